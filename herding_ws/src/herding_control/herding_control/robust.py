"""Robust mode: the paper's three controllers with each dog's top speed inside the problem.

The faithful controllers (``controllers.py``) ask for whatever velocity the barrier rows
demand; a far or weak dog's answer runs to 1e300 m/s (docs/RESULTS.md). Here the same rows
(eq. 11, row-normalized) are solved with

- the speed limit as a constraint: each dog's velocity lies in the regular ``sides``-gon
  inscribed in the disc of radius ``max_speed`` (so |u_k| <= max_speed always);
- an exact (L1) slack on every barrier row, weight ``slack_weight``: the problem is always
  feasible; when the hard problem is feasible within the limit and its multipliers are below
  the weight, the slack is zero and the answer is the hard problem's (an exact penalty);
- a sampled-data margin: every row is tightened by ``margin`` (normalized units, m/s), so that
  a command held over a period keeps some room before the next one.

The same problem is solved three ways, as the paper does with its min-norm problem:
``RobustCentralized`` (one QP over all dogs, eq. 12 with the limits), ``robust_one_to_one_dog``
(approach 1: a dog's own rows with b^H, eq. 13) and ``robust_dual_round`` (Algorithm 1, where the
slack bounds each multiplier by the weight and each dog projects its primal step on its polygon).
"""

from __future__ import annotations

import time

import numpy as np
import proxsuite

from herding_control.assignment import hungarian
from herding_control.barrier import HerdingRows, Zones, clearance
from herding_control.controllers import ControlResult, DualState, QPStatus, dual_round, dual_step, violation
from herding_control.scenario import RobustSettings
from herding_control.unicycle import saturate

# Quadratic weight on the slack beside the L1 weight: keeps the QP strictly convex and leaves
# the penalty exact (the slack stays 0 while a row's multiplier is below slack_weight).
SLACK_CURVATURE = 1.0


def speed_polygon(max_speed: float, sides: int) -> tuple[np.ndarray, np.ndarray]:
    """Normals ``N`` (sides, 2) and offsets ``c`` (sides,) of the polygon N u <= c inscribed in
    the disc |u| <= max_speed (its vertices on the circle)."""
    ang = 2.0 * np.pi * (np.arange(sides) + 0.5) / sides
    N = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return N, np.full(sides, max_speed * np.cos(np.pi / sides))


