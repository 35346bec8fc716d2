"""Dog and bridge nodes started with `ros2 run` and parameters only, fed by a stand-in mocap
publisher (not sheep_sim): their outputs equal the core's answer for the published state."""

import math
import shutil
import signal
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.executors import SingleThreadedExecutor
from rosgraph import ros_processes, wait_for

from conftest import ROOT, SCENARIOS
from herding_core.herding import HerdingController, velocities
from herding_core.scenario import load_scenario
from herding_core.unicycle import Khepera, si_to_unicycle, unicycle_to_wheels, wheel_units
from herding_msgs.msg import DogStatus, NamedPose, NamedPoseArray, WheelSpeeds
from herding_ros.cdr import sec_to_stamp, set_yaw
from herding_ros.qos import COMMAND_QOS, POSE_QOS

pytestmark = pytest.mark.ros  # starts DDS participants


class MocapStandIn:
    """Publishes chosen poses for every body and collects what the dogs and bridges answer."""

    def __init__(self, domain: int, s, frame_topic: str = ""):
        """``frame_topic``: publish each frame as one NamedPoseArray there, the bridges' bodies
        also on their PoseStamped topics (the shape `herd run` gives the graph)."""
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("mocap_stand_in", context=self.ctx)
        self.exec = SingleThreadedExecutor(context=self.ctx)
        self.exec.add_node(self.node)
        self.s = s
        self.bodies = [b.name for b in s.sheep + s.dogs]
        self.pubs = {b: self.node.create_publisher(PoseStamped, f"/vrpn_mocap/{b}/pose", POSE_QOS) for b in self.bodies}
        self.frame_pub = self.node.create_publisher(NamedPoseArray, frame_topic, POSE_QOS) if frame_topic else None
        self.setpoints: dict[str, dict[int, TwistStamped]] = {d.name: {} for d in s.dogs}
        self.wheels: dict[str, dict[int, WheelSpeeds]] = {d.name: {} for d in s.dogs}
        self.cmd: dict[str, dict[int, TwistStamped]] = {d.name: {} for d in s.dogs}
        self.status: list[DogStatus] = []
        for d in s.dogs:
            n = d.name
            self.node.create_subscription(
                TwistStamped,
                f"/{n}/velocity_setpoint",
                lambda m, n=n: self.setpoints[n].__setitem__(_key(m), m),
                COMMAND_QOS,
            )
            self.node.create_subscription(
                WheelSpeeds, f"/{n}/wheel_speeds", lambda m, n=n: self.wheels[n].__setitem__(_key(m), m), COMMAND_QOS
            )
            self.node.create_subscription(
                TwistStamped, f"/{n}/cmd_vel", lambda m, n=n: self.cmd[n].__setitem__(_key(m), m), COMMAND_QOS
            )
        self.node.create_subscription(DogStatus, "/herding/status", self.status.append, 50)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.exec.spin_once(timeout_sec=0.01)

    def spin_until(self, predicate, timeout: float, what: str, state=None) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return
            self.exec.spin_once(timeout_sec=0.02)
        have = f"; have {state()}" if state is not None else ""
        raise AssertionError(f"timed out after {timeout:g} s waiting for {what}{have}")

    def publish(self, t: float, x: np.ndarray, yaw: np.ndarray) -> int:
        frame = NamedPoseArray()
        sec_to_stamp(t, frame.header.stamp)
        frame.header.frame_id = "world"
        # a body of the arena that is not in the scenario: the dogs skip it
        frame.poses.append(NamedPose(name="wand"))
        for j, b in enumerate(self.bodies):
            m = PoseStamped()
            m.header = frame.header
            m.pose.position.x, m.pose.position.y = float(x[j, 0]), float(x[j, 1])
            set_yaw(m.pose.orientation, float(yaw[j]))
            frame.poses.insert(0, NamedPose(name=b, pose=m.pose))  # any order
            self.pubs[b].publish(m)
        if self.frame_pub is not None:
            self.frame_pub.publish(frame)
        return round(t * 1e9)

    def publish_until(self, t: float, x, yaw, predicate, timeout: float, what: str, state=None) -> int:
        """Publish a frame, again every 0.25 s as a mocap driver would, until ``predicate`` holds.

        Best-effort samples sent before a reader has matched the writer are lost; the nodes drop
        the repeats (same stamp)."""
        key = self.publish(t, x, yaw)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            stop = time.monotonic() + 0.25
            while time.monotonic() < stop:
                if predicate(key):
                    return key
                self.exec.spin_once(timeout_sec=0.02)
            self.publish(t, x, yaw)
        have = f"; have {state()}" if state is not None else ""
        raise AssertionError(f"timed out after {timeout:g} s waiting for {what}{have}")

    def wait_for_subscribers(self, count: int, bridges: bool = False, timeout: float = 30.0) -> None:
        """Every pose topic has ``count`` subscribers (+1 on dog topics when bridges run)."""
        dogs = {d.name for d in self.s.dogs}

        def ready() -> bool:
            if self.frame_pub is not None:  # the dogs on the frames, the bridges on their bodies
                return self.frame_pub.get_subscription_count() >= count and all(
                    p.get_subscription_count() >= (bridges and b in dogs) for b, p in self.pubs.items()
                )
            return all(p.get_subscription_count() >= count + (bridges and b in dogs) for b, p in self.pubs.items())

        self.spin_until(ready, timeout, "the nodes to subscribe to the poses")

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def _key(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _ros2() -> str:
    exe = shutil.which("ros2")
    assert exe, "ros2 is not on PATH (scripts/setup installs the venv's `ros2 run`)"
    return exe


def ros2_run(
    procs,
    label: str,
    package: str,
    executable: str,
    *params: str,
    remap: str | None = None,
    extra: list[str] | None = None,
):
    """`ros2 run PACKAGE EXECUTABLE --ros-args [-r REMAP] [EXTRA] -p PARAM ...` as a test process."""
    argv = [_ros2(), "run", package, executable, "--ros-args"]
    if remap:
        argv += ["-r", remap]
    argv += extra or []
    for p in params:
        argv += ["-p", p]
    return procs.start(label, argv)


def _frames(s, rng, count):
    """A few frames near the scenario's start: bodies moved a little each time."""
    x0 = np.vstack([s.x_S0, s.x_D0])
    yaw = rng.uniform(-math.pi, math.pi, len(x0))
    return [(0.05 * k, x0 + rng.normal(scale=0.01, size=x0.shape) * k, yaw) for k in range(count)]


@pytest.mark.parametrize(
    ("controller", "frame_topic"), [("one_to_one", ""), ("centralized", ""), ("centralized", "/mocap/frames")]
)
def test_dog_and_bridge_via_ros2_run_answer_as_the_core_does(controller, frame_topic, tmp_path):
    """Poses from a topic per body (vrpn_mocap), or whole frames (frame_topic) for the dogs."""
    path = tmp_path / "scenario.yaml"
    path.write_text(
        (SCENARIOS / "goal_in_zone_2v2.yaml")
        .read_text()
        .replace("controller: centralized", f"controller: {controller}")
    )
    s = load_scenario(path)
    rng = np.random.default_rng(3)
    frames = _frames(s, rng, 4)
    bridges = {}
    with ros_processes(tmp_path) as procs:
        for d in s.dogs:
            ros2_run(
                procs,
                f"{d.name}_ctl",
                "herding_control",
                "dog_node",
                f"scenario:={path}",
                f"name:={d.name}",
                *([f"frame_topic:={frame_topic}"] if frame_topic else []),
                remap=f"__node:={d.name}_controller",
            )
            bridges[d.name] = ros2_run(
                procs,
                f"{d.name}_br",
                "herding_control",
                "unicycle_bridge",
                f"scenario:={path}",
                f"name:={d.name}",
                "lookahead:=0.08",
                remap=f"__node:={d.name}_bridge",
            )
        mocap = MocapStandIn(int(procs.env["ROS_DOMAIN_ID"]), s, frame_topic)
        try:
            mocap.wait_for_subscribers(len(s.dogs), bridges=True)
            mocap.spin(0.5)
            keys = []
            for t, x, yaw in frames:
                keys.append(
                    mocap.publish_until(
                        t,
                        x,
                        yaw,
                        lambda k: all(
                            k in mocap.wheels[d.name] and k in mocap.cmd[d.name] and k in mocap.setpoints[d.name]
                            for d in s.dogs
                        ),
                        20,
                        f"answers to frame t = {t}",
                        lambda: {
                            n: (sorted(mocap.setpoints[n]), sorted(mocap.wheels[n]), sorted(mocap.cmd[n]))
                            for n in mocap.setpoints
                        },
                    )
                )
            # the mocap goes quiet: each bridge's watchdog stops its robot, once, timeout (0.5 s) on
            quiet = time.monotonic()
            stops = lambda: {n: [k for k in c if k not in keys] for n, c in mocap.cmd.items()}  # noqa: E731
            mocap.spin_until(lambda: all(stops().values()), 10, "the bridges' stop commands", stops)
            waited = time.monotonic() - quiet
            mocap.spin(0.6)  # and no second stop
            by_timeout = stops()
            # Ctrl-C on a bridge leaves its robot stopped: one more zero command, then it ends
            before = {n: (len(mocap.cmd[n]), len(mocap.wheels[n])) for n in mocap.cmd}
            for proc in bridges.values():
                proc.send_signal(signal.SIGINT)
            mocap.spin_until(
                lambda: all(len(mocap.cmd[n]) > c and len(mocap.wheels[n]) > w for n, (c, w) in before.items()),
                10,
                "the bridges' stop commands at shutdown",
                lambda: ({n: (len(mocap.cmd[n]), len(mocap.wheels[n])) for n in before}, before),
            )
            for proc in bridges.values():
                assert proc.wait(timeout=10) == 0
        finally:
            mocap.close()
    assert waited >= 0.4, f"a bridge stopped its robot {waited:.2f} s after the last setpoint (timeout 0.5 s)"
    for n, extra in by_timeout.items():
        assert len(extra) == 1, (n, extra)
        at_shutdown = [k for k in stops()[n] if k not in extra]
        assert len(at_shutdown) == 1, (n, at_shutdown)
        for k in (*extra, *at_shutdown):
            c, w = mocap.cmd[n][k], mocap.wheels[n][k]
            assert (c.twist.linear.x, c.twist.angular.z) == (0.0, 0.0) and (w.left, w.right) == (0.0, 0.0)
    assert "no setpoint for 0.5 s: commanding zero" in procs.log("dog_0_br")

    m = len(s.sheep)
    ctrl = HerdingController(s, frames[0][1][:m], frames[0][1][m:])
    prev = None
    robot = Khepera()
    for (t, x, yaw), key in zip(frames, keys, strict=True):
        u_est = np.zeros((len(s.dogs), 2)) if prev is None else (x[m:] - prev[1][m:]) / (t - prev[0])
        cmds, _ = ctrl.step(x[:m], x[m:], u_est)
        expected = velocities(cmds, sent=True)
        for k, d in enumerate(s.dogs):
            sp = mocap.setpoints[d.name][key]
            np.testing.assert_allclose([sp.twist.linear.x, sp.twist.linear.y], expected[k], rtol=1e-9, atol=1e-9)
            assert sp.header.frame_id == "world"
            v, w = si_to_unicycle(expected[k], np.array(yaw[m + k]), 0.08)
            left, right, v_s, w_s, sat = unicycle_to_wheels(v, w, robot)
            ws = mocap.wheels[d.name][key]
            np.testing.assert_allclose([ws.left, ws.right], [left, right], rtol=1e-9, atol=1e-12)
            assert (ws.left_units, ws.right_units) == (int(wheel_units(left)), int(wheel_units(right)))
            assert ws.saturated == bool(sat)
            cmd = mocap.cmd[d.name][key]
            np.testing.assert_allclose([cmd.twist.linear.x, cmd.twist.angular.z], [v_s, w_s], rtol=1e-9, atol=1e-12)
        prev = (t, x)
    assert {st.dog for st in mocap.status} == {d.name for d in s.dogs}
    assert all(st.controller == controller for st in mocap.status)


def test_dual_subgradient_across_processes_reaches_the_in_process_command(tmp_path):
    """Three dog processes run Algorithm 1 over /herding/dual; the result equals the
    in-process Algorithm 1 on the same frames (warm start included)."""
    path = tmp_path / "scenario.yaml"
    path.write_text(
        (SCENARIOS / "goal_in_zone_3v3.yaml")
        .read_text()
        .replace("controller: one_to_one", "controller: dual_subgradient")
    )
    s = load_scenario(path)
    rng = np.random.default_rng(5)
    frames = _frames(s, rng, 3)
    with ros_processes(tmp_path) as procs:
        for d in s.dogs:
            ros2_run(
                procs,
                f"{d.name}_ctl",
                "herding_control",
                "dog_node",
                f"scenario:={path}",
                f"name:={d.name}",
                "dual.round_timeout:=5.0",
                remap=f"__node:={d.name}_controller",
            )
        mocap = MocapStandIn(int(procs.env["ROS_DOMAIN_ID"]), s)
        try:
            mocap.wait_for_subscribers(len(s.dogs))
            mocap.spin(1.0)  # let the dogs discover each other on /herding/dual
            keys = []
            for t, x, yaw in frames:
                keys.append(
                    mocap.publish_until(
                        t,
                        x,
                        yaw,
                        lambda k: all(k in mocap.setpoints[d.name] for d in s.dogs),
                        30,
                        "the dogs' setpoints",
                    )
                )
        finally:
            mocap.close()
    m = len(s.sheep)
    ctrl = HerdingController(s, frames[0][1][:m], frames[0][1][m:])
    for (_t, x, _yaw), key in zip(frames, keys, strict=True):
        cmds, _ = ctrl.step(x[:m], x[m:], np.zeros((len(s.dogs), 2)))  # the agents, messages in memory
        expected = velocities(cmds, sent=True)
        for k, d in enumerate(s.dogs):
            sp = mocap.setpoints[d.name][key]
            np.testing.assert_allclose([sp.twist.linear.x, sp.twist.linear.y], expected[k], rtol=1e-7, atol=1e-9)
    rounds = [st.iterations for st in mocap.status]
    assert max(rounds) > 1
    assert all(st.qp_status == DogStatus.STATUS_SOLVED for st in mocap.status)


def test_a_bad_parameter_stops_the_node_naming_it(tmp_path):
    path = SCENARIOS / "goal_in_zone_2v2.yaml"
    with ros_processes(tmp_path) as procs:
        p = ros2_run(procs, "bad_name", "herding_control", "dog_node", f"scenario:={path}", "name:=dog_9")
        q = ros2_run(
            procs, "bad_range", "herding_control", "dog_node", f"scenario:={path}", "name:=dog_0", "dual.K_max:=0"
        )
        r = procs.start("no_scenario", [_ros2(), "run", "herding_sim", "sheep_sim"])
        for proc in (p, q, r):
            proc.wait(timeout=30)
        assert p.returncode == 2 and "parameter 'name'" in procs.log("bad_name") and "dog_9" in procs.log("bad_name")
        assert q.returncode == 2 and "parameter 'dual.K_max'" in procs.log("bad_range")
        assert r.returncode == 2 and "parameter 'scenario': required" in procs.log("no_scenario")


def test_a_nominal_from_outside_is_refused_by_name_where_it_cannot_be_taken(tmp_path):
    """A faithful scenario's dog takes no nominal; the player takes only a file of the run's shape."""
    faithful = SCENARIOS / "goal_in_zone_2v2.yaml"
    robust = SCENARIOS / "arena_robust_centralized_2v4.yaml"
    np.save(tmp_path / "short.npy", np.zeros((10, 2, 2)))
    with ros_processes(tmp_path) as procs:
        runs = {
            "faithful_dog": ros2_run(
                procs,
                "faithful_dog",
                "herding_control",
                "dog_node",
                f"scenario:={faithful}",
                "name:=dog_0",
                "nominal.external:=true",
            ),
            "short_file": ros2_run(
                procs,
                "short_file",
                "herding_sim",
                "nominal_player",
                f"scenario:={robust}",
                f"nominal:={tmp_path / 'short.npy'}",
            ),
            "no_file": ros2_run(
                procs,
                "no_file",
                "herding_sim",
                "nominal_player",
                f"scenario:={robust}",
                f"nominal:={tmp_path / 'none.npy'}",
            ),
        }
        for proc in runs.values():
            proc.wait(timeout=30)
        assert all(proc.returncode == 2 for proc in runs.values()), {k: p.returncode for k, p in runs.items()}
        assert "parameter 'nominal.external'" in procs.log("faithful_dog") and "faithful" in procs.log("faithful_dog")
        assert "parameter 'nominal'" in procs.log(
            "short_file"
        ) and "600 finite velocities of 2 dogs; got (10, 2, 2)" in (procs.log("short_file"))
        assert "none.npy: no such file" in procs.log("no_file")


def test_a_bridge_turns_each_setpoint_with_the_heading_of_the_frame_it_answers(tmp_path):
    """A bridge takes its pose when a setpoint comes: with the mocap faster than control
    (poses of three frames, then a setpoint of the second) it steers by the second frame's
    heading, not the newest; a setpoint that overtakes its frame's pose waits for that pose
    and is then turned by it."""
    from herding_core.pose import heading_read_back

    path = SCENARIOS / "goal_in_zone_2v2.yaml"
    s = load_scenario(path)
    u = np.array([0.12, -0.07])
    headings = {1: 0.3, 2: 1.4, 3: -2.6, 4: 2.2}  # frame (of 10 ms) -> heading
    with ros_processes(tmp_path) as procs:
        ros2_run(procs, "bridge", "herding_control", "unicycle_bridge", f"scenario:={path}", "name:=dog_0")
        mocap = MocapStandIn(int(procs.env["ROS_DOMAIN_ID"]), s)
        setpoint = mocap.node.create_publisher(TwistStamped, "/dog_0/velocity_setpoint", COMMAND_QOS)
        x = np.vstack([s.x_S0, s.x_D0])

        def pose(k: int) -> None:
            yaw = np.zeros(len(x))
            yaw[len(s.sheep)] = headings[k]
            mocap.publish(0.01 * k, x, yaw)

        def send(k: int) -> None:
            m = TwistStamped()
            sec_to_stamp(0.01 * k, m.header.stamp)
            m.header.frame_id = "world"
            m.twist.linear.x, m.twist.linear.y = float(u[0]), float(u[1])
            setpoint.publish(m)

        try:
            mocap.spin_until(
                lambda: mocap.pubs["dog_0"].get_subscription_count() >= 1 and setpoint.get_subscription_count() >= 1,
                30,
                "the bridge's readers",
            )
            mocap.spin(0.5)
            for k in (1, 2, 3):
                pose(k)
                mocap.spin(0.05)
            send(2)
            mocap.spin_until(lambda: 20_000_000 in mocap.cmd["dog_0"], 10, "the command of frame 2")
            send(4)  # before frame 4's pose
            mocap.spin(0.3)
            early = 40_000_000 in mocap.cmd["dog_0"]
            pose(4)
            mocap.spin_until(lambda: 40_000_000 in mocap.cmd["dog_0"], 10, "the command of frame 4")
        finally:
            mocap.close()
    assert not early, "the setpoint of frame 4 was turned before frame 4's pose came"
    d = s.lookahead
    for k in (2, 4):
        v, w = si_to_unicycle(u, np.array(heading_read_back(headings[k])), d)
        _, _, v, w, _ = unicycle_to_wheels(float(v), float(w), Khepera())
        c = mocap.cmd["dog_0"][k * 10_000_000]
        assert (c.twist.linear.x, c.twist.angular.z) == pytest.approx((float(v), float(w)), abs=1e-12), k


def test_nodes_stop_cleanly_on_sigint_and_sigterm(tmp_path):
    import signal

    path = SCENARIOS / "goal_in_zone_2v2.yaml"
    with ros_processes(tmp_path) as procs:
        a = ros2_run(procs, "dog", "herding_control", "dog_node", f"scenario:={path}", "name:=dog_0")
        b = ros2_run(procs, "bridge", "herding_control", "unicycle_bridge", f"scenario:={path}", "name:=dog_0")
        wait_for(lambda: "dog_0: centralized" in procs.log("dog"), 30, "the dog to start")
        time.sleep(1.0)
        a.send_signal(signal.SIGINT)
        b.send_signal(signal.SIGTERM)
        assert a.wait(timeout=10) == 0, procs.log("dog")
        assert b.wait(timeout=10) == 0, procs.log("bridge")
        assert "Traceback" not in procs.log("dog") + procs.log("bridge")


def test_the_arena_parameters_file_is_read(tmp_path):
    params = ROOT / "herding_ws" / "src" / "herding_sim" / "config" / "arena.params.yaml"
    path = SCENARIOS / "goal_in_zone_2v2.yaml"
    with ros_processes(tmp_path) as procs:
        ros2_run(
            procs,
            "dog",
            "herding_control",
            "dog_node",
            f"scenario:={path}",
            "name:=dog_0",
            remap="__node:=dog_0_controller",
            extra=["--params-file", str(params)],
        )
        wait_for(lambda: "dog_0: centralized" in procs.log("dog"), 30, "the dog to start")
        log = procs.log("dog")
    assert "(latest frames)" in log and "dual K_max 200" in log, log


def test_sheep_node_publishes_its_boids_velocity(tmp_path):
    """For real sheep robots: eq. (1) from the mocap poses, as the sheep's velocity setpoint."""
    from herding_core.dynamics import sheep_dynamics

    path = SCENARIOS / "goal_in_zone_3v3.yaml"
    s = load_scenario(path)
    frames = _frames(s, np.random.default_rng(9), 3)
    got: dict[int, TwistStamped] = {}
    with ros_processes(tmp_path) as procs:
        ros2_run(procs, "sheep", "herding_sim", "sheep_node", f"scenario:={path}", "name:=sheep_1")
        mocap = MocapStandIn(int(procs.env["ROS_DOMAIN_ID"]), s)
        try:
            mocap.node.create_subscription(
                TwistStamped, "/sheep_1/velocity_setpoint", lambda m: got.__setitem__(_key(m), m), COMMAND_QOS
            )
            mocap.wait_for_subscribers(1)
            mocap.spin(0.3)
            keys = []

            def state() -> str:
                readers = {b: p.get_subscription_count() for b, p in mocap.pubs.items()}
                writers = mocap.node.count_publishers("/sheep_1/velocity_setpoint")
                return f"setpoints {sorted(got)}; pose readers {readers}; setpoint writers {writers}"

            for t, x, yaw in frames:
                keys.append(mocap.publish_until(t, x, yaw, lambda k: k in got, 20, "the sheep's setpoint", state))
        finally:
            mocap.close()
    m = len(s.sheep)
    for (_t, x, _yaw), key in zip(frames, keys, strict=True):
        f = sheep_dynamics(x[:m], x[m:], s.x_G, s.gains)[1]
        np.testing.assert_allclose([got[key].twist.linear.x, got[key].twist.linear.y], f, rtol=1e-12)


def test_garbage_in_never_gives_a_non_finite_command_out(tmp_path):
    """NaN, inf and absurd poses, an out-of-order frame, a NaN quaternion and a NaN setpoint, fed
    to dog nodes, bridges and a sheep node: every message they publish is finite, the bad poses
    are dropped with a warning, and the nodes still answer the next good frame."""
    path = SCENARIOS / "goal_in_zone_2v2.yaml"
    s = load_scenario(path).with_(controller="one_to_one")
    path = tmp_path / "s.yaml"
    path.write_text((SCENARIOS / "goal_in_zone_2v2.yaml").read_text().replace("centralized", "one_to_one"))
    x0 = np.vstack([s.x_S0, s.x_D0])
    yaw = np.zeros(len(x0))
    out: list[tuple[str, list[float]]] = []
    with ros_processes(tmp_path) as procs:
        for d in s.dogs:
            ros2_run(procs, f"{d.name}_ctl", "herding_control", "dog_node", f"scenario:={path}", f"name:={d.name}")
            ros2_run(
                procs, f"{d.name}_br", "herding_control", "unicycle_bridge", f"scenario:={path}", f"name:={d.name}"
            )
        ros2_run(procs, "sheep", "herding_sim", "sheep_node", f"scenario:={path}", "name:=sheep_0")
        mocap = MocapStandIn(int(procs.env["ROS_DOMAIN_ID"]), s)
        try:
            for d in s.dogs:
                mocap.node.create_subscription(
                    TwistStamped,
                    f"/{d.name}/cmd_vel",
                    lambda m: out.append(("cmd_vel", [m.twist.linear.x, m.twist.angular.z])),
                    COMMAND_QOS,
                )
            mocap.node.create_subscription(
                TwistStamped,
                "/sheep_0/velocity_setpoint",
                lambda m: out.append(("sheep", [m.twist.linear.x, m.twist.linear.y])),
                COMMAND_QOS,
            )
            bad_setpoint = mocap.node.create_publisher(TwistStamped, "/dog_0/velocity_setpoint", COMMAND_QOS)
            mocap.wait_for_subscribers(len(s.dogs) + 1, bridges=True)
            mocap.spin(0.5)
            k0 = mocap.publish_until(
                0.0, x0, yaw, lambda k: all(k in mocap.setpoints[d.name] for d in s.dogs), 20, "the first answer"
            )
            garbage = [
                (0.05, 0, np.nan),  # a sheep's position NaN
                (0.10, 2, np.inf),  # a dog's position inf
                (0.15, 1, 1e300),  # absurd
                (0.02, 0, 0.0),  # out of order (older than the last frame)
            ]
            for t, j, v in garbage:
                x = x0.copy()
                x[j] = v
                mocap.publish(t, x, yaw)
                mocap.spin(0.4)
            m = PoseStamped()  # a NaN quaternion
            sec_to_stamp(0.2, m.header.stamp)
            m.pose.orientation.w = float("nan")
            mocap.pubs["dog_1"].publish(m)
            sp = TwistStamped()
            sec_to_stamp(0.2, sp.header.stamp)
            sp.twist.linear.x = float("nan")
            bad_setpoint.publish(sp)
            mocap.spin(0.6)
            k1 = mocap.publish_until(
                0.3, x0, yaw, lambda k: all(k in mocap.setpoints[d.name] for d in s.dogs), 20, "an answer after it all"
            )
        finally:
            mocap.close()
        logs = procs.log("dog_0_ctl") + procs.log("dog_1_ctl")
    assert k1 > k0  # both frames answered (publish_until waits for it)
    for n in mocap.setpoints:
        for key, msg in mocap.setpoints[n].items():
            if n == "dog_0" and key == round(0.2e9):
                continue  # the test's own NaN setpoint, sent to the bridge
            assert np.isfinite([msg.twist.linear.x, msg.twist.linear.y]).all()
    for n in mocap.wheels:
        for msg in mocap.wheels[n].values():
            assert np.isfinite([msg.left, msg.right]).all()
    assert out and all(np.isfinite(v).all() for _, v in out)
    assert all(np.isfinite(st.h).all() or st.qp_status == DogStatus.STATUS_FAILED for st in mocap.status)
    assert "dropped a non-finite or out-of-range pose" in logs
