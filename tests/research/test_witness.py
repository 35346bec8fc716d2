"""What is winnable, from the other side of the bound: a witness (a dog trajectory within the speed
limits under which no sheep gets in), searched for offline and checked on the simulator's world."""

import csv
import json
from dataclasses import replace

import numpy as np
import pytest

from herding_core.catalog import resolve
from herding_core.engine import simulate
from herding_core.scenario import load_scenario, parse_scenario
from herding_core.starts import Ranges, random_scenario
from herding_research.winnable import WitnessSearch, predicted_clearance, race_bound, search_witness
from herding_research.witness import find_witness, start_trajectory
from herding_sim.cli import main as herd

# 2 dogs v 4 sheep, centralized, dogs 0.8 / sheep 0.2 m/s (RESULTS' P2), cut to 8 s: the robust
# mode breaches seed 15 (-0.18 m) and this cheap search finds a trajectory that holds it.
P2 = Ranges(n_dogs=2, n_sheep=4, max_speed=0.8, sheep_max_speed=0.2, mode="robust", duration=8.0)
CHEAP = WitnessSearch(iterations=40, samples=128)


def sheep_walking_in(duration: float = 3.0):
    """A sheep on the zone's edge walking straight in, its only dog 6 m away: the bound calls it lost."""
    data = random_scenario(
        Ranges(n_dogs=1, n_sheep=1, max_speed=0.8, sheep_max_speed=0.4, mode="robust"), "one_to_one", 0
    )
    data.update(
        duration=duration,
        sheep=[{"name": "sheep_0", "position": [0.75, 0.0]}],
        dogs=[{"name": "dog_0", "position": [0.5, 6.0]}],
        barrier={"r": 0.05},
    )
    return data


@pytest.mark.parametrize("name", ["arena_robust_dual_2v4", "sweep"])
def test_a_replay_of_a_runs_velocities_is_that_run(name):
    """A replay takes the path of a controller's commands to the world (a unicycle's map and wheel
    limits included), so replaying what a controller sent gives its run, bit for bit."""
    if name == "sweep":
        s = parse_scenario(random_scenario(replace(P2, duration=3.0), "centralized", 15))
    else:
        s = load_scenario(resolve(name)).with_(duration=3.0)
    run = simulate(s)
    again = simulate(s, replay=np.array(run.u_cmd))
    assert len(again.x_S) == len(run.x_S) == s.steps + 1
    for a, b in zip(run.x_S + run.x_D, again.x_S + again.x_D, strict=True):
        np.testing.assert_array_equal(a, b)
    assert again.min_clearance == run.min_clearance


@pytest.mark.parametrize("name", ["arena_robust_dual_2v4", "sweep"])
def test_the_searchs_rollout_of_a_runs_velocities_predicts_that_runs_clearance(name):
    """The search plans on what the world does with its velocities: single integrators, or unicycles
    as their bridges drive them (the near-identity map, the wheel limit), within 1 cm over 3 s."""
    if name == "sweep":
        s = parse_scenario(random_scenario(replace(P2, duration=3.0), "centralized", 15))
    else:
        s = load_scenario(resolve(name)).with_(duration=3.0)
    run = simulate(s)
    predicted = predicted_clearance(s, np.array(run.u_cmd)[None], substeps=4)
    assert predicted.shape == (1, len(s.sheep))
    assert predicted.min() == pytest.approx(run.min_clearance, abs=0.01)


def test_a_replay_refuses_velocities_over_the_top_speed_or_of_the_wrong_shape():
    s = parse_scenario(random_scenario(replace(P2, duration=1.0), "centralized", 15))
    U = np.zeros((s.steps, 2, 2))
    U[3, 1] = [0.6, 0.6]  # 0.85 m/s
    with pytest.raises(ValueError, match=r"exceeds robot\.max_speed"):
        simulate(s, replay=U)
    with pytest.raises(ValueError, match="a replay is 20 finite velocities of 2 dogs"):
        simulate(s, replay=np.zeros((19, 2, 2)))


