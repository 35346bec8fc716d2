"""The continuous world the dogs act in: sheep by their model (eq. 1 by default), dogs as single integrators or
unicycles, each dog's command held over a control period (zero-order hold)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from herding_core.barrier import Zones, clearance
from herding_core.dynamics import SheepModel
from herding_core.integrate import dopri45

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


@dataclass
class WorldState:
    x_S: np.ndarray  # (m, 2)
    x_D: np.ndarray  # (n, 2)
    theta: np.ndarray  # (n,) dog headings (unicycle); kept at their start for single integrators
    v_S: np.ndarray | None = None  # (m, 2) the sheep's velocities, where they lag their eq. (1) velocity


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

    def advance(self, T: float, command: np.ndarray) -> None:
        """Integrate over T seconds. ``command``: (n, 2) velocities, or (n, 2) of (v, omega)."""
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

    def yaws(self) -> np.ndarray:
        """Every body's yaw as the simulator reports it (``body_yaws``): a lagging sheep faces where
        it walks, its own velocity."""
        s = self.state
        if s.v_S is None:
            return body_yaws(self.model, s.x_S, s.x_D, s.theta)
        return np.concatenate([np.arctan2(s.v_S[:, 1], s.v_S[:, 0]), dog_yaws(s.theta)])
