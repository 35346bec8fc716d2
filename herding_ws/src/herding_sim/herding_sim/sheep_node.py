"""sheep_node: the behaviour of one real sheep robot in the arena.

From the mocap poses of every body it computes its sheep's velocity by eq. (1) (saturated
at the scenario's sheep top speed, if any) and publishes it as /<sheep>/velocity_setpoint,
so a sheep robot runs through the same unicycle bridge as a dog. Not used with sheep_sim.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import TwistStamped

from herding_ros.cdr import MocapPose
from herding_ros.frames import FrameAssembler
from herding_ros.node_runtime import HerdingNode, run_node
from herding_ros.params import ParameterError, common_parameters
from herding_ros.qos import COMMAND_PUB_QOS
from herding_ros.subscriptions import subscribe_mocap
from herding_ros.topics import WORLD_FRAME, setpoint_topic


class SheepNode(HerdingNode):
    def __init__(self) -> None:
        super().__init__("sheep_node")
        common = common_parameters(self)
        s = self.scenario = common.scenario
        self.sheep = [b.name for b in s.sheep]
        self.dogs = [b.name for b in s.dogs]
        if common.name not in self.sheep:
            raise ParameterError(f"parameter 'name': {common.name!r} is not a sheep of the scenario")
        self.i = self.sheep.index(common.name)
        self.model = s.world_sheep_model()  # the herd the sheep robots play: the world's (scenario key world)
        self.frames = FrameAssembler(self.sheep + self.dogs, common.frame_sync)
        self.pub = self.create_publisher(TwistStamped, setpoint_topic(common.name), COMMAND_PUB_QOS)
        subscribe_mocap(self, common, self.frames.names, self.on_pose)
        self.get_logger().info(
            f"{common.name}: eq. (1) on {s.name} ({len(self.sheep)} sheep, {len(self.dogs)} dogs), "
            f"poses from {common.frame_topic or common.mocap_prefix} ({common.frame_sync} frames)"
        )

    def on_pose(self, body: str, msg: MocapPose | None) -> None:
        frame = self.frames.add(body, msg)
        if frame is None:
            return
        m = len(self.sheep)
        u = self.model.velocity(frame.x[:m], frame.x[m:])[self.i : self.i + 1]  # capped at its top speed
        if not np.all(np.isfinite(u)):
            return
        out = TwistStamped()
        out.header.stamp.sec, out.header.stamp.nanosec = divmod(frame.key, 1_000_000_000)  # the frame's stamp
        out.header.frame_id = WORLD_FRAME
        out.twist.linear.x, out.twist.linear.y = float(u[0, 0]), float(u[0, 1])
        self.pub.publish(out)


def main() -> None:
    run_node(SheepNode)


if __name__ == "__main__":
    main()
