"""The herd's start (/herding/start): the positions every dog built its controller from.

The poles (p1, p2) and approach 1's assignment are fixed from the first frame, as the paper does.
A dog process that starts late (restarted after a crash, by hand or by a respawn) did not see
that frame: it takes the positions from this latched topic, which every dog publishes once it
has built its controller, and so builds the same poles and the same first assignment as the
dogs that never stopped. A dog that finds no start there (every dog is new) builds from its own
first frame, which is then the herd's.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from herding_msgs.msg import NamedPose, NamedPoseArray
from herding_ros.qos import LATCHED_QOS, QUIET_PUB, QUIET_SUB, latched_reader_qos
from herding_ros.topics import START_TOPIC, WORLD_FRAME

START_GRACE = 0.25  # s a new dog waits, once it has matched every other dog's start writer, for a start


class HerdStart:
    """One dog's end of START_TOPIC: the start it reads from the others and the one it writes."""

    def __init__(self, node: Any, sheep: list[str], dogs: list[str]) -> None:
        self.node = node
        self.names = sheep + dogs
        self.m = len(sheep)
        self.start: tuple[int, np.ndarray, np.ndarray] | None = None  # (frame key, x_S0, x_D0), the earliest read
        self.matched_at: float | None = None
        self.pub = node.create_publisher(NamedPoseArray, START_TOPIC, LATCHED_QOS, event_callbacks=QUIET_PUB)
        qos = latched_reader_qos(len(dogs))  # one start from each dog
        self.sub = node.create_subscription(NamedPoseArray, START_TOPIC, self.on_start, qos, event_callbacks=QUIET_SUB)

    def on_start(self, msg: NamedPoseArray) -> None:
        names = [p.name for p in msg.poses]
        xy = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
        if names != self.names or not all(math.isfinite(v) for q in xy for v in q):
            self.node.get_logger().warning(
                f"{START_TOPIC}: dropped a start that does not name this scenario's bodies in order with finite "
                f"positions (it names {names[:4]}...)",
                throttle_duration_sec=5.0,
            )
            return
        key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self.start is None or key < self.start[0]:
            x = np.array(xy, dtype=float)
            self.start = (key, x[: self.m], x[self.m :])

    def ready(self, writers: int) -> bool:
        """A start has been read, or the writers of ``writers`` other dogs have matched this
        reader and none sent one within START_GRACE (every dog is new)."""
        if self.start is not None:
            return True
        if self.sub.get_publisher_count() < writers:
            return False
        now = time.monotonic()
        self.matched_at = self.matched_at or now
        return now - self.matched_at >= START_GRACE

    def publish(self, key: int, x_S0: np.ndarray, x_D0: np.ndarray) -> None:
        """Write the start this dog built its controller from (latched for dogs that come later)."""
        msg = NamedPoseArray()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(key), 1_000_000_000)
        msg.header.frame_id = WORLD_FRAME
        for name, (x, y) in zip(self.names, np.vstack([x_S0, x_D0]), strict=True):
            pose = NamedPose(name=name)
            pose.pose.position.x, pose.pose.position.y = float(x), float(y)
            pose.pose.orientation.w = 1.0
            msg.poses.append(pose)
        self.pub.publish(msg)
