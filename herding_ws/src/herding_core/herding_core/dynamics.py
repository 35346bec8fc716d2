"""Sheep dynamics (Reynolds-Boids, eq. 1), their analytic Jacobians, and the sheep model object.

Arrays hold one agent per row: sheep positions ``x_S`` are (m, 2), dog positions ``x_D``
are (n, 2), metres in the world frame. Nothing here loops over agents in Python.

Everything that needs the herd's behaviour (the barrier rows, the poles, the simulator, a
sheep robot's node, the prediction of a stale sheep) asks a ``SheepModel`` for it, so another
herd model is one subclass and one entry of ``SHEEP_MODELS`` (scenario key ``sheep_model``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar, NamedTuple, Protocol

import numpy as np

from herding_core.unicycle import saturate

_I2 = np.eye(2)


@dataclass(frozen=True)
class SheepGains:
    """Gains of the sheep model, eq. (1)."""

    k_S: float = 0.5  # inter-sheep cohesion/repulsion
    k_G: float = 1.0  # attraction to the goal
    k_D: float = 0.1  # repulsion from dogs
    R_S: float = 0.4  # distance a sheep keeps from every other sheep, m


def _norm(v: np.ndarray) -> np.ndarray:
    """|v| over the last axis (length 2), without overflow for very large components."""
    return np.hypot(v[..., 0], v[..., 1])


@lru_cache(maxsize=64)
def _diagonal(m: int) -> np.ndarray:
    """0 .. m - 1, read-only: the diagonal's indices, made once per herd size."""
    i = np.arange(m)
    i.flags.writeable = False
    return i


