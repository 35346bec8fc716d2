"""The QoS of every topic of the stack (docs/INTERFACES.md) and the DDS liveliness of a dog."""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

from herding_control.param_table import LIVENESS_LEASE

# docs/INTERFACES.md: mocap poses are sensor data (best effort, depth 1); commands reliable, depth 1.
# Best effort asks nothing of a writer: no QoS is incompatible with it, so the pose readers and
# writers go without rclpy's default QoS-event handlers (each costs every executor wake-up: 16
# per dog node, 240 in a process of 10 composed dogs and bridges). The herding nodes' own
# publishers go without them too: a reader with an incompatible QoS still says so itself (its
# own subscription's handler), so only the writer's duplicate of that warning is given up.
QUIET_SUB = SubscriptionEventCallbacks(use_default_callbacks=False)


QUIET_PUB = PublisherEventCallbacks(use_default_callbacks=False)


POSE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=qos_profile_sensor_data.reliability,
    durability=qos_profile_sensor_data.durability,
)


COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)


# Whole mocap frames (frame_topic): the simulator's writer is reliable with a deep history. The
# dogs' best-effort readers match it and take the latest frame, as from any mocap; the recorder
# (the monitor, a reliable reader) gets every frame, even seconds after it fell behind, where a
# best-effort reader that falls behind loses what its transport's queue cannot hold.
FRAME_HISTORY = 1000  # frames: 10 s at 100 Hz


FRAME_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=FRAME_HISTORY, reliability=ReliabilityPolicy.RELIABLE)


# Liveliness (DDS, not messages): every dog controller has a writer on /<dog>/alive that is never
# written; DDS asserts its liveliness from its own threads, so a busy Python executor cannot make
# a healthy dog look dead, and a reader learns within the lease that a writer's process (or its
# link) is gone. The commands' publishers (setpoints, cmd_vel) offer the same lease, so that the
# simulator can watch its bridges; any reader with a longer lease (the default: infinite) is
# compatible with them.


def liveliness_qos(lease: float = LIVENESS_LEASE, base: QoSProfile | None = None) -> QoSProfile:
    """``base`` (default: reliable, keep last 1) with automatic liveliness and this lease."""
    base = base or COMMAND_QOS
    return QoSProfile(
        history=base.history,
        depth=base.depth,
        reliability=base.reliability,
        durability=base.durability,
        liveliness=LivelinessPolicy.AUTOMATIC,
        liveliness_lease_duration=Duration(seconds=lease),
    )


COMMAND_PUB_QOS = liveliness_qos()  # what a setpoint or cmd_vel publisher offers


# Dual rounds: every round of every neighbour matters, so keep a deeper reliable queue.
# Transient local: a dog whose reader matches another's writer a moment late (the start of a run)
# still gets the rounds sent before, instead of waiting out a round timeout for them.
DUAL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


# dual.reliability: best_effort. No acknowledgements, no resends by DDS: a round's message costs
# its writer and each reader less (scripts/bench dual_qos); one lost is sent again by the dog
# after round_timeout (DualAgent), so a loss costs time, not agreement. Volatile: a best-effort
# reader gets no history anyway.
DUAL_QOS_BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)


def dual_qos(reliability: str) -> QoSProfile:
    """The QoS of /herding/dual for the scenario's ``dual.reliability``."""
    if reliability == "reliable":
        return DUAL_QOS
    if reliability == "best_effort":
        return DUAL_QOS_BEST_EFFORT
    raise ValueError(f"dual.reliability must be reliable or best_effort, got {reliability!r}")


# Statuses go to the recorder only: a deep history, like the frames', so that a monitor that fell
# seconds behind still gets every one (the run summary's solve times and speeds come from them).
STATUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=FRAME_HISTORY, reliability=ReliabilityPolicy.RELIABLE)


LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
