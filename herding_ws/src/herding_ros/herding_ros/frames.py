"""Mocap poses into frames: the poses of one instant, each body's newest, and what is stale.

Plain Python and numpy: testable without DDS.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from herding_ros.cdr import MocapPose, WholeFrame, pose_is_finite


@dataclass
class Frame:
    """One complete mocap frame: every body's latest pose, all newer than the previous frame."""

    key: int  # stamp in ns (the newest body stamp)
    t: float
    x: np.ndarray  # (N, 2) in the order of the assembler's names
    yaw: np.ndarray  # (N,)
    stale: dict[str, float] = field(default_factory=dict)  # body -> age (s) of the pose used for it


FRAME_SYNC = ("exact", "latest")


class FrameAssembler:
    """Collects poses per body (``MocapPose``, or PoseStamped) and yields complete frames.

    - ``exact`` (the simulator, or a driver that stamps a whole mocap frame once): a frame is
      the set of poses that carry the same stamp, yielded once every body has one, in stamp
      order, even when callbacks arrive interleaved across frames.
    - ``latest`` (a driver whose bodies' stamps differ): a frame is every body's latest pose,
      yielded once every body has a pose newer than the previous frame; the newest stamp names it.

    Non-finite poses and poses not newer than the body's last one are dropped and counted.
    """

    MAX_PENDING = 64

    def __init__(
        self,
        names: list[str],
        sync: str = "exact",
        keep_overtaken: bool = False,
        reach: list[float] | None = None,
        tolerance: float = 0.1,
    ):
        if sync not in FRAME_SYNC:
            raise ValueError(f"frame sync must be one of {', '.join(FRAME_SYNC)}; got {sync!r}")
        self.names = list(names)
        self.sync = sync
        self._latest: dict[str, MocapPose] = {}
        self._latest_whole: tuple[WholeFrame, np.ndarray] | None = None  # poses not yet in _latest
        self._key = {n: -1 for n in self.names}
        self._pending: dict[int, dict[str, MocapPose]] = {}
        self._since: dict[int, float] = {}  # wall time the first pose of each stamp arrived
        self.last_frame_key = -1
        self.dropped_nonfinite = 0
        self.dropped_old = 0
        self._named = set(self.names)
        self._index: dict[tuple[str, ...], np.ndarray] = {}  # a frame's names -> where each of ours is in it
        # exact sync, ``keep_overtaken`` (a recorder): the partial frames a newer whole one overtook,
        # kept for ``take_overtaken`` (a dog acts on the newest frame; a recording loses none)
        self.keep_overtaken = keep_overtaken
        self._overtaken: list[tuple[int, dict[str, MocapPose]]] = []
        # plausible poses only: a body's pose must be within reach[j] m/s x the time since its last
        # accepted pose, plus ``tolerance`` m, of that pose (inf: any); else it is a glitch (a label
        # swapped, a marker lost and found elsewhere), dropped and counted, the body stale
        self.reach = np.full(len(self.names), np.inf) if reach is None else np.asarray(reach, float)
        self.tolerance = tolerance
        self._last_xy = np.full((len(self.names), 2), np.nan)  # the last accepted pose of each body
        self._slot = {n: j for j, n in enumerate(self.names)}
        self.glitches: dict[str, int] = {}  # body -> poses dropped as glitches
        self.glitch_log: list[tuple[int, str, float]] = []  # (stamp, body, jump in m), since last taken

    @property
    def latest(self) -> dict[str, MocapPose]:
        """Each body's latest pose. Those of a whole frame go in when first asked for: a frame
        complete and sound needs none of them (``add_frame``)."""
        if self._latest_whole is not None:
            whole, idx = self._latest_whole
            self._latest_whole = None
            poses = whole.poses
            self._latest.update(zip(self.names, [poses[i] for i in idx], strict=True))
        return self._latest

    def add(self, name: str, msg: MocapPose | Any | None) -> Frame | None:
        """A body's pose, a ``MocapPose`` or what ``MocapPose.of`` reads (a PoseStamped); None: a
        message that could not be read, counted as garbage."""
        if msg is not None and not isinstance(msg, MocapPose):
            msg = MocapPose.of(msg)
        if msg is None or not pose_is_finite(msg):
            self.dropped_nonfinite += 1
            return None
        key = msg.key
        if key > self._key.get(name, -1) and not self._plausible(name, key, msg.x, msg.y):
            return None
        if key == self._key[name]:
            return None  # the same pose again (a simulator re-sends frame 0 until everyone has it)
        if key < self._key[name]:
            self.dropped_old += 1
            return None
        self._key[name] = key
        self.latest[name] = msg
        self._since.setdefault(key, time.monotonic())
        if len(self._since) > self.MAX_PENDING:
            self._since.pop(min(self._since))
        if self.sync == "exact":
            if key <= self.last_frame_key:
                return None
            bucket = self._pending.setdefault(key, {})
            bucket[name] = msg
            if len(bucket) < len(self.names):
                if len(self._pending) > self.MAX_PENDING:
                    self._pending.pop(min(self._pending))
                return None
            self._forget_through(key)
            return self._frame(key, [bucket[n] for n in self.names])
        if len(self.latest) < len(self.names) or min(self._key.values()) <= self.last_frame_key:
            return None
        newest = max(self.names, key=lambda n: self._key[n])
        return self._frame(self._key[newest], [self.latest[n] for n in self.names])

    def add_frame(self, whole: WholeFrame) -> list[Frame]:
        """A whole mocap frame (NamedPoseArray) at once: the frames that ``add`` would yield for
        its bodies in turn. Where it holds every body, each sound and newer than the last frame,
        in ``exact`` sync (the simulator's), that takes no Python call per body."""
        idx = self._index.get(whole.names)
        if idx is None:
            where = {n: i for i, n in enumerate(whole.names)}
            idx = self._index[whole.names] = np.array([where.get(n, -1) for n in self.names], dtype=int)
        key = whole.key
        if (
            self.sync == "exact"
            and key > self.last_frame_key
            and key not in self._pending
            and idx.min() >= 0
            and bool(whole.ok[idx].all())
            and max(self._key.values()) < key
            and self._all_plausible(key, whole.xy[idx])
        ):
            self._last_xy = np.array(whole.xy[idx], float)
            self._key.update(dict.fromkeys(self.names, key))
            self._latest_whole = (whole, idx)
            if self._pending or self._since:
                self._forget_through(key)
            self.last_frame_key = key
            return [Frame(key, key * 1e-9, whole.xy[idx], whole.yaw[idx])]
        out = []
        for body, pose in zip(whole.names, whole.poses, strict=True):
            if body in self._named:
                frame = self.add(body, pose)
                if frame is not None:
                    out.append(frame)
        return out

    def _step_limit(self, key: int) -> np.ndarray:
        """How far each body may have moved since its last accepted pose, by the stamp ``key``."""
        since = (key - np.array([self._key[n] for n in self.names], float)) * 1e-9
        with np.errstate(invalid="ignore"):
            return np.where(np.isfinite(self.reach), self.reach * since, np.inf) + self.tolerance

    def _all_plausible(self, key: int, xy: np.ndarray) -> bool:
        """Every body of a whole frame within reach (a first pose always is)."""
        if not np.isfinite(self.reach).any():
            return True
        jump = np.hypot(*(np.asarray(xy, float) - self._last_xy).T)
        return bool(np.all(~(jump > self._step_limit(key))))

    def _plausible(self, name: str, key: int, x: float, y: float) -> bool:
        """A body's pose within reach of its last accepted one; if so it is the last accepted now,
        else a glitch, counted and logged."""
        j = self._slot.get(name)
        if j is None:
            return True
        if np.isfinite(self.reach[j]) and np.isfinite(self._last_xy[j, 0]):
            jump = math.hypot(x - self._last_xy[j, 0], y - self._last_xy[j, 1])
            if jump > float(self._step_limit(key)[j]):
                self.glitches[name] = self.glitches.get(name, 0) + 1
                self.glitch_log.append((key, name, jump))
                return False
        self._last_xy[j] = (x, y)
        return True

    def take_glitches(self) -> list[tuple[int, str, float]]:
        """The glitches dropped since last asked: (stamp, body, jump in m)."""
        out, self.glitch_log = self.glitch_log, []
        return out

    def has_partial(self) -> bool:
        """Some body's pose of a frame not yet yielded is here, and the frame is not complete: what
        ``flush_partial`` may complete later (a whole sound frame leaves nothing partial)."""
        if self.sync == "exact":
            return any(k > self.last_frame_key for k in self._pending)
        fresh = sum(self._key[n] > self.last_frame_key for n in self.names)
        return 0 < fresh < len(self.names)

    def flush_partial(self, wait: float) -> Frame | None:
        """The oldest pending frame, once it has waited ``wait`` s (wall) for bodies that have not
        come (a frozen or dropped marker): completed with those bodies' last poses, which the
        frame lists in ``stale`` with their age. None when nothing is due, or a body was never seen."""
        if self.sync == "exact":
            now = time.monotonic()
            due = [k for k in self._pending if k > self.last_frame_key and now - self._since.get(k, -np.inf) >= wait]
            if not due:
                return None
            key = min(due)
            bucket = self._pending[key]
            missing = [n for n in self.names if n not in bucket]
            if any(n not in self.latest for n in missing):
                return None
            poses = [bucket.get(n) or self.latest[n] for n in self.names]
            self._forget_through(key)
            # named by its stamp: a missing body's latest pose may be of a later frame already
            frame = self._frame(key, poses, named=key)
            frame.stale = {n: (key - p.key) * 1e-9 for n, p in zip(self.names, poses, strict=True) if p.key != key}
            return frame
        else:
            if len(self.latest) < len(self.names):
                return None
            fresh = [n for n in self.names if self._key[n] > self.last_frame_key]
            if not fresh or len(fresh) == len(self.names):
                return None
            key = max(self._key[n] for n in fresh)
            if time.monotonic() - self._since.get(key, time.monotonic()) < wait:
                return None
            poses = [self.latest[n] for n in self.names]
        frame = self._frame(key, poses)
        frame.stale = {n: (key - p.key) * 1e-9 for n, p in zip(self.names, poses, strict=True) if p.key != key}
        return frame

    def take_overtaken(self, previous: np.ndarray | None) -> list[Frame]:
        """The partial frames overtaken since last asked (``keep_overtaken``), oldest first: each
        with the poses it had, the missing bodies at ``previous`` (N, 2) (the last frame taken)
        and listed in ``stale``. Empty without ``keep_overtaken``, or before any frame."""
        out = []
        for key, bucket in sorted(self._overtaken):
            if previous is None:
                continue
            x = np.array(previous, float)
            yaw = np.zeros(len(self.names))
            stale = {}
            for j, n in enumerate(self.names):
                p = bucket.get(n)
                if p is None:
                    stale[n] = math.inf
                else:
                    x[j], yaw[j] = (p.x, p.y), p.yaw
            frame = Frame(key, key * 1e-9, x, yaw)
            frame.stale = stale
            out.append(frame)
            previous = x
        self._overtaken = []
        return out

    def _forget_through(self, key: int) -> None:
        """Pending frames up to ``key`` are done (yielded, or overtaken by it)."""
        if self.keep_overtaken:
            self._overtaken += [(k, b) for k, b in self._pending.items() if self.last_frame_key < k < key]
        self._pending = {k: v for k, v in self._pending.items() if k > key}
        self._since = {k: v for k, v in self._since.items() if k > key}

    def _frame(self, key: int, poses: list[MocapPose], named: int | None = None) -> Frame:
        """The frame of these poses, named by the newest of them (or ``named``)."""
        self.last_frame_key = key
        x = np.array([[p.x, p.y] for p in poses])
        yaw = np.array([p.yaw for p in poses])
        newest = max(p.key for p in poses) if named is None else named
        return Frame(newest, newest * 1e-9, x, yaw)
