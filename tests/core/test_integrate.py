"""dopri45, the world's hand-written Dormand-Prince 5(4), against scipy's RK45 (the same method)
on eq. (1): the capped Boids herd with dogs driving through it, close encounters included."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from conftest import PAPER_GAINS, random_state
from herding_core.dynamics import Boids
from herding_core.integrate import IntegrationError, dopri45


def herd_ode(m: int, n: int, u_D: np.ndarray, sheep_max_speed: float | None):
    model = Boids(PAPER_GAINS, np.array([-1.5, 0.0]), sheep_max_speed)

    def fun(_t, y):
        x_S, x_D = y[: 2 * m].reshape(m, 2), y[2 * m :].reshape(n, 2)
        return np.concatenate([model.velocity(x_S, x_D).ravel(), u_D.ravel()])

    return fun


@pytest.mark.parametrize("cap", [None, 0.2], ids=["eq1", "eq1-capped"])
@pytest.mark.parametrize("seed", range(4))
def test_dopri45_agrees_with_scipys_rk45_on_eq_1(seed, cap):
    rng = np.random.default_rng(seed)
    m, n = 4, 3
    x_S, x_D = random_state(rng, m, n, min_sep=0.2)
    centre = x_S.mean(axis=0)
    u_D = 0.6 * (centre - x_D) / np.linalg.norm(centre - x_D, axis=1, keepdims=True)  # the dogs drive in
    fun, y0, T = herd_ode(m, n, u_D, cap), np.concatenate([x_S.ravel(), x_D.ravel()]), 1.0
    ref = solve_ivp(fun, (0.0, T), y0, method="RK45", rtol=1e-12, atol=1e-14).y[:, -1]
    tight, _, _ = dopri45(fun, y0, T, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(tight, ref, rtol=0, atol=1e-10)
    y, steps, h = dopri45(fun, y0, T)  # the world's tolerances (world.RTOL, world.ATOL)
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-6)
    scipy_steps = solve_ivp(fun, (0.0, T), y0, method="RK45", rtol=1e-7, atol=1e-9).t.size - 1
    assert steps <= 3 * scipy_steps + 3 and h > 0  # the same method: no more work than scipy's, to a factor


def test_dopri45_carries_the_step_size_and_sees_every_accepted_step():
    fun = lambda _t, y: -y  # noqa: E731
    seen = []
    y, steps, h = dopri45(fun, np.array([1.0]), 2.0, observe=lambda y: seen.append(float(y[0])))
    assert len(seen) == steps and seen[-1] == y[0] == pytest.approx(np.exp(-2.0), abs=1e-8)
    _, again, _ = dopri45(fun, y, 2.0, h0=h)  # starts from the last step size: no growing again
    assert again <= steps


def test_a_collapsing_step_is_an_error_naming_the_time():
    with pytest.raises(IntegrationError, match=r"step size .* at t = "):
        dopri45(lambda t, y: np.array([1.0 / (1.0 - t) ** 3]), np.array([0.0]), 2.0)
