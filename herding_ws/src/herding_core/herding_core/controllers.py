"""The controller interface, and the paper's centralized controller and approach 1 behind it.

Every controller, in either mode, answers a ``Problem`` (one frame's barrier rows and what the
dogs know) with a ``DogCommand`` per dog. A dog process asks for its own dog; the in-process
simulator asks for all of them. The mode is a setting of the same class: ``faithful`` solves
the paper's problem as printed, ``robust`` the same rows with the speed polygon, an exact slack
and the guard nominal (``robust.py``). Approach 2 is in ``dual_subgradient.py``; the names are in
``registry.py``.

- ``Centralized``: the min-norm QP over all dogs, eq. (12), every dog applying its own block.
- ``OneToOne``: approach 1, eq. (14): each dog holds its assigned sheep's rows (b^H, eq. 13);
  a two-variable QP in closed form (faithful) or with the polygon and slack (robust).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from herding_core.assignment import assign_by_arrival, assign_sheep_to_dogs
from herding_core.barrier import HerdingRows, clearance
from herding_core.dynamics import SheepModel
from herding_core.qp import FEAS_TOL, QPForm, QPStatus, SlackQP, speed_polygon
from herding_core.scenario import RobustSettings, Scenario
from herding_core.unicycle import saturate

__all__ = [
    "FEAS_TOL",
    "SLACK_WEIGHT",
    "Centralized",
    "Controller",
    "DogCommand",
    "Eq12",
    "OneToOne",
    "Problem",
    "QPStatus",
    "Setup",
    "min_norm_halfplanes",
    "violation",
]

# Penalty on the slack of the faithful fallback QP (min |u|^2 + W |s|^2, A u - s <= b, s >= 0).
SLACK_WEIGHT = 1.0e4
# Quadratic weight on the robust slack beside its L1 weight: keeps the QP strictly convex and
# leaves the penalty exact (the slack stays 0 while a row's multiplier is below slack_weight).
SLACK_CURVATURE = 1.0


@dataclass
class DogCommand:
    """One dog's answer to one frame, the same for every controller and mode."""

    u: np.ndarray  # (2,) world-frame velocity the controller asked for, m/s (finite)
    u_sent: np.ndarray  # (2,) the same after the speed limit robot.max_speed: what the dog sends
    saturated: bool  # the speed limit cut it
    status: QPStatus
    iterations: int = 0  # solver iterations, or Algorithm 1 rounds
    residual: float = 0.0  # Algorithm 1's stopping residual (-1: not known)
    missed_rounds: int = 0  # Algorithm 1: neighbour messages that did not arrive in time
    slack: float = 0.0  # largest barrier-row slack (robust mode); -1 when the dog cannot know it
    barrier_met: bool | None = None  # the sent command still meets the rows this dog solves; None: unknown
    fallback: bool = False  # u is a fallback, not the solution of the stated problem
    nonfinite: bool = False  # the solver's answer was not finite (replaced by zero, status FAILED)
    solve_time: float = 0.0  # seconds of wall time of the solve
    graph_pieces: int = 0  # approach 2: connected pieces of the live communication graph (0: no graph)
    neighbours: tuple[int, ...] = ()  # approach 2: the dogs this one exchanged messages with


@dataclass
class Setup:
    """What a controller is built from: the scenario, and the frame it starts at."""

    scenario: Scenario
    model: SheepModel
    x_S0: np.ndarray
    x_D0: np.ndarray
    robust: RobustSettings | None  # None: faithful mode
    dog_of: np.ndarray | None = None  # approach 1: a given assignment instead of the computed one

    @property
    def n(self) -> int:
        return self.x_D0.shape[0]


