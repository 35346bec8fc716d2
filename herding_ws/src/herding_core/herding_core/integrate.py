"""An adaptive Dormand-Prince 5(4) integrator for the continuous world between control steps.

The 1/d^3 couplings of eq. (1) make the sheep dynamics stiff when agents come close; forward
Euler at the control period would invent breaches. The step size adapts to the error
tolerance, so close encounters get small steps and open ground large ones.

Written here rather than taken from scipy's ``solve_ivp`` (the same RK45 tableau) because the world
needs what solve_ivp does not give cheaply: the step size carried from one control period to the
next (``h0``), a look at the state after every accepted step (``observe``: the clearance between
frames), and no scipy in the core. tests/core/test_integrate.py pins it to scipy's RK45 on eq. (1).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

# Dormand-Prince 5(4) tableau.
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
]
_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
_E = _B - np.array([5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])


class IntegrationError(RuntimeError):
    """The step size fell below what the tolerance allows in floating point."""


def dopri45(
    fun: Callable[[float, np.ndarray], np.ndarray],
    y0: np.ndarray,
    T: float,
    rtol: float = 1e-7,
    atol: float = 1e-9,
    h0: float | None = None,
    observe: Callable[[np.ndarray], None] | None = None,
    max_steps: int = 100_000,
) -> tuple[np.ndarray, int, float]:
    """Integrate y' = fun(t, y) over [0, T]. Returns (y(T), accepted steps, last step size).

    ``observe`` sees the state after every accepted step (for breach checks between frames).
    """
    y = np.array(y0, dtype=float)
    t, h = 0.0, (h0 if h0 else T)
    h = min(h, T)
    k = np.empty((7, y.size))
    k[0] = fun(0.0, y)
    steps = 0
    # A step that lands within round-off of T ends the period: what is left (1e-18 s, say) is no
    # step to take, and a step that small would read as the step size collapsing.
    end = T - 1e-14 * max(1.0, T)
    while t < end:
        if t + h > T:
            h = T - t
        for s in range(1, 7):
            k[s] = fun(t + _C[s] * h, y + h * (np.asarray(_A[s]) @ k[:s]))
        y_new = y + h * (_B @ k)
        err_vec = h * (_E @ k)
        scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
        err = float(np.sqrt(np.mean((err_vec / scale) ** 2)))
        if not np.isfinite(err):
            err = np.inf
        if err <= 1.0:
            t += h
            y = y_new
            k[0] = k[6]  # first same as last
            steps += 1
            if observe is not None:
                observe(y)
            if steps >= max_steps:
                raise IntegrationError(f"more than {max_steps} steps for one period of {T:g} s")
        factor = 0.9 * err**-0.2 if err > 0 else 5.0
        h *= min(5.0, max(0.2, factor))
        if h < 1e-14 * max(1.0, t):
            raise IntegrationError(f"step size {h:.3g} s at t = {t:.6g} s")
    return y, steps, h
