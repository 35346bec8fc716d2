"""The nominals from outside that a dog's QP takes (``nominal.external``), without rclpy.

A planner above the barrier publishes each dog's velocity on /<dog>/nominal_velocity, stamped
with the frame it answers. The inbox keeps the latest of each sender and, for a frame, gives the
matrix ``HerdingController.problem`` takes: a NaN row (the dog's own nominal) where a sender's
nominal is missing or stamped further than ``timeout`` from the frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Generic, TypeVar

import numpy as np

from herding_ros.cdr import PlanarTwist

F = TypeVar("F")


class NominalInbox:
    def __init__(self, n_dogs: int, senders: Sequence[int], timeout: float) -> None:
        self.n = n_dogs
        self.senders = list(senders)  # the dogs whose nominals the QP takes (every dog's where it is joint)
        self.timeout = timeout  # s of mocap time
        self.latest: dict[int, PlanarTwist] = {}  # by dog

    def live_senders(self, alive: np.ndarray | None) -> list[int]:
        """The senders but the dead ones (they are commanded zero); ``alive`` None: all."""
        return [r for r in self.senders if alive is None or alive[r]]

    def put(self, r: int, msg: PlanarTwist | None) -> bool:
        """Keep dog r's nominal; False (and nothing kept) for a malformed or non-finite one."""
        if msg is None or not (math.isfinite(msg.vx) and math.isfinite(msg.vy)):
            return False
        self.latest[r] = msg
        return True

    def stamped(self, key: int, alive: np.ndarray | None) -> bool:
        """Every live sender's nominal has come, stamped with the frame ``key`` (ns)."""
        return all(r in self.latest and self.latest[r].key == key for r in self.live_senders(alive))

    def matrix(self, key: int, alive: np.ndarray | None) -> tuple[np.ndarray, list[int]]:
        """(n, 2): the live senders' nominals stamped within ``timeout`` of the frame ``key``, NaN
        rows for the others; and the senders whose nominal was late or missing (their own stands)."""
        u = np.full((self.n, 2), np.nan)
        late = []
        for r in self.live_senders(alive):
            msg = self.latest.get(r)
            if msg is not None and abs(key - msg.key) <= self.timeout * 1e9 + 1.0:
                u[r] = msg.vx, msg.vy
            else:
                late.append(r)
        return u, late

    def late_warning(self, late: list[int], t: float, names: Sequence[str]) -> str | None:
        """What a dog says when senders' nominals were late for the frame at time t (``matrix``)."""
        if not late:
            return None
        return (
            f"no nominal within nominal.timeout ({self.timeout:g} s) of the frame at t = {t:.2f} s "
            f"from {', '.join(names[r] for r in late)}: the own nominal stands"
        )


class NominalWait(Generic[F]):
    """``nominal.wait``: a frame held until every live sender's nominal stamped with it has come, or
    ``wait`` seconds have passed (a newer frame takes the place of one held)."""

    def __init__(self, inbox: NominalInbox, wait: float) -> None:
        self.inbox, self.wait = inbox, wait
        self.held: tuple[F, int, float] | None = None  # (frame, its key, since when)

    def hold(self, frame: F, key: int, alive: np.ndarray | None, now: float) -> bool:
        """Whether to hold ``frame`` (its nominals have not all come); False: act on it now."""
        self.held = None
        if self.wait > 0 and not self.inbox.stamped(key, alive):
            self.held = (frame, key, now)
        return self.held is not None

    def stamped(self, alive: np.ndarray | None) -> F | None:
        """The frame held, now that its nominals have all come (None: none held, or still short)."""
        if self.held is None or not self.inbox.stamped(self.held[1], alive):
            return None
        return self._let_go()

    def expired(self, now: float) -> F | None:
        """The frame held, once it has waited ``wait`` (on with the nominals at hand)."""
        if self.held is None or now - self.held[2] < self.wait:
            return None
        return self._let_go()

    def _let_go(self) -> F:
        assert self.held is not None
        frame, self.held = self.held[0], None
        return frame