def _pairs(x_S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """d[..., i, j] = x_Sj - x_Si and |d|, with inf on the diagonal (no self-interaction)."""
    d = x_S[..., None, :, :] - x_S[..., :, None, :]
    dist = _norm(d)
    i = _diagonal(x_S.shape[-2])
    dist[..., i, i] = np.inf
    return d, dist


class _Geometry(NamedTuple):
    """What eq. (1) and its Jacobians share at a state: the sheep-sheep offsets ``d`` (..., m, m, 2)
    (``d[i, j] = x_Sj - x_Si``), their distances ``dist`` (inf on the diagonal) and ``dist3`` =
    dist^3, the sheep-dog offsets ``e`` (..., m, n, 2) (``e[i, l] = x_Si - x_Dl``), their
    distances ``r`` and directions ``e_hat`` = e / r."""

    d: np.ndarray
    dist: np.ndarray
    e: np.ndarray
    r: np.ndarray
    dist3: np.ndarray
    e_hat: np.ndarray


def _geometry(x_S: np.ndarray, x_D: np.ndarray) -> _Geometry:
    d, dist = _pairs(x_S)
    e = x_S[..., :, None, :] - x_D[..., None, :, :]
    r = _norm(e)
    return _Geometry(d, dist, e, r, dist**3, e / r[..., None])


def sheep_dynamics(
    x_S: np.ndarray, x_D: np.ndarray, x_G: np.ndarray, gains: SheepGains, geo: _Geometry | None = None
) -> np.ndarray:
    """f_i(x) for every sheep, eq. (1): cohesion/repulsion, goal attraction, dog repulsion. (m, 2).

    Leading batch dimensions are allowed: ``x_S`` (..., m, 2) and ``x_D`` (..., n, 2) give
    (..., m, 2), one herd per batch entry (the predictive guard rolls many futures at once).
    ``geo``: the state's ``_geometry``, when the caller has it already.
    """
    d, _, _, r, dist3, e_hat = _geometry(x_S, x_D) if geo is None else geo
    cohesion = gains.k_S * np.einsum("...ij,...ijk->...ik", 1.0 - gains.R_S**3 / dist3, d)
    goal = gains.k_G * (np.asarray(x_G) - x_S)
    # e / |e|^3 written as e_hat / |e|^2: no overflow when a dog is very far away.
    repulsion = gains.k_D * np.einsum("...il,...ilk->...ik", (1.0 / r) ** 2, e_hat)
    return cohesion + goal + repulsion


# Eq. (1) is linear in these six numbers, given the positions: f_i = Phi_i(x) theta.
THETA = ("k_S", "k_S R_S^3", "k_G", "k_G x_G", "k_G y_G", "k_D")


def boids_theta(gains: SheepGains, x_G: np.ndarray) -> np.ndarray:
    """theta of eq. (1) (``THETA``) for these gains and goal. (6,)."""
    g = gains
    return np.array([g.k_S, g.k_S * g.R_S**3, g.k_G, g.k_G * x_G[0], g.k_G * x_G[1], g.k_D], float)


def boids_regressor(x_S: np.ndarray, x_D: np.ndarray) -> np.ndarray:
    """Phi (m, 2, 6) with f_i = Phi_i theta, eq. (1) written linear in ``THETA``:
    f_i = k_S sum_j d_ij - k_S R_S^3 sum_j d_ij / |d_ij|^3 + k_G (x_G - x_Si) + k_D sum_l e_il / |e_il|^3,
    d_ij = x_Sj - x_Si, e_il = x_Si - x_Dl. What the herd estimator (learn.py) fits."""
    d, _, _, r, dist3, e_hat = _geometry(x_S, x_D)
    m = x_S.shape[0]
    Phi = np.zeros((m, 2, 6))
    Phi[:, :, 0] = d.sum(axis=1)
    Phi[:, :, 1] = -np.einsum("ij,ijk->ik", 1.0 / dist3, d)
    Phi[:, :, 2] = -x_S
    Phi[:, 0, 3] = 1.0
    Phi[:, 1, 4] = 1.0
    Phi[:, :, 5] = np.einsum("il,ilk->ik", (1.0 / r) ** 2, e_hat)
    return Phi


def _cohesion_jacobian(d: np.ndarray, dist: np.ndarray, dist3: np.ndarray, R_S: float) -> np.ndarray:
    """G(d) = d/dd [(1 - R^3/|d|^3) d] = (1 - R^3/|d|^3) I + 3 R^3 d d^T / |d|^5, per pair."""
    scale = 1.0 - R_S**3 / dist3
    unit = d / dist[..., None]  # 0 on the diagonal (dist = inf there)
    outer = np.einsum("...a,...b->...ab", unit, unit)
    return scale[..., None, None] * _I2 + (3.0 * R_S**3 / dist3)[..., None, None] * outer


def _repulsion_jacobian(e_hat: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Q(e) = d/de [e / |e|^3] = I / |e|^3 - 3 e e^T / |e|^5, per pair (``e_hat`` = e / |e|, ``r`` = |e|)."""
    outer = np.einsum("...a,...b->...ab", e_hat, e_hat)
    return ((1.0 / r) ** 3)[..., None, None] * (_I2 - 3.0 * outer)


def sheep_jacobians(
    x_S: np.ndarray, x_D: np.ndarray, gains: SheepGains, geo: _Geometry | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Analytic Jacobians of eq. (1).

    Returns ``J_S`` (m, m, 2, 2) with ``J_S[j, i] = J^S_ji = d f_i / d x_Sj`` (j = i included) and
    ``J_D`` (n, m, 2, 2) with ``J_D[l, i] = J^D_li = d f_i / d x_Dl``. Each 2x2 block is
    ``[a, b] = d f_i[a] / d x[b]``. ``geo``: the state's ``_geometry``, when the caller has it.
    """
    m = x_S.shape[0]
    d, dist, _, r, dist3, e_hat = _geometry(x_S, x_D) if geo is None else geo  # d[i, j] = x_Sj - x_Si
    G = _cohesion_jacobian(d, dist, dist3, gains.R_S)  # G[i, j]; zero on the diagonal since d = 0 there
    i = _diagonal(m)
    G[i, i] = 0.0
    Q = _repulsion_jacobian(e_hat, r)  # Q[i, l]

    J_S = gains.k_S * np.swapaxes(G, 0, 1).copy()  # J_S[j, i] = k_S G(d_ij), j != i
    diag = -gains.k_S * G.sum(axis=1) - gains.k_G * _I2 + gains.k_D * Q.sum(axis=1)
    J_S[i, i] = diag
    J_D = -gains.k_D * np.swapaxes(Q, 0, 1)  # J_D[l, i]
    return J_S, J_D


def saturate_model(
    f: np.ndarray, J_S: np.ndarray, J_D: np.ndarray, v_max: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (1) with each sheep's speed capped at ``v_max``, f_sat = f min(1, v_max / |f|), and
    its Jacobians by the chain rule: d f_sat / d f = (v_max / |f|) (I - f^ f^T) where the cap
    binds (only the heading of a sheep at top speed can change), I elsewhere."""
    speed = _norm(f)
    over = speed > v_max
    scale = np.where(over, v_max / np.where(over, speed, 1.0), 1.0)
    unit = f / np.where(speed > 0, speed, 1.0)[:, None]
    D = np.where(
        over[:, None, None], scale[:, None, None] * (_I2 - np.einsum("ia,ib->iab", unit, unit)), _I2
    )  # (m, 2, 2)
    return f * scale[:, None], np.einsum("iab,jibc->jiac", D, J_S), np.einsum("iab,libc->liac", D, J_D)


# --------------------------------------------------------------------------------------
# The sheep model as one object
# --------------------------------------------------------------------------------------


class SheepModel(ABC):
    """A herd model: the sheep velocities f(x_S, x_D) and their Jacobians.

    Subclasses give the model as written (``raw``, ``raw_jacobians``); the speed cap of real
    sheep robots (``max_speed``, robot.sheep_max_speed) is applied here, the same for every
    model. ``velocity`` is what the sheep do (capped); ``linearize`` is what the barrier rows
    use, capped or not (the faithful mode takes the model as printed).
    """

    name: ClassVar[str]

    def __init__(self, max_speed: float | None = None):
        self.max_speed = max_speed

    @abstractmethod
    def raw(self, x_S: np.ndarray, x_D: np.ndarray) -> np.ndarray:
        """f_i for every sheep, without the speed cap. (m, 2); with leading batch dimensions
        (..., m, 2) and (..., n, 2), one herd per entry (``predict.py`` rolls futures so)."""

    @abstractmethod
    def raw_jacobians(self, x_S: np.ndarray, x_D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``J_S`` (m, m, 2, 2), ``J_S[j, i] = d f_i / d x_Sj``, and ``J_D`` (n, m, 2, 2),
        ``J_D[l, i] = d f_i / d x_Dl``, of ``raw``."""

    def raw_linearize(self, x_S: np.ndarray, x_D: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``raw`` and ``raw_jacobians`` at one state; a model whose two share work overrides it."""
        return self.raw(x_S, x_D), *self.raw_jacobians(x_S, x_D)

    def velocity(self, x_S: np.ndarray, x_D: np.ndarray) -> np.ndarray:
        """What the sheep do: ``raw`` capped at ``max_speed``. (m, 2)."""
        return saturate(self.raw(x_S, x_D), self.max_speed)[0]

    def linearize(
        self, x_S: np.ndarray, x_D: np.ndarray, capped: bool = False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """f, J_S, J_D at this state; with ``capped`` (and a ``max_speed``) those of the capped model."""
        f, J_S, J_D = self.raw_linearize(x_S, x_D)
        if capped and self.max_speed is not None:
            return saturate_model(f, J_S, J_D, self.max_speed)
        return f, J_S, J_D


class Boids(SheepModel):
    """Reynolds-Boids, eq. (1): cohesion/repulsion among sheep, goal attraction, dog repulsion."""

    name = "boids"

    def __init__(self, gains: SheepGains, x_G: np.ndarray, max_speed: float | None = None):
        super().__init__(max_speed)
        self.gains = gains
        self.x_G = np.asarray(x_G, float)

    def raw(self, x_S: np.ndarray, x_D: np.ndarray) -> np.ndarray:
        return sheep_dynamics(x_S, x_D, self.x_G, self.gains)

    def raw_jacobians(self, x_S: np.ndarray, x_D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return sheep_jacobians(x_S, x_D, self.gains)

    def raw_linearize(self, x_S: np.ndarray, x_D: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        geo = _geometry(x_S, x_D)  # the pair offsets and distances, once for f and its Jacobians
        return sheep_dynamics(x_S, x_D, self.x_G, self.gains, geo), *sheep_jacobians(x_S, x_D, self.gains, geo)


class SheepModelFactory(Protocol):
    def __call__(self, gains: SheepGains, x_G: np.ndarray, max_speed: float | None = None) -> SheepModel: ...


# Scenario key ``sheep_model``: name -> the class, built from (gains, goal, sheep top speed).
SHEEP_MODELS: dict[str, SheepModelFactory] = {Boids.name: Boids}
