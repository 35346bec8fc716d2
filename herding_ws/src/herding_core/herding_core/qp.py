"""The one QP every controller solves: a min-norm (or nearest-to-nominal) velocity under
barrier rows, optionally with a slack on every row and each dog's speed polygon.

    min  |u - u_nom|^2 + w1 1^T s + w2 s^T s
    s.t. A u - s <= b,  s >= 0          (s only when the QP has a slack)
         N u_k <= c for every dog k     (only with a speed polygon)

- eq. (12) as printed: no slack, no polygon (``QPForm()``);
- its fallback when that is infeasible: a quadratic slack (``w2 = 1e4``), the least-violating
  small command;
- the robust problem: an exact L1 slack (``w1``, with a small ``w2`` to keep it strictly
  convex) and the polygon.

One proxsuite dense QP per shape, updated and warm-started from the previous answer.
"""

from __future__ import annotations

import sys
import types
import warnings
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np


def _portable_proxsuite() -> Any:
    """proxsuite, its portable build. On import, proxsuite picks its AVX2 or AVX-512 build when
    the CPU has those; their answers depend on where in memory the solver's buffers happen to
    lie (Eigen peels a different number of leading scalars for each alignment), so the same
    step could end in different last bits in two processes, or after other work in the same
    one: on the robust centralized 3 v 5 arena twin, 7e-12 m apart after 8 s, and apart
    further with time. The portable build gives the same bits every time, a little slower (docs/PERFORMANCE.md).
    If something imported proxsuite before this module, its choice stands, with a warning."""
    if "proxsuite" not in sys.modules:
        portable = types.ModuleType("proxsuite.instructionset")
        portable.has_AVX512F = portable.has_AVX2 = lambda: False  # type: ignore[attr-defined]
        sys.modules["proxsuite.instructionset"] = portable
        try:
            import proxsuite
        finally:
            del sys.modules["proxsuite.instructionset"]
    import proxsuite

    build = getattr(getattr(proxsuite, "_submodule", None), "__name__", "")
    if build.endswith(("_avx2", "_avx512")):
        warnings.warn(
            f"proxsuite was imported before herding_core.qp and uses {build}: QP answers may differ "
            "in the last bits from run to run (import herding_core.qp first)",
            RuntimeWarning,
            stacklevel=2,
        )
    return proxsuite


proxsuite = _portable_proxsuite()

# A returned command is taken as satisfying a row when A u - b <= FEAS_TOL * max(1, |b|).
FEAS_TOL = 1.0e-7


class QPStatus(IntEnum):
    """Same numbers as herding_msgs/DogStatus STATUS_* (a test checks it)."""

    SOLVED = 0
    MAX_ITER = 1
    INFEASIBLE = 2
    FAILED = 3


_STATUS = {
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED: QPStatus.SOLVED,
    proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: QPStatus.MAX_ITER,
    proxsuite.proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE: QPStatus.INFEASIBLE,
}


def speed_polygon(max_speed: float, sides: int) -> tuple[np.ndarray, np.ndarray]:
    """Normals ``N`` (sides, 2) and offsets ``c`` (sides,) of the polygon N u <= c inscribed in
    the disc |u| <= max_speed (its vertices on the circle)."""
    ang = 2.0 * np.pi * (np.arange(sides) + 0.5) / sides
    N = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return N, np.full(sides, max_speed * np.cos(np.pi / sides))


