"""unicycle_bridge: a world-frame velocity setpoint to unicycle (v, omega) and Khepera IV wheels.

Subscribes /<robot>/velocity_setpoint and the robot's mocap pose (for its heading, taken when a
setpoint comes); publishes /<robot>/cmd_vel (body frame, stamped with the setpoint's stamp) and
/<robot>/wheel_speeds.
With no setpoint for ``timeout`` seconds it commands zero. Its command writers appear once its
pose and setpoint readers have matched a writer each (``open_when_read``).
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from typing import Any

import numpy as np
from geometry_msgs.msg import TwistStamped
from rclpy.duration import Duration
from rclpy.qos import HistoryPolicy, QoSProfile

from herding_control.cdr import MocapPose, PlanarTwist, parse_twist, pose_is_finite, serialize_twist, serialize_wheels
from herding_control.executor import on_demand, take_queued
from herding_control.lifecycle import HerdingNode, run_node
from herding_control.param_table import BRIDGE
from herding_control.params import common_parameters, declare_table
from herding_control.qos import COMMAND_PUB_QOS, COMMAND_QOS, POSE_QOS, QUIET_PUB
from herding_control.subscriptions import subscribe_mocap
from herding_control.topics import cmd_vel_topic, setpoint_topic, wheel_topic
from herding_core.unicycle import Khepera, si_to_unicycle, unicycle_to_wheels, wheel_units
from herding_msgs.msg import WheelSpeeds

# The bridge's pose reader keeps this many poses (best effort, as every pose reader): the poses
# of the frames between two setpoints, at a mocap rate a few times the control rate, so that a
# setpoint finds the heading of the frame it answers.
POSE_QUEUE = 16
STOP_ACK_TIMEOUT = 1.0  # s a stop command at shutdown may take to be acknowledged by every reader
POSE_QUEUE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=POSE_QUEUE, reliability=POSE_QOS.reliability, durability=POSE_QOS.durability
)


class UnicycleBridge(HerdingNode):
    def __init__(self, node_name: str = "unicycle_bridge", **node_options: Any) -> None:
        super().__init__(node_name, **node_options)
        common = common_parameters(self)
        s = common.scenario
        self.name = common.name
        p = declare_table(self, BRIDGE, s)
        self.d, self.timeout = p["lookahead"], p["timeout"]
        self.robot = Khepera(
            wheel_base=p["wheel_base"], speed_unit=p["speed_unit"], max_wheel_speed=p["max_wheel_speed"]
        )  # the wheel radius: Khepera's
        self.yaw: float | None = None
        self.frame_sync = common.frame_sync
        self.yaw_at: OrderedDict[int, float] = OrderedDict()  # heading by pose stamp
        self.pose_key = -1
        self.pending: PlanarTwist | None = None
        self.stopped = True
        self.cmd_pub: Any = None
        self.wheel_pub: Any = None
        # Its pose is taken when a setpoint comes (``take_queued``), not in a wake-up of its own:
        # the reader keeps the poses since (POSE_QUEUE), and wakes the bridge only while a
        # setpoint waits for its frame's pose (``on_demand``, LeanExecutor).
        self.pose_subs = [
            on_demand(sub, lambda: self.pending is not None)
            for sub in subscribe_mocap(self, common, [self.name], lambda _b, p: self.on_pose(p), qos=POSE_QUEUE_QOS)
        ]
        self.create_subscription(TwistStamped, setpoint_topic(self.name), self.on_raw_setpoint, COMMAND_QOS, raw=True)
        # Every timeout / 2, not a 50 ms poll (20 wake-ups a second, each costing about as much as
        # a message here), and not a watchdog reset by every setpoint: rcl's timer reset wakes
        # the executor, an empty wake-up a frame. A robot stops timeout to 1.5 timeout after its
        # last setpoint.
        self.last_setpoint = time.monotonic()
        self.watchdog = self.create_timer(self.timeout / 2, self.check_timeout)
        # The commands are written once the pose and the setpoint are read: whoever waits for this
        # bridge's writers (the simulator for a unicycle's cmd_vel, a recorder for both) then
        # waits for a bridge that can answer frame 0. A reader can match its writer seconds late
        # on a loaded machine (DDS discovery), and a bridge that had not was silent for a run.
        self._readers = list(self.subscriptions)
        self._gate = self.create_timer(0.05, self.open_when_read)
        self.open_when_read()

    def open_when_read(self) -> None:
        """Make the command writers once every reader of this bridge has matched a writer."""
        if self.cmd_pub is None and all(r.get_publisher_count() >= 1 for r in self._readers):
            self.open()

    def open(self) -> None:
        """Make the command writers; the gate's timer goes (it would be in every wait after)."""
        self.destroy_timer(self._gate)
        self.cmd_pub = self.create_publisher(
            TwistStamped, cmd_vel_topic(self.name), COMMAND_PUB_QOS, event_callbacks=QUIET_PUB
        )
        self.wheel_pub = self.create_publisher(
            WheelSpeeds, wheel_topic(self.name), COMMAND_PUB_QOS, event_callbacks=QUIET_PUB
        )

    def on_pose(self, msg: MocapPose | None) -> None:
        if msg is None or not pose_is_finite(msg):
            return
        key = msg.key
        self.yaw = msg.yaw
        self.pose_key = max(self.pose_key, key)
        self.yaw_at[key] = self.yaw
        while len(self.yaw_at) > 64:
            self.yaw_at.popitem(last=False)
        if self.pending is not None and self.pending.key <= key:
            pending, self.pending = self.pending, None
            self.on_setpoint(pending)

    def on_raw_setpoint(self, raw: bytes) -> None:
        for sub in self.pose_subs:  # the poses that came since the last setpoint
            take_queued(sub)
        msg = parse_twist(raw)
        if msg is None:
            self.get_logger().warning("dropped a malformed setpoint", throttle_duration_sec=1.0)
            return
        self.on_setpoint(msg)

    def on_setpoint(self, msg: PlanarTwist) -> None:
        ux, uy = msg.vx, msg.vy
        if not (math.isfinite(ux) and math.isfinite(uy)):
            self.get_logger().warning("dropped a non-finite setpoint", throttle_duration_sec=1.0)
            return
        key = msg.key
        # The heading of the frame the setpoint answers. With one stamp per mocap frame, a setpoint
        # that overtook its frame's pose waits for it (the simulator's lockstep relies on this).
        yaw = self.yaw_at.get(key)
        if yaw is None and self.frame_sync == "exact" and key > self.pose_key:
            self.pending = msg
            return
        if yaw is None:
            yaw = self.yaw
        if yaw is None:
            self.get_logger().warning(
                "no pose yet: cannot turn a setpoint into wheel speeds", throttle_duration_sec=1.0
            )
            return
        self.stopped = False
        self.last_setpoint = time.monotonic()
        v, w = si_to_unicycle(np.array([ux, uy]), np.array(yaw), self.d)
        self.send(key, float(v), float(w))

    def send(self, key: int, v: float, w: float) -> None:
        """cmd_vel and the wheel speeds, stamped ``key`` ns (the setpoint's), in the robot's frame."""
        if self.cmd_pub is None:  # a setpoint and a pose came before the gate looked: open now
            self.open()
        left, right, v, w, saturated = unicycle_to_wheels(v, w, self.robot)
        self.cmd_pub.publish(serialize_twist(key, self.name, float(v), 0.0, float(w)))
        units = int(wheel_units(left, self.robot)), int(wheel_units(right, self.robot))
        self.wheel_pub.publish(serialize_wheels(key, self.name, float(left), float(right), *units, bool(saturated)))

    def check_timeout(self) -> None:
        """Stop the robot once, when no setpoint was taken for ``timeout`` s."""
        if not self.stopped and time.monotonic() - self.last_setpoint >= self.timeout:
            self.get_logger().warning(f"no setpoint for {self.timeout:g} s: commanding zero")
            self.stopped = True
            self.send(self.get_clock().now().nanoseconds, 0.0, 0.0)

    def close(self) -> None:
        """On shutdown, leave the robot stopped."""
        if self.cmd_pub is None:  # it never wrote a command
            return
        self.send(self.get_clock().now().nanoseconds, 0.0, 0.0)
        deadline = time.monotonic() + STOP_ACK_TIMEOUT  # one timeout for the pair
        for pub in (self.cmd_pub, self.wheel_pub):  # delivered to every reader before the process ends
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(seconds=left)):
                self.get_logger().warning(
                    f"the stop command on {pub.topic_name} was not acknowledged within {STOP_ACK_TIMEOUT:g} s"
                )


def main() -> None:
    run_node(UnicycleBridge)


if __name__ == "__main__":
    main()