@dataclass
class Problem:
    """One frame's problem: the barrier rows and what the dogs know about each other."""

    rows: HerdingRows  # eq. (11) as built
    u_est: np.ndarray  # (n, 2) the dogs' velocities as estimated from the frames (Assumption 2)
    alive: np.ndarray  # (n,) bool: dogs that take part (a dead dog is commanded zero)
    u_nom: np.ndarray | None = None  # (n, 2) robust mode's guard nominal; None = min-norm
    x_S: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    x_D: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    predicted: np.ndarray | None = None  # (n,) bool: the dog's nominal is a predicted plan (robust.predict)

    @property
    def rows_n(self) -> HerdingRows:
        """The rows, each scaled to |A^C_i| = 1 (same feasible set and solution), for the
        controllers that solve them so (``HerdingRows.normalized``, worked out once)."""
        return self.rows.normalized()

    @property
    def finite(self) -> bool:
        """Every row is finite (A and b, as built): else no controller answers the frame."""
        return bool(np.isfinite(self.rows.A).all() and np.isfinite(self.rows.b).all())


def violation(rows: HerdingRows, u: np.ndarray) -> float:
    """Largest A^C u - b^C over the rows (<= 0 when every barrier row holds)."""
    if rows.b.size == 0:
        return 0.0
    return float(np.max(np.einsum("rlk,lk->r", rows.A, u) - rows.b))


def rows_met(A: np.ndarray, b: np.ndarray, u: np.ndarray) -> bool:
    """A u <= b to FEAS_TOL (relative to max(1, |b|)), for A (R, d), u (d,)."""
    return bool((A @ u - b <= FEAS_TOL * np.maximum(1.0, np.abs(b))).all())


class Controller(ABC):
    """A herding controller: one class per entry of ``registry.CONTROLLERS``.

    ``solve`` answers a frame for the dogs asked (a dog process asks for its own dog, the
    simulator for all); ``set_alive`` goes on without dead dogs. A controller whose dogs talk
    to each other during a step (``distributed``) also gives each dog a message-driven agent
    (``dual.DualSubgradient.agent``).
    """

    name: ClassVar[str]
    distributed: ClassVar[bool] = False
    one_dog_per_sheep: ClassVar[bool] = False  # every sheep needs a dog of its own (the scenario is refused otherwise)
    # Every dog's answer uses every dog's nominal (one joint QP): a dog must compute them all.
    shared_nominal: ClassVar[bool] = False

    @classmethod
    def nominals_read(cls, dogs: Sequence[int], n: int) -> list[int]:
        """The dogs (of ``n``) whose nominals the commands of ``dogs`` take: every dog's where the
        QP is joint (``shared_nominal``), else their own."""
        return list(range(n)) if cls.shared_nominal else list(dogs)

    def __init__(self, setup: Setup):
        self.setup = setup
        self.n = setup.n
        self.max_speed = setup.scenario.max_speed
        self.alive = np.ones(self.n, dtype=bool)

    @property
    def dog_of(self) -> np.ndarray | None:
        """The sheep-to-dog assignment (m,), for controllers that have one."""
        return None

    @abstractmethod
    def solve(self, p: Problem, dogs: Sequence[int]) -> list[DogCommand]:
        """Commands of ``dogs`` (dog indices) for this frame, in that order."""

    def set_alive(self, alive: np.ndarray, x_S: np.ndarray, x_D: np.ndarray) -> list[str]:
        """Go on with the dogs that are ``alive`` (n,) bool; returns what changed, in words."""
        self.alive = np.asarray(alive, dtype=bool).copy()
        return []

    def command(
        self,
        u: np.ndarray,
        status: QPStatus,
        t0: float,
        *,
        met: bool | None = None,
        **fields: Any,
    ) -> DogCommand:
        """A dog's command from its raw answer: non-finite -> zero (status FAILED), speed limit."""
        u = np.asarray(u, dtype=float).reshape(2)
        nonfinite = not bool(np.isfinite(u).all())
        if nonfinite:
            u, status, met = np.zeros(2), QPStatus.FAILED, None
        u_sent, saturated = saturate(u[None], self.max_speed)
        return DogCommand(
            u=u,
            u_sent=u_sent[0],
            saturated=bool(saturated[0]),
            status=QPStatus(status),
            barrier_met=met,
            nonfinite=nonfinite,
            solve_time=time.perf_counter() - t0,
            **fields,
        )


