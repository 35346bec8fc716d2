"""The three controllers: closed forms against proxsuite, Algorithm 1 against eq. (12)."""

import itertools

import numpy as np
import proxsuite
import pytest

from conftest import PAPER_GAINS, make_controller, random_state, solve_rows
from herding_core.assignment import assign_sheep_to_dogs, hungarian
from herding_core.barrier import Zones, herding_rows
from herding_core.controllers import Problem, QPStatus, min_norm_halfplanes, violation
from herding_core.dual_subgradient import DualAgent, solve_dual
from herding_core.dynamics import Boids
from herding_core.graph import complete_graph, metropolis_weights
from herding_core.scenario import DualSettings

X_G0 = np.array([0.0, 0.0])  # goal inside the zone: the constraints bite
ZONE = Zones.of([[0.0, 0.0]], [0.6])
MODEL = Boids(PAPER_GAINS, X_G0)


def centralized(rows):
    """eq. (12) on these rows: velocities (n, 2) and the first dog's command (they share status)."""
    n = rows.A.shape[1]
    u, cmds = solve_rows(make_controller("centralized", n, 1), rows)
    return u, cmds[0]


def dual(rows, W, K_max=500, tol=1e-4, step="accelerated", agent=None, warm_start=True):
    """Algorithm 1 for every dog in one agent: its result (u (n, 2), status, rounds)."""
    n = rows.A.shape[1]
    settings = DualSettings(K_max=K_max, tol=tol, step=step)
    agent = agent or DualAgent(range(n), n, settings, warm_start=warm_start)
    return solve_dual(rows.normalized(), W, settings, agent=agent)


def _active_rows(rng, m, n, zones=ZONE, min_active=1, alpha=3.0, beta=2.0):
    """Random states where at least ``min_active`` rows are violated by u = 0."""
    while True:
        x_S, x_D = random_state(rng, m, n)
        rows = herding_rows(x_S, x_D, MODEL, zones, 0.1, alpha, beta)
        if (rows.b < 0).sum() >= min_active:
            return rows


def _proxsuite_min_norm(a, b):
    qp = proxsuite.proxqp.dense.QP(a.shape[1], 0, a.shape[0])
    qp.settings.eps_abs = 1e-12
    qp.init(2 * np.eye(a.shape[1]), np.zeros(a.shape[1]), None, None, a, None, b)
    qp.solve()
    return np.asarray(qp.results.x)


def test_min_norm_halfplanes_closed_form_equals_proxsuite(rng):
    for R in (1, 2, 3):
        a = rng.normal(size=(200, R, 2))
        b = rng.normal(size=(200, R))
        u, feasible = min_norm_halfplanes(a, b)
        for k in np.flatnonzero(feasible)[:60]:
            np.testing.assert_allclose(u[k], _proxsuite_min_norm(a[k], b[k]), atol=1e-6)
        if R == 1:
            assert feasible.all()  # one row with a != 0 is always feasible (Theorem 1)


def test_one_row_takes_a_shorter_path_to_the_same_answer_bit_for_bit(rng):
    """With one row a problem (one zone: eq. 14, a dog's step every frame), min_norm_halfplanes
    answers without building every candidate: its answer and feasibility are those of the
    general path to the bit, at every scale, for rows of zero norm, b of either sign, b within
    the feasibility tolerance of 0, and non-finite rows (which take the general path)."""
    from herding_core import controllers as c

    K = 4000
    a = rng.normal(size=(K, 1, 2)) * 10.0 ** rng.integers(-8, 9, size=(K, 1, 1))
    b = rng.normal(size=(K, 1)) * 10.0 ** rng.integers(-12, 9, size=(K, 1))
    a[::17] = 0.0
    a[5::23, 0, 0] = 0.0
    b[::13] = 0.0
    b[3::29] = -0.5 * c.FEAS_TOL
    b[7::31] = -0.0
    a[11::37, 0, 1] = 1e-200
    norm2 = np.einsum("krc,krc->kr", a, a)
    safe = np.where(norm2 > 0, norm2, 1.0)
    proj = a * (np.minimum(b, 0.0) / safe)[..., None]
    for rows in (slice(None), slice(0, 1), slice(7, 8)):
        got = c.min_norm_halfplanes(a[rows], b[rows])
        want = c._vertices(a[rows], b[rows], norm2[rows], proj[rows])
        assert got[0].tobytes() == want[0].tobytes() and np.array_equal(got[1], want[1])
    assert not c.min_norm_halfplanes(np.zeros((1, 1, 2)), np.array([[-1.0]]))[1][0]  # 0 . u <= -1
    bad = np.array([[[np.inf, 1.0]], [[np.nan, 0.0]], [[1.0, 1.0]]]), np.array([[-1.0], [-1.0], [-np.inf]])
    with np.errstate(invalid="ignore", over="ignore"):
        u, feasible = c.min_norm_halfplanes(*bad)
    assert np.isfinite(u).all() and not feasible[1]


