"""sheep_sim: the simulated world, publishing every body's pose as a mocap driver would.

Sheep follow eq. (1); dogs follow their cmd_vel (unicycle) or velocity setpoint (single
integrator), each command held over the period, the world integrated accurately between
frames (``World``). Stamps are simulated time from 0.

Clocks:
- lockstep: frame k+1 is published once every live dog's command for frame k has arrived: as
  fast as the graph allows, and the same run every time. A dog is live while DDS says its
  controller (/<dog>/alive) and its command's publisher are alive; one that is gone is not waited
  for and its robot holds still. ``command_timeout`` is a last resort (a hung process).
  Frame 0 goes out once every pose publisher has matched (DDS) every subscriber it needs.
  A kill of the launcher's (``fault_kill``) takes effect at its frame: the simulator holds that
  frame until the launcher confirms the process is gone (``out_dir/hold``, ``hold.done``).
- realtime: frames at 1/dt of wall time with the latest command held; a command older than
  ``command_timeout`` reads as zero. The clock starts once every live dog has answered frame 0.
Optional pose noise and latency make it look like a Vicon.
"""

from __future__ import annotations

import json
import math
import time
from array import array
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from std_msgs.msg import Empty

from herding_core.integrate import IntegrationError
from herding_core.registry import distributed
from herding_core.world import mocap_dropout, mocap_noise, scenario_world
from herding_msgs.msg import NamedPoseArray
from herding_ros.cdr import PlanarTwist, parse_twist, serialize_frame, serialize_pose, time_key
from herding_ros.node_runtime import HerdingNode, run_node
from herding_ros.params import ParameterError, common_parameters, declare_table
from herding_ros.qos import FRAME_PUB_QOS, POSE_QOS, QUIET_PUB, liveliness_qos
from herding_ros.subscriptions import watch_liveliness
from herding_ros.topics import DUAL_TOPIC, WORLD_FRAME, alive_topic, cmd_vel_topic, pose_topic, setpoint_topic
from herding_sim.faults import parse_windows
from herding_sim.outputs import write_atomic
from herding_sim.pose_faults import PoseFaultError, PoseFaults
from herding_sim.sim_params import SHEEP_SIM

HOLD_TIMEOUT = 30.0  # s a held frame waits for the launcher to confirm a kill
# s a held frame waits, once DDS says a restarted process is back, for the other dogs to hear of it
# the same way (their DDS discovery of the new process: up to 0.55 s measured here on a loaded machine)
REJOIN_SETTLE = 2.0
REJOIN_TIMEOUT = 30.0  # s a held frame waits for a restarted process to be back (then goes on without it)
FRAME_ACK_WAIT = 10.0  # s the simulator waits at the end for its frames' reliable readers
RESEND_FIRST = 0.5  # s between re-sends of frame 0 until every live dog has answered it
SENT_KEPT = 256  # frames whose send time is kept, for the answers' latency


def latency_figures(seconds: Sequence[float]) -> dict[str, float | int | None]:
    """p50, p99 and max (ms) of latencies given in seconds, and how many (None where there are none)."""
    if not seconds:
        return {"p50": None, "p99": None, "max": None, "n": 0}
    ms = np.asarray(seconds) * 1e3
    p50, p99 = np.percentile(ms, [50, 99])
    return {"p50": round(float(p50), 3), "p99": round(float(p99), 3), "max": round(float(ms.max()), 3), "n": len(ms)}