def robust_form(st: RobustSettings) -> QPForm:
    """The robust problem: the dogs' speed polygons and an exact L1 slack on every row."""
    assert st.max_speed is not None
    return QPForm(
        slack_linear=st.slack_weight,
        slack_quadratic=SLACK_CURVATURE,
        polygon=speed_polygon(st.max_speed, st.sides),
        eps_abs=1e-9,
        max_iter=2000,
        max_iter_in=1500,
        scale_b=False,
        retry_cold=True,
    )


# --------------------------------------------------------------------------------------
# Centralized, eq. (12)
# --------------------------------------------------------------------------------------


@dataclass
class Eq12Answer:
    u: np.ndarray  # (K, 2)
    status: QPStatus
    iterations: int
    slack: float  # largest row slack (robust; 0 in faithful mode, whose fallback is not exact)
    fallback: bool


class Eq12:
    """Eq. (12) over some dogs' columns, in either mode, as every caller solves it.

    Faithful: min |u|^2 s.t. A u <= b; when that is infeasible or fails, the same problem with a
    quadratic slack on every row (SLACK_WEIGHT), or zero if that fails too (the status still
    says what happened). Robust: the speed polygons, an exact L1 slack and the guard nominal.
    """

    def __init__(self, robust: RobustSettings | None):
        self.margin = robust.margin if robust else 0.0
        self.qp = SlackQP(robust_form(robust) if robust else QPForm())
        self.soft = None if robust else SlackQP(QPForm(slack_linear=0.0, slack_quadratic=SLACK_WEIGHT))

    def reset(self) -> None:
        self.qp.reset()
        if self.soft is not None:
            self.soft.reset()

    def solve(self, A: np.ndarray, b: np.ndarray, u_nom: np.ndarray | None = None) -> Eq12Answer:
        """``A`` (M, K, 2) the K dogs' blocks of the normalized rows, ``b`` (M,), ``u_nom`` (K, 2)."""
        M, K, _ = A.shape
        A2 = A.reshape(M, 2 * K)
        b = b - self.margin
        ans = self.qp.solve(A2, b, u_nom)
        iterations, status, fallback = ans.iterations, ans.status, False
        u = ans.u.reshape(K, 2)
        if self.soft is None:  # robust: always feasible; a failure returns the projected iterate
            return Eq12Answer(u, status, iterations, float(np.max(ans.slack, initial=0.0)), status != QPStatus.SOLVED)
        s = max(1.0, float(np.max(np.abs(b), initial=0.0)))
        if not (status == QPStatus.SOLVED and rows_met_scaled(A2, b, u.ravel(), s)):
            if status == QPStatus.SOLVED:
                status = QPStatus.FAILED
            self.qp.reset()  # do not warm-start the next exact solve from an infeasible problem
            soft = self.soft.solve(A2, b)
            iterations += soft.iterations
            u = soft.u.reshape(K, 2) if soft.status == QPStatus.SOLVED else np.zeros((K, 2))
            fallback = True
        return Eq12Answer(u, status, iterations, 0.0, fallback)