@pytest.mark.parametrize("name", ["arena_robust_dual_2v4", "sweep"])
def test_a_nominal_from_outside_of_the_guards_own_nominals_is_the_robust_run(name):
    """simulate(nominal=U) puts U in place of the guard nominal, into the same robust QP: given the
    nominals the guard itself chose at the run's frames, it gives that run, bit for bit."""
    from herding_core.herding import HerdingController

    if name == "sweep":
        s = parse_scenario(random_scenario(replace(P2, duration=3.0), "centralized", 15))
    else:
        s = load_scenario(resolve(name)).with_(duration=3.0)
    run = simulate(s)
    ctrl = HerdingController(s)
    n = len(s.dogs)
    U = np.array(
        [ctrl.problem(x_S, x_D, np.zeros((n, 2))).u_nom for x_S, x_D in zip(run.x_S[:-1], run.x_D[:-1], strict=True)]
    )
    again = simulate(s, nominal=U)
    for a, b in zip(run.x_S + run.x_D, again.x_S + again.x_D, strict=True):
        np.testing.assert_array_equal(a, b)
    other = simulate(s, nominal=np.zeros_like(U))  # a nominal that asks for nothing: the barrier's own answer
    assert not np.array_equal(np.array(other.x_D), np.array(run.x_D))
    assert np.hypot(*np.array(other.u_cmd).reshape(-1, 2).T).max() <= s.max_speed * (1 + 1e-9)


def test_a_row_of_nan_in_a_nominal_from_outside_is_that_dogs_own_nominal():
    """What a dog node gives its QP when a dog's nominal is late (/<dog>/nominal_velocity): the
    guard's for that dog, the planner's for the others; a non-finite nominal is refused."""
    from herding_core.herding import HerdingController

    s = parse_scenario(random_scenario(replace(P2, duration=1.0), "centralized", 15))
    ctrl = HerdingController(s)
    u_est = np.zeros((2, 2))
    own = ctrl.problem(s.x_S0, s.x_D0, u_est).u_nom
    planned = np.array([[0.3, -0.2], [np.nan, np.nan]])
    got = ctrl.problem(s.x_S0, s.x_D0, u_est, u_nom=planned).u_nom
    np.testing.assert_array_equal(got, [planned[0], own[1]])
    np.testing.assert_array_equal(ctrl.problem(s.x_S0, s.x_D0, u_est, u_nom=np.full((2, 2), np.nan)).u_nom, own)
    with pytest.raises(ValueError, match="a nominal from outside is finite"):
        ctrl.problem(s.x_S0, s.x_D0, u_est, u_nom=np.array([[np.inf, 0.0], [0.0, 0.0]]))
    # the predictive guard plans for the dog asked that has no nominal from outside, as without one
    r = replace(P2, n_dogs=3, n_sheep=3, sheep_max_speed=0.4, duration=1.0, robust=(("predict", True),))
    s = parse_scenario(random_scenario(r, "one_to_one", 0))  # dog 1 takes a plan here
    ctrl, u_est = HerdingController(s), np.zeros((3, 2))
    alone = ctrl.problem(s.x_S0, s.x_D0, u_est, [1])
    mixed = ctrl.problem(s.x_S0, s.x_D0, u_est, [1], u_nom=np.array([[0.3, -0.2], [np.nan] * 2, [np.nan] * 2]))
    np.testing.assert_array_equal(mixed.u_nom[:2], [[0.3, -0.2], alone.u_nom[1]])
    assert alone.predicted[1] and mixed.predicted[1] and mixed.predicted[0]


def test_a_nominal_from_outside_is_robust_modes_and_is_checked():
    s = parse_scenario(random_scenario(replace(P2, duration=1.0), "centralized", 15))
    with pytest.raises(ValueError, match="a nominal is 20 finite velocities of 2 dogs"):
        simulate(s, nominal=np.zeros((20, 3, 2)))
    with pytest.raises(ValueError, match="give a replay or a nominal"):
        simulate(s, nominal=np.zeros((20, 2, 2)), replay=np.zeros((20, 2, 2)))
    faithful = parse_scenario(random_scenario(replace(P2, duration=1.0, mode="faithful"), "centralized", 15))
    with pytest.raises(ValueError, match=r"the robust QP's \(mode: robust\)"):
        simulate(faithful, nominal=np.zeros((20, 2, 2)))


def test_a_witness_holds_a_start_the_robust_mode_breaches():
    s = parse_scenario(random_scenario(P2, "centralized", 15))
    robust = simulate(s)
    assert robust.summary()["breached"] is True
    w = find_witness(s, (CHEAP,), start=robust)
    assert w.held and w.by == "search" and w.controller_min_clearance == robust.min_clearance < 0
    summary = w.run.summary()
    assert summary["breached"] is False and summary["breaches"] == [] and w.min_clearance > 0
    speeds = np.hypot(*np.array(w.run.u_cmd).reshape(-1, 2).T)
    assert speeds.max() <= s.max_speed + 1e-12  # within the speed limit, every period
    assert "winnable: a witness holds it" in w.describe()
    # and the same velocities as the robust QP's nominal, the barrier with the last word
    through = simulate(s, nominal=np.array(w.run.u_cmd)).min_clearance
    assert w.through_barrier == through and w.record()["through_barrier"] == through
    assert f"as the robust QP's nominal it {'still holds' if through > 0 else 'breaches'}" in w.describe()


