"""The second-order barrier on each (sheep, protected zone) pair and its linear constraint on
the dogs' velocities (eqs. 3-13).

Rows are sheep-major, zone-minor: row ``i * Z + z`` is sheep i against zone z. Several zones
compose by stacking rows; every controller takes the rows as they come.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from herding_core.dynamics import SheepModel

# "auto" gains: each of p1, p2 is this factor above the bound of eq. (5) / (7), and not below
# P_FLOOR (the bounds only ask for p > 0 when the initial state already satisfies them).
P_MARGIN = 1.1
P_FLOOR = 1.0


@dataclass(frozen=True)
class Zones:
    """Protected zones: discs of radius ``R_p`` centred at ``x_P`` (Z, 2)."""

    x_P: np.ndarray  # (Z, 2)
    R_p: np.ndarray  # (Z,)

    @classmethod
    def of(cls, centers: ArrayLike, radii: ArrayLike) -> Zones:
        return cls(np.asarray(centers, float).reshape(-1, 2), np.asarray(radii, float).reshape(-1))

    def __len__(self) -> int:
        return self.x_P.shape[0]


def hdef(x_S: np.ndarray, zones: Zones, r: float) -> np.ndarray:
    """h = |x_Si - x_P|^2 - (r + R_p)^2, eq. (3). (m, Z)."""
    rho = x_S[:, None, :] - zones.x_P[None, :, :]
    return np.einsum("izk,izk->iz", rho, rho) - (r + zones.R_p) ** 2


def clearance(x_S: np.ndarray, zones: Zones) -> np.ndarray:
    """Distance of each sheep to each zone's edge, negative inside: Problem 1's measure. (..., m, Z)
    from positions (..., m, 2): a herd, or a batch of them (the predictive guard's and the witness
    search's rollouts)."""
    rel = x_S[..., None, :] - zones.x_P
    return np.hypot(rel[..., 0], rel[..., 1]) - zones.R_p


def hd(x_S: np.ndarray, f: np.ndarray, zones: Zones) -> np.ndarray:
    """dh/dt = 2 (x_Si - x_P)^T f_i, eq. (9). (m, Z)."""
    rho = x_S[:, None, :] - zones.x_P[None, :, :]
    return 2.0 * np.einsum("izk,ik->iz", rho, f)


def hdd(x_S: np.ndarray, f: np.ndarray, J_S: np.ndarray, J_D: np.ndarray, u_D: np.ndarray, zones: Zones) -> np.ndarray:
    """d2h/dt2, eq. (10). (m, Z).

    The paper prints ``J^S_ji f_i`` inside the sum; since dx_Sj/dt = f_j the term is
    ``J^S_ji f_j`` (eq. 11's b^C has it right), and that is what is computed here.
    """
    rho = x_S[:, None, :] - zones.x_P[None, :, :]
    flow = np.einsum("jiab,jb->ia", J_S, f) + np.einsum("liab,lb->ia", J_D, u_D)
    return 2.0 * np.einsum("ik,ik->i", f, f)[:, None] + 2.0 * np.einsum("izk,ik->iz", rho, flow)


@dataclass(frozen=True)
class HerdingRows:
    """All barrier rows A^C u_D^all <= b^C (eq. 11), one per (sheep, zone).

    ``A`` is (M, n, 2): ``A[row, l]`` is the block of dog l, so ``A.reshape(M, 2n)`` is A^C and
    ``A[:, k]`` is A_k of Algorithm 1 (and A^H of eq. 13 on the rows of dog k's sheep).
    """

    A: np.ndarray  # (M, n, 2)
    b: np.ndarray  # (M,)
    h: np.ndarray  # (M,)
    sheep: np.ndarray  # (M,) sheep index of each row
    zone: np.ndarray  # (M,) zone index of each row
    f: np.ndarray  # (m, 2) sheep velocities f_i at this state

    @property
    def A_C(self) -> np.ndarray:
        return self.A.reshape(self.A.shape[0], -1)

    def normalized(self) -> HerdingRows:
        """The same constraints with each row scaled to |A^C_i| = 1 (rows of zero norm kept).

        The feasible set and the min-norm solution do not change; the dual of Algorithm 1
        becomes well conditioned (unit diagonal curvature) instead of spanning the 1/d^3 range.
        Worked out once, when first asked for (approach 1 never asks), and read-only, as the
        rows are.
        """
        done = self.__dict__.get("_normalized")
        if done is None:
            done = self._normalize()
            for a in (done.A, done.b):
                a.flags.writeable = self.A.flags.writeable
            object.__setattr__(self, "_normalized", done)
        return done

    def _normalize(self) -> HerdingRows:
        C = self.A_C
        peak = np.max(np.abs(C), axis=1, initial=0.0)
        safe = np.where(peak > 0, peak, 1.0)
        norm = peak * np.linalg.norm(C / safe[:, None], axis=1)  # no underflow when |A| ~ 1e-200
        s = np.where(norm > 0, 1.0 / np.where(norm > 0, norm, 1.0), 1.0)
        return HerdingRows(self.A * s[:, None, None], self.b * s, self.h, self.sheep, self.zone, self.f)

    def b_H(self, k: int, u_D: np.ndarray) -> np.ndarray:
        """b^H for dog k (eq. 13): b^C with the other dogs' terms moved to the right-hand side,
        using their (estimated, Assumption 2) velocities ``u_D`` (n, 2); ``u_D[k]`` is ignored."""
        others = np.einsum("rlk,lk->r", self.A, u_D) - self.A[:, k] @ u_D[k]
        return self.b - others


def herding_rows(
    x_S: np.ndarray,
    x_D: np.ndarray,
    model: SheepModel,
    zones: Zones,
    r: float,
    alpha: float,
    beta: float,
    capped: bool = False,
) -> HerdingRows:
    """The linear constraint on all dogs' velocities for every sheep and zone, eq. (11).

    A^C_i = (x_P - x_Si)^T [J^D_1i ... J^D_ni]
    b^C_i = f_i^T f_i + (x_Si - x_P)^T sum_j J^S_ji f_j + alpha (x_Si - x_P)^T f_i + beta h / 2
    so that A^C_i u <= b^C_i  <=>  h'' + alpha h' + beta h >= 0 (eq. 8).
    With ``capped`` (robust mode) the rows use the speed-capped model, as the simulator and the
    sheep robots run it (``SheepModel.linearize``).
    """
    m, Z = x_S.shape[0], len(zones)
    f, J_S, J_D = model.linearize(x_S, x_D, capped)
    rho = x_S[:, None, :] - zones.x_P[None, :, :]  # (m, Z, 2)
    h = np.einsum("izk,izk->iz", rho, rho) - (r + zones.R_p) ** 2
    A = -np.einsum("iza,liab->izlb", rho, J_D)  # (m, Z, n, 2)
    drift = np.einsum("jiab,jb->ia", J_S, f)  # sum_j J^S_ji f_j
    b = np.einsum("ik,ik->i", f, f)[:, None] + np.einsum("izk,ik->iz", rho, drift + alpha * f) + 0.5 * beta * h
    n = x_D.shape[0]
    return HerdingRows(
        A=A.reshape(m * Z, n, 2),
        b=b.reshape(m * Z),
        h=h.reshape(m * Z),
        sheep=np.repeat(np.arange(m), Z),
        zone=np.tile(np.arange(Z), m),
        f=f,
    )


@dataclass(frozen=True)
class PoleChoice:
    """p1, p2 of eqs. (5)-(7) and the bounds the initial state puts on them."""

    p1: float
    p2: float
    p1_bound: float  # max over sheep and zones of -h'(0)/h(0)
    p2_bound: float  # max over sheep and zones of -(h''(0) + p1 h'(0)) / (h'(0) + p1 h(0))

    @property
    def alpha(self) -> float:
        return self.p1 + self.p2  # eq. (8)

    @property
    def beta(self) -> float:
        return self.p1 * self.p2  # eq. (8)

    def problems(self) -> list[str]:
        """What conditions (5) and (7) say about the chosen numbers; empty when both hold."""
        out = []
        if not (self.p1 > 0 and self.p1 > self.p1_bound):
            out.append(f"p1 = {self.p1:g} violates condition (5): needs p1 > max(0, {self.p1_bound:.4g})")
        if not (self.p2 > 0 and self.p2 > self.p2_bound):
            out.append(f"p2 = {self.p2:g} violates condition (7): needs p2 > max(0, {self.p2_bound:.4g})")
        return out


def choose_poles(
    x_S: np.ndarray,
    x_D: np.ndarray,
    model: SheepModel,
    zones: Zones,
    r: float,
    p1: float | None = None,
    p2: float | None = None,
    u_D: np.ndarray | None = None,
    capped: bool = False,
) -> PoleChoice:
    """Choose p1 and p2 from the initial state by conditions (5) and (7), or check given ones.

    ``None`` means "auto": ``max(P_FLOOR, P_MARGIN * bound)``. The initial dog velocities
    ``u_D`` enter h''(0); dogs start at rest unless given. Every sheep must start with h > 0.
    ``capped``: the speed-capped model (robust mode), as in ``herding_rows``.
    """
    u_D = np.zeros_like(x_D) if u_D is None else u_D
    h0 = hdef(x_S, zones, r)
    if np.any(h0 <= 0):
        raise ValueError("a sheep starts inside a zone's buffer (h <= 0): conditions (5), (7) need h(0) > 0")
    f, J_S, J_D = model.linearize(x_S, x_D, capped)
    hd0 = hd(x_S, f, zones)
    hdd0 = hdd(x_S, f, J_S, J_D, u_D, zones)
    p1_bound = float(np.max(-hd0 / h0))
    if p1 is None:
        p1 = max(P_FLOOR, P_MARGIN * p1_bound)
    v0 = hd0 + p1 * h0  # eq. (6), > 0 when (5) holds
    p2_bound = float(np.max(-(hdd0 + p1 * hd0) / v0)) if np.all(v0 > 0) else np.inf
    if p2 is None:
        if not np.isfinite(p2_bound):
            raise ValueError(f"p1 = {p1:g} violates condition (5), so no p2 satisfies (7)")
        p2 = max(P_FLOOR, P_MARGIN * p2_bound)
    return PoleChoice(float(p1), float(p2), p1_bound, p2_bound)
