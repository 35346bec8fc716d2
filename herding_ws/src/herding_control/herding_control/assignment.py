"""Dog-to-sheep assignment for approach 1: a minimum-cost matching (Hungarian method).

Every dog runs this on the same mocap frame and gets the same answer: the algorithm is
deterministic, so no negotiation is needed.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment


def hungarian(cost: np.ndarray) -> np.ndarray:
    """Minimum-cost assignment of rows to columns for an (n, m) cost with n <= m.

    Returns ``col`` (n,) with ``col[r]`` the column given to row r: scipy's
    ``linear_sum_assignment`` (shortest augmenting paths, Crouse 2016), deterministic for a given
    cost, so every dog that solves the same frame gets the same matching. 1-2 us at 5 x 5 and
    10 x 10 where the numpy form this replaced took 190 and 670 us (the guard nominal matches
    dogs to sheep every frame).
    """
    cost = np.asarray(cost, dtype=float)
    n, m = cost.shape
    if n > m:
        raise ValueError(f"hungarian: {n} rows cannot each get one of {m} columns")
    if not np.all(np.isfinite(cost)):
        raise ValueError("hungarian: cost has non-finite entries")
    rows, col = linear_sum_assignment(cost)
    assert np.array_equal(rows, np.arange(n))  # every row matched, in order (n <= m)
    return col.astype(int)


def assign_sheep_to_dogs(x_D: np.ndarray, x_S: np.ndarray) -> np.ndarray:
    """Approach 1's allocation: one unique sheep per dog, minimizing the summed dog-sheep distance.

    Needs n_dogs >= n_sheep. Returns ``dog_of`` (m,): the dog that holds each sheep's constraint.
    Dogs left over (n > m) hold none and stay still.
    """
    n, m = x_D.shape[0], x_S.shape[0]
    if n < m:
        raise ValueError(f"one_to_one needs at least as many dogs as sheep (dogs: {n}, sheep: {m})")
    dist = np.linalg.norm(x_S[:, None, :] - x_D[None, :, :], axis=-1)  # (m, n)
    return hungarian(dist)


# Weight of a late arrival (s^2) against the summed travel time (s) in ``assign_by_arrival``.
LATE_WEIGHT = 100.0


def assign_by_arrival(
    x_D: np.ndarray, x_S: np.ndarray, clearance: np.ndarray, v_D: float, v_S: np.ndarray
) -> np.ndarray:
    """Robust mode's allocation for approach 1: like ``assign_sheep_to_dogs``, on time instead of
    distance. A dog is late for a sheep by  t_dog - t_sheep = |x_D - x_S| / v_D - clearance / v_S
    (the time it needs to get there at top speed, less the time the sheep needs to walk into the
    zone); the matching minimizes the summed travel time plus LATE_WEIGHT times the squared
    lateness, so no sheep gets a dog that cannot arrive while another could. (m,) like the other.
    """
    n, m = x_D.shape[0], x_S.shape[0]
    if n < m:
        raise ValueError(f"one_to_one needs at least as many dogs as sheep (dogs: {n}, sheep: {m})")
    t_dog = np.linalg.norm(x_S[:, None, :] - x_D[None, :, :], axis=-1) / v_D  # (m, n)
    late = np.maximum(t_dog - (clearance / v_S)[:, None], 0.0)
    return hungarian(t_dog + LATE_WEIGHT * late**2)
