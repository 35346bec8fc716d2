"""Robust mode (robust.py): speed limits inside the problem, exact slack, the capped sheep model."""

import numpy as np
import pytest

from conftest import PAPER_GAINS, SCENARIOS, make_controller, random_state, solve_rows
from herding_core.assignment import assign_sheep_to_dogs
from herding_core.barrier import Zones, herding_rows
from herding_core.controllers import violation
from herding_core.dual_subgradient import DualAgent, solve_dual
from herding_core.dynamics import Boids, saturate_model, sheep_dynamics, sheep_jacobians
from herding_core.engine import simulate
from herding_core.graph import complete_graph, metropolis_weights
from herding_core.qp import project_polygon, speed_polygon
from herding_core.robust import guard_targets, guard_velocity
from herding_core.scenario import DualSettings, RobustSettings, ScenarioError, load_scenario, parse_scenario

ZONE = Zones.of([[0.0, 0.0]], [0.6])
X_G = np.array([0.0, 0.0])


def _rows(rng, m, n, v_S=None, zones=ZONE):
    x_S, x_D = random_state(rng, m, n)
    model = Boids(PAPER_GAINS, X_G, v_S)
    return herding_rows(x_S, x_D, model, zones, 0.1, 3.0, 2.0, capped=v_S is not None), x_S, x_D


def _solve(name, rows, st=None, u_est=None, u_nom=None, dog_of=None):
    """Velocities (n, 2) and commands of the controller ``name`` on these rows (st: robust mode)."""
    n = rows.A.shape[1]
    m = int(rows.sheep.max()) + 1
    return solve_rows(make_controller(name, n, m, robust=st, dog_of=dog_of), rows, u_est, u_nom)


def _robust_dual(rows, st, K_max=300, tol=1e-5, u_nom=None):
    n = rows.A.shape[1]
    settings = DualSettings(K_max=K_max, tol=tol)
    agent = DualAgent(range(n), n, settings, st)
    return solve_dual(rows.normalized(), metropolis_weights(complete_graph(n)), settings, st, u_nom, agent)


def _speeds(u):
    return np.hypot(u[:, 0], u[:, 1])


@pytest.mark.parametrize("v_max", [0.4, 0.8])
def test_robust_never_commands_a_dog_above_its_top_speed(rng, zones, v_max):
    """Property over random states, one and two zones, with and without the guard nominal."""
    st = RobustSettings(max_speed=v_max)
    worst = 0.0
    for trial in range(60):
        m, n = rng.integers(2, 5), rng.integers(2, 5)
        z = ZONE if trial % 2 else zones
        rows, x_S, x_D = _rows(rng, m, n, v_S=0.2, zones=z)
        u_nom = guard_velocity(x_S, x_D, rows.f, z, guard_targets(x_S, x_D, z, None), st) if trial % 3 else None
        results = [_solve("centralized", rows, st, u_nom=u_nom)[0]]
        results.append(_robust_dual(rows, st).u)
        if n >= m:
            dog_of = assign_sheep_to_dogs(x_D, x_S)
            results.append(_solve("one_to_one", rows, st, rng.normal(size=(n, 2)), u_nom, dog_of)[0])
        for u in results:
            assert np.all(np.isfinite(u))
            worst = max(worst, _speeds(u).max())
    assert worst <= v_max * (1 + 1e-9)
    assert worst > 0.9 * v_max  # the limit was reached: the property was exercised


def test_polygon_projection_is_the_nearest_point_of_the_polygon(rng):
    N, c = speed_polygon(0.5, 16)
    u = rng.normal(scale=1.0, size=(400, 2))
    p = project_polygon(u, N, c)
    assert np.all(p @ N.T <= c + 1e-12)
    inside = np.all(u @ N.T <= c, axis=1)
    np.testing.assert_array_equal(p[inside], u[inside])
    # Nothing in the polygon is nearer: compare with a dense sampling of it.
    g = np.stack(np.meshgrid(np.linspace(-0.5, 0.5, 201), np.linspace(-0.5, 0.5, 201)), -1).reshape(-1, 2)
    g = g[np.all(g @ N.T <= c, axis=1)]
    for k in np.flatnonzero(~inside)[:40]:
        assert np.linalg.norm(u[k] - p[k]) <= np.min(np.linalg.norm(g - u[k], axis=1)) + 1e-9


