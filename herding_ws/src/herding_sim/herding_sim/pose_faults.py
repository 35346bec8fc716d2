"""The mocap's faults that sheep_sim injects into the poses it publishes, without rclpy.

From the node's parameters (``herd run --glitch/--swap/--freeze/--nan``, faults.py):

- ``fault_glitch`` 'body@t:metres': in the frame of time t the body's pose is that far off in x;
- ``fault_swap`` 'a+b@t:d': from t for d seconds the two bodies' labels are swapped;
- ``fault_freeze`` 'body@t:d': from t for d seconds the body's pose is not published;
- ``fault_nan`` 'body@t': in the frame of time t the body's pose is NaN.

The simulator asks, frame by frame, for the poses distorted (``distort``) and for each body
whether it is published (``hidden``) and whether it is garbage (``garbage``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from herding_sim.faults import parse_windows

SYNTAX = "expected 'body@t:d,...' / 'body@t,...' / 'body@t:metres,...' / 'body+body@t:d,...'"


class PoseFaultError(ValueError):
    """A fault parameter that does not parse, or names no body of the scenario."""


class PoseFaults:
    """The pose faults of one run, for the bodies ``names`` (sheep, then dogs) and frames ``half``
    a mocap period either side of their time (``fault_glitch`` and ``fault_nan`` hit one frame)."""

    def __init__(self, names: Sequence[str], half: float, freeze: str = "", nan: str = "", glitch: str = "",
                 swap: str = "") -> None:  # fmt: skip
        self.names, self.half = list(names), half
        try:
            self.freeze = parse_windows(freeze, True)  # (body, t, d)
            self.nan = parse_windows(nan, False)  # (body, t, 0)
            self.glitch = parse_windows(glitch, True)  # (body, t, metres)
            self.swap = [(*pair.split("+", 1), t, d) for pair, t, d in parse_windows(swap, True)]  # (a, b, t, d)
        except ValueError:
            raise PoseFaultError(SYNTAX) from None
        named = [b for b, *_ in self.freeze + self.nan + self.glitch] + [b for a, b, *_ in self.swap]
        named += [a for a, *_ in self.swap]
        for body in named:
            if body not in self.names:
                raise PoseFaultError(f"no body {body!r} in the scenario")

    def distort(self, t: float, x: np.ndarray, yaw: np.ndarray) -> None:
        """The frame of time t as the faulty mocap sees it: glitches and swaps, in place."""
        for body, t0, metres in self.glitch:
            if abs(t - t0) < self.half:
                x[self.names.index(body), 0] += metres
        for a, b, t0, d in self.swap:
            if t0 - 1e-9 <= t < t0 + d - 1e-9:
                i, j = self.names.index(a), self.names.index(b)
                x[[i, j]], yaw[[i, j]] = x[[j, i]], yaw[[j, i]]

    def hidden(self, body: str, t: float) -> bool:
        """The body's pose is not published in the frame of time t (a marker lost by the mocap)."""
        return any(b == body and t0 - 1e-9 <= t < t0 + d - 1e-9 for b, t0, d in self.freeze)

    def garbage(self, body: str, t: float) -> bool:
        """The body's pose in the frame of time t is garbage (NaN)."""
        return any(b == body and abs(t - t0) < self.half for b, t0, _ in self.nan)
