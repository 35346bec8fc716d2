"""Closed loop, in-process: the paper's controllers on the scenario library.

Every library scenario is one where the sheep breach without dogs (checked first). Some the
faithful controllers hold; others they do not, and those are kept as recorded facts: the run
completes, its numbers are finite, and the summary reports the breach. Coordinates were
fixed before these tests were written; see docs/RESULTS.md for the numbers.
"""

import json
import math

import numpy as np
import pytest

from conftest import SCENARIOS
from herding_core.barrier import clearance
from herding_core.engine import clearance_without_dogs, simulate
from herding_core.scenario import load_scenario


def _scenario(name, **changes):
    return load_scenario(SCENARIOS / f"{name}.yaml").with_(**changes)


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.stem)
def test_without_dogs_the_sheep_breach(path):
    s = load_scenario(path)
    clear = clearance_without_dogs(s)
    assert clear < 0, f"{s.name}: sheep stay out even without dogs (clearance {clear:.3f})"


HELD = [
    ("goal_in_zone_2v2", "centralized", 0.05),
    ("goal_in_zone_2v2", "one_to_one", 0.05),
    ("goal_in_zone_2v2", "dual_subgradient", 0.05),
    ("goal_in_zone_3v3", "centralized", 0.05),
    ("goal_in_zone_3v3", "dual_subgradient", 0.05),
    pytest.param("goal_in_zone_3v3", "one_to_one", 0.01, marks=pytest.mark.slow),
    ("paper_2v2", "one_to_one", 0.05),
    pytest.param("paper_4v4_two_zones", "one_to_one", 0.01, marks=pytest.mark.slow),
]


@pytest.mark.parametrize(
    "name,controller,dt", HELD, ids=[f"{n}-{c}-{d}" for n, c, d in (getattr(h, "values", h) for h in HELD)]
)
def test_faithful_controllers_keep_every_sheep_out(name, controller, dt):
    run = simulate(_scenario(name, controller=controller, dt=dt))
    s = run.summary()
    assert run.ended == "completed"
    assert not s["breached"], f"min clearance {s['min_zone_clearance']:.3f} m"
    assert s["min_zone_clearance"] > 0
    assert s["fallback_steps"] == 0


BREACHED = [
    # Fewer dogs than sheep, goal beyond the zone: the centralized QP has no feasibility guarantee.
    ("underactuated_2v4", "centralized", 0.05),
    # Fast sheep, far dogs: the min-norm answer is a huge speed held for a whole period.
    ("fast_sheep_2v2", "one_to_one", 0.05),
    # Approach 1 at 20 Hz: b^H feeds the other dogs' last velocities back; the loop diverges.
    ("goal_in_zone_3v3", "one_to_one", 0.05),
    ("paper_3v3", "one_to_one", 0.05),
]


def test_breaches_list_each_sheep_seen_inside_once_in_the_order_they_got_in():
    """summary.json's ``breaches`` from the frames alone: a sheep that walks in and out is listed
    once with its first frame inside; a frame where a sheep was not seen (NaN) neither starts nor
    ends its time inside; a run that stays out has none."""
    from herding_core.summary import breaches

    s = _scenario("paper_2v2")
    (cx, cy), R = s.zone_centers[0], s.zone_radii[0]
    t = [0.0, 0.1, 0.2, 0.3, 0.4]
    out = [cx + R + 1.0, cy]
    a = [out, [cx + R - 0.1, cy], [np.nan, np.nan], [cx, cy], out]  # in at 0.1 s, 0.6 m deep at 0.3 s
    b = [out, out, out, [cx - R + 0.05, cy], out]  # in at 0.3 s only
    x_S = np.array([[p, q] for p, q in zip(a, b, strict=True)])
    got = breaches(s, t, x_S)
    assert [(e["sheep"], e["t_in"], e["frames_inside"]) for e in got] == [
        (s.sheep[0].name, 0.1, 2),
        (s.sheep[1].name, 0.3, 1),
    ]
    assert got[0]["min_clearance"] == pytest.approx(-R) and got[0]["x_in"] == a[1] and got[0]["zone"] == 0
    assert breaches(s, t, np.full_like(x_S, 5.0)) == [] and breaches(s, [], np.zeros((0, 2, 2))) == []


def test_runaway_speeds_are_recorded_in_the_summary():
    s = simulate(_scenario("fast_sheep_2v2")).summary()
    assert s["steps_over_100_m_s"] > 0
    assert s["max_commanded_speed"] is None or s["max_commanded_speed"] > 100