def project_polygon(u: np.ndarray, N: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Euclidean projection of each row of u (K, 2) onto the regular polygon N u <= c (centred)."""
    u = np.asarray(u, float)
    inside = np.all(u @ N.T <= c + 1e-12, axis=1)
    if inside.all():
        return u.copy()
    # Vertices v_j = intersection of edges j-1 and j; project onto every edge segment, keep the nearest.
    ang = np.arctan2(N[:, 1], N[:, 0])
    half = np.pi / N.shape[0]
    R = c[0] / np.cos(half)
    verts = R * np.stack([np.cos(ang - half), np.sin(ang - half)], axis=1)  # (S, 2)
    d = np.roll(verts, -1, axis=0) - verts  # (S, 2)
    w = u[:, None, :] - verts[None]  # (K, S, 2)
    tt = np.clip(np.einsum("ksc,sc->ks", w, d) / np.einsum("sc,sc->s", d, d), 0.0, 1.0)
    p = verts[None] + tt[..., None] * d[None]
    dist = np.einsum("ksc,ksc->ks", u[:, None] - p, u[:, None] - p)
    best = p[np.arange(u.shape[0]), np.argmin(dist, axis=1)]
    return np.where(inside[:, None], u, best)


@dataclass(frozen=True)
class QPForm:
    """Which problem of the module docstring, and how hard to solve it."""

    slack_linear: float | None = None  # w1; None = no slack variables at all
    slack_quadratic: float = 0.0  # w2
    polygon: tuple[np.ndarray, np.ndarray] | None = None  # (N, c) of ``speed_polygon``
    eps_abs: float = 1e-11
    max_iter: int = 1000
    max_iter_in: int = 200
    # Solve for b / max(1, |b|_inf) and scale back (the problem is homogeneous in b without a
    # polygon): the tolerances then mean the same at 0.1 m/s and at 1e6 m/s.
    scale_b: bool = True
    # Warm-started from a far-off previous answer, proxsuite can report an always-feasible
    # problem infeasible: solve it again from a cold start.
    retry_cold: bool = False

    @property
    def has_slack(self) -> bool:
        return self.slack_linear is not None


@dataclass
class QPAnswer:
    u: np.ndarray  # (n, 2), finite; within the polygon when there is one
    slack: np.ndarray  # (R,) slack of each row (zeros without slack variables)
    status: QPStatus
    iterations: int


class SlackQP:
    """The QP of the module docstring for n dogs, solved again each step on new rows."""

    def __init__(self, form: QPForm):
        if form.polygon is not None and form.scale_b:
            raise ValueError("a speed polygon makes the problem inhomogeneous in b: scale_b must be False")
        self.form = form
        self._qp: Any = None  # proxsuite.proxqp.dense.QP
        self._shape: tuple[int, int] | None = None
        self._buffers: tuple | None = None  # ((R, nv), H, g, C, upper bounds): see _matrices

    def reset(self) -> None:
        """Forget the warm start (the next solve builds the QP afresh)."""
        self._shape = None

    def _matrices(
        self, A: np.ndarray, b: np.ndarray, u_nom: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """H, g, C and the upper bounds of this step's problem. What depends only on the shape
        (H, the polygon and slack blocks of C, their bounds) is built once per shape and kept;
        a step writes its rows, b and nominal into those buffers (proxsuite copies what it is given)."""
        R, nv = A.shape
        if self._buffers is None or self._buffers[0] != (R, nv):
            self._buffers = ((R, nv), *self._template(R, nv))
        _, H, g, C, up = self._buffers
        C[:R, :nv] = A
        up[:R] = b
        if u_nom is not None:
            g[:nv] = -2.0 * np.asarray(u_nom, float).ravel()
        else:
            g[:nv] = 0.0
        return H, g, C, up

    def _template(self, R: int, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """H, g, C and the upper bounds for R rows on nv velocities, the rows and b left zero."""
        f = self.form
        ns = R if f.has_slack else 0
        polys = [] if f.polygon is None else [f.polygon] * (nv // 2)
        S = sum(N.shape[0] for N, _ in polys)
        C = np.zeros((R + S + ns, nv + ns))
        up = [np.zeros(R)]
        row = R
        for k, (N, c) in enumerate(polys):
            C[row : row + N.shape[0], 2 * k : 2 * k + 2] = N
            up.append(c)
            row += N.shape[0]
        if ns:
            C[:R, nv:] = -np.eye(R)
            C[row:, nv:] = -np.eye(R)
            up.append(np.zeros(R))
        H = np.zeros((nv + ns, nv + ns))
        H[:nv, :nv] = 2.0 * np.eye(nv)
        if ns:
            H[nv:, nv:] = 2.0 * f.slack_quadratic * np.eye(R)
        g = np.zeros(nv + ns)
        if ns:
            g[nv:] = f.slack_linear
        return H, g, C, np.concatenate(up)

    def _build(self, H: np.ndarray, g: np.ndarray, C: np.ndarray, up: np.ndarray) -> None:
        f = self.form
        qp = proxsuite.proxqp.dense.QP(H.shape[0], 0, C.shape[0])
        qp.settings.eps_abs = f.eps_abs
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = f.max_iter
        qp.settings.max_iter_in = f.max_iter_in
        qp.settings.verbose = False
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        qp.init(H, g, None, None, C, None, up)
        self._qp = qp

    def solve(self, A: np.ndarray, b: np.ndarray, u_nom: np.ndarray | None = None) -> QPAnswer:
        """``A`` (R, 2n), ``b`` (R,): rows A u <= b on the stacked velocities u (2n,)."""
        f = self.form
        R, nv = A.shape
        s = max(1.0, float(np.max(np.abs(b), initial=0.0))) if f.scale_b else 1.0
        H, g, C, up = self._matrices(A, b / s, None if u_nom is None else np.asarray(u_nom) / s)
        warm = self._shape == (R, nv)
        if warm:
            self._qp.update(H=None, g=g, A=None, b=None, C=C, l=None, u=up)
        else:
            self._build(H, g, C, up)
            self._shape = (R, nv)
        self._qp.solve()
        info = self._qp.results.info
        if warm and f.retry_cold and info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            self._build(H, g, C, up)
            self._qp.solve()
            info = self._qp.results.info
        status = _STATUS.get(info.status, QPStatus.FAILED)
        x = np.asarray(self._qp.results.x) * s
        u = x[:nv].reshape(nv // 2, 2)
        slack = np.maximum(x[nv:], 0.0) if f.has_slack else np.zeros(R)
        finite = bool(np.all(np.isfinite(x)))
        if status != QPStatus.SOLVED or not finite:
            self._shape = None  # never warm-start from a failed iterate
            if status == QPStatus.SOLVED:
                status = QPStatus.FAILED
            u = np.nan_to_num(u, nan=0.0, posinf=0.0, neginf=0.0)
            slack = np.maximum(A @ u.ravel() - b, 0.0) if f.has_slack else np.zeros(R)
        if f.polygon is not None:  # the tolerance lets u sit eps outside its polygon (a no-op within eps)
            u = project_polygon(u, *f.polygon)
        return QPAnswer(u, slack, status, int(info.iter))
