"""Robust mode: what is robust-specific beside the shared controllers.

The faithful controllers ask for whatever velocity the barrier rows demand; a far or weak dog's
answer runs to 1e300 m/s (docs/RESULTS.md). In robust mode (scenario key ``mode: robust``, a
setting of the same controllers) the same rows (eq. 11, row-normalized) are solved with

- the speed limit as a constraint: each dog's velocity lies in the regular ``sides``-gon
  inscribed in the disc of radius ``max_speed`` (``qp.speed_polygon``);
- an exact (L1) slack on every barrier row, weight ``slack_weight``: the problem is always
  feasible; while the hard problem is feasible within the limit, the answer is its answer
  (``controllers.robust_form``; in Algorithm 1 the weight caps the multipliers);
- the rows on the speed-capped sheep model (``SheepModel.linearize(capped=True)``);
- a guard nominal instead of the min-norm objective (here);
- approach 1's assignment on arrival time (``assignment.assign_by_arrival``).
"""

from __future__ import annotations

import numpy as np

from herding_core.assignment import hungarian
from herding_core.barrier import Zones, clearance
from herding_core.scenario import RobustSettings
from herding_core.unicycle import saturate


def guard_targets(x_S: np.ndarray, x_D: np.ndarray, zones: Zones, dog_of: np.ndarray | None) -> np.ndarray:
    """The sheep each dog guards (n,), -1 for none.

    With approach 1's assignment ``dog_of``, a dog guards the sheep it holds nearest to a zone.
    Otherwise the dogs are matched (Hungarian, on distance) to the most threatened sheep, those
    nearest to a zone's edge, one dog per sheep.
    """
    n, m = x_D.shape[0], x_S.shape[0]
    clear = clearance(x_S, zones).min(axis=1)  # (m,)
    out = np.full(n, -1)
    if dog_of is not None:  # each dog's sheep nearest to a zone (the lowest index on a tie)
        order = np.lexsort((np.arange(m), clear, dog_of))  # by dog, then clearance, then index
        first = np.ones(m, dtype=bool)
        first[1:] = dog_of[order[1:]] != dog_of[order[:-1]]
        out[dog_of[order[first]]] = order[first]
        return out
    pick = np.argsort(clear, kind="stable")[: min(n, m)]
    dist = np.linalg.norm(x_D[:, None] - x_S[None, pick], axis=-1)  # (n, len(pick))
    if n <= pick.size:
        out[:] = pick[hungarian(dist)]
    else:
        dogs = hungarian(dist.T)  # one dog per sheep, the rest guard nothing
        out[dogs] = pick
    return out


def herd_side(x_S: np.ndarray, zones: Zones, goal: np.ndarray) -> float:
    """Which side of its nearest zone the herd is on: +1 when its centroid c is to the right of the
    line from that zone's centre x_P to the goal x_G ((c - x_P) x (x_G - x_P) >= 0), else -1. A
    guard direction turned by side * herd_turn (herd_turn > 0) has each dog push its sheep further
    out on that side, the herd as one round it."""
    c = x_S.mean(axis=0)
    z = int(np.argmin(np.linalg.norm(zones.x_P - c, axis=1)))
    r, g = c - zones.x_P[z], np.asarray(goal, float) - zones.x_P[z]
    return 1.0 if r[0] * g[1] - r[1] * g[0] >= 0.0 else -1.0


def guard_velocity(
    x_S: np.ndarray,
    x_D: np.ndarray,
    f: np.ndarray,
    zones: Zones,
    targets: np.ndarray,
    st: RobustSettings,
    goal: np.ndarray | None = None,
) -> np.ndarray:
    """Nominal velocities (n, 2): each dog with a target (``targets`` (n,), -1 for none) to the
    guard point of its sheep (``guard_law``); the others stand still. With ``st.herd_turn`` every
    guard direction is turned by it towards the herd's side of the zone (``herd_side``, which
    needs the sheep's ``goal``)."""
    n = x_D.shape[0]
    u = np.zeros((n, 2))
    k_ = targets >= 0
    if not k_.any() or st.guard_distance <= 0:
        return u
    i = targets[k_]
    turn = 0.0
    if st.herd_turn:
        if goal is None:
            raise ValueError("robust.herd_turn needs the sheep's goal")
        turn = herd_side(x_S, zones, goal) * np.radians(st.herd_turn)
    u[k_] = guard_law(x_S[i], x_D[k_], f[i], zones, st, turn)
    return u


def guard_law(
    xs: np.ndarray, x_D: np.ndarray, f: np.ndarray, zones: Zones, st: RobustSettings, turn: np.ndarray | float = 0.0
) -> np.ndarray:
    """The guard nominal of dogs at ``x_D`` (..., 2), each guarding a sheep at ``xs`` (..., 2)
    moving with ``f`` (..., 2): to the guard point, ``guard_distance`` from the sheep on the side
    of the zones (nearest weighted most), moving with the sheep. (..., 2), within the speed limit.

    In the sheep's polar frame the dog closes the radius and swings round the sheep by the shorter
    way, keeping further out while it is on the far side, so that it does not drive the sheep
    into the zone on its way to the guard point. ``turn`` (radians, (...) or scalar) turns the
    guard direction round the sheep: a dog off the line to the zone pushes its sheep round the
    zone instead of straight back (the predictive guard's plans, predict.py).
    """
    to_zone = zones.x_P - xs[..., None, :]  # (..., Z, 2)
    dist = np.linalg.norm(to_zone, axis=-1)
    dz = dist - zones.R_p
    # Towards the zones, each weighted by 1 / clearance^2: the nearest zone's side with one zone
    # in reach, the side between two zones a sheep is walking between.
    w = 1.0 / np.maximum(dz, 0.05) ** 2
    unit = to_zone / dist[..., None]
    g_dir = np.einsum("...z,...zc->...c", w, unit)
    phi_g = np.arctan2(g_dir[..., 1], g_dir[..., 0]) + turn
    rel = x_D - xs
    phi = np.arctan2(rel[..., 1], rel[..., 0])
    turn_by = phi_g - phi
    dphi = np.arctan2(np.sin(turn_by), np.cos(turn_by))  # wrapped to (-pi, pi]
    # Aim at a point on the circle of radius rho_target round the sheep, at most an eighth of a turn
    # further round from the dog towards the guard direction.
    rho_target = st.guard_distance * (1.0 + np.abs(dphi) / np.pi)
    ang = phi + np.clip(dphi, -np.pi / 4, np.pi / 4)
    aim = xs + rho_target[..., None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    v = f + st.guard_gain * (aim - x_D)
    return saturate(v, st.max_speed)[0]
