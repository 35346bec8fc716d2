"""monitor: breach check, metrics, markers and recording of a run.

Subscribes to every topic of docs/INTERFACES.md, records them to DIR/run.mcap (raw CDR, as
rosbag2 would), checks every mocap frame for breaches, writes DIR/trajectory.csv as frames
come (flushed per frame), publishes (and records) the scene on /herding/markers, and on
shutdown writes DIR/summary.json and the plots. With ``live_port`` it also serves what it
records over the Foxglove WebSocket protocol (live.py).
"""

from __future__ import annotations

import json
import struct
import time
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import MarkerArray

from herding_core.barrier import hdef
from herding_core.registry import distributed
from herding_core.summary import BreachLog, CommandRecord, summarize
from herding_msgs.msg import DogStatus, DualMultipliers, NamedPoseArray, WheelSpeeds
from herding_ros.cdr import (
    MocapPose,
    PlanarTwist,
    StatusFields,
    header_and_name,
    parse_pose,
    parse_status,
    parse_twist,
    read_frame,
)
from herding_ros.node_runtime import HerdingNode, run_node
from herding_ros.params import ParameterError, common_parameters, declare_table
from herding_ros.qos import LATCHED_QOS, QUIET_SUB, RECORD_ALL, RECORD_BE, RECORD_RELIABLE, RECORD_ROUNDS_BE
from herding_ros.topics import (
    DUAL_TOPIC,
    MARKERS_TOPIC,
    STATUS_TOPIC,
    WORLD_FRAME,
    cmd_vel_topic,
    nominal_topic,
    pose_topic,
    setpoint_topic,
    wheel_topic,
)
from herding_ros.writers import WriterWatch
from herding_sim.bag import BagWriter
from herding_sim.live import LAYOUT_TOPICS, LiveView, LiveViewError
from herding_sim.markers import serialize_marker_array
from herding_sim.outputs import (
    TrajectoryCsv,
    animate_run,
    herd_truth,
    plot_herd,
    plot_run,
    plot_snapshots,
    write_atomic,
    write_herd,
    write_summary,
)
from herding_sim.runlog import RunLog
from herding_sim.scene import body_marks, static_marks
from herding_sim.sim_params import MONITOR

MARKERS_TYPE = "visualization_msgs/msg/MarkerArray"
RECORDED_PERIOD = 0.1  # s: partial frames are completed, and DIR/recorded written, this often
WRITERS_PERIOD = 1.0  # s between looks at who writes the setpoints and the mocap (writers.py)


def header_stamp_ns(raw: bytes, msg_type, default: int) -> int:
    """header.stamp of a serialized message that starts with a std_msgs/Header, in ns.

    Every recorded type does; in little-endian CDR the stamp's sec and nanosec are the first
    two fields after the 4-byte encapsulation header, so no deserialization is needed.
    """
    if raw[:2] == b"\x00\x01" and len(raw) >= 12:  # CDR_LE
        sec, nanosec = struct.unpack_from("<iI", raw, 4)
        return sec * 1_000_000_000 + nanosec
    header = getattr(deserialize_message(raw, msg_type), "header", None)
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec if header is not None else default


MARKER_SHARE = 5.0  # the scene is rebuilt at most every MARKER_SHARE times its own CPU cost