def test_slack_is_zero_and_the_answer_the_papers_when_the_faithful_qp_is_feasible_within_the_limit(rng):
    """Same objective as eq. (12) (guard_distance 0): the exact penalty changes nothing while the
    hard problem is feasible inside the speed polygon."""
    st = RobustSettings(max_speed=2.0, guard_distance=0.0)
    N, c = speed_polygon(st.max_speed, st.sides)
    checked = 0
    for _ in range(3000):
        rows, x_S, x_D = _rows(rng, 3, 3)
        u_f, (faithful, *_) = _solve("centralized", rows)
        if faithful.fallback or not np.all(u_f @ N.T <= c - 1e-6) or np.abs(u_f).max() < 1e-3:
            continue
        checked += 1
        u_r, (r, *_) = _solve("centralized", rows, st)
        assert r.slack <= 1e-7
        np.testing.assert_allclose(u_r, u_f, atol=1e-6)
        d = _robust_dual(rows, st, K_max=20000, tol=1e-9)
        np.testing.assert_allclose(d.u, u_f, atol=1e-3)
        dog_of = assign_sheep_to_dogs(x_D, x_S)
        u_est = rng.normal(scale=0.3, size=(3, 2))
        u_one, one = _solve("one_to_one", rows, u_est=u_est, dog_of=dog_of)
        if not any(c_.fallback for c_ in one) and np.all(u_one @ N.T <= c - 1e-6):
            u_o, o = _solve("one_to_one", rows, st, u_est=u_est, dog_of=dog_of)
            assert max(c_.slack for c_ in o) <= 1e-7
            np.testing.assert_allclose(u_o, u_one, atol=1e-6)
        if checked >= 25:
            break
    assert checked >= 25


def test_slack_is_reported_when_the_limit_makes_a_row_unreachable(rng):
    st = RobustSettings(max_speed=0.05, guard_distance=0.0)
    for _ in range(200):
        rows, *_ = _rows(rng, 3, 3)
        u_f, (faithful, *_) = _solve("centralized", rows)
        if not faithful.fallback and _speeds(u_f).max() > 1.0:
            break
    u, (r, *_) = _solve("centralized", rows, st)
    assert r.slack > 0
    assert violation(rows, u) > 0 and r.barrier_met is False  # the rows are not met, and the result says so
    assert _speeds(u).max() <= 0.05 * (1 + 1e-9)


def test_capped_model_jacobians_match_finite_differences(rng):
    x_S, x_D = random_state(rng, 3, 2)
    x_G = np.array([-3.0, 0.0])
    v = 0.3

    def f_sat(xs, xd):
        f = sheep_dynamics(xs, xd, x_G, PAPER_GAINS)
        s = np.hypot(f[:, 0], f[:, 1])
        return f * np.minimum(1.0, v / s)[:, None]

    f = sheep_dynamics(x_S, x_D, x_G, PAPER_GAINS)
    fs, J_S, J_D = saturate_model(f, *sheep_jacobians(x_S, x_D, PAPER_GAINS), v)
    np.testing.assert_allclose(fs, f_sat(x_S, x_D))
    eps = 1e-6
    for j in range(3):
        for c in range(2):
            d = np.zeros_like(x_S)
            d[j, c] = eps
            num = (f_sat(x_S + d, x_D) - f_sat(x_S - d, x_D)) / (2 * eps)
            np.testing.assert_allclose(J_S[j, :, :, c], num, atol=1e-5)
    for lo in range(2):
        for c in range(2):
            d = np.zeros_like(x_D)
            d[lo, c] = eps
            num = (f_sat(x_S, x_D + d) - f_sat(x_S, x_D - d)) / (2 * eps)
            np.testing.assert_allclose(J_D[lo, :, :, c], num, atol=1e-5)


def test_guard_nominal_heads_for_the_zone_side_of_its_sheep():
    x_S = np.array([[1.5, 0.0]])
    st = RobustSettings(max_speed=0.8)
    targets = np.array([0])
    f = np.zeros((1, 2))
    # A dog already at the guard point stays; one beyond the sheep goes round it, not through it.
    at_guard = guard_velocity(x_S, np.array([[1.3, 0.0]]), f, ZONE, targets, st)
    np.testing.assert_allclose(at_guard, 0.0, atol=1e-12)
    x_D = np.array([[2.0, 0.01]])  # behind the sheep, seen from the zone
    closest = np.inf
    for _ in range(800):
        u = guard_velocity(x_S, x_D, f, ZONE, targets, st)
        assert np.hypot(*u[0]) <= 0.8 + 1e-12
        x_D = x_D + 0.01 * u
        closest = min(closest, float(np.linalg.norm(x_D - x_S)))
    np.testing.assert_allclose(x_D, [[1.3, 0.0]], atol=1e-3)  # arrived at the guard point
    assert closest > 0.19  # and never drove through the sheep on the way


