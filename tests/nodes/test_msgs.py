"""herding_msgs: each message goes from one process to another over DDS."""

import json

import pytest
from rosgraph import ros_processes

from herding_core.qp import QPStatus

pytestmark = pytest.mark.ros  # starts DDS participants

PUBLISHER = r"""
import sys, rclpy
from rclpy.node import Node
from herding_msgs.msg import WheelSpeeds, DualMultipliers, DogStatus
rclpy.init()
node = Node("msg_pub")
types = (WheelSpeeds, DualMultipliers, DogStatus)
pubs = {t.__name__: node.create_publisher(t, "/test/" + t.__name__, 10) for t in types}
w = WheelSpeeds(left=0.1, right=-0.2, left_units=147, right_units=-295, saturated=True)
w.header.frame_id = "dog_0"
d = DualMultipliers(dog="dog_1", round=7, mu=[0.5, 0.0, 2.25], residual=1e-3)
d.header.stamp.sec = 12
s = DogStatus(dog="dog_2", controller="one_to_one", assigned_sheep=["sheep_1"], h_labels=["sheep_1/zone_0"],
              h=[0.42], qp_status=DogStatus.STATUS_INFEASIBLE, qp_status_text="infeasible", solve_time=2e-5,
              iterations=3, residual=0.0, commanded_speed=0.4, saturated=True)
def tick():
    pubs["WheelSpeeds"].publish(w); pubs["DualMultipliers"].publish(d); pubs["DogStatus"].publish(s)
node.create_timer(0.05, tick)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""

SUBSCRIBER = r"""
import json, rclpy
from rclpy.node import Node
from herding_msgs.msg import WheelSpeeds, DualMultipliers, DogStatus
rclpy.init()
node = Node("msg_sub")
got = {}
def keep(name):
    def cb(msg):
        if name not in got:
            fields = {f: getattr(msg, f) for f in msg.get_fields_and_field_types() if f != "header"}
            fields = {k: (v if isinstance(v, str) or not hasattr(v, "__len__") else list(v))
                      for k, v in fields.items()}
            fields["stamp_sec"] = msg.header.stamp.sec
            fields["frame_id"] = msg.header.frame_id
            got[name] = fields
    return cb
for t in (WheelSpeeds, DualMultipliers, DogStatus):
    node.create_subscription(t, "/test/" + t.__name__, keep(t.__name__), 10)
while rclpy.ok() and len(got) < 3:
    rclpy.spin_once(node, timeout_sec=0.1)
print("RESULT " + json.dumps(got), flush=True)
"""


def test_each_message_crosses_between_two_processes(tmp_path):
    with ros_processes(tmp_path) as procs:
        procs.python("pub", PUBLISHER)
        sub = procs.python("sub", SUBSCRIBER)
        sub.wait(timeout=60)
        line = [x for x in procs.log("sub").splitlines() if x.startswith("RESULT ")]
        assert line, procs.log("sub") + procs.log("pub")
        got = json.loads(line[0][len("RESULT ") :])
    w = got["WheelSpeeds"]
    assert (w["left"], w["right"], w["left_units"], w["right_units"], w["saturated"]) == (0.1, -0.2, 147, -295, True)
    assert w["frame_id"] == "dog_0"
    d = got["DualMultipliers"]
    assert d["dog"] == "dog_1" and d["round"] == 7 and d["mu"] == [0.5, 0.0, 2.25] and d["stamp_sec"] == 12
    s = got["DogStatus"]
    assert s["dog"] == "dog_2" and s["assigned_sheep"] == ["sheep_1"] and s["h"] == [0.42]
    assert s["qp_status"] == 2 and s["saturated"] is True


def test_qp_status_numbers_are_the_status_message_constants():
    from herding_msgs.msg import DogStatus

    for st in QPStatus:
        assert getattr(DogStatus, f"STATUS_{st.name}") == int(st)
    assert {k for k in dir(DogStatus) if k.startswith("STATUS_")} == {f"STATUS_{st.name}" for st in QPStatus}
    from herding_ros.cdr import BARRIER_UNKNOWN

    assert DogStatus.BARRIER_UNKNOWN == BARRIER_UNKNOWN  # the dog node writes the status without the message class
