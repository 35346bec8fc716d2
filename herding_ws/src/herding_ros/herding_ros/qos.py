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

from herding_ros.param_spec import LIVENESS_LEASE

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
STATUS_QOS = FRAME_PUB_QOS


# Best effort, the last message only: a reader there for its QoS events (a liveliness watch), not its messages.
BEST_EFFORT_LAST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


# The recorder's readers (the monitor).
# Deep queues: the monitor must not lose a message even when it is seconds behind the others. A
# reliable writer keeps what the monitor has not acknowledged only as deep as its own history:
# the whole frames' and the statuses' (FRAME_HISTORY) are deep, the commands' keep the last one
# (a robot must never be handed a stale command), so a stalled monitor's bag can lack commands.
# A reader's depth (FRAME_HISTORY here) is shared by all the topic's writers: every dog's rounds
# on /herding/dual (whose writers keep only the last 100 each); the statuses' reader keeps all.
RECORD_BE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
# Best-effort rounds (dual.reliability: best_effort) match only a best-effort reader: this one
# is as deep as the reliable readers (every dog's rounds share it), unlike the poses' RECORD_BE.
RECORD_ROUNDS_BE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=FRAME_HISTORY, reliability=ReliabilityPolicy.BEST_EFFORT
)
RECORD_RELIABLE = FRAME_PUB_QOS  # as deep as the deepest writer: the frames' and the statuses'
# The statuses of all dogs come on one topic: a reader's KEEP_LAST depth is shared by its writers
# (a burst of two fast dogs' after a 1 s stall overflowed 1000), so this reader keeps all and
# each dog's writer (keep last 1000) bounds what a monitor that fell behind can still get.
RECORD_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


# The unicycle bridge's readers.
# The bridge's pose reader keeps this many poses (best effort, as every pose reader): the poses
# of the frames between two setpoints, at a mocap rate a few times the control rate, so that a
# setpoint finds the heading of the frame it answers.
POSE_QUEUE = 16
# The setpoint reader keeps several: a reader's history is one queue for all its writers, and a
# second writer (a teleop node at 50 Hz) would push the dog's setpoint out of a queue of one.
SETPOINT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=COMMAND_QOS.reliability, durability=COMMAND_QOS.durability
)
POSE_QUEUE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=POSE_QUEUE, reliability=POSE_QOS.reliability, durability=POSE_QOS.durability
)


def latched_reader_qos(writers: int) -> QoSProfile:
    """A reader of a latched topic (LATCHED_QOS) with this many writers: the last message of each."""
    return QoSProfile(
        history=LATCHED_QOS.history,
        depth=writers,
        reliability=LATCHED_QOS.reliability,
        durability=LATCHED_QOS.durability,
    )