# -- scenarios --------------------------------------------------------------------------


HELD = [
    ("goal_in_zone_2v2", "centralized"),
    ("goal_in_zone_2v2", "one_to_one"),
    ("goal_in_zone_2v2", "dual_subgradient"),
    ("paper_2v2", "one_to_one"),
]


@pytest.mark.parametrize("name,controller", HELD, ids=[f"{n}-{c}" for n, c in HELD])
def test_robust_mode_runs_a_held_paper_scenario_like_the_faithful_mode_when_no_limit_binds(name, controller):
    """Robust mode with the paper's objective (guard_distance 0), a top speed above anything the
    faithful run asked for, and no sheep cap: the same trajectory, no slack."""
    s = load_scenario(SCENARIOS / f"{name}.yaml").with_(controller=controller)
    faithful = simulate(s)
    peak = faithful.summary()["max_commanded_speed"]
    assert not faithful.summary()["breached"]
    limit = 2.0 * peak / np.cos(np.pi / 16) + 1.0
    opts = s.robust.__class__(guard_distance=0.0)
    robust = simulate(s.with_(mode="robust", max_speed=limit, robust=opts))
    r = robust.summary()
    assert r["slack_steps"] == 0
    assert not r["breached"]
    tol = 1e-3 if controller == "dual_subgradient" else 1e-5
    np.testing.assert_allclose(np.array(robust.x_S), np.array(faithful.x_S), atol=tol)
    np.testing.assert_allclose(np.array(robust.x_D), np.array(faithful.x_D), atol=tol)


def _base(**over):
    d = {
        "name": "t",
        "controller": "one_to_one",
        "duration": 1.0,
        "dt": 0.05,
        "goal": [-1.5, 0.0],
        "zones": [{"center": [0.0, 0.0], "radius": 0.6}],
        "sheep": [{"name": "sheep_0", "position": [1.5, 0.0]}],
        "dogs": [{"name": "dog_0", "position": [1.2, 0.5]}],
        "robot": {"max_speed": 0.8},
    }
    d.update(over)
    return d


def test_scenario_mode_key_and_its_refusals():
    s = parse_scenario(_base(mode="robust", robust={"guard_distance": 0.3, "sides": 8}))
    assert s.mode == "robust" and s.robust_settings().guard_distance == 0.3 and s.robust_settings().max_speed == 0.8
    assert parse_scenario(_base()).mode == "faithful"
    bad = [
        (_base(mode="robust", robot={}), "robot.max_speed"),
        (_base(mode="fast"), "'mode'"),
        (_base(mode="robust", robust={"sides": 3}), "robust.sides"),
        (_base(mode="robust", robust={"margin": -0.1}), "robust.margin"),
        (_base(mode="robust", robust={"slack": 1}), "robust.slack"),
        (_base(mode="robust", robust={"guard_distance": float("nan")}), "robust.guard_distance"),
    ]
    for data, key in bad:
        with pytest.raises(ScenarioError, match=key.replace(".", r"\.")):
            parse_scenario(data, "f.yaml")


@pytest.mark.slow
def test_arena_4v4_two_zones_robust_twin_holds_where_the_faithful_one_breaches():
    faithful = simulate(load_scenario(SCENARIOS / "arena_one_to_one_4v4_two_zones.yaml")).summary()
    run = simulate(load_scenario(SCENARIOS / "arena_robust_one_to_one_4v4_two_zones.yaml"))
    robust = run.summary()
    assert faithful["breached"] and not robust["breached"]
    assert robust["min_zone_clearance"] > 0
    assert robust["max_commanded_speed"] <= 0.5 + 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name", ["arena_robust_centralized_2v4", "arena_robust_dual_2v4"])
def test_underactuated_arena_robust_runs_are_recorded_breaches_within_the_limits(name):
    """Two dogs v four sheep: the robust mode still breaches (docs/RESULTS.md says why); the run
    completes, keeps every command within the top speed and reports its slack."""
    run = simulate(load_scenario(SCENARIOS / f"{name}.yaml"))
    s = run.summary()
    assert run.ended == "completed" and s["breached"]
    assert s["max_commanded_speed"] <= 0.5 + 1e-9
    assert s["slack_steps"] > 0 and s["max_slack"] > 0


