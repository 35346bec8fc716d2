"""The barrier h, its derivatives and the constraint rows (eqs. 3-13), checked independently."""

import numpy as np
import pytest

from conftest import PAPER_GAINS, random_state
from herding_core.barrier import Zones, choose_poles, hd, hdd, hdef, herding_rows
from herding_core.dynamics import Boids, sheep_dynamics, sheep_jacobians

X_G = np.array([-3.0, 0.5])
MODEL = Boids(PAPER_GAINS, X_G)
R = 0.1


def _flow_h(x_S, x_D, u_D, zones, tau):
    """h along the exact flow for time tau, dogs moving at u_D: RK4 with tiny steps."""

    def deriv(xs, xd):
        return sheep_dynamics(xs, xd, X_G, PAPER_GAINS)

    xs, xd = x_S.copy(), x_D.copy()
    steps = 20
    dt = tau / steps
    for _ in range(steps):
        k1 = deriv(xs, xd)
        k2 = deriv(xs + 0.5 * dt * k1, xd + 0.5 * dt * u_D)
        k3 = deriv(xs + 0.5 * dt * k2, xd + 0.5 * dt * u_D)
        k4 = deriv(xs + dt * k3, xd + dt * u_D)
        xs = xs + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        xd = xd + dt * u_D
    return hdef(xs, zones, R)


