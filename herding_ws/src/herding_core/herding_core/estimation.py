"""Velocities of the other dogs by numerical differentiation of their positions (Assumption 2)."""

from __future__ import annotations

import numpy as np

# s: a pose older than this stops a dog (dog_node's stale_timeout by default; herding.positions_seen)
STALE_TIMEOUT = 1.0


def stamp_ns(t: float) -> int:
    """A time in seconds as a header stamp holds it: whole nanoseconds, rounded."""
    return round(t * 1e9)


def stamp_time(t: float) -> float:
    """A time as a node reads it back from its stamp. The in-process engine differentiates
    positions over these times too, so that its velocity estimates are the graph's to the last
    bit (over k dt itself they differ by about 1e-15, which the sheep's dynamics amplify: a
    5 v 5 run parted from the graph's by 0.15 m after 65 s)."""
    return stamp_ns(t) * 1e-9


class VelocityEstimator:
    """Backward difference of successive positions: u_l ~ (x_l(t) - x_l(t')) / (t - t').

    Zero until two frames have been seen. Frames with a non-increasing stamp are ignored.
    """

    def __init__(self, n: int):
        self._x: np.ndarray | None = None
        self._t: float | None = None
        self.u = np.zeros((n, 2))

    def update(self, t: float, x_D: np.ndarray) -> np.ndarray:
        if self._t is not None and t > self._t and self._x is not None:
            self.u = (x_D - self._x) / (t - self._t)
        if self._t is None or t > self._t:
            self._x, self._t = np.array(x_D, dtype=float), t
        return self.u