def test_arrival_assignment_gives_a_threatened_sheep_a_dog_that_can_reach_it_in_time():
    """Seed 319 of the 3 v 3 sweep: by distance, the sheep 0.62 m from the zone gets the dog 2.7 m
    away (3.4 s at 0.8 m/s, the sheep needs 3.1 s at 0.2 m/s); by arrival time it gets one in reach."""
    from herding_core.assignment import assign_by_arrival

    x_S = np.array([[1.111, 0.502], [1.415, -1.244], [1.650, -0.886]])
    x_D = np.array([[0.310, -2.156], [1.535, -0.641], [1.197, -1.575]])
    clear = np.linalg.norm(x_S, axis=1) - 0.6
    assert assign_sheep_to_dogs(x_D, x_S)[0] == 0
    dog_of = assign_by_arrival(x_D, x_S, clear, 0.8, np.full(3, 0.2))
    t_dog = np.linalg.norm(x_S - x_D[dog_of], axis=1) / 0.8
    assert np.all(t_dog < clear / 0.2)
    assert sorted(dog_of) == [0, 1, 2]


# 2 dogs v 4 sheep, centralized, dogs 0.8 / sheep 0.2 m/s (RESULTS' P2 ranges): starts the robust
# mode's guard breaches and robust.herd_turn: 45 holds (found in-process, herd sweep's seeds).
HELD_BY_HERD_TURN = [8, 10]


@pytest.mark.slow
def test_herd_turn_holds_2v4_starts_the_unturned_guard_breaches():
    from herding_core.starts import Ranges, random_scenario

    r = Ranges(n_dogs=2, n_sheep=4, max_speed=0.8, sheep_max_speed=0.2, mode="robust")
    for seed in HELD_BY_HERD_TURN:
        data = random_scenario(r, "centralized", seed)
        assert simulate(parse_scenario(data)).summary()["breached"] is True, seed
        turned = simulate(parse_scenario({**data, "robust": {"herd_turn": 45.0}})).summary()
        assert turned["breached"] is False and turned["max_commanded_speed"] <= 0.8 + 1e-9, seed


def test_herd_side_is_the_side_of_the_zone_to_goal_line_the_herd_is_on():
    from herding_core.robust import guard_law, herd_side

    goal = np.array([-1.5, 0.0])  # the herd comes from +x, the goal beyond the zone at the origin
    assert herd_side(np.array([[1.0, 0.5], [1.2, 0.1]]), ZONE, goal) == 1.0  # right of the line, facing the goal
    assert herd_side(np.array([[1.0, -0.5], [1.2, -0.1]]), ZONE, goal) == -1.0
    # turned by +45 degrees on the herd's side, a dog comes round below its sheep: it pushes it out (+y)
    st = RobustSettings(max_speed=0.8, herd_turn=45.0)
    xs, f = np.array([1.0, 0.5]), np.array([-0.2, 0.0])
    dog = xs + 0.2 * np.array([np.cos(np.radians(206.6 + 45)), np.sin(np.radians(206.6 + 45))])
    u_turned = guard_law(xs, dog, f, ZONE, st, np.radians(45.0))
    u_straight = guard_law(xs, dog, f, ZONE, st)
    assert np.linalg.norm(u_turned - f) < np.linalg.norm(u_straight - f)  # already at its turned guard point


def test_herd_turn_is_read_and_bad_values_refused():
    data = load_scenario(SCENARIOS / "arena_robust_centralized_2v4.yaml")
    assert data.robust.herd_turn == 0.0
    from herding_core.starts import Ranges, random_scenario

    base = random_scenario(
        Ranges(n_dogs=2, n_sheep=4, max_speed=0.8, sheep_max_speed=0.2, mode="robust"), "centralized", 0
    )
    assert parse_scenario({**base, "robust": {"herd_turn": 30}}).robust.herd_turn == 30.0
    with pytest.raises(ScenarioError, match=r"robust\.herd_turn.*within \[-90, 90\]"):
        parse_scenario({**base, "robust": {"herd_turn": 120}})
    with pytest.raises(ScenarioError, match=r"robust\.herd_turn.*does not combine with robust\.predict"):
        parse_scenario({**base, "robust": {"herd_turn": 45, "predict": True}})
    with pytest.raises(ScenarioError, match=r"robust\.herd_turn.*the goal \[0\.0, 0\.0\] is inside a zone"):
        parse_scenario({**base, "goal": [0.0, 0.0], "robust": {"herd_turn": 45}})
