"""Stopping, fifty times over: a bridge and a dog, started together and sent SIGINT or SIGTERM at
the same instant (the case in which Fast DDS's teardown can deadlock while the other participant
leaves). Every process must exit 0 within 2 s, and every bridge must have sent its robot a stop
(a zero cmd_vel and zero wheel speeds, after the signal) before it exits.

Not in the default suite (about three minutes): `scripts/stress`, or `scripts/test -m stress`.
"""

import os
import signal
import sys
import time

import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.executors import SingleThreadedExecutor
from rosgraph import Processes, isolated_env

from conftest import SCENARIOS
from herding_msgs.msg import WheelSpeeds
from herding_ros.cdr import sec_to_stamp, set_yaw
from herding_ros.qos import COMMAND_QOS, POSE_QOS

pytestmark = [pytest.mark.ros, pytest.mark.stress]

ROUNDS = int(os.environ.get("HERDING_STRESS_ROUNDS", "50"))
EXIT_WITHIN = 2.0  # s from the signal


class Robot:
    """dog_0's mocap pose and a setpoint for its bridge, and what the bridge commands."""

    def __init__(self, domain: int):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("stress_robot", context=self.ctx)
        self.exec = SingleThreadedExecutor(context=self.ctx)
        self.exec.add_node(self.node)
        self.pose = self.node.create_publisher(PoseStamped, "/vrpn_mocap/dog_0/pose", POSE_QOS)
        self.setpoint = self.node.create_publisher(TwistStamped, "/dog_0/velocity_setpoint", COMMAND_QOS)
        self.cmd: list[tuple[float, float, float]] = []  # (received at, v, omega)
        self.wheels: list[tuple[float, float, float]] = []
        self.node.create_subscription(TwistStamped, "/dog_0/cmd_vel", self.on_cmd, COMMAND_QOS)
        self.node.create_subscription(WheelSpeeds, "/dog_0/wheel_speeds", self.on_wheels, COMMAND_QOS)
        self.t = 0.0

    def on_cmd(self, m: TwistStamped) -> None:
        self.cmd.append((time.monotonic(), m.twist.linear.x, m.twist.angular.z))

    def on_wheels(self, m: WheelSpeeds) -> None:
        self.wheels.append((time.monotonic(), m.left, m.right))

    def drive(self) -> None:
        """One frame: dog_0 at the origin facing +x, and a setpoint of 0.2 m/s along +x."""
        self.t += 0.05
        pose = PoseStamped()
        sec_to_stamp(self.t, pose.header.stamp)
        pose.header.frame_id = "world"
        set_yaw(pose.pose.orientation, 0.0)
        self.pose.publish(pose)
        sp = TwistStamped()
        sp.header = pose.header
        sp.twist.linear.x = 0.2
        self.setpoint.publish(sp)
        self.exec.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def _start(procs: Processes, label: str, exe: str, path) -> object:
    from shutil import which

    ros2 = which("ros2") or os.path.join(os.path.dirname(sys.executable), "ros2")
    argv = [ros2, "run", "herding_control", exe, "--ros-args", "-p", f"scenario:={path}", "-p", "name:=dog_0"]
    return procs.start(label, argv)


def test_a_bridge_and_a_dog_stop_cleanly_fifty_times_each(tmp_path):
    path = SCENARIOS / "goal_in_zone_2v2.yaml"
    procs = Processes(isolated_env(), tmp_path)
    robot = Robot(int(procs.env["ROS_DOMAIN_ID"]))
    failures = []
    try:
        for k in range(ROUNDS):
            sig = (signal.SIGINT, signal.SIGTERM)[k % 2]
            dog = _start(procs, f"dog_{k}", "dog_node", path)
            bridge = _start(procs, f"bridge_{k}", "unicycle_bridge", path)
            deadline = time.monotonic() + 30
            robot.cmd.clear()
            while not any(v > 0 for _, v, _ in robot.cmd) or "dog_0: centralized" not in procs.log(f"dog_{k}"):
                if time.monotonic() > deadline:
                    raise AssertionError(f"round {k}: the bridge never drove; {procs.log(f'bridge_{k}')}")
                robot.drive()
            signalled = time.monotonic()
            dog.send_signal(sig)
            bridge.send_signal(sig)
            while (dog.poll() is None or bridge.poll() is None) and time.monotonic() < signalled + 10:
                robot.exec.spin_once(timeout_sec=0.005)
            gone = time.monotonic()
            robot.exec.spin_once(timeout_sec=0.05)
            stops = [at for at, v, w in robot.cmd if at >= signalled and v == 0.0 and w == 0.0]
            wheel_stops = [at for at, left, right in robot.wheels if at >= signalled and left == right == 0.0]
            for name, p in (("dog", dog), ("bridge", bridge)):
                code = p.poll()
                if code != 0 or gone - signalled > EXIT_WITHIN:
                    log = procs.log(f"{name}_{k}")
                    failures.append(
                        f"round {k} ({sig.name}): {name} exit {code} after {gone - signalled:.2f} s: {log[-800:]}"
                    )
            if not stops or not wheel_stops:
                failures.append(f"round {k} ({sig.name}): no stop (cmd_vel {bool(stops)}, wheels {bool(wheel_stops)})")
            procs.stop(grace=1.0)  # nothing left to stop, unless a round failed
            procs.procs.clear()
    finally:
        procs.stop()
        robot.close()
    assert not failures, "\n".join(failures)