class Centralized(Controller):
    """u^all = argmin |u|^2  s.t.  A^C_i u <= b^C_i for every sheep and zone, eq. (12).

    Every dog solves the whole problem (the same frame, solver and warm start give the same
    answer) and applies its own block: the centralized algorithm with no central computer.
    Faithful: when the QP is infeasible or fails, the command is the fallback, the same problem
    with a quadratic slack on every row (SLACK_WEIGHT), or zero if that fails too; the status
    still says what happened. Robust: the speed polygons and an exact slack keep it feasible.
    Dead dogs' columns are left out (their robots stand still).
    """

    name = "centralized"
    shared_nominal = True

    def __init__(self, setup: Setup):
        super().__init__(setup)
        self.eq12 = Eq12(setup.robust)

    def set_alive(self, alive: np.ndarray, x_S: np.ndarray, x_D: np.ndarray) -> list[str]:
        super().set_alive(alive, x_S, x_D)
        self.eq12.reset()
        return []

    def solve(self, p: Problem, dogs: Sequence[int]) -> list[DogCommand]:
        t0 = time.perf_counter()
        live = self.alive
        u = np.zeros((self.n, 2))
        if not p.finite:
            return [self.command(np.zeros(2), QPStatus.FAILED, t0, fallback=True) for _ in dogs]
        u_nom = None if p.u_nom is None else p.u_nom[live]
        ans = self.eq12.solve(p.rows_n.A[:, live], p.rows_n.b, u_nom)
        u[live] = ans.u
        status, iterations, slack, fallback = ans.status, ans.iterations, ans.slack, ans.fallback
        # Every dog knows every dog's command: the rows' check with the commands as sent.
        u_sent, _ = saturate(np.nan_to_num(u), self.max_speed)
        b_raw = p.rows.b
        met = bool(violation(p.rows, u_sent) <= FEAS_TOL * max(1.0, float(np.max(np.abs(b_raw), initial=0.0))))
        return [
            self.command(u[k], status, t0, met=met, iterations=iterations, slack=slack, fallback=fallback) for k in dogs
        ]


def rows_met_scaled(A: np.ndarray, b: np.ndarray, u: np.ndarray, s: float) -> bool:
    """max(A u - b) <= FEAS_TOL * s: the exact QP's answer meets its rows (b scaled by s)."""
    return bool(b.size == 0 or np.max(A @ u - b) <= FEAS_TOL * s)


# --------------------------------------------------------------------------------------
# Approach 1, eqs. (13)-(14)
# --------------------------------------------------------------------------------------


_FMAX = np.finfo(float).max