def project_polygon(u: np.ndarray, N: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Euclidean projection of each row of u (K, 2) onto the polygon N u <= c (convex, centred)."""
    u = np.asarray(u, float)
    inside = np.all(u @ N.T <= c + 1e-12, axis=1)
    if inside.all():
        return u.copy()
    # Vertices v_j = intersection of edges j-1 and j; project onto every edge segment, keep the nearest.
    ang = np.arctan2(N[:, 1], N[:, 0])
    half = np.pi / N.shape[0]
    R = c[0] / np.cos(half)
    verts = R * np.stack([np.cos(ang - half), np.sin(ang - half)], axis=1)  # (S, 2)
    nxt = np.roll(verts, -1, axis=0)
    d = nxt - verts  # (S, 2)
    w = u[:, None, :] - verts[None]  # (K, S, 2)
    tt = np.clip(np.einsum("ksc,sc->ks", w, d) / np.einsum("sc,sc->s", d, d), 0.0, 1.0)
    p = verts[None] + tt[..., None] * d[None]
    dist = np.einsum("ksc,ksc->ks", u[:, None] - p, u[:, None] - p)
    best = p[np.arange(u.shape[0]), np.argmin(dist, axis=1)]
    return np.where(inside[:, None], u, best)


def guard_targets(x_S: np.ndarray, x_D: np.ndarray, zones: Zones, dog_of: np.ndarray | None) -> np.ndarray:
    """The sheep each dog guards (n,), -1 for none.

    With approach 1's assignment ``dog_of``, a dog guards the sheep it holds nearest to a zone.
    Otherwise the dogs are matched (Hungarian, on distance) to the most threatened sheep, those
    nearest to a zone's edge, one dog per sheep.
    """
    n, m = x_D.shape[0], x_S.shape[0]
    clear = clearance(x_S, zones).min(axis=1)  # (m,)
    out = np.full(n, -1)
    if dog_of is not None:
        for k in range(n):
            mine = np.flatnonzero(dog_of == k)
            if mine.size:
                out[k] = mine[np.argmin(clear[mine])]
        return out
    pick = np.argsort(clear, kind="stable")[: min(n, m)]
    dist = np.linalg.norm(x_D[:, None] - x_S[None, pick], axis=-1)  # (n, len(pick))
    if n <= pick.size:
        out[:] = pick[hungarian(dist)]
    else:
        dogs = hungarian(dist.T)  # one dog per sheep, the rest guard nothing
        out[dogs] = pick
    return out


def guard_velocity(
    x_S: np.ndarray, x_D: np.ndarray, f: np.ndarray, zones: Zones, targets: np.ndarray, st: RobustSettings
) -> np.ndarray:
    """Nominal velocities (n, 2): each dog to the guard point of its sheep, `guard_distance` from
    the sheep on the side of the zones (nearest weighted most), moving with the sheep (f).

    In the sheep's polar frame the dog closes the radius and swings round the sheep by the shorter
    way, keeping further out while it is on the far side, so that it does not drive the sheep
    into the zone on its way to the guard point. Clipped to the speed limit.
    """
    n = x_D.shape[0]
    u = np.zeros((n, 2))
    k_ = targets >= 0
    if not k_.any() or st.guard_distance <= 0:
        return u
    i = targets[k_]
    xs = x_S[i]
    to_zone = zones.x_P[None] - xs[:, None]  # (K, Z, 2)
    dz = np.linalg.norm(to_zone, axis=-1) - zones.R_p
    # Towards the zones, each weighted by 1 / clearance^2: the nearest zone's side with one zone
    # in reach, the side between two zones a sheep is walking between.
    w = 1.0 / np.maximum(dz, 0.05) ** 2
    unit = to_zone / np.linalg.norm(to_zone, axis=-1, keepdims=True)
    g_dir = np.einsum("kz,kzc->kc", w, unit)
    phi_g = np.arctan2(g_dir[:, 1], g_dir[:, 0])
    rel = x_D[k_] - xs
    phi = np.arctan2(rel[:, 1], rel[:, 0])
    dphi = np.angle(np.exp(1j * (phi_g - phi)))
    # Aim at a point on the circle of radius rho_target round the sheep, at most an eighth of a turn
    # further round from the dog towards the guard direction.
    rho_target = st.guard_distance * (1.0 + np.abs(dphi) / np.pi)
    ang = phi + np.clip(dphi, -np.pi / 4, np.pi / 4)
    aim = xs + rho_target[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    v = f[i] + st.guard_gain * (aim - x_D[k_])
    u[k_] = saturate(v, st.max_speed)[0]
    return u


class RobustQP:
    """min |u|^2 + W 1^T s + s^T s  s.t.  A u - s <= b - margin,  s >= 0,  each dog's u in its polygon.

    ``A`` (R, 2n), ``b`` (R,) are normalized rows. One proxsuite QP per problem shape, warm-started.
    Returns the velocities (n, 2), the slacks (R,), the status and the iterations.
    """

    def __init__(self, settings: RobustSettings, eps_abs: float = 1e-9, max_iter: int = 2000):
        self.settings = settings
        self.N, self.c = speed_polygon(settings.max_speed, settings.sides)
        self._eps, self._max_iter = eps_abs, max_iter
        self._qp = None
        self._shape: tuple[int, int] | None = None

    def _init(self, nv: int, R: int, H, g, C, lo, up) -> None:
        qp = proxsuite.proxqp.dense.QP(nv + R, 0, C.shape[0])
        qp.settings.eps_abs = self._eps
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = self._max_iter
        qp.settings.verbose = False
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        qp.init(H, g, None, None, C, lo, up)
        self._qp, self._shape = qp, (nv, R)

    @staticmethod
    def _hessian(nv: int, R: int) -> np.ndarray:
        H = np.zeros((nv + R, nv + R))
        H[:nv, :nv] = 2.0 * np.eye(nv)
        H[nv:, nv:] = 2.0 * SLACK_CURVATURE * np.eye(R)
        return H

    def solve(
        self, A: np.ndarray, b: np.ndarray, u_nom: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, QPStatus, int]:
        R, nv = A.shape
        n = nv // 2
        st = self.settings
        S = self.N.shape[0]
        # Variables [u (nv), s (R)]; rows: barrier (R), speed polygon (S per dog), s >= 0 (R).
        C = np.zeros((R + S * n + R, nv + R))
        C[:R, :nv] = A
        C[:R, nv:] = -np.eye(R)
        for k in range(n):
            C[R + S * k : R + S * (k + 1), 2 * k : 2 * k + 2] = self.N
        C[R + S * n :, nv:] = -np.eye(R)
        up = np.concatenate([b - st.margin, np.tile(self.c, n), np.zeros(R)])
        lo = np.full(up.size, -1e30)
        u0 = np.zeros(nv) if u_nom is None else np.asarray(u_nom, float).ravel()
        g = np.concatenate([-2.0 * u0, np.full(R, st.slack_weight)])  # |u - u_nom|^2 + W 1^T s + s^T s
        warm = self._shape == (nv, R)
        if warm:
            self._qp.update(H=None, g=g, A=None, b=None, C=C, l=lo, u=up)
        else:
            self._init(nv, R, self._hessian(nv, R), g, C, lo, up)
        self._qp.solve()
        info = self._qp.results.info
        if warm and info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            # Warm-started from a far-off previous answer, proxsuite can report this (always
            # feasible) problem infeasible: solve it again from a cold start.
            self._init(nv, R, self._hessian(nv, R), g, C, lo, up)
            self._qp.solve()
            info = self._qp.results.info
        x = np.asarray(self._qp.results.x)
        status = {
            proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED: QPStatus.SOLVED,
            proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: QPStatus.MAX_ITER,
        }.get(info.status, QPStatus.FAILED)
        u = x[:nv].reshape(n, 2)
        if status != QPStatus.SOLVED or not np.all(np.isfinite(x)):
            self._shape = None  # rebuild next time; never warm-start from a failed iterate
            # A defined, finite command within the limits: each dog's own nearest point.
            u = project_polygon(np.nan_to_num(u, nan=0.0, posinf=0.0, neginf=0.0), self.N, self.c)
            s = np.maximum(A @ u.ravel() - b, 0.0)
            return u, s, status if status != QPStatus.SOLVED else QPStatus.FAILED, int(info.iter)
        # The QP's tolerance lets u sit eps outside its polygon: project (a no-op within eps).
        u = project_polygon(u, self.N, self.c)
        return u, np.maximum(x[nv:], 0.0), status, int(info.iter)


def _finite_rows(rows: HerdingRows) -> bool:
    return bool(np.all(np.isfinite(rows.A)) and np.all(np.isfinite(rows.b)))


def _result(u, slack, status, t0, iters, original, fallback=None, **extra) -> ControlResult:
    """A robust solve's result; ``fallback`` defaults to "the solve did not succeed"."""
    viol = violation(original, u)
    return ControlResult(
        u,
        status,
        time.perf_counter() - t0,
        iters,
        viol,
        fallback=status != QPStatus.SOLVED if fallback is None else fallback,
        extra={"slack": float(np.max(slack, initial=0.0)), **extra},
    )


class RobustCentralized:
    """Eq. (12) with the dogs' speed polygons and exact slacks."""

    def __init__(self, settings: RobustSettings):
        self.qp = RobustQP(settings)

    def solve(self, rows: HerdingRows, u_nom: np.ndarray | None = None) -> ControlResult:
        t0 = time.perf_counter()
        n = rows.A.shape[1]
        if not _finite_rows(rows):
            return _result(np.zeros((n, 2)), np.zeros(0), QPStatus.FAILED, t0, 0, rows, reason="non-finite rows")
        nr = rows.normalized()
        u, s, status, iters = self.qp.solve(nr.A_C, nr.b, u_nom)
        return _result(u, s, status, t0, iters, rows)


def robust_one_to_one_dog(
    qp: RobustQP, rows: HerdingRows, k: int, dog_of: np.ndarray, u_others: np.ndarray, u_nom: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, QPStatus, int]:
    """Approach 1 for dog k with its limit: its sheep's rows, b^H from the other dogs' velocities
    ``u_others`` (n, 2; row k ignored), normalized by |A^H| (eq. 13). Velocity, slacks, status."""
    mine = np.flatnonzero(dog_of[rows.sheep] == k)
    if mine.size == 0:
        u0 = np.zeros(2) if u_nom is None else np.asarray(u_nom, float)
        return u0, np.zeros(0), QPStatus.SOLVED, 0
    a = rows.A[mine, k]  # (R, 2)
    bH = rows.b_H(k, u_others)[mine]
    norm = np.hypot(a[:, 0], a[:, 1])
    s = np.where(norm > 0, 1.0 / np.where(norm > 0, norm, 1.0), 1.0)
    u, slack, status, iters = qp.solve(a * s[:, None], bH * s, u_nom)
    return u[0], slack, status, iters


class RobustOneToOne:
    """Approach 1 for all dogs (the simulator and tests): one ``RobustQP`` per dog."""

    def __init__(self, settings: RobustSettings, dog_of: np.ndarray, n_dogs: int):
        self.settings = settings
        self.dog_of = np.asarray(dog_of)
        self.qps = [RobustQP(settings) for _ in range(n_dogs)]

    def solve(self, rows: HerdingRows, u_others: np.ndarray, u_nom: np.ndarray | None = None) -> ControlResult:
        t0 = time.perf_counter()
        n = rows.A.shape[1]
        u = np.zeros((n, 2))
        u_nom = np.zeros((n, 2)) if u_nom is None else u_nom
        if not _finite_rows(rows):
            return _result(u, np.zeros(0), QPStatus.FAILED, t0, 0, rows, reason="non-finite rows")
        slacks, worst, iters = [], QPStatus.SOLVED, 0
        for k in range(n):
            u[k], s, status, it = robust_one_to_one_dog(self.qps[k], rows, k, self.dog_of, u_others, u_nom[k])
            slacks.append(s)
            worst = max(worst, status)
            iters += it
        return _result(u, np.concatenate(slacks) if slacks else np.zeros(0), QPStatus(worst), t0, iters, rows)


def robust_dual_round(
    rule: str,
    state: DualState,
    A_k: np.ndarray,
    b: np.ndarray,
    W_rows: np.ndarray,
    msgs: np.ndarray,
    gamma: float,
    settings: RobustSettings,
    N: np.ndarray,
    c: np.ndarray,
    u_nom: np.ndarray | None = None,
    n_D: int | None = None,
) -> tuple[np.ndarray, float]:
    """One round of Algorithm 1 on the robust problem (same interface as ``dual_round``).

    The dual of the robust problem differs from the faithful one in two places: the L1 slack
    bounds every multiplier by ``slack_weight`` (projection on [0, W] instead of [0, inf)), and a
    dog's primal step is the projection of -A_k^T mu / 2 on its speed polygon (the minimizer of
    |u|^2 + mu^T A_k u over the polygon). The margin tightens b.
    """
    u0 = 0.0 if u_nom is None else u_nom

    def primal(mu: np.ndarray) -> np.ndarray:  # argmin over the polygon of |u - u_nom|^2 + mu^T A_k u
        return project_polygon(u0 - 0.5 * np.einsum("kmc,km->kc", A_k, mu), N, c)

    return dual_round(
        rule, state, A_k, b - settings.margin, W_rows, msgs, gamma, n_D, mu_hi=settings.slack_weight, primal=primal
    )


class RobustDual:
    """Algorithm 1 on the robust problem for all dogs in one process (cf. ``DualSubgradient``)."""

    def __init__(self, settings: RobustSettings, W: np.ndarray, K_max: int, tol: float, step: str, gamma0: float):
        self.settings, self.W, self.K_max, self.tol, self.step, self.gamma0 = settings, W, K_max, tol, step, gamma0
        self.N, self.c = speed_polygon(settings.max_speed, settings.sides)
        self.msgs: np.ndarray | None = None

    def solve(self, rows: HerdingRows, u_nom: np.ndarray | None = None) -> ControlResult:
        t0 = time.perf_counter()
        M, n = rows.A.shape[:2]
        if not _finite_rows(rows):
            return _result(np.zeros((n, 2)), np.zeros(0), QPStatus.FAILED, t0, 0, rows, reason="non-finite rows")
        nr = rows.normalized()
        if self.msgs is None or self.msgs.shape != (n, M):
            self.msgs = np.zeros((n, M))
        A_k = np.swapaxes(nr.A, 0, 1)
        state = DualState(mu_prev=np.clip(self.msgs, 0.0, self.settings.slack_weight), u_out=np.zeros((n, 2)))
        msgs, residual = self.msgs, np.inf
        gamma = dual_step(self.step, self.gamma0, 1, nr)
        for t in range(1, self.K_max + 1):
            if self.step == "diminishing":
                gamma = dual_step(self.step, self.gamma0, t, nr)
            msgs, residual = robust_dual_round(
                self.step, state, A_k, nr.b, self.W, msgs, gamma, self.settings, self.N, self.c, u_nom
            )
            if residual <= self.tol:
                break
        self.msgs = msgs
        u = state.u_out.copy()
        # A row is softened only where its multiplier reached the slack weight; elsewhere a
        # small excess is the tolerance of the rounds, as in the faithful Algorithm 1.
        capped = np.mean(state.mu_prev, axis=0) >= self.settings.slack_weight * (1.0 - 1e-3)
        excess = np.einsum("rlk,lk->r", nr.A, u) - (nr.b - self.settings.margin)
        slack = np.where(capped, np.maximum(excess, 0.0), 0.0)
        status = QPStatus.SOLVED if residual <= self.tol else QPStatus.MAX_ITER
        # MAX_ITER is the rounds' last iterate, not a fallback (as in DualSubgradient)
        return _result(u, slack, status, t0, state.t, rows, fallback=False, residual=residual)