@pytest.mark.parametrize("m,n", [(2, 2), (3, 2), (4, 4)])
def test_hd_and_hdd_match_derivatives_of_h_along_the_flow(rng, zones, m, n):
    for _ in range(5):
        x_S, x_D = random_state(rng, m, n)
        u_D = rng.normal(size=(n, 2))
        f = sheep_dynamics(x_S, x_D, X_G, PAPER_GAINS)
        J_S, J_D = sheep_jacobians(x_S, x_D, PAPER_GAINS)
        h0 = hdef(x_S, zones, R)
        tau = 1e-5
        fd1 = (_flow_h(x_S, x_D, u_D, zones, tau) - _flow_backward(x_S, x_D, u_D, zones, tau)) / (2 * tau)
        tau = 2e-4
        fd2 = (_flow_h(x_S, x_D, u_D, zones, tau) - 2 * h0 + _flow_backward(x_S, x_D, u_D, zones, tau)) / tau**2
        np.testing.assert_allclose(hd(x_S, f, zones), fd1, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(hdd(x_S, f, J_S, J_D, u_D, zones), fd2, rtol=2e-3, atol=2e-3)


def _flow_backward(x_S, x_D, u_D, zones, tau):
    """h along the flow run backwards in time for tau (central differences need both sides)."""

    def deriv(xs, xd):
        return -sheep_dynamics(xs, xd, X_G, PAPER_GAINS)

    xs, xd = x_S.copy(), x_D.copy()
    steps = 20
    dt = tau / steps
    for _ in range(steps):
        k1 = deriv(xs, xd)
        k2 = deriv(xs + 0.5 * dt * k1, xd - 0.5 * dt * u_D)
        k3 = deriv(xs + 0.5 * dt * k2, xd - 0.5 * dt * u_D)
        k4 = deriv(xs + dt * k3, xd - dt * u_D)
        xs = xs + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        xd = xd - dt * u_D
    return hdef(xs, zones, R)


def test_row_holds_exactly_when_the_second_order_barrier_condition_holds(rng, zones):
    """A^C u <= b^C  <=>  h'' + alpha h' + beta h >= 0, with h'' from finite differences of h."""
    alpha, beta = 3.0, 2.0
    agree = 0
    for _ in range(40):
        m, n = 3, 2
        x_S, x_D = random_state(rng, m, n)
        u_D = rng.normal(scale=3.0, size=(n, 2))
        rows = herding_rows(x_S, x_D, MODEL, zones, R, alpha, beta)
        lhs = np.einsum("rlk,lk->r", rows.A, u_D) - rows.b  # <= 0 means the row holds
        tau = 2e-4
        hp = _flow_h(x_S, x_D, u_D, zones, tau).reshape(-1)
        hm = _flow_backward(x_S, x_D, u_D, zones, tau).reshape(-1)
        h0 = hdef(x_S, zones, R).reshape(-1)
        cbf = (hp - 2 * h0 + hm) / tau**2 + alpha * (hp - hm) / (2 * tau) + beta * h0
        # The row is exactly -cbf / 2.
        np.testing.assert_allclose(lhs, -cbf / 2, rtol=1e-3, atol=1e-3 * max(1.0, np.abs(cbf).max()))
        clear = np.abs(cbf) > 1e-2 * max(1.0, np.abs(cbf).max())
        assert np.array_equal((lhs <= 0)[clear], (cbf >= 0)[clear])
        agree += clear.sum()
    assert agree > 100


def test_several_zones_stack_rows_sheep_major(rng):
    zones = Zones.of([[0, 0], [3, 0], [0, 3]], [0.6, 0.5, 0.4])
    x_S, x_D = random_state(rng, 2, 2)
    rows = herding_rows(x_S, x_D, MODEL, zones, R, 2.0, 1.0)
    assert rows.A.shape == (6, 2, 2)
    np.testing.assert_array_equal(rows.sheep, [0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(rows.zone, [0, 1, 2, 0, 1, 2])
    for z in range(3):
        single = herding_rows(x_S, x_D, MODEL, Zones.of([zones.x_P[z]], [zones.R_p[z]]), R, 2.0, 1.0)
        np.testing.assert_allclose(rows.A[rows.zone == z], single.A)
        np.testing.assert_allclose(rows.b[rows.zone == z], single.b)


def test_b_H_moves_the_other_dogs_terms_to_the_right(rng, zones):
    """eq. (13) from eq. (11): A_k u_k <= b^C - sum_{l != k} A_l u_l."""
    x_S, x_D = random_state(rng, 3, 3)
    u = rng.normal(size=(3, 2))
    rows = herding_rows(x_S, x_D, MODEL, zones, R, 2.0, 1.0)
    full = np.einsum("rlk,lk->r", rows.A, u) - rows.b
    for k in range(3):
        np.testing.assert_allclose(rows.A[:, k] @ u[k] - rows.b_H(k, u), full, atol=1e-10)


def test_auto_poles_satisfy_conditions_5_and_7(rng):
    zones = Zones.of([[0, 0]], [0.6])
    for _ in range(20):
        x_S, x_D = random_state(rng, 3, 3)
        pc = choose_poles(x_S, x_D, MODEL, zones, R)
        assert pc.problems() == []
        h0 = hdef(x_S, zones, R)
        f = sheep_dynamics(x_S, x_D, X_G, PAPER_GAINS)
        J_S, J_D = sheep_jacobians(x_S, x_D, PAPER_GAINS)
        hd0 = hd(x_S, f, zones)
        hdd0 = hdd(x_S, f, J_S, J_D, np.zeros_like(x_D), zones)
        assert np.all(pc.p1 > -hd0 / h0) and pc.p1 > 0
        assert np.all(pc.p2 > -(hdd0 + pc.p1 * hd0) / (hd0 + pc.p1 * h0)) and pc.p2 > 0
        assert pc.alpha == pytest.approx(pc.p1 + pc.p2) and pc.beta == pytest.approx(pc.p1 * pc.p2)


def test_given_poles_that_violate_the_conditions_are_reported():
    zones = Zones.of([[0, 0]], [0.6])
    x_S = np.array([[1.5, 0.0]])  # running at the zone
    x_D = np.array([[3.0, 3.0]])
    pc = choose_poles(x_S, x_D, MODEL, zones, R, p1=0.01, p2=0.01)
    problems = pc.problems()
    assert any("condition (5)" in p for p in problems)
