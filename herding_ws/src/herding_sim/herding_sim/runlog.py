"""The run a monitor records, kept on disk as it comes, not in memory.

A recorder of an hours-long session must not grow with it: it kept every frame's positions and
every dog's status in Python lists (about 3 MB a minute at 5 v 5, 20 Hz). The frames and the
commands go into two binary files of fixed-size records (``OUT/.runlog/``), read back whole at
the end for the summary and the figures; in memory it keeps only the last TRAIL frames (the
scene's trails). The files are removed once the summary is written: run.mcap and
trajectory.csv hold the run.
"""

from __future__ import annotations

import shutil
from collections import deque
from pathlib import Path

import numpy as np

from herding_core.summary import CommandRecord

TRAIL = 60  # frames kept in memory: the scene's trails (3 s at 20 Hz)

_COMMAND = np.dtype(
    [
        ("step", "i8"),
        ("dog", "i4"),
        ("status", "i4"),
        ("speed_asked", "f8"),
        ("saturated", "?"),
        ("slack", "f8"),
        ("barrier_met", "i1"),  # -1: unknown
        ("stopped_stale", "?"),
        ("solve_time", "f8"),
        ("iterations", "i8"),
        ("graph_pieces", "i4"),
        ("own_nominals", "i4"),  # -1: the command takes no nominal from outside
    ]
)


class RunLog:
    """Frames (time, stamp, every body's position and yaw, the barrier values h) and commands
    (``CommandRecord``), appended to files under ``folder`` as they come."""

    def __init__(self, folder: Path, bodies: int, h_size: int) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._frame = np.dtype([("t", "f8"), ("key", "i8"), ("x", "f8", (bodies, 2)), ("yaw", "f8", (bodies,)),
                                ("h", "f8", (h_size,))])  # fmt: skip
        self._frames = (self.folder / "frames.bin").open("wb")
        self._commands = (self.folder / "commands.bin").open("wb")
        self.n_frames = 0
        self.n_commands = 0
        self.recent: deque[tuple[float, int, np.ndarray, np.ndarray]] = deque(maxlen=TRAIL)

    def add_frame(self, t: float, key: int, x: np.ndarray, yaw: np.ndarray, h: np.ndarray) -> None:
        row = np.zeros(1, self._frame)
        row["t"], row["key"], row["x"], row["yaw"], row["h"] = t, key, x, yaw, np.ravel(h)
        self._frames.write(row.tobytes())
        self.n_frames += 1
        self.recent.append((t, key, x, yaw))

    def add_command(self, c: CommandRecord) -> None:
        row = np.zeros(1, _COMMAND)
        for name in _COMMAND.names[:-1]:
            if name != "barrier_met":
                row[name] = getattr(c, name)
        row["barrier_met"] = -1 if c.barrier_met is None else int(c.barrier_met)
        row["own_nominals"] = -1 if c.own_nominals is None else c.own_nominals
        self._commands.write(row.tobytes())
        self.n_commands += 1

    # -- the newest ---------------------------------------------------------------------
    @property
    def last_t(self) -> float | None:
        return self.recent[-1][0] if self.recent else None

    @property
    def last_key(self) -> int | None:
        return self.recent[-1][1] if self.recent else None

    # -- the whole run, at the end ------------------------------------------------------------
    def frames(self) -> np.ndarray:
        """Every frame (a structured array: t, key, x, yaw, h)."""
        self._frames.flush()
        return np.fromfile(self.folder / "frames.bin", dtype=self._frame)

    def commands(self) -> list[CommandRecord]:
        """Every command, as it was added."""
        self._commands.flush()
        rows = np.fromfile(self.folder / "commands.bin", dtype=_COMMAND)
        out = []
        for r in rows.tolist():
            c = dict(zip(_COMMAND.names, r, strict=True))
            c["barrier_met"] = None if c["barrier_met"] < 0 else bool(c["barrier_met"])
            c["own_nominals"] = None if c["own_nominals"] < 0 else c["own_nominals"]
            out.append(CommandRecord(**c))
        return out

    def close(self, remove: bool = True) -> None:
        self._frames.close()
        self._commands.close()
        if remove:
            shutil.rmtree(self.folder, ignore_errors=True)
