"""The continuous world the dogs act in: sheep by their model (eq. 1 by default), dogs as single integrators or
unicycles, each dog's command held over a control period (zero-order hold)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from herding_core.barrier import Zones, clearance
from herding_core.dynamics import SheepModel
from herding_core.estimation import stamp_ns
from herding_core.integrate import dopri45

if TYPE_CHECKING:
    from herding_core.scenario import Scenario

RTOL = 1e-7
ATOL = 1e-9


def body_yaws(model: SheepModel, x_S: np.ndarray, x_D: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Every body's yaw as the simulator reports it, sheep first (m + n,): a sheep faces where it
    walks (its capped eq. (1) velocity), a dog has its own heading; radians in (-pi, pi], as a
    quaternion gives them back. One definition for the pose topics and for trajectory.csv,
    in-process and through the graph."""
    f = model.velocity(x_S, x_D)
    return np.concatenate([np.arctan2(f[:, 1], f[:, 0]), dog_yaws(theta)])


def dog_yaws(theta: np.ndarray) -> np.ndarray:
    """The dogs' part of ``body_yaws``: each heading wrapped to (-pi, pi]."""
    th = np.asarray(theta, float).reshape(-1)
    return np.arctan2(np.sin(th), np.cos(th))


def mocap_noise(seed: int, key: int, n: int, position: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """The mocap's Gaussian noise on the frame stamped ``key`` (ns) for n bodies: (n, 2) on the
    positions (std ``position``, m) and (n,) on the yaws (std ``yaw``, rad). Drawn from (seed, key),
    so that the in-process engine and the simulator node add the same noise to the same frame."""
    rng = np.random.default_rng([seed, key])
    return rng.normal(scale=position, size=(n, 2)), rng.normal(scale=yaw, size=n)


def mocap_dropout(seed: int, key: int, n: int, p: float) -> np.ndarray:
    """Which of n bodies the mocap has in the frame stamped ``key`` (ns), each lost with probability
    ``p`` (world.dropout), drawn from (seed, key): the same in every engine. Frame 0 has every
    body (the dogs fix their poles and assignment from it), and a frame never loses every body."""
    present = np.ones(n, dtype=bool)
    if p > 0 and key > 0:
        present = np.random.default_rng([seed, key, 2]).random(n) >= p
        if not present.any():
            present[0] = True
    return present


@dataclass(frozen=True)
class Latency:
    """Scenario key ``world.latency``: how old a frame's poses are when the dogs get it. The frame
    stamped t carries the bodies' poses of t - L (the dogs act on it as if it were current: the
    delay an arena's mocap, network and driver add between capture and control). L is ``mean``
    plus Gaussian ``jitter`` (std), held within [0, mean + 4 jitter], drawn from (seed, the stamp):
    the same for the same frame in every engine."""

    mean: float
    jitter: float
    seed: int

    @property
    def bound(self) -> float:
        return self.mean + 4.0 * self.jitter

    def age(self, key: int) -> float:
        """L (s) of the frame stamped ``key`` (ns)."""
        if self.jitter == 0:
            return self.mean
        z = float(np.random.default_rng([self.seed, key, 1]).normal())
        return min(max(self.mean + self.jitter * z, 0.0), self.bound)


@dataclass
class WorldState:
    x_S: np.ndarray  # (m, 2)
    x_D: np.ndarray  # (n, 2)
    theta: np.ndarray  # (n,) dog headings (unicycle); kept at their start for single integrators
    v_S: np.ndarray | None = None  # (m, 2) the sheep's velocities, where they lag their eq. (1) velocity


def _copy(s: WorldState) -> WorldState:
    return WorldState(s.x_S.copy(), s.x_D.copy(), s.theta.copy(), None if s.v_S is None else s.v_S.copy())


class World:
    """Integrates the world over one period with the dogs' commands held.

    For single integrators the command is a world velocity (n, 2); for unicycles it is
    (v, omega) per dog, body frame (what a bridge sends as cmd_vel). Tracks, over every accepted
    integrator step, the smallest distance of a sheep to a zone's edge (negative inside).

    ``sheep_lag`` (s, scenario key ``world.sheep_lag``): each sheep's velocity follows its capped
    eq. (1) velocity f through a first-order lag, v' = (f - v) / sheep_lag, as a robot's would; the
    sheep start at rest. 0: the sheep move at f itself (the model).
    """

    def __init__(
        self,
        x_S: ArrayLike,
        x_D: ArrayLike,
        theta: ArrayLike,
        model: SheepModel,
        zones: Zones,
        kinematics: str = "single_integrator",
        sheep_lag: float = 0.0,
        latency: Latency | None = None,
        frame_period: float | None = None,
        changes: list[tuple[float, SheepModel]] | None = None,
    ) -> None:
        self.state = WorldState(
            np.array(x_S, float).reshape(-1, 2), np.array(x_D, float).reshape(-1, 2), np.array(theta, float).reshape(-1)
        )
        self.sheep_lag = sheep_lag
        if sheep_lag > 0:
            self.state.v_S = np.zeros_like(self.state.x_S)
        self.model = model  # the sheep move as the model says, capped at their top speed
        self.zones = zones
        self.kinematics = kinematics
        self.min_clearance = float(clearance(self.state.x_S, zones).min())
        self.substeps = 0
        self._h: float | None = None
        # world.latency: the state at each frame's capture time, kept until the frame is published
        self.t = 0.0
        self.latency = latency if latency is not None and latency.bound > 0 else None
        self.frame_period = frame_period
        if self.latency is not None and not (frame_period and frame_period > 0):
            raise ValueError("a world with latency needs the period of its frames")
        self._start = _copy(self.state)
        self._captured: dict[int, WorldState] = {}
        self.changes = list(changes or [])  # (t, the herd's model from t on), in time order: world.change, goal_moves

    def advance(self, T: float, command: np.ndarray) -> None:
        """Integrate over T seconds. ``command``: (n, 2) velocities, or (n, 2) of (v, omega).
        With ``latency``, the integration stops at every capture time of a frame inside the
        period and keeps the state there (``seen``); with ``changes``, at each time the herd
        changes."""
        t0, t1 = self.t, self.t + T
        # the instants inside the period where the integration stops: the herd's change of gains
        # (world.change) and, with latency, every capture time of a frame (its state is kept)
        stops: list[tuple[float, int | None]] = []
        stops += [(t, None) for t, _ in self.changes if t0 + 1e-9 < t < t1 - 1e-9]
        if self.latency is not None:
            stops += [(tau, key) for key, tau in self._captures(t0, t1) if tau > t0 + 1e-9]  # at t0: kept before
        stops.sort(key=lambda s: s[0])
        at = t0
        for tau, key in stops:
            if tau >= t1 - 1e-9:
                break
            if tau > at:
                self._integrate(tau - at, command)
                at = tau
            if key is None:
                self._switch()
            else:
                self._captured[key] = _copy(self.state)
        self._integrate(t1 - at, command)
        self.t = t1
        for tau, key in stops:
            if tau >= t1 - 1e-9 and key is not None:
                self._captured[key] = _copy(self.state)
        if self.changes and abs(self.changes[0][0] - t1) <= 1e-9:
            self._switch()

    def _switch(self) -> None:
        """world.change, world.goal_moves: the herd changes now (its next change)."""
        self.model = self.changes.pop(0)[1]

    def _captures(self, t0: float, t1: float) -> list[tuple[int, float]]:
        """(stamp, capture time) of the frames captured within [t0, t1], by capture time."""
        assert self.latency is not None and self.frame_period is not None
        p = self.frame_period
        out = []
        for j in range(max(math.ceil(t0 / p - 1e-6), 0), math.floor((t1 + self.latency.bound) / p + 1e-6) + 1):
            key = stamp_ns(j * p)
            tau = j * p - self.latency.age(key)
            if t0 - 1e-9 <= tau <= t1 + 1e-9 and tau > 1e-9:
                out.append((key, tau))
        return sorted(out, key=lambda kt: kt[1])

    def seen(self, t: float) -> WorldState:
        """The state the frame stamped t carries: the state at t itself, or with ``latency`` at its
        capture time t - L (the start, for a capture before it)."""
        if self.latency is None:
            return self.state
        key = stamp_ns(t)
        if t - self.latency.age(key) <= 1e-9:
            return self._start
        state = self._captured.pop(key, None)
        if state is None:
            raise RuntimeError(f"the world kept no state for the frame at t = {t:.6f} s (not a frame of its period)")
        return state

    def _integrate(self, T: float, command: np.ndarray) -> None:
        s = self.state
        m, n = s.x_S.shape[0], s.x_D.shape[0]
        command = np.asarray(command, float).reshape(n, 2)
        unicycle = self.kinematics == "unicycle"

        lag, end = self.sheep_lag, 2 * m + 3 * n  # the sheep's velocities follow, past the headings

        def fun(_t: float, y: np.ndarray) -> np.ndarray:
            x_S = y[: 2 * m].reshape(m, 2)
            x_D = y[2 * m : 2 * m + 2 * n].reshape(n, 2)
            dy = np.empty_like(y)
            if lag > 0:
                dy[: 2 * m] = y[end:]
                dy[end:] = (self.model.velocity(x_S, x_D).ravel() - y[end:]) / lag
            else:
                dy[: 2 * m] = self.model.velocity(x_S, x_D).ravel()
            if unicycle:
                th = y[2 * m + 2 * n : end]
                v, w = command[:, 0], command[:, 1]
                dy[2 * m : 2 * m + 2 * n] = np.stack([v * np.cos(th), v * np.sin(th)], axis=1).ravel()
                dy[2 * m + 2 * n : end] = w
            else:
                dy[2 * m : 2 * m + 2 * n] = command.ravel()
                dy[2 * m + 2 * n : end] = 0.0
            return dy

        def observe(y: np.ndarray) -> None:
            c = clearance(y[: 2 * m].reshape(m, 2), self.zones).min()
            if c < self.min_clearance:
                self.min_clearance = float(c)

        parts = [s.x_S.ravel(), s.x_D.ravel(), s.theta] + ([s.v_S.ravel()] if s.v_S is not None else [])
        y, steps, self._h = dopri45(fun, np.concatenate(parts), T, RTOL, ATOL, h0=self._h, observe=observe)
        self.substeps += steps
        s.x_S = y[: 2 * m].reshape(m, 2).copy()
        s.x_D = y[2 * m : 2 * m + 2 * n].reshape(n, 2).copy()
        s.theta = np.arctan2(np.sin(y[2 * m + 2 * n : end]), np.cos(y[2 * m + 2 * n : end]))
        if s.v_S is not None:
            s.v_S = y[end:].reshape(m, 2).copy()

    def yaws(self, state: WorldState | None = None) -> np.ndarray:
        """Every body's yaw as the simulator reports it (``body_yaws``) in ``state`` (default: now):
        a lagging sheep faces where it walks, its own velocity."""
        s = self.state if state is None else state
        if s.v_S is None:
            return body_yaws(self.model, s.x_S, s.x_D, s.theta)
        return np.concatenate([np.arctan2(s.v_S[:, 1], s.v_S[:, 0]), dog_yaws(s.theta)])


def scenario_world(s: Scenario, theta0: ArrayLike, frame_period: float) -> World:
    """The world of a scenario as the simulator moves it (its herd, lag and latency: scenario key
    ``world``), from its start; ``frame_period`` (s): the spacing of the frames it publishes."""
    w = s.world
    latency = Latency(w.latency[0], w.latency[1], w.seed) if any(w.latency) else None
    return World(
        s.x_S0,
        s.x_D0,
        theta0,
        s.world_sheep_model(),
        s.zones,
        s.kinematics,
        w.sheep_lag,
        latency,
        frame_period,
        s.world_models(),
    )
