"""nominal_player: a planner's nominal velocities, played to the dogs frame by frame.

It reads a file of nominal velocities, one row of every dog's per control period (a .npy of
shape (steps, dogs, 2), m/s in the world frame: a witness's velocities.npy from
``herd winnable --search``, or any planner's), and on every mocap frame publishes each dog's
velocity for the frame's control period on /<dog>/nominal_velocity, stamped with the frame's
time. Dogs started with ``nominal.external: true`` take them as their robust QP's nominal, so
the barrier rows, their slack and the speed limit have the last word over the plan.

It stands in for a planner above the barrier, as sheep_sim stands in for the mocap:

    ros2 run herding_sim nominal_player --ros-args -p scenario:=arena.yaml -p nominal:=velocities.npy

``herd run SCENARIO --nominal FILE`` starts it with the graph. It listens for frames only once
every dog that reads a nominal (and ``other_readers`` more, a recorder) has matched its writer,
so that none of them misses the first.
"""

from __future__ import annotations

import time

from geometry_msgs.msg import TwistStamped

from herding_core.engine import load_velocities
from herding_core.registry import controller_class
from herding_ros.cdr import MocapPose, WholeFrame, serialize_twist
from herding_ros.node_runtime import HerdingNode, run_node
from herding_ros.params import ParameterError, common_parameters, declare_table
from herding_ros.qos import COMMAND_PUB_QOS, QUIET_PUB
from herding_ros.subscriptions import subscribe_mocap
from herding_ros.topics import WORLD_FRAME, nominal_topic
from herding_sim.sim_params import NOMINAL_PLAYER

READY_TIMEOUT = 10.0  # s to wait for the dogs' readers before playing anyway


class NominalPlayer(HerdingNode):
    def __init__(self) -> None:
        super().__init__("nominal_player")
        self.common = common_parameters(self, need_name=False)
        s = self.scenario = self.common.scenario
        p = declare_table(self, NOMINAL_PLAYER, s)
        path = p["nominal"]
        if not path:
            raise ParameterError("parameter 'nominal': required (e.g. -p nominal:=velocities.npy)")
        try:
            self.U = load_velocities(s, path)
        except ValueError as e:
            raise ParameterError(f"parameter 'nominal': {e}") from None
        self.dogs = [d.name for d in s.dogs]
        self.pubs = [
            self.create_publisher(TwistStamped, nominal_topic(d), COMMAND_PUB_QOS, event_callbacks=QUIET_PUB)
            for d in self.dogs
        ]
        # each dog's nominal is read by the dogs whose QP takes it (every dog where the QP is joint)
        takes = controller_class(s.controller).nominals_read
        n = len(self.dogs)
        others = p["other_readers"]
        self.readers = [others + sum(r in takes([k], n) for k in range(n)) for r in range(n)]
        self.last_key = -1
        self.past_end = False
        self.created = time.monotonic()
        self.gate = self.create_timer(0.05, self.open)
        self.get_logger().info(
            f"playing {path} ({self.U.shape[0]} periods of {len(self.dogs)} dogs) on {s.name}, "
            f"frames from {self.common.frame_topic or self.common.mocap_prefix}"
        )

    def open(self) -> None:
        """Listen for frames once every reader has matched (or after READY_TIMEOUT, warning)."""
        missing = [
            d
            for d, p, readers in zip(self.dogs, self.pubs, self.readers, strict=True)
            if p.get_subscription_count() < readers
        ]
        waited = time.monotonic() - self.created
        if missing and waited < READY_TIMEOUT:
            return
        if missing:
            self.get_logger().warning(f"playing although {', '.join(missing)}'s nominal has too few readers")
        self.gate.cancel()
        self.destroy_timer(self.gate)
        names = [b.name for b in self.scenario.sheep + self.scenario.dogs]
        subscribe_mocap(self, self.common, names, self.on_pose, self.on_whole_frame)

    def on_pose(self, _body: str, msg: MocapPose | None) -> None:
        if msg is not None:
            self.play(msg.key)

    def on_whole_frame(self, whole: WholeFrame) -> None:
        self.play(whole.key)

    def play(self, key: int) -> None:
        """Every dog's nominal of the control period of the frame stamped ``key`` (ns), stamped so."""
        if key == self.last_key:
            return
        self.last_key = key
        k = self.scenario.period(key * 1e-9)  # the dogs' period of it
        if not 0 <= k < self.U.shape[0]:  # (the frame at the run's end, which no command follows: quietly)
            if k != self.U.shape[0] and not self.past_end:
                self.get_logger().warning(f"a frame at t = {key * 1e-9:.2f} s is beyond the file: nothing sent")
                self.past_end = True
            return
        for pub, (vx, vy) in zip(self.pubs, self.U[k], strict=True):
            pub.publish(serialize_twist(key, WORLD_FRAME, float(vx), float(vy), 0.0))


def main() -> None:
    run_node(NominalPlayer)


if __name__ == "__main__":
    main()