class Monitor(HerdingNode):
    # It only records: what arrives within 5 ms is taken in one wake-up (a frame's messages came
    # in several wake-ups, each with a cost of its own: docs/PERFORMANCE.md), and each message is
    # logged at its reception time (the message info), not when it is taken.
    min_wake_interval = 0.005

    def __init__(self) -> None:
        super().__init__("monitor")
        common = common_parameters(self, need_name=False)
        s = self.scenario = common.scenario
        p = declare_table(self, MONITOR, s)
        if not p["out_dir"]:
            raise ParameterError("parameter 'out_dir': required")
        self.out = Path(p["out_dir"])
        self.out.mkdir(parents=True, exist_ok=True)
        self.record, self.plots, self.animate = p["record"], p["plots"], p["animate"]
        self.marker_period, live_port, live_host = p["marker_period"], p["live_port"], p["live_host"]
        self.live_all, self.record_nominal = p["live_all_topics"], p["record_nominal"]
        self.wait_for_writers = p["wait_for_writers"]
        self.live: LiveView | None = None
        live_channels = [(MARKERS_TOPIC, MARKERS_TYPE)]  # what the live view will serve: (topic, type)
        self.sheep = [b.name for b in s.sheep]
        self.dogs = [b.name for b in s.dogs]
        # a recorder keeps the partial frames a newer one overtook (world.dropout, a lost marker)
        self.frames = common.frame_assembler(keep_overtaken=True)
        self.zones = s.zones
        self.bag = BagWriter(self.out / "run.mcap") if self.record else None
        self.trajectory = TrajectoryCsv(self.out / "trajectory.csv")
        self.trajectory.flush()
        # the frames and commands, on disk as they come (the summary's and the figures' input)
        h_size = len(self.sheep) * len(s.zone_radii)
        self.log = RunLog(self.out / ".runlog", len(self.frames.names), h_size)
        self.breach_log = BreachLog(s)  # who got in, when: drawn in the scene (summary.json has the same)
        self.inside = np.zeros(len(self.sheep), dtype=bool)  # which sheep the last frame shows inside a zone
        self.scene_key: int | None = None  # the frame of the last scene drawn
        self.stale_frames = 0  # frames completed without some body's pose (faults)
        self.fault_events: list[dict] = []
        self.first_wall: float | None = None
        self.last_wall = 0.0
        self._markers_at = 0.0
        self._markers_cost = 0.0  # CPU seconds the last scene took
        self.scenes = 0  # scenes built from frames
        self.assigned: dict[str, list[str]] = {}  # dog -> the sheep it holds (its last status)
        self.velocity: dict[str, tuple[float, float]] = {}  # dog -> its last setpoint (world frame)
        self._live_status_at: dict[str, int] = {}  # dog -> when its status last went to the live view (ns)
        self.status_t: dict[str, float] = {}  # dog -> the frame (s) of its newest status
        self.status_n: dict[str, int] = {}  # dog -> statuses taken in
        self.herd: dict[int, tuple[list[float], list[float]]] = {}  # frame key -> the learnt herd and its std
        self._recorded = ""
        self.marker_pub = self.create_publisher(MarkerArray, MARKERS_TOPIC, LATCHED_QOS)
        self.closed = False

        # The pose readers are made last (``_read_poses``): with ``wait_for_writers``, once every
        # other reader has matched its writers, since the simulator sends frame 0 only once its
        # pose writers have matched the monitor.
        self._pose_subs: list[tuple] = []
        self._gated: list[tuple[object, int]] = []  # (reader, the writers it must match)
        self._made_at = time.monotonic()

        def sub(msg_type, topic: str, qos, handler=None, parse=None, writers: int = 0, **kw) -> None:
            type_name = f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"
            if topic != DUAL_TOPIC and (self.live_all or topic in LAYOUT_TOPICS):
                live_channels.append((topic, type_name))
            read = parse or (lambda raw: deserialize_message(raw, msg_type))

            def on_message(raw, info):  # with the message info: the reception time
                self.on_raw(topic, type_name, msg_type, raw, handler, read, info.get("received_timestamp"))

            args = (msg_type, topic, on_message, qos)
            if not writers:
                self._pose_subs.append((args, kw))
                return
            self._gated.append((self.create_subscription(*args, raw=True, **kw), writers))

        # With frame_topic (the simulator's whole frames), frames are read from there, reliably:
        # a monitor that falls behind still gets every one. The per-body topics are recorded
        # either way; without frame_topic (a mocap driver's topics) they are the frames.
        whole = bool(common.frame_topic)
        for b in self.sheep + self.dogs:
            topic = pose_topic(common.mocap_prefix, b)
            on_pose = None if whole else (lambda m, b=b: self.on_pose(b, m))
            sub(PoseStamped, topic, RECORD_BE, on_pose, parse_pose, event_callbacks=QUIET_SUB)
        if whole:
            sub(NamedPoseArray, common.frame_topic, RECORD_RELIABLE, self.on_whole_frame, read_frame)
        n = len(self.dogs)
        for d in self.dogs:
            on_setpoint = lambda m, d=d: self.on_setpoint(d, m)  # noqa: E731
            sub(TwistStamped, setpoint_topic(d), RECORD_RELIABLE, on_setpoint, parse_twist, writers=1)
            sub(TwistStamped, cmd_vel_topic(d), RECORD_RELIABLE, writers=1)
            sub(WheelSpeeds, wheel_topic(d), RECORD_RELIABLE, writers=1)
            if self.record_nominal:
                sub(TwistStamped, nominal_topic(d), RECORD_RELIABLE, writers=1)
        sub(DogStatus, STATUS_TOPIC, RECORD_ALL, self.on_status, parse_status, writers=n)
        if distributed(s.controller):
            qos = RECORD_RELIABLE if s.dual.reliability == "reliable" else RECORD_ROUNDS_BE
            sub(DualMultipliers, DUAL_TOPIC, qos, writers=n)
        if live_port:  # once its channels are known: they exist before any client can connect
            try:
                self.live = LiveView(live_port, live_host, channels=live_channels)
                self.get_logger().info(f"live view: connect Foxglove to ws://{live_host}:{self.live.port}")
            except LiveViewError as e:  # the run goes on without it
                self.get_logger().error(f"live view off: {e}")
        self.publish_markers(static_only=True)
        self.create_timer(RECORDED_PERIOD, self.flush_partial_frame)
        # writers that do not belong: on a dog's setpoint, a second on a pose topic or the frames
        single = [pose_topic(common.mocap_prefix, b) for b in self.sheep + self.dogs]
        self.writers = WriterWatch(self, self.dogs, single + ([common.frame_topic] if whole else []))
        self.create_timer(WRITERS_PERIOD, self.check_writers)
        self._gate = self.create_timer(0.05, self._read_poses) if self.wait_for_writers > 0 else None
        if self._gate is None:
            self._read_poses()

    def _read_poses(self) -> None:
        """Make the pose readers: at once, or once every other reader has matched its writers
        (``wait_for_writers``: at most that long, then with a warning naming what is missing)."""
        short = [r.topic_name for r, n in self._gated if r.get_publisher_count() < n]
        waited = time.monotonic() - self._made_at
        if short and waited < self.wait_for_writers:
            return
        if self._gate is not None:
            self.destroy_timer(self._gate)  # else it would be in every wait from now on
            self._gate = None
            if short:
                self.get_logger().warning(
                    f"reading poses without every writer after {waited:.1f} s: {', '.join(short[:5])}"
                    " (what they sent before they matched is not recorded)"
                )
        for args, kw in self._pose_subs:
            self.create_subscription(*args, raw=True, **kw)
        self._pose_subs = []

    def on_raw(self, topic, type_name, msg_type, raw: bytes, handler, read, received: int | None = None) -> None:
        """Record one message, logged at ``received`` (ns, the reception time DDS gives; the
        clock now when unknown), serve it live, and hand it, read, to ``handler``."""
        now = received or time.time_ns()
        if self.bag is not None:
            self.bag.write(topic, type_name, raw, now, header_stamp_ns(raw, msg_type, now))
        if self.live is not None and topic != DUAL_TOPIC and (self.live_all or topic in LAYOUT_TOPICS):
            self.serve_live(topic, type_name, msg_type, raw, now)
        if handler is not None:
            handler(read(raw))

    def serve_live(self, topic: str, type_name: str, msg_type, raw: bytes, now: int) -> None:
        """Forward one recorded message to the live view; a dog's status at most every
        ``marker_period`` / 2 of wall time (a lockstep run makes them faster than anyone reads
        a plot; run.mcap has them all)."""
        assert self.live is not None
        if topic == STATUS_TOPIC:
            head = header_and_name(raw)
            dog = head[1] if head else ""
            if now - self._live_status_at.get(dog, 0) < self.marker_period * 0.5e9:
                return
            self._live_status_at[dog] = now
        self.live.send(topic, type_name, raw, header_stamp_ns(raw, msg_type, now))

    def on_setpoint(self, dog: str, msg: PlanarTwist | None) -> None:
        if msg is not None:
            self.velocity[dog] = (msg.vx, msg.vy)

    # -- frames ---------------------------------------------------------------------------
    def on_pose(self, body: str, msg: MocapPose | None) -> None:
        frame = self.frames.add(body, msg)
        if frame is not None:
            self.take_overtaken()
            self.on_frame(frame)

    def on_whole_frame(self, whole) -> None:
        if whole is None:
            self.get_logger().warning("dropped a malformed whole frame", throttle_duration_sec=1.0)
            return
        for frame in self.frames.add_frame(whole):
            self.take_overtaken()
            self.on_frame(frame)

    def take_overtaken(self) -> None:
        """The partial frames a newer frame overtook before their wait was over: recorded first, each
        with the poses it had (a body it lacked: no row, its last position for the breach check)."""
        for frame in self.frames.take_overtaken(self.log.recent[-1][2] if self.log.recent else None):
            self.stale_frames += 1
            self.on_frame(frame)

    def flush_partial_frame(self) -> None:
        frame = self.frames.flush_partial(0.3)
        if frame is not None:
            self.take_overtaken()
            self.stale_frames += 1
            self.on_frame(frame)
        if time.monotonic() - self.last_wall >= RECORDED_PERIOD:
            self.write_recorded()

    def write_recorded(self) -> None:
        """DIR/recorded: the newest frame and each dog's newest status this monitor has taken in
        (JSON, replaced whole), for the launcher to wait on at the end of a run: written once
        frames have stopped for RECORDED_PERIOD (while they flow nobody reads it, and a write costs
        CPU)."""
        text = json.dumps({"frame": self.log.last_t, "status": self.status_t, "statuses": self.status_n})
        if text != self._recorded:
            self._recorded = text
            write_atomic(self.out / "recorded", text)

    def on_frame(self, frame) -> None:
        for key, body, jump in self.frames.take_glitches():
            self.fault_events.append(
                {
                    "t": round(key * 1e-9, 4),
                    "body": body,
                    "event": f"glitch: a pose {jump:.2f} m from its last, dropped",
                }
            )
        now = time.monotonic()
        if self.first_wall is None:
            self.first_wall = now
            self.check_writers()  # the graph is whole at frame 0 (the simulator waited for it)
        self.last_wall = now
        m = len(self.sheep)
        self.log.add_frame(frame.t, frame.key, frame.x, frame.yaw, hdef(frame.x[:m], self.zones, self.scenario.r))
        before = len(self.breach_log)
        self.inside = self.breach_log.add(frame.t, frame.x[:m])
        if len(self.breach_log) > before:  # a sheep seen inside a zone for the first time: say so now
            for e in self.breach_log.entries()[before:]:
                self.get_logger().warning(f"breach: {e['sheep']} is inside zone {e['zone']} at t = {e['t_in']:.2f} s")
        self.trajectory.frame(frame.t, self.frames.names, frame.x, frame.yaw, absent=frame.stale)
        self.trajectory.flush()
        # Every marker_period of wall time, and never more than a fifth of the monitor's time:
        # a scene of hundreds of markers (50 v 50) takes tens of ms to build and serialize.
        if now - self._markers_at >= max(self.marker_period, MARKER_SHARE * self._markers_cost):
            self._markers_at = now
            self.scenes += 1
            t0 = time.thread_time()  # this thread's CPU: not DDS's or the live view's threads meanwhile
            self.publish_markers()
            self._markers_cost = time.thread_time() - t0

    def check_writers(self) -> None:
        """Name each writer that does not belong (``WriterWatch``) once, as a fault event."""
        for topic, event in self.writers.check():
            self.get_logger().warning(event)
            t = self.log.last_t
            self.fault_events.append({"t": round(t, 4) if t is not None else 0.0, "topic": topic, "event": event})

    def on_status(self, msg: StatusFields | None) -> None:
        if msg is None:
            self.get_logger().warning("dropped a malformed status", throttle_duration_sec=1.0)
            return
        if msg.dog not in self.dogs:
            return
        key = msg.key
        k = self.dogs.index(msg.dog)
        for e in msg.events:
            self.fault_events.append({"t": round(key * 1e-9, 4), "dog": msg.dog, "event": e})
        met = None if msg.barrier_met == DogStatus.BARRIER_UNKNOWN else msg.barrier_met == DogStatus.BARRIER_MET
        self.log.add_command(
            CommandRecord(
                step=key,
                dog=k,
                status=msg.qp_status,
                speed_asked=msg.commanded_speed,
                saturated=msg.saturated,
                slack=msg.slack,
                barrier_met=met,
                stopped_stale=msg.stopped_stale,
                solve_time=msg.solve_time,
                iterations=msg.iterations,
                graph_pieces=msg.graph_pieces,
                # a dog with nominal.external names at least its own nominal in one of the two
                own_nominals=len(msg.own_nominals) if msg.external_nominals or msg.own_nominals else None,
            )
        )
        if msg.herd_estimate:  # the learnt herd: every dog's is the same, the first heard is kept
            self.herd.setdefault(key, (msg.herd_estimate, msg.herd_std))
        self.status_t[msg.dog] = max(self.status_t.get(msg.dog, -1.0), round(key * 1e-9, 6))
        self.status_n[msg.dog] = self.status_n.get(msg.dog, 0) + 1
        self.assigned[msg.dog] = list(msg.assigned_sheep)

    # -- markers --------------------------------------------------------------------------
    def publish_markers(self, static_only: bool = False, final: bool = False) -> None:
        """The scene (scene.py) on /herding/markers, also recorded and served live, stamped with the
        frame. ``final``: the last frame's scene, into the bag only (the node is closing: its topic
        may be gone)."""
        s = self.scenario
        key = self.log.last_key if self.log.recent and not static_only else 0
        marks = static_marks(s)
        if not static_only and self.log.recent:
            entries = self.breach_log.entries()
            names = self.frames.names
            marks += body_marks(s, names, self.log.recent, self.inside, self.velocity, self.assigned, entries)
        raw = serialize_marker_array(key, WORLD_FRAME, marks)  # once, for the topic, the bag and the live view
        self.scene_key = key
        if not final:
            self.marker_pub.publish(raw)
        now = time.time_ns()
        if self.bag is not None:
            self.bag.write(MARKERS_TOPIC, MARKERS_TYPE, raw, now, key)
        if self.live is not None and not final:
            self.live.send(MARKERS_TOPIC, MARKERS_TYPE, raw, key)

    # -- end ------------------------------------------------------------------------------
    def summary(self, frames: np.ndarray, commands: list[CommandRecord]) -> dict:
        """The run summary from the whole run (``RunLog.frames``, ``RunLog.commands``)."""
        s = self.scenario
        m = len(self.sheep)
        t = frames["t"].tolist()
        x = frames["x"]
        sim_time = t[-1] if t else 0.0
        completed = bool(t) and sim_time >= s.duration - 0.5 * s.dt
        return summarize(
            s,
            "ros",
            t,
            x[:, :m],
            x[:, m:],
            commands,
            "completed" if completed else self.ended_by,
            (self.last_wall - self.first_wall) if self.first_wall is not None else 0.0,
            fault_events=self.fault_events,
            frames_with_missing_poses=self.stale_frames,
            dropped_poses={
                "nonfinite": self.frames.dropped_nonfinite,
                "out_of_order": self.frames.dropped_old,
                "glitches": dict(self.frames.glitches),
            },
            bag_messages=self.bag.count if self.bag is not None else 0,
        ).to_dict()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.bag is not None:
            if self.log.recent and self.scene_key != self.log.last_key:
                self.publish_markers(final=True)  # the bag's last scene is the run's last frame
            self.bag.close()
        if self.live is not None:
            self.get_logger().info(f"live view: {self.live.sent} messages sent, {self.scenes} scenes built")
            self.live.close()
        self.trajectory.close()
        try:  # a last look at who writes: a short run may have ended between two
            self.check_writers()
        except Exception as e:
            self.get_logger().warning(f"no last look at the writers: {e}")
        frames, commands = self.log.frames(), self.log.commands()
        summary = self.summary(frames, commands)
        outputs = ["summary.json", "trajectory.csv"] + (["run.mcap"] if self.bag is not None else [])
        # the learnt herd after frames 0 .. K-1 (those commanded for), as an in-process run records it
        keys, t, h = frames["key"].tolist(), frames["t"].tolist(), frames["h"]
        acted = set(keys[:-1])
        herd = sorted((key, v) for key, v in self.herd.items() if key in acted)
        if herd:
            t_herd = [key * 1e-9 for key, _ in herd]
            write_herd(self.out / "herd.csv", t_herd, [v for _, (v, _) in herd], [sd for _, (_, sd) in herd])
            outputs.append("herd.csv")
        if len(t) > 1 and self.plots:
            m = len(self.sheep)
            x = frames["x"]
            # commanded speeds in answer to frames 0 .. K-1, NaN where no status was heard
            by_key: dict[int, np.ndarray] = {}
            for c in commands:
                by_key.setdefault(c.step, np.zeros(len(self.dogs)))[c.dog] = c.speed_asked
            nan = np.full(len(self.dogs), np.nan)
            speeds = np.array([by_key.get(k, nan) for k in keys[:-1]])
            try:
                plots = plot_run(
                    self.out,
                    self.scenario,
                    t,
                    x[:, :m],
                    x[:, m:],
                    h.reshape(len(t), m, -1),
                    speeds,
                    "  (BREACHED)" if summary["breached"] else "",
                )
                yaw = frames["yaw"][:, m:]
                plots.append(plot_snapshots(self.out, self.scenario, t, x[:, :m], x[:, m:], yaw))
                if self.animate:
                    plots.append(animate_run(self.out, self.scenario, t, x[:, :m], x[:, m:]))
                if herd:
                    values = [v for _, (v, _) in herd]
                    stds = [sd for _, (_, sd) in herd]
                    plots.append(plot_herd(self.out, self.scenario, t_herd, values, stds, herd_truth(self.scenario)))
                outputs += [p.name for p in plots]
            except Exception as e:  # a plot must never cost the recorded data
                summary["plot_error"] = str(e)
        summary["outputs"] = outputs
        write_summary(self.out / "summary.json", summary)
        self.log.close()  # run.mcap and trajectory.csv hold the run


def main() -> None:
    run_node(Monitor)


if __name__ == "__main__":
    main()
