"""Dog-to-sheep assignment for approach 1: a minimum-cost matching (Hungarian method).

Every dog runs this on the same mocap frame and gets the same answer: the algorithm is
deterministic (ties go to the lower index), so no negotiation is needed.
"""

from __future__ import annotations

import math

import numpy as np


def hungarian(cost: np.ndarray) -> np.ndarray:
    """Minimum-cost assignment of rows to columns for an (n, m) cost with n <= m.

    Returns ``col`` (n,) with ``col[r]`` the column given to row r. Shortest augmenting path
    with potentials (Jonker-Volgenant form), O(n^2 m), on Python floats: at the sizes of a herd
    a scalar loop beats array operations, whose per-call cost dominates there (the guard nominal
    matches dogs to sheep every frame); scipy's linear_sum_assignment is not imported because its
    import costs every node process memory (docs/PERFORMANCE.md, "Figures behind the code's
    choices"). Ties go to the lower index.
    """
    cost = np.asarray(cost, dtype=float)
    n, m = cost.shape
    if n > m:
        raise ValueError(f"hungarian: {n} rows cannot each get one of {m} columns")
    if not np.all(np.isfinite(cost)):
        raise ValueError("hungarian: cost has non-finite entries")
    c = cost.tolist()
    u = [0.0] * (n + 1)  # row potentials (1-based; 0 is the virtual row)
    v = [0.0] * (m + 1)  # column potentials
    row_of = [0] * (m + 1)  # row_of[j] = 1-based row matched to column j; 0 = free
    way = [0] * (m + 1)
    for i in range(1, n + 1):
        row_of[0] = i
        j0 = 0
        minv = [math.inf] * (m + 1)
        used = [False] * (m + 1)
        while True:
            used[j0] = True
            i0 = row_of[j0]
            row, u_i = c[i0 - 1], u[i0]
            delta, j1 = math.inf, 0
            for j in range(1, m + 1):
                if not used[j]:
                    reduced = row[j - 1] - u_i - v[j]
                    if reduced < minv[j]:
                        minv[j], way[j] = reduced, j0
                    if minv[j] < delta:
                        delta, j1 = minv[j], j
            for j in range(m + 1):
                if used[j]:
                    u[row_of[j]] += delta
                    v[j] -= delta
                else:
                    minv[j] -= delta
            j0 = j1
            if row_of[j0] == 0:
                break
        while j0:  # augment along the path
            j1 = way[j0]
            row_of[j0] = row_of[j1]
            j0 = j1
    col = np.empty(n, dtype=int)
    for j in range(1, m + 1):
        if row_of[j]:
            col[row_of[j] - 1] = j - 1
    return col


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
