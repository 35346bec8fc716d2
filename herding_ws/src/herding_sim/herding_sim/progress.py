"""Progress a person can read: tqdm bars on stderr, and nothing at all when stderr is not a terminal
(a log file, CI, a pipe), so that what is recorded stays clean.

``bar`` counts runs (a sweep, a search, a section of scripts/results); ``SimTime`` shows a run's
simulated time against its wall time (`herd run`, either engine): its rate is the real-time factor.
"""

from __future__ import annotations

import os
import sys
import time

from tqdm import tqdm


def shown() -> bool:
    """Bars are drawn only on a terminal."""
    return sys.stderr.isatty()


def _width() -> dict:
    """tqdm's width: the terminal's as it is resized; 80 columns where the terminal reports none (a pty
    opened without a size, as `script` does: tqdm would draw nothing)."""
    try:
        columns = os.get_terminal_size(sys.stderr.fileno()).columns
    except (OSError, ValueError):
        columns = 0
    return {"dynamic_ncols": True} if columns > 0 else {"ncols": 80, "nrows": 24}


def bar(total: int, desc: str, unit: str = "run", enabled: bool | None = None) -> tqdm:
    """A bar of ``total`` ``unit``s: done and left, the rate and an ETA. Quiet off a terminal (or when
    ``enabled`` is False)."""
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        disable=not (shown() if enabled is None else enabled),
        smoothing=0.05,  # runs differ in length by 10x: an ETA from the mean rate, not the last run's
        **_width(),
    )


class SimTime:
    """A run's simulated seconds against wall seconds; call it with the simulated time reached."""

    def __init__(self, duration: float, desc: str = "sim", enabled: bool | None = None) -> None:
        self.duration = duration
        self._bar = tqdm(
            total=duration,
            desc=desc,
            unit="sim s",
            file=sys.stderr,
            disable=not (shown() if enabled is None else enabled),
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} sim s [{elapsed}<{remaining}, "
            "{rate_fmt}]",
            **_width(),
        )
        self._last = time.monotonic()

    def __call__(self, t: float, force: bool = False) -> None:
        t = min(t, self.duration)
        now = time.monotonic()
        if t >= self.duration or now - self._last > 0.2 or force:  # a 20 Hz run need not redraw 20 times a second
            self._last = now
            self._bar.update(t - self._bar.n)
            if t >= self.duration:
                self.close()

    def close(self) -> None:
        self._bar.close()