def test_min_norm_halfplanes_reports_an_empty_intersection_with_a_finite_answer():
    a = np.array([[[1.0, 0.0], [-1.0, 0.0]]])  # x <= -1 and -x <= -1: no point
    b = np.array([[-1.0, -1.0]])
    u, feasible = min_norm_halfplanes(a, b)
    assert not feasible[0]
    assert np.all(np.isfinite(u))


def test_approach_1_equals_proxsuite_on_each_dogs_qp(rng):
    """eq. (14): the closed form of each dog's QP (its sheep's rows, b^H with the others' u)."""
    zones = Zones.of([[0, 0], [2.5, 1.0]], [0.6, 0.4])
    for _ in range(20):
        rows = _active_rows(rng, 3, 3, zones)
        dog_of = np.array([2, 0, 1])
        u_est = rng.normal(size=(3, 2))
        ctrl = make_controller("one_to_one", 3, 3, dog_of=dog_of)
        u, _ = solve_rows(ctrl, rows, u_est)
        for k in range(3):
            mine = np.flatnonzero(dog_of[rows.sheep] == k)
            expected = _proxsuite_min_norm(rows.A[mine, k], rows.b_H(k, u_est)[mine])
            np.testing.assert_allclose(u[k], expected, atol=1e-6)
            # what dog k's own process computes: its command alone
            (own,) = ctrl.solve(Problem(rows, u_est, np.ones(3, bool)), [k])
            assert own.status == QPStatus.SOLVED
            np.testing.assert_allclose(own.u, u[k], atol=1e-12)


def test_hungarian_is_optimal_against_brute_force(rng):
    for m, n in [(3, 3), (4, 5), (5, 5), (2, 6)]:
        for _ in range(10):
            cost = rng.uniform(size=(m, n))
            col = hungarian(cost)
            assert len(set(col)) == m
            best = min(sum(cost[i, p[i]] for i in range(m)) for p in itertools.permutations(range(n), m))
            assert cost[np.arange(m), col].sum() == pytest.approx(best)


def test_assignment_refuses_fewer_dogs_than_sheep():
    with pytest.raises(ValueError, match="at least as many dogs as sheep"):
        assign_sheep_to_dogs(np.zeros((2, 2)), np.ones((3, 2)))


def test_centralized_qp_meets_every_row_and_is_min_norm(rng):
    for _ in range(20):
        rows = _active_rows(rng, 3, 2, min_active=1)
        u, r = centralized(rows)
        assert r.status == QPStatus.SOLVED and not r.fallback
        assert violation(rows, u) <= 1e-6 * max(1.0, np.abs(rows.b).max())
        expected = _proxsuite_min_norm(rows.A_C, rows.b)
        np.testing.assert_allclose(u.ravel(), expected, rtol=1e-4, atol=1e-6 * np.abs(expected).max())
        assert r.solve_time > 0


def test_centralized_qp_is_warm_started_across_steps(rng):
    rows = _active_rows(rng, 4, 3, min_active=2)
    ctrl = make_controller("centralized", 3, 1)
    u1, (first, *_) = solve_rows(ctrl, rows)
    u2, (again, *_) = solve_rows(ctrl, rows)
    assert again.status == QPStatus.SOLVED
    assert again.iterations <= first.iterations
    np.testing.assert_allclose(u2, u1, atol=1e-6)


def test_infeasible_centralized_qp_says_so_and_gives_the_slack_fallback():
    """Two sheep that need opposite pushes from one dog: no command meets both rows."""
    x_S = np.array([[1.0, 0.0], [-1.0, 0.0]])
    x_D = np.array([[0.0, 0.9]])
    rows = herding_rows(x_S, x_D, MODEL, ZONE, 0.1, 1.0, 1.0)
    # Make both rows demand motion the other's row forbids: A_1 = -A_0 direction, b < 0.
    A = rows.A.copy()
    A[1] = -A[0]
    b = np.array([-1.0, -1.0])
    bad = type(rows)(A, b, rows.h, rows.sheep, rows.zone, rows.f)
    u, r = centralized(bad)
    assert r.status == QPStatus.INFEASIBLE
    assert r.fallback
    assert np.all(np.isfinite(u))
    assert violation(bad, u) > 0
    assert r.barrier_met is False
    # The fallback is the penalized least-violation command: here the two rows cancel, u ~ 0.
    assert np.linalg.norm(u) < 1e-3


