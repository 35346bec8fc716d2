"""The nominals from outside that a dog's QP takes (``nominal.external``), without rclpy.

A planner above the barrier publishes each dog's velocity on /<dog>/nominal_velocity, stamped
with the frame it answers. The inbox keeps the latest of each sender and, for a frame, gives the
matrix ``HerdingController.problem`` takes: a NaN row (the dog's own nominal) where a sender's
nominal is missing or stamped further than ``timeout`` from the frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from herding_ros.cdr import PlanarTwist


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