class SheepSim(HerdingNode):
    def __init__(self) -> None:
        super().__init__("sheep_sim")
        common = common_parameters(self, need_name=False)
        s = self.scenario = common.scenario
        p = declare_table(self, SHEEP_SIM, s)
        self.clock_mode, self.command_timeout = p["clock"], p["command_timeout"]
        self.latency, rate = p["latency"], p["mocap_rate"]
        # the world's mocap noise (scenario key world.pose_noise); the parameter pose_noise, where set,
        # stands for its position part, and seed for its seed
        self.noise = (p["pose_noise"] or s.world.pose_noise[0], s.world.pose_noise[1])
        self.sub = max(1, round(rate * s.dt)) if rate > 0 else 1
        if rate > 0 and abs(self.sub - rate * s.dt) > 1e-6:
            raise ParameterError(
                f"parameter 'mocap_rate': {rate:g} Hz is not a whole number of frames per control period "
                f"(dt = {s.dt:g} s)"
            )
        self.j = 0  # mocap frames since the last control frame
        self.expected, self.expected_frame = p["expected_subscribers"], p["expected_frame_subscribers"]
        self.expected_bridge, self.discovery_timeout = p["expected_bridge_subscribers"], p["discovery_timeout"]
        self.out_dir, self.noise_seed = p["out_dir"], p["seed"]
        bodies = [b.name for b in s.sheep + s.dogs]
        try:
            kills = parse_windows(p["fault_kill"], False)
            self.kills = sorted(((name, t) for name, t, _ in kills), key=lambda x: x[1])
            restarts = parse_windows(p["fault_restart"], False)
            self.restarts = sorted(((name, t) for name, t, _ in restarts), key=lambda x: x[1])
        except ValueError:
            raise ParameterError("parameters 'fault_kill'/'fault_restart': expected 'name@t,...'") from None
        try:
            windows = {k: p[f"fault_{k}"] for k in ("freeze", "nan", "glitch", "swap")}
            self.pose_faults = PoseFaults(bodies, 0.5 * s.dt / self.sub, **windows)
        except PoseFaultError as e:
            raise ParameterError(f"parameters 'fault_freeze'/'fault_nan'/'fault_glitch'/'fault_swap': {e}") from None

        self.sheep = [b.name for b in s.sheep]
        self.dogs = [b.name for b in s.dogs]
        headings = [d.heading for d in s.dogs]  # the herd is the world's (scenario key world), not the model
        self.world = scenario_world(s, headings, s.dt / self.sub)
        self.pubs = {
            b: self.create_publisher(
                PoseStamped, pose_topic(common.mocap_prefix, b), POSE_QOS, event_callbacks=QUIET_PUB
            )
            for b in self.sheep + self.dogs
        }
        self.pubs_by_topic = {p.topic_name: p for p in self.pubs.values()}
        # Whole frames too (frame_topic): what a node that reads one message per frame takes.
        self.frame_pub = (
            self.create_publisher(NamedPoseArray, common.frame_topic, FRAME_PUB_QOS, event_callbacks=QUIET_PUB)
            if common.frame_topic
            else None
        )
        unicycle = s.kinematics == "unicycle"
        self.command_topics = [cmd_vel_topic(d) if unicycle else setpoint_topic(d) for d in self.dogs]
        self.commands: dict[int, tuple[int, np.ndarray, float]] = {}
        # DDS liveliness of each dog's controller and of its command's publisher (None: not yet seen)
        self.controller_alive: dict[int, bool] = {}
        self.command_alive: dict[int, bool] = {}
        self.command_subs = []
        for k, topic in enumerate(self.command_topics):
            self.command_subs.append(
                self.create_subscription(
                    TwistStamped,
                    topic,
                    lambda raw, k=k: self.on_command(k, parse_twist(raw)),
                    liveliness_qos(),
                    event_callbacks=SubscriptionEventCallbacks(
                        liveliness=lambda info, k=k: self.on_liveliness(self.command_alive, k, info.alive_count > 0),
                        use_default_callbacks=False,  # one event handler per dog, not four (each costs every wake-up)
                    ),
                    raw=True,
                )
            )
            watch_liveliness(
                self, Empty, alive_topic(self.dogs[k]), lambda a, k=k: self.on_liveliness(self.controller_alive, k, a)
            )
        self.killed: set[int] = set()  # dogs whose controller or bridge the launcher killed
        self.held_at: float | None = None
        self.k = -1  # last published frame
        self.sent_wall = 0.0
        # Wall time (monotonic s) each frame was first sent, and the seconds from there to each
        # dog's first command answering it, as the simulator (the robots' side) receives them:
        # the latency of the whole loop, dog and bridge included, whoever records the run.
        self.sent_at: dict[int, float] = {}
        self.answer_latency = array("d")  # 8 bytes each, not a list's 32: an hours-long run keeps them all
        self._answered_key: dict[int, int] = {}
        self.resend = lambda: None
        self.mocap_frames = 0  # pose frames published (a re-sent frame 0 counts once)
        self.answers: dict[int, int] = {}  # lockstep: frames each dog has answered
        self.frame_key = -1
        self.frame_wall = 0.0
        self.missing_commands = 0
        # Lockstep: a dog that missed a frame's deadline is not waited for again until it answers
        # (a dead dog must not cost command_timeout on every frame); its robot holds still.
        self.unresponsive: set[int] = set()
        self.fault_log: list[str] = []
        self.started_wall = time.monotonic()
        self.discovery_s: float | None = None  # wall s from this node's start to the graph complete (None: not yet)
        self.first_frame_unix: float | None = None  # when frame 0 was first sent (Unix time, s)
        self.finished = False
        self.ended = "running"
        self._progress_at = 0.0
        self._graph_timer = self.create_timer(0.05, self.wait_for_graph)
        self.get_logger().info(f"{s.name}: {len(self.sheep)} sheep, {len(self.dogs)} dogs, {self.clock_mode} clock")

    # -- start ------------------------------------------------------------------------------
    def wait_for_graph(self) -> None:
        if self.discovery_s is not None:
            return
        s = self.scenario
        need = {
            topic: self.expected + (self.expected_bridge if b in self.dogs else 0)
            for b, topic in ((b, self.pubs[b].topic_name) for b in self.pubs)
        }
        # matched in DDS, not only seen in the graph: a frame sent now reaches every reader
        short = [t for t, n in need.items() if self.pubs_by_topic[t].get_subscription_count() < n]
        if self.frame_pub is not None and self.frame_pub.get_subscription_count() < self.expected_frame:
            short.append(self.frame_pub.topic_name)
        short += [sub.topic_name for sub in self.command_subs if sub.get_publisher_count() < 1]
        # every dog's controller seen alive (DDS): a process still starting up does not lapse later
        short += [alive_topic(d) for k, d in enumerate(self.dogs) if not self.controller_alive.get(k, False)]
        if distributed(s.controller) and self.count_publishers(DUAL_TOPIC) < len(self.dogs):
            short.append(DUAL_TOPIC)
        waited = time.monotonic() - self.started_wall
        if short and waited < self.discovery_timeout:
            if waited > 5.0:
                self.get_logger().info(f"waiting for the graph: {', '.join(short[:3])}...", throttle_duration_sec=5.0)
            return
        if short:
            self.get_logger().warning(f"starting without a complete graph after {waited:.1f} s: {short[:5]}")
        self.discovery_s = waited
        self.destroy_timer(self._graph_timer)  # else it would wake this process 20 times a second for the run
        self.get_logger().info(f"graph discovered in {waited:.2f} s")
        self._start_timer = self.create_timer(0.3, self._start_once)  # let the dogs discover each other too

    def _start_once(self) -> None:
        self._start_timer.cancel()
        if self.k >= 0:
            return
        self.first_frame_unix = time.time()
        self.publish_frame()
        if self.clock_mode == "realtime":
            self._first_timer = self.create_timer(0.02, self.start_realtime)
        else:
            # Commands trigger the check; this timer catches a late answer (frame 0 sent again,
            # command_timeout): 8 wake-ups a second at the defaults, not 20. Not reset by every
            # frame: rcl's timer reset wakes the executor, an empty wake-up a frame.
            self.create_timer(max(1e-3, min(self.command_timeout, RESEND_FIRST) / 4), self.lockstep_check)

    def start_realtime(self) -> None:
        """Realtime: the clock starts once every live dog has answered frame 0 (sent again until
        then), as lockstep's first step does, so that no frame of the run goes unanswered because
        a dog was still starting up (at 10 dogs, the first second's commands were missed)."""
        waiting = self.owing()
        waited = time.monotonic() - self.frame_wall
        if waiting and waited < self.discovery_timeout:
            self.resend_first()
            return
        if waiting:
            self.fault_log.append(
                f"t = 0.00 s: started the clock without an answer to frame 0 from {[self.dogs[k] for k in waiting]} "
                f"after {waited:.1f} s"
            )
            self.get_logger().warning(self.fault_log[-1])
        self._first_timer.cancel()
        self.create_timer(self.scenario.dt / self.sub, self.realtime_tick)

    # -- commands ---------------------------------------------------------------------------
    def on_command(self, k: int, msg: PlanarTwist | None) -> None:
        if msg is None:
            self.get_logger().warning(f"dropped a malformed command of {self.dogs[k]}", throttle_duration_sec=1.0)
            return
        c = np.array([msg.vx, msg.wz] if self.scenario.kinematics == "unicycle" else [msg.vx, msg.vy])
        if not np.all(np.isfinite(c)):
            self.get_logger().warning(f"dropped a non-finite command of {self.dogs[k]}", throttle_duration_sec=1.0)
            return
        key = msg.key
        sent = self.sent_at.get(key)
        if sent is not None and self._answered_key.get(k) != key:
            self._answered_key[k] = key
            self.answer_latency.append(time.monotonic() - sent)
        if self.clock_mode == "lockstep":
            # Only an answer to the current frame counts: a bridge's timeout stop (stamped with its
            # own clock) or a late answer must not replace it.
            if key != self.frame_key:
                return
            if k in self.unresponsive:
                self.unresponsive.discard(k)
                self.get_logger().info(f"{self.dogs[k]} answers again")
            if self.commands.get(k, (None,))[0] != key:
                self.answers[k] = self.answers.get(k, 0) + 1
            self.commands[k] = (key, c, time.monotonic())
            self.lockstep_check()
        else:
            self.commands[k] = (key, c, time.monotonic())

    def command_matrix(self, fresh, count: bool = True) -> np.ndarray:
        """The commands to hold (zero where a dog's is not fresh; ``count``: count those missing)."""
        out = np.zeros((len(self.dogs), 2))
        for k in range(len(self.dogs)):
            entry = self.commands.get(k)
            if entry is not None and fresh(entry):
                out[k] = entry[1]
            elif count:
                self.missing_commands += 1
        return out

    # -- clocks -----------------------------------------------------------------------------
    def on_liveliness(self, table: dict[int, bool], k: int, alive: bool) -> None:
        before = table.get(k)
        table[k] = alive
        what = "controller" if table is self.controller_alive else "command publisher"
        if before and not alive:
            self.fault_log.append(f"t = {max(self.k, 0) * self.scenario.dt:.2f} s: {self.dogs[k]}'s {what} is gone")
            self.get_logger().warning(self.fault_log[-1] + "; its robot holds still")
        elif before is False and alive:
            self.fault_log.append(f"t = {max(self.k, 0) * self.scenario.dt:.2f} s: {self.dogs[k]}'s {what} is back")
            self.get_logger().info(self.fault_log[-1])
        if self.clock_mode == "lockstep":
            self.lockstep_check()

    def live(self, k: int) -> bool:
        """Dog k is waited for: not killed, and DDS has not said its controller or command publisher is gone."""
        return k not in self.killed and self.controller_alive.get(k, True) and self.command_alive.get(k, True)

    def owing(self) -> list[int]:
        """The dogs waited for that have not answered the current frame: live, and not given up
        on as unresponsive."""
        return [
            k
            for k in range(len(self.dogs))
            if self.live(k) and k not in self.unresponsive and self.commands.get(k, (None,))[0] != self.frame_key
        ]

    def resend_first(self) -> None:
        """Frame 0 again, every RESEND_FIRST s while it is unanswered: a reader matches the writer
        on its own side a little after the writer matched it, so frame 0 (best effort) can reach
        a dog before that and be lost."""
        if self.k == 0 and time.monotonic() - self.sent_wall > RESEND_FIRST:
            self.resend()

    def lockstep_check(self) -> None:
        if self.finished or self.k < 0 or self.held_at is not None:
            return
        late = self.owing()
        if late:
            self.resend_first()
        if late and time.monotonic() - self.frame_wall < self.command_timeout:
            return
        if late:  # a live process that does not answer: hung; not waited for until it answers
            self.unresponsive.update(late)
            msg = f"t = {self.k * self.scenario.dt:.2f} s: no command from {[self.dogs[k] for k in late]}"
            self.fault_log.append(f"{msg} after {self.command_timeout:g} s; not waited for until they answer")
            self.get_logger().warning(self.fault_log[-1])
        self.step(self.command_matrix(lambda e: e[0] == self.frame_key))

    def realtime_tick(self) -> None:
        """One mocap period of wall time: the world advances by it with the latest commands held;
        every ``sub``-th frame is a control instant."""
        if self.finished:
            return
        now = time.monotonic()
        command = self.command_matrix(lambda e: now - e[2] <= self.command_timeout, count=self.j == 0)
        if not self.advance(self.scenario.dt / self.sub, command):
            return
        self.j = (self.j + 1) % self.sub
        if self.j == 0:
            self.publish_frame()
        else:
            self.send_poses((self.k + self.j / self.sub) * self.scenario.dt)

    def step(self, command: np.ndarray) -> None:
        """Lockstep: the control period with these commands held, the mocap frames in between
        published as they come (nobody answers them), then the next control frame."""
        h = self.scenario.dt / self.sub
        for j in range(1, self.sub + 1):
            if not self.advance(h, command):
                return
            if j < self.sub:
                self.send_poses((self.k + j / self.sub) * self.scenario.dt)
        self.publish_frame()

    def advance(self, h: float, command: np.ndarray) -> bool:
        try:
            self.world.advance(h, command)
        except IntegrationError as e:
            self.get_logger().error(f"integrator stopped: {e}")
            self.finish("integration_failed")
            return False
        return True

    # -- kills and restarts on time -------------------------------------------------------
    def hold_for_kills(self, t: float) -> bool:
        """Lockstep: before the frame of time t, the kills and restarts due by then. The frame is
        held (True) until the launcher has confirmed them (hold.done) and DDS has reported the
        killed processes gone and the restarted ones back, so that they take effect at this frame
        for everyone."""
        due = [name for name, t0 in self.kills if t0 <= t + 1e-9]
        due += ["+" + name for name, t0 in self.restarts if t0 <= t + 1e-9]
        if not due or self.clock_mode != "lockstep" or not self.out_dir:
            return False
        if self.held_at is None:
            self.held_at = t
            self.hold_since = time.monotonic()
            self.hold_confirmed: float | None = None
            self.back_since: float | None = None
            write_atomic(Path(self.out_dir, "hold"), f"{t:.6f} {','.join(due)}\n")
            self._hold_timer = self.create_timer(0.02, self.check_hold)
        return True

    def _held_dogs(self, names: list[str]) -> dict[int, dict[int, bool]]:
        """The dogs of these process names, each with the liveliness table that tells of it."""
        out = {}
        for n in names:
            dog, kind = n.rsplit("_", 1)
            if dog in self.dogs:
                out[self.dogs.index(dog)] = self.controller_alive if kind == "controller" else self.command_alive
        return out

    def check_hold(self) -> None:
        t = self.held_at
        if t is None:
            return
        now = time.monotonic()
        due = [name for name, t0 in self.kills if t0 <= t + 1e-9]
        back = [name for name, t0 in self.restarts if t0 <= t + 1e-9]
        done = Path(self.out_dir, "hold.done")
        if self.hold_confirmed is None:
            if done.exists() and done.read_text().split()[:1] == [f"{t:.6f}"]:
                self.hold_confirmed = now
            elif now - self.hold_since < HOLD_TIMEOUT:
                return
            else:
                self.fault_log.append(f"t = {t:.2f} s: the launcher did not confirm the faults {due + back}")
                self.hold_confirmed = now - HOLD_TIMEOUT  # go on at once
        killed = self._held_dogs(due)
        self.killed.update(killed)
        gone = all(not table.get(k, True) for k, table in killed.items())
        if not gone and now - self.hold_confirmed < 3.0:
            return  # the other dogs learn of it the same way, from DDS: give it the lease
        returning = self._held_dogs(back)
        if returning and self.back_since is None:
            if not all(table.get(k, False) for k, table in returning.items()):
                if now - self.hold_confirmed < REJOIN_TIMEOUT:
                    return
                self.fault_log.append(f"t = {t:.2f} s: {', '.join(back)} not back after {REJOIN_TIMEOUT:g} s")
            self.back_since = now
        if returning and now - self.back_since < REJOIN_SETTLE:
            return  # the other dogs hear of it from DDS as this node did: give them the time to
        for k in returning:
            self.killed.discard(k)
            self.unresponsive.discard(k)
        self._hold_timer.cancel()
        self.kills = [(n, t0) for n, t0 in self.kills if t0 > t + 1e-9]
        self.restarts = [(n, t0) for n, t0 in self.restarts if t0 > t + 1e-9]
        if due:
            self.fault_log.append(f"t = {t:.2f} s: frame held until {', '.join(due)} was killed")
        if back:
            self.fault_log.append(f"t = {t:.2f} s: frame held until {', '.join(back)} was back")
        self.held_at = self.hold_confirmed = None
        self.publish_frame()

    def publish_frame(self) -> None:
        """The next control frame (the one the dogs answer)."""
        if self.hold_for_kills((self.k + 1) * self.scenario.dt):
            return
        self.k += 1
        t = self.k * self.scenario.dt
        self.send_poses(t)
        self.frame_key = time_key(t)
        self.frame_wall = time.monotonic()
        if self.k >= self.scenario.steps:
            self.finish("completed")

    def send_poses(self, t: float) -> None:
        """Every body's pose at time t, as a mocap driver publishes a frame."""
        st = self.world.seen(t)  # with world.latency, the bodies at the frame's capture time
        x = np.vstack([st.x_S, st.x_D])
        yaw = self.world.yaws(st)
        key = time_key(t)
        if any(self.noise):  # the same noise for the same frame as the in-process engine (mocap_noise)
            dx, dyaw = mocap_noise(self.noise_seed, key, len(x), *self.noise)
            x, yaw = x + dx, yaw + dyaw
        self.pose_faults.distort(t, x, yaw)
        msgs = []
        seen = []  # the bodies of this frame
        # world.dropout: the bodies the mocap lost in this frame (the same as in-process, mocap_dropout)
        present = mocap_dropout(self.noise_seed, key, len(x), self.scenario.world.dropout)
        for j, body in enumerate(self.sheep + self.dogs):
            if not present[j]:
                continue
            if self.pose_faults.hidden(body, t):
                continue
            if self.pose_faults.garbage(body, t):
                x[j] = np.nan
            # serialized here: a PoseStamped's Python-to-C conversion was a third of this node's time
            msgs.append((body, serialize_pose(key, WORLD_FRAME, float(x[j, 0]), float(x[j, 1]), float(yaw[j]))))
            seen.append(j)
        names = self.sheep + self.dogs
        frame = (
            serialize_frame(key, WORLD_FRAME, [names[j] for j in seen], x[seen], yaw[seen])
            if self.frame_pub is not None
            else None
        )

        counted = False

        dogs = set(self.dogs)

        def send() -> None:
            nonlocal counted
            # The dogs' poses first: each bridge then holds its robot's pose when its dog's
            # setpoint comes (it takes the pose then, without a wake-up for it).
            for body, m in msgs:
                if body in dogs:
                    self.pubs[body].publish(m)
            if frame is not None:
                self.frame_pub.publish(frame)
            for body, m in msgs:
                if body not in dogs:
                    self.pubs[body].publish(m)
            self.sent_wall = time.monotonic()
            if t > 0:  # frame 0 waits for the whole graph: not a latency
                self.sent_at.setdefault(key, self.sent_wall)
            if len(self.sent_at) > SENT_KEPT:
                del self.sent_at[next(iter(self.sent_at))]
            if seen and not counted:
                counted = True
                self.mocap_frames += 1

        self.resend = send
        if self.latency > 0:
            timer = None

            def delayed() -> None:
                send()
                timer.cancel()

            timer = self.create_timer(self.latency, delayed)
        else:
            send()
        self.write_progress(t)

    # -- end --------------------------------------------------------------------------------
    def write_progress(self, t: float, force: bool = False) -> None:
        if not self.out_dir:
            return
        now = time.monotonic()
        if force or now - self._progress_at > 0.2:
            self._progress_at = now
            write_atomic(Path(self.out_dir, "progress"), f"{t:.4f} {self.scenario.duration:.4f}\n")

    def finish(self, how: str) -> None:
        self.finished = True
        self.ended = how
        self.write_summary()
        self.get_logger().info(f"{how} at frame {self.k} (t = {self.k * self.scenario.dt:.2f} s)")
        # Give the last frame time to reach every subscriber before the process exits; the
        # launcher, which knows when the recorder has it all, stops the process sooner.
        self._finished_wall = time.monotonic()
        self._exit_timer = self.create_timer(0.05, self._exit_when_acked)

    def _exit_when_acked(self) -> None:
        """Leave 0.5 s after the last frame, once the whole frames' reliable readers have
        acknowledged every one (or FRAME_ACK_WAIT after it, with a warning). Polled, not waited
        on: a reader acknowledges at the writer's next heartbeat (seconds apart), and a blocking
        wait would not see the launcher's SIGINT until then."""
        waited = time.monotonic() - self._finished_wall
        if waited < 0.5:
            return
        acked = self.frame_pub is None or self.frame_pub.wait_for_all_acked(Duration(seconds=0))
        if not acked and waited < FRAME_ACK_WAIT:
            return
        if not acked:
            self.get_logger().warning(
                f"a reader of {self.frame_pub.topic_name} had not acknowledged every frame {FRAME_ACK_WAIT:g} s "
                "after the last one"
            )
        raise SystemExit(0)

    def write_summary(self) -> None:
        if not self.out_dir:
            return
        self.write_progress(self.k * self.scenario.dt, force=True)
        data = {
            "ended": self.ended,
            "frames": self.k + 1,
            "mocap_frames": self.mocap_frames,
            "sim_time": self.k * self.scenario.dt,
            "min_zone_clearance_continuous": float(self.world.min_clearance),
            "integrator_substeps": int(self.world.substeps),
            "missing_commands": int(self.missing_commands),
            # the frame each dog's last command answered (s): the launcher waits, at the end, until
            # the monitor has recorded those dogs' statuses of it
            "last_answers": {self.dogs[k]: round(key * 1e-9, 6) for k, (key, _, _) in self.commands.items()},
            "answers": {self.dogs[k]: n for k, n in self.answers.items()},  # lockstep only
            "answer_latency_ms": latency_figures(self.answer_latency),
            "faults_seen": self.fault_log,
            "clock": self.clock_mode,
            "discovery_s": self.discovery_s,
            "first_frame_unix": self.first_frame_unix,
        }
        write_atomic(
            Path(self.out_dir, "sim_summary.json"),
            json.dumps(
                {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in data.items()}, indent=2
            )
            + "\n",
        )

    def close(self) -> None:
        if not self.finished:
            self.ended = "interrupted"
            self.write_summary()


def main() -> None:
    run_node(SheepSim)


if __name__ == "__main__":
    main()