def test_metropolis_weights_are_doubly_stochastic():
    line = np.zeros((4, 4), dtype=bool)
    for i in range(3):
        line[i, i + 1] = line[i + 1, i] = True
    W = metropolis_weights(line)
    np.testing.assert_allclose(W.sum(axis=0), 1)
    np.testing.assert_allclose(W.sum(axis=1), 1)
    assert np.all(W >= 0) and np.allclose(W, W.T)
    np.testing.assert_allclose(metropolis_weights(complete_graph(3)), np.full((3, 3), 1 / 3))


@pytest.mark.parametrize("n,m", [(2, 3), (3, 3), (2, 4)])
def test_dual_subgradient_reaches_the_centralized_solution(rng, n, m):
    """Algorithm 1's output within 1e-3 (relative) of eq. (12)'s solution, complete graph."""
    for _ in range(5):
        rows = _active_rows(rng, m, n, min_active=2)
        ref, st = centralized(rows)
        assert st.status == QPStatus.SOLVED
        r = dual(rows, metropolis_weights(complete_graph(n)), K_max=5000, tol=1e-7, step="accelerated")
        err = np.linalg.norm(r.u - ref) / max(np.linalg.norm(ref), 1e-9)
        assert err < 1e-3, f"relative error {err:.2e} after {r.rounds} rounds"


def test_dual_subgradient_paper_rule_on_a_line_graph_closes_in(rng):
    """Any connected graph: the paper's rule, with Metropolis weights, gets closer with rounds."""
    rows = _active_rows(rng, 3, 3, min_active=2)
    ref, _ = centralized(rows)
    line = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], dtype=bool)
    errs = []
    for K in (10, 1000, 10000):
        r = dual(rows, metropolis_weights(line), K_max=K, tol=0.0, step="diminishing", warm_start=False)
        errs.append(np.linalg.norm(r.u - ref) / np.linalg.norm(ref))
    assert errs[2] < errs[1] < errs[0]


def test_dual_subgradient_paper_rule_moves_toward_the_solution(rng):
    """The paper's diminishing step converges, slowly: closer after more rounds."""
    rows = _active_rows(rng, 3, 2, min_active=1)
    ref, _ = centralized(rows)
    errs = []
    for K in (10, 300, 3000):
        r = dual(rows, metropolis_weights(complete_graph(2)), K_max=K, tol=0.0, step="diminishing", warm_start=False)
        errs.append(np.linalg.norm(r.u - ref) / np.linalg.norm(ref))
    assert errs[2] < errs[0]
    assert errs[2] < 0.5


def test_dual_warm_start_takes_fewer_rounds_than_cold(rng):
    """Two nearby control steps: starting from the previous multipliers saves rounds."""
    x_S, x_D = random_state(rng, 3, 2)
    while True:
        x_S, x_D = random_state(rng, 3, 2)
        rows = herding_rows(x_S, x_D, MODEL, ZONE, 0.1, 3.0, 2.0)
        if (rows.b < 0).sum() >= 1:
            break
    nxt = herding_rows(x_S + 0.002, x_D - 0.001, MODEL, ZONE, 0.1, 3.0, 2.0)
    W = metropolis_weights(complete_graph(2))
    agent = DualAgent(range(2), 2, DualSettings(K_max=5000, tol=1e-6))
    dual(rows, W, K_max=5000, tol=1e-6, agent=agent)
    warm_r = dual(nxt, W, K_max=5000, tol=1e-6, agent=agent)
    cold_r = dual(nxt, W, K_max=5000, tol=1e-6, warm_start=False)
    assert warm_r.rounds < cold_r.rounds
    np.testing.assert_allclose(warm_r.u, cold_r.u, rtol=1e-2, atol=1e-3)


def test_violation_is_positive_exactly_when_a_row_fails(rng):
    rows = _active_rows(rng, 2, 2)
    assert violation(rows, np.zeros((2, 2))) > 0
    ok, _ = centralized(rows)
    assert violation(rows, ok) <= 1e-6 * max(1.0, np.abs(rows.b).max())