def test_halving_the_integrator_tolerance_changes_no_reported_result(monkeypatch):
    import herding_core.world as world

    base = simulate(_scenario("goal_in_zone_2v2")).summary()
    monkeypatch.setattr(world, "RTOL", world.RTOL / 10)
    monkeypatch.setattr(world, "ATOL", world.ATOL / 10)
    fine = simulate(_scenario("goal_in_zone_2v2")).summary()
    assert fine["breached"] == base["breached"]
    assert fine["min_zone_clearance"] == pytest.approx(base["min_zone_clearance"], abs=1e-5)
    assert fine["dog_path_length"] == pytest.approx(base["dog_path_length"], rel=1e-4)


def test_a_period_whose_last_step_lands_within_round_off_of_its_end_completes():
    """Steps that add up to 1e-18 s short of the period are the period (they raised a collapsed
    step size: 3 of 80 2 v 4 runs at dt 0.01 ended integration_failed so)."""
    from herding_core.integrate import dopri45

    y, steps, _ = dopri45(lambda t, y: np.zeros_like(y), np.ones(1), 0.01, h0=0.0020218847516188564)
    assert y[0] == 1.0 and steps == 2
    from herding_core.scenario import parse_scenario
    from herding_core.starts import Ranges, random_scenario

    r = Ranges(n_dogs=2, n_sheep=4, max_speed=0.8, sheep_max_speed=0.2, mode="robust", dt=0.01, duration=9.1)
    run = simulate(parse_scenario(random_scenario(r, "centralized", 20), "seed 20"))
    assert run.ended == "completed", run.notes


def test_unicycle_dogs_with_a_speed_limit_run_and_stay_finite():
    s = _scenario("goal_in_zone_2v2").with_(kinematics="unicycle", max_speed=0.8)
    run = simulate(s)
    assert run.ended == "completed"
    assert max(np.max(np.linalg.norm(u, axis=1)) for u in run.u_cmd) <= 0.8 + 1e-9
    assert all(np.all(np.abs(th) <= np.pi) for th in run.theta)


def test_arena_5v5_goal_in_zone_ends_in_the_papers_deadlock():
    """Fig. 6: five sheep whose goal is the zone's centre come to a stop outside the zone."""
    from herding_core.dynamics import sheep_dynamics

    s = _scenario("arena_one_to_one_5v5_goal_in_zone")
    run = simulate(s)
    summary = run.summary()
    assert run.ended == "completed" and not summary["breached"]
    assert summary["min_zone_clearance"] > 0
    f = sheep_dynamics(run.x_S[-1], run.x_D[-1], s.x_G, s.gains)
    assert np.max(np.linalg.norm(f, axis=1)) < 0.01  # stopped
    assert np.max(np.linalg.norm(run.x_S[-1] - run.x_S[-20], axis=1)) < 0.01


@pytest.mark.parametrize("name,controller,dt", BREACHED, ids=[f"{n}-{c}-{d}" for n, c, d in BREACHED])
def test_recorded_breaches_complete_with_finite_numbers(name, controller, dt):
    run = simulate(_scenario(name, controller=controller, dt=dt))
    assert run.ended == "completed"
    assert all(np.all(np.isfinite(x)) for x in run.x_S + run.x_D)
    assert all(np.all(np.isfinite(u)) for u in run.u_cmd)
    on_disk = json.loads(json.dumps(run.summary()))  # summary.json's content
    assert on_disk["min_zone_clearance"] < 0
    assert on_disk["breached"] is True
    for key in ("min_h", "min_zone_clearance", "sim_time", "wall_time", "steps"):
        assert isinstance(on_disk[key], (int, float)) and math.isfinite(on_disk[key]), key
    # who got in, when and how deep: each entry is its sheep's first frame inside a zone
    clear = np.array([clearance(x, run.scenario.zones).min(axis=1) for x in run.x_S])  # (K, m)
    names = [b.name for b in run.scenario.sheep]
    assert on_disk["breaches"] and [b["t_in"] for b in on_disk["breaches"]] == sorted(
        b["t_in"] for b in on_disk["breaches"]
    )
    assert {b["sheep"] for b in on_disk["breaches"]} == {names[i] for i in np.flatnonzero((clear < 0).any(axis=0))}
    for b in on_disk["breaches"]:
        i = names.index(b["sheep"])
        k = int(np.argmax(clear[:, i] < 0))
        assert b["t_in"] == run.t[k] and b["x_in"] == run.x_S[k][i].tolist()
        assert b["frames_inside"] == int((clear[:, i] < 0).sum())
        assert b["min_clearance"] == clear[:, i].min() >= on_disk["min_zone_clearance"]