def min_norm_halfplanes(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """argmin |u|^2 s.t. a_r . u <= b_r, in closed form, for K independent 2-variable problems.

    ``a`` (K, R, 2), ``b`` (K, R). With one row (one zone) this is the formula of eq. (14):
    u = 0 if b >= 0, else a b / |a|^2. With R rows the minimizer is 0, the projection onto one
    row's line, or the crossing of two rows' lines, whichever is feasible and shortest.
    Returns ``u`` (K, 2) and ``feasible`` (K,). Where no point is feasible, ``u`` is the
    candidate with the smallest worst violation (finite).
    """
    R = a.shape[1]
    norm2 = np.einsum("krc,krc->kr", a, a)
    safe = np.where(norm2 > 0, norm2, 1.0)
    proj = a * (np.minimum(b, 0.0) / safe)[..., None]  # (K, R, 2): 0 where b >= 0
    if R == 1 and np.isfinite(proj).all():
        return _one_halfplane(a, b, proj)
    return _vertices(a, b, norm2, proj)


def _one_halfplane(a: np.ndarray, b: np.ndarray, proj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``min_norm_halfplanes`` with one row a problem (one zone, eq. 14) and a finite projection:
    the same two candidates (0 and the projection), judged and picked by the same arithmetic as
    ``_vertices``, in a third of its numpy calls (a dog's step takes it every frame)."""
    scale = np.maximum(1.0, np.abs(b))  # (K, 1)
    zero_worst = (0.0 - b) / scale  # the slack of u = 0
    proj_worst = (np.einsum("krd,krd->kr", a, proj) - b) / scale
    zero_ok = zero_worst[:, 0] <= FEAS_TOL
    proj_ok = proj_worst[:, 0] <= FEAS_TOL
    # 0 where it is feasible (the shortest), else the projection where it is, else the candidate
    # of the smaller violation, 0 on a tie (argmin's first)
    take = ~zero_ok & (proj_ok | (proj_worst[:, 0] < zero_worst[:, 0]))
    u = np.where(take[:, None], proj[:, 0], 0.0)
    return u, zero_ok | proj_ok


def _vertices(a: np.ndarray, b: np.ndarray, norm2: np.ndarray, proj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``min_norm_halfplanes`` over every candidate: 0, each row's projection, each crossing."""
    K, R, _ = a.shape
    cands = [np.zeros((K, 1, 2)), proj]
    if R > 1:
        r, s = np.triu_indices(R, 1)
        a1, a2, b1, b2 = a[:, r], a[:, s], b[:, r], b[:, s]
        det = a1[..., 0] * a2[..., 1] - a1[..., 1] * a2[..., 0]
        ok = np.abs(det) > 1e-14 * np.sqrt(norm2[:, r] * norm2[:, s]) + 1e-300
        dsafe = np.where(ok, det, 1.0)
        vx = (b1 * a2[..., 1] - b2 * a1[..., 1]) / dsafe
        vy = (a1[..., 0] * b2 - a2[..., 0] * b1) / dsafe
        vert = np.stack([vx, vy], axis=-1)
        vert[~ok] = np.nan
        cands.append(vert)
    c = np.concatenate(cands, axis=1)  # (K, C, 2)
    missing = np.isnan(c[..., 0])  # a crossing of parallel lines
    # as np.nan_to_num(c) does it (NaN -> 0, +-inf -> +-max), at a fraction of its cost
    c = np.where(np.isnan(c), 0.0, np.minimum(np.maximum(c, -_FMAX), _FMAX))
    slack = np.einsum("krd,kcd->kcr", a, c) - b[:, None, :]
    scale = np.maximum(1.0, np.abs(b))[:, None, :]
    worst = (slack / scale).max(axis=2)
    worst[missing] = np.inf
    feasible_c = worst <= FEAS_TOL
    norms = np.where(feasible_c, np.einsum("kcd,kcd->kc", c, c), np.inf)
    feasible = feasible_c.any(axis=1)
    pick = np.where(feasible, norms.argmin(axis=1), worst.argmin(axis=1))
    u = c[np.arange(K), pick]
    return u, np.asarray(feasible)


class OneToOne(Controller):
    """Approach 1: dog k holds the rows of the sheep assigned to it and solves them alone, the
    other dogs' terms moved to the right-hand side with their estimated velocities (b^H, eq. 13).

    The assignment is fixed at the first frame (Hungarian: on distance as the paper does; in
    robust mode on arrival time). A dog that holds no sheep commands zero (robust: its nominal).
    When a dog dies, each of its sheep goes to the live dog that can reach it soonest; a dog
    may then hold several sheep and solves all their rows together (eq. 14 with several
    half-planes). A dog that comes back (a restarted process) takes back the sheep first
    assigned to it: the assignment a dog rebuilds from the herd's first frame.
    """

    name = "one_to_one"
    one_dog_per_sheep = True

    def __init__(self, setup: Setup):
        super().__init__(setup)
        rb = setup.robust
        x_S0, x_D0 = setup.x_S0, setup.x_D0
        if setup.dog_of is not None:
            self._dog_of = np.array(setup.dog_of, dtype=int)
        elif rb:  # which dog can reach which sheep before it reaches a zone
            assert rb.max_speed is not None
            f0 = setup.model.velocity(x_S0, x_D0)
            v_S = np.maximum(np.hypot(f0[:, 0], f0[:, 1]), 1e-6)
            clear = clearance(x_S0, setup.scenario.zones).min(axis=1)
            self._dog_of = assign_by_arrival(x_D0, x_S0, clear, rb.max_speed, v_S)
        else:
            self._dog_of = assign_sheep_to_dogs(x_D0, x_S0)
        self.first_dog_of = self._dog_of.copy()  # the first frame's: a dog that comes back takes its own back
        self.robust = rb
        self.qps = [SlackQP(robust_form(rb)) for _ in range(self.n)] if rb else []

    @property
    def dog_of(self) -> np.ndarray:
        return self._dog_of

    def set_alive(self, alive: np.ndarray, x_S: np.ndarray, x_D: np.ndarray) -> list[str]:
        back = np.asarray(alive, dtype=bool) & ~self.alive
        super().set_alive(alive, x_S, x_D)
        s = self.setup.scenario
        names, sheep = [d.name for d in s.dogs], [b.name for b in s.sheep]
        v = self.robust.max_speed if self.robust and self.robust.max_speed else 1.0
        out = []
        for i in np.flatnonzero(back[self.first_dog_of] & (self._dog_of != self.first_dog_of)):
            k = int(self.first_dog_of[i])
            out.append(f"{sheep[i]} (of {names[self._dog_of[i]]}) back to {names[k]}")
            self._dog_of[i] = k
        for i in np.flatnonzero(~self.alive[self._dog_of]):
            t = np.linalg.norm(x_D - x_S[i], axis=1) / v
            t[~self.alive] = np.inf
            k = int(np.argmin(t))
            out.append(f"{sheep[i]} (of {names[self._dog_of[i]]}) goes to {names[k]}")
            self._dog_of[i] = k
        return out

    def held_rows(self, rows: HerdingRows, k: int) -> np.ndarray:
        """Indices of the rows dog k holds."""
        return np.flatnonzero(self._dog_of[rows.sheep] == k)

    def solve(self, p: Problem, dogs: Sequence[int]) -> list[DogCommand]:
        t0 = time.perf_counter()
        if not p.finite:
            return [self.command(np.zeros(2), QPStatus.FAILED, t0, fallback=True) for _ in dogs]
        rows, u_est = p.rows, p.u_est
        mine = [self.held_rows(rows, k) for k in dogs]
        b_H = [rows.b_H(k, u_est)[r] for k, r in zip(dogs, mine, strict=True)]  # eq. (13)
        if self.robust is None:
            R = max(max((r.size for r in mine), default=0), 1)
            # Pack each dog's rows into a (K, R, 2) problem; unused slots are 0 . u <= 1 (always met).
            a, b = np.zeros((len(dogs), R, 2)), np.ones((len(dogs), R))
            for j, (k, r) in enumerate(zip(dogs, mine, strict=True)):
                a[j, : r.size], b[j, : r.size] = rows.A[r, k], b_H[j]
            u, feasible = min_norm_halfplanes(a, b)
            answers = [
                (u[j], QPStatus.SOLVED if feasible[j] else QPStatus.INFEASIBLE, 0, 0.0, not feasible[j])
                for j in range(len(dogs))
            ]
        else:
            answers = [self._robust_dog(k, rows, r, bh, p.u_nom) for k, r, bh in zip(dogs, mine, b_H, strict=True)]
        out = []
        for k, r, bh, (u_k, status, iters, slack, fallback) in zip(dogs, mine, b_H, answers, strict=True):
            cmd = self.command(u_k, status, t0, iterations=iters, slack=slack, fallback=fallback)
            # this dog's rows (b^H) with the command as sent
            cmd.barrier_met = None if cmd.nonfinite else rows_met(rows.A[r, k], bh, cmd.u_sent)
            out.append(cmd)
        return out

    def _robust_dog(
        self, k: int, rows: HerdingRows, mine: np.ndarray, b_H: np.ndarray, u_nom: np.ndarray | None
    ) -> tuple[np.ndarray, QPStatus, int, float, bool]:
        rb = self.robust
        assert rb is not None
        u0 = np.zeros(2) if u_nom is None else np.asarray(u_nom[k], float)
        if mine.size == 0:
            return u0, QPStatus.SOLVED, 0, 0.0, False
        a = rows.A[mine, k]  # (R, 2), normalized by |A^H| (eq. 13)
        norm = np.hypot(a[:, 0], a[:, 1])
        s = np.where(norm > 0, 1.0 / np.where(norm > 0, norm, 1.0), 1.0)
        ans = self.qps[k].solve(a * s[:, None], b_H * s - rb.margin, u0)
        slack = float(np.max(ans.slack, initial=0.0))
        return ans.u[0], ans.status, ans.iterations, slack, ans.status != QPStatus.SOLVED
