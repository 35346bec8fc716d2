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


@dataclass
class WorldState:
    x_S: np.ndarray  # (m, 2)
    x_D: np.ndarray  # (n, 2)
    theta: np.ndarray  # (n,) dog headings (unicycle); kept at their start for single integrators


class World:
    """Integrates the world over one period with the dogs' commands held.

    For single integrators the command is a world velocity (n, 2); for unicycles it is
    (v, omega) per dog, body frame (what a bridge sends as cmd_vel). Tracks, over every accepted
    integrator step, the smallest distance of a sheep to a zone's edge (negative inside).
    """

    def __init__(
        self,
        x_S: ArrayLike,
        x_D: ArrayLike,
        theta: ArrayLike,
        model: SheepModel,
        zones: Zones,
        kinematics: str = "single_integrator",
    ) -> None:
        self.state = WorldState(
            np.array(x_S, float).reshape(-1, 2), np.array(x_D, float).reshape(-1, 2), np.array(theta, float).reshape(-1)
        )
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

        def fun(_t: float, y: np.ndarray) -> np.ndarray:
            x_S = y[: 2 * m].reshape(m, 2)
            x_D = y[2 * m : 2 * m + 2 * n].reshape(n, 2)
            dy = np.empty_like(y)
            dy[: 2 * m] = self.model.velocity(x_S, x_D).ravel()
            if unicycle:
                th = y[2 * m + 2 * n :]
                v, w = command[:, 0], command[:, 1]
                dy[2 * m : 2 * m + 2 * n] = np.stack([v * np.cos(th), v * np.sin(th)], axis=1).ravel()
                dy[2 * m + 2 * n :] = w
            else:
                dy[2 * m : 2 * m + 2 * n] = command.ravel()
                dy[2 * m + 2 * n :] = 0.0
            return dy

        def observe(y: np.ndarray) -> None:
            c = clearance(y[: 2 * m].reshape(m, 2), self.zones).min()
            if c < self.min_clearance:
                self.min_clearance = float(c)

        y0 = np.concatenate([s.x_S.ravel(), s.x_D.ravel(), s.theta])
        y, steps, self._h = dopri45(fun, y0, T, RTOL, ATOL, h0=self._h, observe=observe)
        self.substeps += steps
        s.x_S = y[: 2 * m].reshape(m, 2).copy()
        s.x_D = y[2 * m : 2 * m + 2 * n].reshape(n, 2).copy()
        s.theta = np.arctan2(np.sin(y[2 * m + 2 * n :]), np.cos(y[2 * m + 2 * n :]))
