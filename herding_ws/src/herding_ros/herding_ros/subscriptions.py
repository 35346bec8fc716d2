"""Subscriptions every node makes the same way: the mocap (per-body topics or whole frames), a
dog's DDS liveliness, and whether a publisher has matched its readers.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from geometry_msgs.msg import PoseStamped
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.qos import (
    QoSProfile,
)
from std_msgs.msg import Empty

from herding_ros.cdr import MocapPose, WholeFrame, parse_pose, read_frame
from herding_ros.lean_executor import poll_only
from herding_ros.param_spec import LIVENESS_LEASE
from herding_ros.params import Common
from herding_ros.qos import BEST_EFFORT_LAST, POSE_QOS, QUIET_SUB, liveliness_qos
from herding_ros.topics import alive_topic, pose_topic


def subscribe_poses(
    node: Node, prefix: str, bodies: list[str], on_pose: Callable[[str, MocapPose | None], None], qos: QoSProfile
) -> list[Any]:
    """A raw subscription per body's mocap topic, read without rclpy's deserializer."""
    return [
        node.create_subscription(
            PoseStamped,
            pose_topic(prefix, body),
            lambda raw, b=body: on_pose(b, parse_pose(raw)),
            qos,
            raw=True,
            event_callbacks=QUIET_SUB,
        )
        for body in bodies
    ]


def subscribe_mocap(
    node: Node,
    common: Common,
    bodies: list[str],
    on_pose: Callable[[str, MocapPose | None], None],
    on_whole: Callable[[WholeFrame], None] | None = None,
    qos: QoSProfile = POSE_QOS,
) -> list[Any]:
    """The mocap poses of ``bodies``, each as ``on_pose(body, pose)``: from a PoseStamped topic per
    body under ``common.mocap_prefix`` (``subscribe_poses``), or, when ``common.frame_topic`` is
    set, from one herding_msgs/NamedPoseArray per frame on it (one callback per frame, not one
    per body; bodies of the frame not in ``bodies`` are skipped, a body absent from it is not
    called). With ``on_whole``, a frame message goes to it whole instead (``WholeFrame``).
    ``qos``: best effort, of any depth (a reader's depth is its own). Returns the subscriptions."""
    if not common.frame_topic:
        return subscribe_poses(node, common.mocap_prefix, bodies, on_pose, qos)
    wanted = set(bodies)

    def on_frame(raw: bytes) -> None:
        frame = read_frame(raw)
        if frame is None:
            node.get_logger().warning(f"dropped a malformed frame on {common.frame_topic}", throttle_duration_sec=1.0)
            return
        if on_whole is not None:
            on_whole(frame)
            return
        for body, pose in zip(frame.names, frame.poses, strict=True):
            if body in wanted:
                on_pose(body, pose)

    from herding_msgs.msg import NamedPoseArray

    return [
        node.create_subscription(NamedPoseArray, common.frame_topic, on_frame, qos, raw=True, event_callbacks=QUIET_SUB)
    ]


class _LivelinessWatch:
    """One liveliness subscription of a process, and the callbacks of every node that watches it."""

    def __init__(self) -> None:
        self.callbacks: list[Callable[[bool], None]] = []
        self.alive: bool | None = None  # the last state DDS reported
        self.subscription: Any = None

    def changed(self, alive: bool) -> None:
        self.alive = alive
        for callback in list(self.callbacks):
            callback(alive)

    def valid(self) -> bool:
        try:
            return self.subscription is not None and self.subscription.handle.pointer is not None
        except InvalidHandle:
            return False


_watches: dict[tuple[int, str, float], _LivelinessWatch] = {}


def watch_liveliness(
    node: Node, msg_type: Any, topic: str, on_change: Callable[[bool], None], lease: float = LIVENESS_LEASE
) -> None:
    """Subscribe to ``topic`` only to learn whether its writer is alive: ``on_change(alive)`` when
    its DDS liveliness is gained or lost. Messages on the topic, if any, are taken raw and dropped.

    The nodes of one process (compose) share one subscription per topic and lease: ten dogs of
    a process that each watch the 49 others of a 50-dog run hold 49 subscriptions, not 490 (each
    costs every wake-up of the executor). A node that joins a watch learns its last state."""
    key = (id(node.context), topic, lease)
    watch = _watches.get(key)
    if watch is None or not watch.valid():
        watch = _watches[key] = _LivelinessWatch()
        watch.subscription = poll_only(  # there for its liveliness events, not for messages
            node.create_subscription(
                msg_type,
                topic,
                lambda _raw: None,
                liveliness_qos(lease, BEST_EFFORT_LAST),  # Fast DDS times a writer out by the reader's lease: the same
                raw=True,
                event_callbacks=SubscriptionEventCallbacks(
                    liveliness=lambda info: watch.changed(info.alive_count > 0), use_default_callbacks=False
                ),
            )
        )
    elif watch.alive is not None:
        on_change(watch.alive)
    watch.callbacks.append(on_change)


def watch_dogs(
    node: Node, dogs: list[str], me: int, colocated: list[str], on_change: Callable[[int, bool], None], lease: float
) -> list[int]:
    """Watch every other dog's controller by the DDS liveliness of its /<dog>/alive writer
    (``on_change(r, alive)``), but the dogs of this very process, which live and die with it:
    those are returned, for the caller to count alive."""
    together = []
    for r, other in enumerate(dogs):
        if r == me:
            continue
        if other in colocated:
            together.append(r)
        else:
            watch_liveliness(node, Empty, alive_topic(other), lambda a, r=r: on_change(r, a), lease)
    return together


def all_matched(node: Node, publisher: Any, at_least: int = 1) -> bool:
    """``publisher`` has matched (DDS, not just seen in the graph) every subscription the graph
    knows of on its topic, and at least ``at_least``: a reliable message sent now reaches them all."""
    known = node.count_subscribers(publisher.topic_name)
    return publisher.get_subscription_count() >= max(at_least, known)