def test_no_witness_is_found_where_the_bound_calls_the_start_lost():
    """The two sides never both claim a start: the bound's lost start has no trajectory that holds it."""
    s = parse_scenario(sheep_walking_in())
    assert race_bound(s).lost
    w = find_witness(s, (CHEAP,))
    assert not w.held and w.min_clearance < 0 and w.describe().startswith("undecided")


def test_a_start_its_controller_holds_is_its_own_witness():
    s = parse_scenario(random_scenario(replace(P2, duration=2.0), "centralized", 0))
    w = find_witness(s, (CHEAP,))
    assert w.held and w.by == "controller" and w.searches == 0


def test_the_search_needs_a_top_speed_and_a_trajectory_of_the_runs_shape():
    s = parse_scenario(random_scenario(replace(P2, duration=1.0), "centralized", 15))
    with pytest.raises(ValueError, match=r"the run needs \(20, 2, 2\)"):
        search_witness(s, np.zeros((10, 2, 2)), CHEAP)
    with pytest.raises(ValueError, match=r"robot\.max_speed is null"):
        search_witness(s.with_(max_speed=None, mode="faithful"), np.zeros((20, 2, 2)), CHEAP)
    assert start_trajectory(simulate(s)).shape == (20, 2, 2)


def test_herd_winnable_prints_the_bound_and_writes_the_search(tmp_path, capsys):
    import yaml

    path = tmp_path / "walking_in.yaml"
    path.write_text(yaml.safe_dump(sheep_walking_in(duration=1.5)))
    assert herd(["winnable", str(path)]) == 0
    assert "the bound: lost: sheep_0 is in by t =" in capsys.readouterr().err
    out = tmp_path / "w"
    assert herd(["winnable", str(path), "--search", "--out", str(out), "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert "its controller (one_to_one, robust, in-process): BREACHED" in err and "undecided" in err
    record = json.loads((out / "witness.json").read_text())
    assert record["held"] is False and record["bound"].startswith("lost") and record["searches"] == 1
    assert json.loads((out / "summary.json").read_text())["breached"] is True
    assert np.load(out / "velocities.npy").shape == (30, 1, 2)  # what herd run --nominal takes
    assert herd(["winnable", "paper_2v2"]) == 2  # faithful: no top speed to reason on
    assert "needs robot.max_speed" in capsys.readouterr().err


def test_herd_winnable_searches_every_breached_start_of_a_sweep_and_resumes(tmp_path, capsys, monkeypatch):
    """`herd winnable --search --sweep DIR`: a witness looked for on each start the sweep breached, its
    record in DIR/witness.jsonl as it ends and a held witness's velocities beside it; a second call
    searches nothing again. A sweep without a top speed is refused by name."""
    from herding_research import sweep as sw
    from herding_research import witness
    from herding_research.executor import InProcess

    real = witness.find_witness
    monkeypatch.setattr(witness, "find_witness", lambda s, *a, **k: real(s, (CHEAP,)))  # in-process: --jobs 1
    sw.sweep(P2, ["centralized"], 1, 15, tmp_path, InProcess(), progress=False)  # breached
    breached = [r for r in csv.DictReader((tmp_path / "runs.csv").open()) if r["breached"] == "True"]
    assert [int(r["seed"]) for r in breached] == [15]
    assert herd(["winnable", "--search", "--sweep", str(tmp_path), "--jobs", "1"]) == 0
    out, err = capsys.readouterr()
    assert "1 breached starts, 0 searched before, 1 to search" in err
    assert "centralized: 1 breached starts searched: 1 winnable" in out
    (record,) = map(json.loads, (tmp_path / "witness.jsonl").read_text().splitlines())
    assert record["seed"] == 15 and record["from"] == "centralized" and record["held"] is True
    s = parse_scenario(random_scenario(P2, "centralized", 15))
    assert simulate(s, replay=np.load(tmp_path / "witness" / "centralized" / "15.npy")).min_clearance > 0
    assert herd(["winnable", "--search", "--sweep", str(tmp_path), "--jobs", "1"]) == 0
    assert "1 searched before, 0 to search" in capsys.readouterr().err
    assert len((tmp_path / "witness.jsonl").read_text().splitlines()) == 1
    faithful = tmp_path / "faithful"
    sw.sweep(Ranges(n_dogs=1, n_sheep=1, duration=0.5), ["centralized"], 1, 0, faithful, InProcess(), progress=False)
    assert herd(["winnable", "--search", "--sweep", str(faithful), "--jobs", "1"]) == 2
    assert "no top speed (max_speed)" in capsys.readouterr().err
    assert herd(["winnable", "paper_2v2", "--search", "--sweep", str(tmp_path)]) == 2  # one or the other
