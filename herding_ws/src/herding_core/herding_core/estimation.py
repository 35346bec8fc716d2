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
    """Backward difference of positions: u_l ~ (x_l(t) - x_l(t')) / (t - t'), t' the frame
    ``frames`` back (scenario key ``estimation.dog_velocity_frames``; 1, the default: the last one).

    A difference over k frames divides the mocap's noise by k (2 mm at 20 Hz: +-0.06 m/s over one
    frame, +-0.02 over three) and lags the velocity by (k - 1) / 2 frames. Zero until two frames
    have been seen. Frames with a non-increasing stamp are ignored.
    """

    def __init__(self, n: int, frames: int = 1):
        if frames < 1:
            raise ValueError(f"a velocity is a difference over at least one frame, got {frames}")
        self.frames = frames
        self._past: list[tuple[float, np.ndarray]] = []
        self.u = np.zeros((n, 2))

    def update(self, t: float, x_D: np.ndarray) -> np.ndarray:
        if self._past and t <= self._past[-1][0]:
            return self.u
        self._past.append((t, np.array(x_D, dtype=float)))
        if len(self._past) > self.frames + 1:
            del self._past[0]
        if len(self._past) > 1:
            t0, x0 = self._past[0]
            self.u = (self._past[-1][1] - x0) / (t - t0)
        return self.u
