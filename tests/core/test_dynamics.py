"""Eq. (1) and its analytic Jacobians against central finite differences."""

import numpy as np
import pytest

from conftest import PAPER_GAINS, random_state
from herding_core.dynamics import SheepGains, sheep_dynamics, sheep_jacobians


def test_sheep_dynamics_matches_eq1_term_by_term():
    x_S = np.array([[1.0, 0.0], [1.0, 1.0]])
    x_D = np.array([[0.0, 0.0]])
    x_G = np.array([-2.0, 0.0])
    g = PAPER_GAINS
    f = sheep_dynamics(x_S, x_D, x_G, g)
    # sheep 0: other sheep at distance 1 straight up; dog at distance 1 to the left.
    expected0 = g.k_S * (1 - g.R_S**3) * np.array([0.0, 1.0]) + g.k_G * (x_G - x_S[0]) + g.k_D * np.array([1.0, 0.0])
    np.testing.assert_allclose(f[0], expected0, rtol=1e-14)
    e = x_S[1] - x_D[0]
    expected1 = (
        g.k_S * (1 - g.R_S**3) * np.array([0.0, -1.0]) + g.k_G * (x_G - x_S[1]) + g.k_D * e / np.linalg.norm(e) ** 3
    )
    np.testing.assert_allclose(f[1], expected1, rtol=1e-14)


def test_sheep_repel_inside_R_S_and_attract_outside():
    g = SheepGains(k_S=1.0, k_G=0.0, k_D=0.1, R_S=0.4)
    far = np.array([[0.0, 0.0], [1.0, 0.0]])
    near = np.array([[0.0, 0.0], [0.2, 0.0]])
    dogs = np.array([[100.0, 100.0]])
    assert sheep_dynamics(far, dogs, np.zeros(2), g)[0, 0] > 0  # pulled toward the other sheep
    assert sheep_dynamics(near, dogs, np.zeros(2), g)[0, 0] < 0  # pushed away


@pytest.mark.parametrize("m,n", [(1, 1), (3, 3), (4, 2), (6, 5)])
def test_jacobians_match_central_differences(rng, m, n):
    x_G = np.array([-3.0, 0.2])
    for _ in range(5):
        x_S, x_D = random_state(rng, m, n)
        J_S, J_D = sheep_jacobians(x_S, x_D, PAPER_GAINS)
        eps = 1e-6
        for j in range(m):
            for c in range(2):
                dx = np.zeros_like(x_S)
                dx[j, c] = eps
                fd = (
                    sheep_dynamics(x_S + dx, x_D, x_G, PAPER_GAINS) - sheep_dynamics(x_S - dx, x_D, x_G, PAPER_GAINS)
                ) / (2 * eps)
                np.testing.assert_allclose(J_S[j, :, :, c], fd, rtol=1e-6, atol=1e-6 * np.abs(J_S).max())
        for dog in range(n):
            for c in range(2):
                dx = np.zeros_like(x_D)
                dx[dog, c] = eps
                fd = (
                    sheep_dynamics(x_S, x_D + dx, x_G, PAPER_GAINS) - sheep_dynamics(x_S, x_D - dx, x_G, PAPER_GAINS)
                ) / (2 * eps)
                np.testing.assert_allclose(J_D[dog, :, :, c], fd, rtol=1e-6, atol=1e-6 * np.abs(J_D).max())


def test_dog_jacobian_is_never_singular(rng):
    """Theorem 1, possibility 1: det J^D_ki != 0 at any finite distance, so A^H != 0."""
    for _ in range(50):
        x_S, x_D = random_state(rng, 1, 1, min_sep=0.05)
        _, J_D = sheep_jacobians(x_S, x_D, PAPER_GAINS)
        d = np.linalg.norm(x_S[0] - x_D[0])
        # det(k_D Q) with Q = I/d^3 - 3 e e^T / d^5 has eigenvalues 1/d^3 and -2/d^3.
        np.testing.assert_allclose(np.linalg.det(J_D[0, 0]), -2 * PAPER_GAINS.k_D**2 / d**6, rtol=1e-9)
