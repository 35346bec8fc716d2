"""One object that turns a scenario into dog commands: the sheep model, poles, rows, the
registered controller, liveness and the consensus graph.

The in-process simulator asks it for every dog at once; a dog process builds the same object
from the same scenario and first frame and asks for its own dog, so every dog computes the same
rows, assignment and weights.

    ctrl = HerdingController(scenario, x_S0, x_D0)
    problem = ctrl.problem(x_S, x_D, u_est)     # eq. (11) rows, nominal, who is alive
    commands = ctrl.command(problem)            # a DogCommand per dog (or ctrl.command(problem, [k]))
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from typing import Any, Generic, Protocol, TypeVar

import numpy as np

from herding_core.barrier import HerdingRows, PoleChoice, choose_poles, herding_rows
from herding_core.controllers import Controller, DogCommand, Problem, Setup
from herding_core.dynamics import SheepModel
from herding_core.learn import HerdEstimator
from herding_core.predict import Plans, Predictor
from herding_core.registry import scenario_controller
from herding_core.robust import guard_targets, guard_velocity
from herding_core.scenario import Scenario


def predict_sheep(
    x_S: np.ndarray, x_D: np.ndarray, stale: np.ndarray, age: np.ndarray, model: SheepModel, step: float = 0.01
) -> np.ndarray:
    """Positions of the sheep whose pose is ``age`` (m,) seconds old (``stale`` (m,) bool): the
    model (capped at the sheep's top speed) integrated forward from their last pose, the other
    bodies where they are now. The others are returned unchanged."""
    x = np.array(x_S, float)
    if not stale.any():
        return x
    remaining = np.where(stale, age, 0.0)
    while np.any(remaining > 1e-12):
        h = np.minimum(remaining, step)
        x = x + h[:, None] * model.velocity(x, x_D)
        remaining = remaining - h
    return x


def positions_seen(
    x_S: np.ndarray, x_D: np.ndarray, age: np.ndarray, stale_timeout: float, model: SheepModel | None
) -> tuple[np.ndarray, np.ndarray, bool]:
    """The positions a dog acts on in a frame where some bodies' poses are ``age`` (m + n,) seconds
    old (0: of this frame; a body the mocap lost in it keeps its last pose), and whether it stops:
    a pose older than ``stale_timeout`` stops it; below that a stale sheep is predicted by its
    model over its pose's age (``model`` None, before the first command: as it was seen), a stale
    dog is held. The dog node and the in-process engine (world.dropout) both take a frame so."""
    m = x_S.shape[0]
    stale = age > 0
    stopped = bool(stale.any()) and float(age.max()) > stale_timeout
    if stale.any() and not stopped and model is not None:
        x_S = predict_sheep(x_S, x_D, stale[:m], age[:m], model)
    return x_S, x_D, stopped


V = TypeVar("V")


class _Shared:
    """The last frame's answer of each configuration, for every HerdingController of a process.
    The dogs of one process (``compose``) each ask for the rows and guard nominal of the same
    frame; these are a function of the frame and the configuration alone, so they are computed
    once. Their arrays are made read-only: a caller that changed them would fail loudly. The
    KEEP configurations used last are kept (a sweep runs thousands in one process)."""

    KEEP = 16

    def __init__(self) -> None:
        self.last: dict[tuple, tuple[tuple, Any]] = {}

    def get(self, config: tuple, frame: tuple, make: Callable[[], V]) -> V:
        hit = self.last.get(config)
        if hit is not None and hit[0] == frame:
            return hit[1]
        value = make()
        for part in value if isinstance(value, tuple) else (value,):
            for a in vars(part).values():
                if isinstance(a, np.ndarray):
                    a.flags.writeable = False
        self.last.pop(config, None)
        self.last[config] = (frame, value)
        if len(self.last) > self.KEEP:
            del self.last[next(iter(self.last))]
        return value


_SHARED = _Shared()


class HerdingController:
    """The configured controller of a scenario, for all dogs.

    ``x_S0``/``x_D0`` are the positions at the first frame: p1, p2 ("auto") and approach 1's
    assignment are fixed from them, as the paper does. The controller is the scenario's entry
    of ``registry.CONTROLLERS``; the mode (faithful or robust) is a setting of it.
    """

    def __init__(self, scenario: Scenario, x_S0: np.ndarray | None = None, x_D0: np.ndarray | None = None):
        self.scenario = s = scenario
        x_S0 = s.x_S0 if x_S0 is None else np.asarray(x_S0, float)
        x_D0 = s.x_D0 if x_D0 is None else np.asarray(x_D0, float)
        self.zones = s.zones
        self.model = s.make_sheep_model()
        self.robust = s.robust_settings() if s.mode == "robust" else None
        # Both modes take the poles of the paper's rule on eq. (1) as printed (robust mode too: the
        # capped model's smaller |h'| gives poles near P_FLOOR, and those breached more, RESULTS.md).
        self.poles: PoleChoice = choose_poles(x_S0, x_D0, self.model, self.zones, s.r, s.p1, s.p2)
        for problem in self.poles.problems():
            warnings.warn(f"{s.source}: {problem}", stacklevel=2)
        self.n = x_D0.shape[0]
        self.controller: Controller = scenario_controller(s)(Setup(s, self.model, x_S0, x_D0, self.robust))
        self.alive = np.ones(self.n, dtype=bool)
        self.predictor: Predictor | None = None
        if self.robust is not None and self.robust.predict is not None:
            self.predictor = Predictor(self.model, self.zones, self.robust, self.robust.predict)
        # the herd learnt from the frames (scenario key estimation.herd: online), else None
        est = s.estimation
        self.learner = HerdEstimator(s.gains, s.x_G, s.sheep_max_speed, est) if est.online else None
        # what the rows and the guard nominal depend on besides the frame and the estimate (``_SHARED``)
        self._settings = (
            s.sheep_model,
            s.gains,
            tuple(np.ravel(s.x_G)),
            s.sheep_max_speed,
            tuple(np.ravel(self.zones.x_P)),
            tuple(self.zones.R_p),
            s.r,
            self.poles.alpha,
            self.poles.beta,
            self.robust,
            est,
        )

    @property
    def _config(self) -> tuple:
        return self._settings if self.learner is None else (*self._settings, self.learner.key())

    def observe(self, t: float, x_S: np.ndarray, x_D: np.ndarray, seen: np.ndarray | None = None) -> bool:
        """Learn the herd from the frame at t (estimation.herd: online; else nothing): call it once
        per frame acted on, before ``problem``. ``seen`` (m,): the sheep whose pose the frame
        carries. True when the model changed (the rows, guards and predictions use it from now)."""
        if self.learner is None or not self.learner.observe(t, x_S, x_D, seen):
            return False
        self.model = self.learner.model()
        if self.predictor is not None:  # its rollouts move off the prior only on evidence (guard_prior)
            self.predictor.model = self.learner.guard_model()
        return True

    # -- what the controller holds --------------------------------------------------------
    @property
    def dog_of(self) -> np.ndarray | None:
        """Approach 1's sheep-to-dog assignment (m,); None for the other controllers."""
        return self.controller.dog_of

    @property
    def distributed(self) -> bool:
        """The dogs exchange messages during a step (approach 2)."""
        return self.controller.distributed

    def weights(self) -> np.ndarray:
        """Consensus weights (n, n) on the live dogs' communication graph (dead dogs: zero)."""
        W = getattr(self.controller, "W", None)
        if W is None:
            raise AttributeError(f"{self.scenario.controller} has no communication graph")
        return W

    def neighbours(self, k: int) -> list[int]:
        """The live dogs dog k exchanges multipliers with."""
        W = self.weights()
        return [r for r in range(self.n) if r != k and W[k, r] > 0]

    def assigned(self, k: int) -> list[int]:
        """The sheep dog k holds (approach 1), else []."""
        return [] if self.dog_of is None else [int(i) for i in np.flatnonzero(self.dog_of == k)]

    # -- liveness -------------------------------------------------------------------------
    def set_alive(self, alive: np.ndarray, x_S: np.ndarray, x_D: np.ndarray) -> list[str]:
        """Go on without the dogs that are not ``alive`` (n,) bool. Returns what changed, in words.

        - one_to_one: each orphaned sheep goes to the live dog that can reach it soonest (a dog may
          then hold several sheep: it solves the min-norm QP over all their rows, eq. 14 with
          several half-planes);
        - centralized: the QP is solved over the live dogs' columns (a dead robot stands still);
        - dual_subgradient: Metropolis weights on the live dogs' graph, b shared among them.
        """
        alive = np.asarray(alive, dtype=bool)
        if np.array_equal(alive, self.alive):
            return []
        if not alive.any():
            raise ValueError("no dog is alive")
        names = [d.name for d in self.scenario.dogs]
        out = [f"dogs alive: {', '.join(n for n, a in zip(names, alive, strict=True) if a)}"]
        self.alive = alive.copy()
        return out + self.controller.set_alive(self.alive, x_S, x_D)

    # -- one frame ------------------------------------------------------------------------
    def rows(self, x_S: np.ndarray, x_D: np.ndarray, u_D: np.ndarray | None = None) -> HerdingRows:
        """The barrier rows of eq. (11) at this frame (robust mode: on the speed-capped model).
        With the herd learnt online, in robust mode, each row is tightened by the estimate's
        uncertainty (``tightened``) at the dogs' velocities ``u_D``."""
        s = self.scenario
        rows = herding_rows(
            x_S, x_D, self.model, self.zones, s.r, self.poles.alpha, self.poles.beta, capped=self.robust is not None
        )
        if self.learner is None or self.robust is None or s.estimation.tighten == 0:
            return rows
        return self.tightened(rows, x_S, x_D, np.zeros_like(x_D) if u_D is None else u_D)

    def tightened(self, rows: HerdingRows, x_S: np.ndarray, x_D: np.ndarray, u_D: np.ndarray) -> HerdingRows:
        """``rows`` with b lowered by kappa standard deviations of the barrier condition's left side
        h'' + alpha h' + beta h = b - A u (eq. 8) over the estimate, kappa = estimation.tighten:
        the spread of b - A u_D over the estimate's sigma points (theta +- kappa sqrt(lambda) v
        along each principal axis of its covariance), at the dogs' current velocities u_D
        (first order in u about them). A robust adaptive barrier in the spirit of Lopez, Slotine
        and How (2020): a parameter the frames have pinned down costs nothing; one they have not
        (k_D before a dog came near) costs what it could be wrong by."""
        assert self.learner is not None
        s = self.scenario
        points = self.learner.sigma_points(s.estimation.tighten)
        alpha, beta = self.poles.alpha, self.poles.beta
        spread = np.zeros_like(rows.b)
        for plus, minus in zip(points[::2], points[1::2], strict=True):
            ends = [
                herding_rows(x_S, x_D, self.learner.model_at(p), self.zones, s.r, alpha, beta, capped=True)
                for p in (plus, minus)
            ]
            lhs = [e.b - np.einsum("rlk,lk->r", e.A, u_D) for e in ends]
            spread += (0.5 * (lhs[0] - lhs[1])) ** 2
        return HerdingRows(rows.A, rows.b - np.sqrt(spread), rows.h, rows.sheep, rows.zone, rows.f)

    def guard_targets(self, x_S: np.ndarray, x_D: np.ndarray) -> np.ndarray:
        """The sheep each dog guards (n,), -1 for none (a dead dog guards nothing)."""
        live = self.alive
        dog_of = self.dog_of
        if dog_of is not None:  # approach 1: a dead dog holds no sheep
            return guard_targets(x_S, x_D, self.zones, dog_of)
        targets = np.full(self.n, -1)  # the live dogs are matched to the most threatened sheep
        targets[live] = guard_targets(x_S, x_D[live], self.zones, None)
        return targets

    def nominal(
        self,
        x_S: np.ndarray,
        x_D: np.ndarray,
        rows: HerdingRows,
        dogs: Sequence[int] | None = None,
    ) -> Plans:
        """Robust mode's nominal velocities: each live dog toward the guard point of its sheep, or,
        with ``robust.predict``, the first velocity of its predicted plan (predict.py) for the dogs
        planned for (``dogs``: every dog by default; none: the guard nominal alone)."""
        assert self.robust is not None
        targets = self.guard_targets(x_S, x_D)
        u = guard_velocity(x_S, x_D, rows.f, self.zones, targets, self.robust, np.asarray(self.scenario.goal))
        dogs = range(self.n) if dogs is None else dogs
        if self.predictor is None or not dogs:
            return Plans(u, np.zeros(self.n, dtype=bool))
        return self.predictor.choose(x_S, x_D, targets, u, list(dogs))

    def _nominals_read(self, dogs: Sequence[int] | None) -> list[int]:
        """The dogs whose nominals the commands of ``dogs`` (None: every dog) take."""
        return self.controller.nominals_read(range(self.n) if dogs is None else dogs, self.n)

    def _guard_plans(self, x_S: np.ndarray, x_D: np.ndarray, rows: HerdingRows, frame: tuple) -> Plans:
        """The guard nominal, the same for every dog of the frame (worked out once a frame)."""
        who = (self.alive.tobytes(), None if self.dog_of is None else self.dog_of.tobytes())
        return _SHARED.get((*self._config, "nominal", who), frame, lambda: self.nominal(x_S, x_D, rows, []))

    def problem(
        self,
        x_S: np.ndarray,
        x_D: np.ndarray,
        u_est: np.ndarray,
        dogs: Sequence[int] | None = None,
        u_nom: np.ndarray | None = None,
    ) -> Problem:
        """This frame's problem: the rows, the nominal (robust) and the live dogs.
        ``dogs``: the dogs that will be asked for commands (the predictive guard plans for them).
        ``u_nom`` (n, 2): robust mode's nominal from outside (a planner above the barrier, a
        witness: ``engine.simulate(nominal=...)``, a dog node's /<dog>/nominal_velocity) in place of
        the guard's; a row of NaN: that dog's own nominal (none came from outside). The barrier
        rows, their slack and the speed polygons still have the last word."""
        frame: tuple[bytes, ...] = (x_S.tobytes(), x_D.tobytes())
        if self.learner is not None:  # the tightened rows depend on the dogs' velocities too
            frame += (np.asarray(u_est, float).tobytes(),)
        rows = _SHARED.get(self._config, frame, lambda: self.rows(x_S, x_D, np.asarray(u_est, float)))
        if u_nom is not None:
            if self.robust is None:
                raise ValueError(f"{self.scenario.source}: a nominal from outside is robust mode's (mode: robust)")
            u = np.array(u_nom, float).reshape(self.n, 2)
            given = ~np.isnan(u).all(axis=1)
            if not np.isfinite(u[given]).all():
                raise ValueError(f"{self.scenario.source}: a nominal from outside is finite (or a row of NaN: none)")
            chosen = given.copy()
            if not given.all():  # those dogs' own nominal, as the mode would choose it; planned (predict)
                # only for the dogs without one whose nominal the commands asked for take
                need = [r for r in self._nominals_read(dogs) if not given[r]]
                if self.predictor is None or not need:
                    own = self._guard_plans(x_S, x_D, rows, frame)
                else:
                    own = self.nominal(x_S, x_D, rows, need)
                u[~given] = own.u[~given]
                chosen |= own.chosen & ~given
            plans = Plans(u, chosen)
        elif self.robust is None:
            plans = None
        elif self.predictor is None:  # the guard nominal: the same for every dog of the frame
            plans = self._guard_plans(x_S, x_D, rows, frame)
        else:
            plans = self.nominal(x_S, x_D, rows, self._nominals_read(dogs))
        return Problem(
            rows,
            np.asarray(u_est, float),
            self.alive.copy(),
            None if plans is None else plans.u,
            x_S,
            x_D,
            None if plans is None else plans.chosen,
        )

    def command(self, problem: Problem, dogs: Sequence[int] | None = None) -> list[DogCommand]:
        """The commands of ``dogs`` (default: every dog) for this frame; dead dogs get zero."""
        dogs = range(self.n) if dogs is None else dogs
        return self.controller.solve(problem, list(dogs))

    def step(
        self, x_S: np.ndarray, x_D: np.ndarray, u_est: np.ndarray, u_nom: np.ndarray | None = None
    ) -> tuple[list[DogCommand], Problem]:
        """Every dog's command at one frame. ``u_est`` are the dogs' estimated velocities; ``u_nom``
        a nominal from outside (robust mode, ``problem``)."""
        p = self.problem(x_S, x_D, u_est, u_nom=u_nom)
        return self.command(p), p


def velocities(commands: Sequence[DogCommand], sent: bool = False) -> np.ndarray:
    """The commands' velocities stacked (n, 2): as asked, or as sent (speed-limited)."""
    return np.array([c.u_sent if sent else c.u for c in commands], dtype=float).reshape(-1, 2)


class Liveness:
    """Which dogs are alive, as dog ``me`` sees it. The transport reports each other dog's
    liveliness as it changes (a dog process gone, or its link, for longer than ``timeout``
    seconds: DDS liveliness in a dog node); ``update`` applies it at a frame, so that a dog's
    set of live dogs changes only between control steps. A dog not yet reported is alive."""

    def __init__(self, names: Sequence[str], me: int, timeout: float):
        self.names = list(names)
        self.me = me
        self.timeout = timeout
        self.reported: dict[int, bool] = {}

    def report(self, r: int, alive: bool) -> None:
        if r != self.me:
            self.reported[r] = alive

    def update(self, ctrl: HerdingController, x_S: np.ndarray, x_D: np.ndarray) -> str | None:
        """Tell ``ctrl`` who is alive now; returns the event, in words, if anything changed."""
        alive = np.array([self.reported.get(r, True) for r in range(len(self.names))])
        before = ctrl.alive.copy()
        if np.array_equal(alive, before):
            return None
        what = ctrl.set_alive(alive, x_S, x_D)
        gone = [self.names[r] for r in np.flatnonzero(before & ~alive)]
        back = [self.names[r] for r in np.flatnonzero(~before & alive)]
        head = f"{', '.join(gone)} silent for more than {self.timeout:g} s: counted dead" if gone else ""
        head += ("; " if head and back else "") + (f"{', '.join(back)} heard again" if back else "")
        return f"{head}; {'; '.join(what)}"


F = TypeVar("F")


class _StepAgentLike(Protocol):
    done: bool

    def ahead(self) -> int | None: ...

    def abandon(self) -> None: ...


class Pacer(Generic[F]):
    """When a dog acts: once per control period, on the first frame of it, whatever the mocap's
    rate (frames in between only refresh the latest). A frame due while approach 2's rounds
    still run waits for them (a new frame never cuts them short) and is taken when they end;
    but when a neighbour has been heard on a later frame, the rounds of this one ran past its
    period and cannot end well: the step is given up and the dog joins that frame, so that all
    dogs work on one frame again (the robot holds its last setpoint meanwhile).

    ``period`` is the frame's control period; ``agent`` the dog's approach-2 agent (None for
    the other controllers).
    """

    def __init__(self) -> None:
        self.next: int | None = None  # the next control period to act in
        self.pending: tuple[int, F] | None = None  # the latest due frame, while the rounds run
        self.abandoned = 0  # steps given up to join the neighbours on a later frame

    def due(self, period: int, frame: F, agent: _StepAgentLike | None) -> bool:
        """Whether to act on ``frame`` now (if not, it may be kept for later)."""
        if self.next is not None and period < self.next:
            return False
        if agent is not None and not agent.done:
            ahead = agent.ahead()
            if ahead is None or period < ahead:
                self.pending = (period, frame)
                return False
            agent.abandon()
            self.abandoned += 1
        self.pending = None
        self.next = period + 1
        return True

    def after_step(self) -> F | None:
        """The frame that came due while the rounds ran (act on it now), if any."""
        frame = None if self.pending is None else self.pending[1]
        self.pending = None
        return frame

    def join(self, agent: _StepAgentLike) -> F | None:
        """After a message: the due frame to act on now because the neighbours are on it."""
        ahead = agent.ahead()
        if ahead is not None and self.pending is not None and self.pending[0] >= ahead:
            return self.pending[1]
        return None
