"""unicycle_bridge: a world-frame velocity setpoint to unicycle (v, omega) and Khepera IV wheels.

Subscribes /<robot>/velocity_setpoint and the robot's mocap pose (for its heading, taken when a
setpoint comes); publishes /<robot>/cmd_vel (body frame, stamped with the setpoint's stamp) and
/<robot>/wheel_speeds.
With no setpoint for ``timeout`` seconds it commands zero. Its command writers appear once its
pose and setpoint readers have matched a writer each (``open_when_read``).

One writer: the setpoint belongs to the node that writes /<robot>/alive (its dog's controller).
Once the graph shows another writer on it (``writers.WriterWatch``, named once in the log), the
bridge takes only setpoints that answer a frame: stamped with a pose stamp it holds, the first
answer of that frame, never an older frame's. A dog's setpoints always do; a teleop node's or a
stray test's (stamped with its clock) never do, so the robot keeps following its dog.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from typing import Any

import numpy as np
from geometry_msgs.msg import TwistStamped
from rclpy.duration import Duration

from herding_control.dog_params import BRIDGE
from herding_core.unicycle import Khepera, si_to_unicycle, unicycle_to_wheels, wheel_units
from herding_msgs.msg import WheelSpeeds
from herding_ros.cdr import MocapPose, PlanarTwist, parse_twist, pose_is_finite, serialize_twist, serialize_wheels
from herding_ros.lean_executor import on_demand, take_queued
from herding_ros.node_runtime import HerdingNode, run_node
from herding_ros.params import common_parameters, declare_table
from herding_ros.qos import COMMAND_PUB_QOS, POSE_QUEUE_QOS, QUIET_PUB, SETPOINT_QOS
from herding_ros.subscriptions import subscribe_mocap
from herding_ros.topics import cmd_vel_topic, setpoint_topic, wheel_topic
from herding_ros.writers import WriterWatch

PENDING_KEPT = 8  # strict: setpoints kept waiting for their frame's pose
STOP_ACK_TIMEOUT = 1.0  # s a stop command at shutdown may take to be acknowledged by every reader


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
        # setpoints that overtook their frame's pose, by stamp: the latest only, or (strict) up to
        # PENDING_KEPT, the furthest ahead dropped first (a writer stamping with its own clock is ahead)
        self.pending: dict[int, PlanarTwist] = {}
        self.writers = WriterWatch(self, setpoints=[self.name])
        self.strict = False  # another node writes the setpoint: take only answers to frames
        self.taken: tuple[int, float, float] | None = None  # strict: the last setpoint taken (key, vx, vy)
        self.refused = 0  # setpoints refused as answering no frame (strict)
        self.stopped = True
        self.cmd_pub: Any = None
        self.wheel_pub: Any = None
        # Its pose is taken when a setpoint comes (``take_queued``), not in a wake-up of its own:
        # the reader keeps the poses since (POSE_QUEUE), and wakes the bridge only while a
        # setpoint waits for its frame's pose (``on_demand``, LeanExecutor).
        self.pose_subs = [
            on_demand(sub, lambda: bool(self.pending))
            for sub in subscribe_mocap(self, common, [self.name], lambda _b, p: self.on_pose(p), qos=POSE_QUEUE_QOS)
        ]
        self.create_subscription(TwistStamped, setpoint_topic(self.name), self.on_raw_setpoint, SETPOINT_QOS, raw=True)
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
        for k in sorted(k for k in self.pending if k <= key):
            pending = self.pending.pop(k)
            if self.strict and k != key:
                self.refuse(pending, "stamped with no frame's time")
            else:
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
            if not self.strict:
                self.pending.clear()
            self.pending[key] = msg
            if len(self.pending) > PENDING_KEPT:
                self.refuse(self.pending.pop(max(self.pending)), "stamped ahead of every frame")
            return
        if self.strict and not self.answers_a_frame(msg, yaw is not None):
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

    def answers_a_frame(self, msg: PlanarTwist, held: bool) -> bool:
        """Strict (another writer on the setpoint): the setpoint answers a frame this bridge holds,
        is the first answer to it (the dog's own answer sent again is the same), and is not an
        older frame's than the last taken."""
        if not held:
            return self.refuse(msg, "stamped with no frame's time")
        if self.taken is not None and msg.key < self.taken[0]:
            return self.refuse(msg, "an older frame's")
        if self.taken is not None and msg.key == self.taken[0] and (msg.vx, msg.vy) != self.taken[1:]:
            return self.refuse(msg, "a second, different answer to a frame")
        self.taken = (msg.key, msg.vx, msg.vy)
        return True

    def refuse(self, msg: PlanarTwist, why: str) -> bool:
        self.refused += 1
        self.get_logger().warning(
            f"refused a setpoint {why} (t = {msg.key * 1e-9:.3f} s; {self.refused} so far): "
            "another node writes this robot's setpoint",
            throttle_duration_sec=2.0,
        )
        return False

    def check_writers(self) -> None:
        """Name, once, each node that writes this robot's setpoint and is not its dog's controller;
        from then on take only setpoints that answer frames (``answers_a_frame``)."""
        for _topic, event in self.writers.check():
            self.strict = True
            self.get_logger().warning(f"{event}: from now on only setpoints that answer a frame are taken")

    def send(self, key: int, v: float, w: float) -> None:
        """cmd_vel and the wheel speeds, stamped ``key`` ns (the setpoint's), in the robot's frame."""
        if self.cmd_pub is None:  # a setpoint and a pose came before the gate looked: open now
            self.open()
        left, right, v, w, saturated = unicycle_to_wheels(v, w, self.robot)
        self.cmd_pub.publish(serialize_twist(key, self.name, float(v), 0.0, float(w)))
        units = int(wheel_units(left, self.robot)), int(wheel_units(right, self.robot))
        self.wheel_pub.publish(serialize_wheels(key, self.name, float(left), float(right), *units, bool(saturated)))

    def check_timeout(self) -> None:
        """Stop the robot once, when no setpoint was taken for ``timeout`` s; and look for
        writers that do not belong (``check_writers``)."""
        self.check_writers()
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
