"""Writers that do not belong (issue 36), through the real graph: a rogue node on a dog's setpoint
changes nothing the robot does, and it is named, as is a second writer of a mocap pose topic."""

import time

import numpy as np
import pytest
from rosgraph import ros_processes
from test_faults import _bag, _scenario, herd_run

from herding_ros.topics import pose_topic, setpoint_topic

# serial: the monitor names a rogue writer from looks at the graph once a second; timing that a
# second worker's load shifts (scripts/test runs these alone)
pytestmark = [pytest.mark.ros, pytest.mark.serial]  # starts DDS participants

# A teleop node left running, or a stray test: zero setpoints at 50 Hz stamped with its own clock,
# and a pose writer it never writes.
ROGUE = """
import sys, rclpy
from rclpy.node import Node
from geometry_msgs.msg import PoseStamped, TwistStamped
rclpy.init()
node = Node("rogue_teleop")
pub = node.create_publisher(TwistStamped, sys.argv[1], 10)
node.create_publisher(PoseStamped, sys.argv[2], 10)
def tick():
    m = TwistStamped()
    m.header.stamp = node.get_clock().now().to_msg()
    m.header.frame_id = "world"
    pub.publish(m)
node.create_timer(0.02, tick)
print("writing", flush=True)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


def _wheels(out) -> list[tuple]:
    """dog_0's wheel commands that answer frames (stamped with simulated time; not the stop at the
    end, stamped with the clock)."""
    return [
        (m.header.stamp.sec, m.header.stamp.nanosec, m.left, m.right)
        for t, m in _bag(out)
        if t == "/dog_0/wheel_speeds" and m.header.stamp.sec < 1_000_000
    ]


def test_a_rogue_setpoint_writer_changes_nothing_and_is_named(tmp_path):
    f = _scenario(tmp_path, duration=3.0, kinematics="unicycle")
    code, text, clean, clean_out = herd_run(tmp_path / "clean", f)
    assert code == 0, text
    with ros_processes(tmp_path) as procs:
        rogue = procs.python("rogue", ROGUE, setpoint_topic("dog_0"), pose_topic("/vrpn_mocap", "sheep_0"))
        deadline = time.monotonic() + 30
        while "writing" not in procs.log("rogue") and rogue.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert "writing" in procs.log("rogue"), procs.log("rogue")
        code, text, summary, out = herd_run(tmp_path / "rogue", f, env=procs.env)
        assert rogue.poll() is None, procs.log("rogue")  # it wrote the whole run long
    assert code == 0, text
    # the robot followed its dog: the same run, the same wheel commands, as without the rogue
    assert (out / "trajectory.csv").read_text() == (clean_out / "trajectory.csv").read_text()
    wheels = _wheels(out)
    assert wheels and wheels == _wheels(clean_out)
    assert not np.isclose([w[2] for w in wheels], 0.0).all()
    # named once each, in the run's fault events and the bridge's log
    named = [e for e in summary["fault_events"] if "topic" in e]
    assert [e["topic"] for e in named if e["topic"] == "/dog_0/velocity_setpoint"] == ["/dog_0/velocity_setpoint"]
    setpoint = next(e for e in named if e["topic"] == "/dog_0/velocity_setpoint")
    assert "node /rogue_teleop" in setpoint["event"] and "/dog_0_controller" in setpoint["event"]
    pose = [e for e in named if e["topic"] == "/vrpn_mocap/sheep_0/pose"]
    assert len(pose) == 1 and "/rogue_teleop" in pose[0]["event"] and "/sheep_sim" in pose[0]["event"]
    assert len(named) == 2, named
    bridge = (out / "logs" / "dog_0_bridge.log").read_text()
    assert bridge.count("a writer that does not belong on /dog_0/velocity_setpoint: node /rogue_teleop") == 1
    assert not [e for e in clean["fault_events"] if "topic" in e]
