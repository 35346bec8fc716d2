"""monitor: breach check, metrics, markers and recording of a run.

Subscribes to every topic of docs/INTERFACES.md, records them to DIR/run.mcap (raw CDR, as
rosbag2 would), checks every mocap frame for breaches, writes DIR/trajectory.csv as frames
come (flushed per frame), publishes /herding/markers, and on shutdown writes
DIR/summary.json and the plots.
"""

from __future__ import annotations

import csv
import struct
import time
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point, PoseStamped, TwistStamped
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import Marker, MarkerArray

from herding_control.barrier import hdef
from herding_control.ros_common import (
    DUAL_TOPIC,
    LATCHED_QOS,
    MARKERS_TOPIC,
    QUIET_SUB,
    STATUS_TOPIC,
    WORLD_FRAME,
    FrameAssembler,
    HerdingNode,
    MocapPose,
    ParameterError,
    cmd_vel_topic,
    common_parameters,
    declare,
    parse_pose,
    pose_topic,
    run_node,
    setpoint_topic,
    stamp_key,
    stamp_to_sec,
    wheel_topic,
)
from herding_msgs.msg import DogStatus, DualMultipliers, WheelSpeeds
from herding_sim.bag import BagWriter
from herding_sim.outputs import animate_run, plot_run, plot_snapshots, write_summary
from herding_sim.summary import CommandRecord, summarize

# Deep queues: the monitor must not lose a frame even when it is briefly slower than the dogs.
RECORD_BE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
RECORD_RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.RELIABLE)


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


class Monitor(HerdingNode):
    def __init__(self) -> None:
        super().__init__("monitor")
        common = common_parameters(self, need_name=False)
        s = self.scenario = common.scenario
        out = declare(self, "out_dir", "", "Folder for run.mcap, trajectory.csv, summary.json and plots.")
        if not out:
            raise ParameterError("parameter 'out_dir': required")
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.record = declare(self, "record", True, "Record every topic to run.mcap.")
        self.animate = declare(self, "animate", False, "Also write run.gif at the end.")
        self.marker_period = declare(
            self, "marker_period", 0.1, "Wall seconds between marker updates.", lo=0.0, hi=60.0
        )
        self.sheep = [b.name for b in s.sheep]
        self.dogs = [b.name for b in s.dogs]
        self.frames = FrameAssembler(self.sheep + self.dogs, common.frame_sync)
        self.zones = s.zones
        self.bag = BagWriter(self.out / "run.mcap") if self.record else None
        self._csv_fh = (self.out / "trajectory.csv").open("w", newline="")
        self._csv = csv.writer(self._csv_fh)
        self._csv.writerow(["t", "body", "x", "y", "yaw"])
        self._csv_fh.flush()
        self.t: list[float] = []
        self.keys: list[int] = []
        self.yaws: list[np.ndarray] = []
        self.x: list[np.ndarray] = []
        self.h: list[np.ndarray] = []
        self.speeds: dict[int, np.ndarray] = {}
        self.commands: list[CommandRecord] = []  # one per dog status: the summary's input
        self.stale_frames = 0  # frames completed without some body's pose (faults)
        self.fault_events: list[dict] = []
        self.first_wall: float | None = None
        self.last_wall = 0.0
        self._markers_at = 0.0
        self.marker_pub = self.create_publisher(MarkerArray, MARKERS_TOPIC, LATCHED_QOS)
        self.closed = False

        def sub(msg_type, topic: str, qos, handler=None, parse=None, **kw) -> None:
            type_name = f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"
            read = parse or (lambda raw: deserialize_message(raw, msg_type))
            self.create_subscription(
                msg_type,
                topic,
                lambda raw: self.on_raw(topic, type_name, msg_type, raw, handler, read),
                qos,
                raw=True,
                **kw,
            )

        for b in self.sheep + self.dogs:
            topic = pose_topic(common.mocap_prefix, b)
            sub(PoseStamped, topic, RECORD_BE, lambda m, b=b: self.on_pose(b, m), parse_pose, event_callbacks=QUIET_SUB)
        for d in self.dogs:
            sub(TwistStamped, setpoint_topic(d), RECORD_RELIABLE)
            sub(TwistStamped, cmd_vel_topic(d), RECORD_RELIABLE)
            sub(WheelSpeeds, wheel_topic(d), RECORD_RELIABLE)
        sub(DogStatus, STATUS_TOPIC, RECORD_RELIABLE, self.on_status)
        if s.controller == "dual_subgradient":
            sub(DualMultipliers, DUAL_TOPIC, RECORD_RELIABLE)
        self.publish_markers(static_only=True)
        self.create_timer(0.05, self.flush_partial_frame)

    def on_raw(self, topic, type_name, msg_type, raw: bytes, handler, read) -> None:
        now = time.time_ns()
        if self.bag is not None:
            self.bag.write(topic, type_name, raw, now, header_stamp_ns(raw, msg_type, now))
        if handler is not None:
            handler(read(raw))

    # -- frames ---------------------------------------------------------------------------
    def on_pose(self, body: str, msg: MocapPose | None) -> None:
        frame = self.frames.add(body, msg)
        if frame is not None:
            self.on_frame(frame)

    def flush_partial_frame(self) -> None:
        frame = self.frames.flush_partial(0.3)
        if frame is not None:
            self.stale_frames += 1
            self.on_frame(frame)

    def on_frame(self, frame) -> None:
        now = time.monotonic()
        if self.first_wall is None:
            self.first_wall = now
        self.last_wall = now
        m = len(self.sheep)
        self.h.append(hdef(frame.x[:m], self.zones, self.scenario.r))
        self.t.append(frame.t)
        self.keys.append(frame.key)
        self.x.append(frame.x)
        self.yaws.append(frame.yaw)
        yaw = frame.yaw
        for j, name in enumerate(self.frames.names):
            if name in frame.stale:
                continue  # no pose of this body in this frame: no row (the frame's others are written)
            self._csv.writerow(
                [f"{frame.t:.4f}", name, f"{frame.x[j, 0]:.6f}", f"{frame.x[j, 1]:.6f}", f"{yaw[j]:.6f}"]
            )
        self._csv_fh.flush()
        if now - self._markers_at >= self.marker_period:
            self._markers_at = now
            self.publish_markers()

    def on_status(self, msg: DogStatus) -> None:
        if msg.dog not in self.dogs:
            return
        key = stamp_key(msg.header.stamp)
        k = self.dogs.index(msg.dog)
        for e in msg.events:
            self.fault_events.append({"t": round(stamp_to_sec(msg.header.stamp), 4), "dog": msg.dog, "event": e})
        met = None if msg.barrier_met == DogStatus.BARRIER_UNKNOWN else msg.barrier_met == DogStatus.BARRIER_MET
        self.commands.append(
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
            )
        )
        speeds = self.speeds.setdefault(key, np.zeros(len(self.dogs)))
        speeds[k] = msg.commanded_speed

    # -- markers --------------------------------------------------------------------------
    def publish_markers(self, static_only: bool = False) -> None:
        s = self.scenario
        arr = MarkerArray()
        stamp = self.get_clock().now().to_msg()

        def marker(ns: str, mid: int, mtype: int, rgba, scale) -> Marker:
            mk = Marker()
            mk.header.frame_id = WORLD_FRAME
            mk.header.stamp = stamp
            mk.ns, mk.id, mk.type, mk.action = ns, mid, mtype, Marker.ADD
            mk.color.r, mk.color.g, mk.color.b, mk.color.a = rgba
            mk.scale.x, mk.scale.y, mk.scale.z = scale
            mk.pose.orientation.w = 1.0
            mk.lifetime = Duration()
            return mk

        for z, (c, R) in enumerate(zip(s.zone_centers, s.zone_radii, strict=True)):
            mk = marker("zones", z, Marker.CYLINDER, (0.2, 0.7, 0.3, 0.4), (2 * R, 2 * R, 0.01))
            mk.pose.position.x, mk.pose.position.y = c
            arr.markers.append(mk)
        g = marker("goal", 0, Marker.SPHERE, (0.55, 0.0, 0.0, 0.9), (0.12, 0.12, 0.12))
        g.pose.position.x, g.pose.position.y = s.goal
        arr.markers.append(g)
        if not static_only and self.x:
            m = len(self.sheep)
            x = self.x[-1]
            trail = np.array(self.x[-400:])[::-4][::-1]  # the last 400 frames, every 4th (building Points is slow)
            for j, name in enumerate(self.frames.names):
                rgba = (0.85, 0.2, 0.2, 1.0) if j < m else (0.15, 0.4, 0.85, 1.0)
                a = marker("agents", j, Marker.SPHERE, rgba, (0.1, 0.1, 0.05))
                a.pose.position.x, a.pose.position.y = float(x[j, 0]), float(x[j, 1])
                a.text = name
                arr.markers.append(a)
                tr = marker("trails", j, Marker.LINE_STRIP, (*rgba[:3], 0.6), (0.015, 0.0, 0.0))
                tr.points = [Point(x=float(p[0]), y=float(p[1]), z=0.0) for p in trail[:, j]]
                arr.markers.append(tr)
        self.marker_pub.publish(arr)

    # -- end ------------------------------------------------------------------------------
    def summary(self) -> dict:
        s = self.scenario
        m = len(self.sheep)
        x = np.array(self.x).reshape(len(self.t), len(self.frames.names), 2)
        sim_time = self.t[-1] if self.t else 0.0
        completed = bool(self.t) and sim_time >= s.duration - 0.5 * s.dt
        return summarize(
            s,
            "ros",
            self.t,
            x[:, :m],
            x[:, m:],
            self.commands,
            "completed" if completed else self.ended_by,
            (self.last_wall - self.first_wall) if self.first_wall is not None else 0.0,
            fault_events=self.fault_events,
            frames_with_missing_poses=self.stale_frames,
            dropped_poses={"nonfinite": self.frames.dropped_nonfinite, "out_of_order": self.frames.dropped_old},
            bag_messages=self.bag.count if self.bag is not None else 0,
        ).to_dict()

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.bag is not None:
            self.bag.close()
        self._csv_fh.close()
        summary = self.summary()
        outputs = ["summary.json", "trajectory.csv"] + (["run.mcap"] if self.bag is not None else [])
        if len(self.t) > 1:
            m = len(self.sheep)
            x = np.array(self.x)
            # commanded speeds in answer to frames 0 .. K-1, NaN where no status was heard
            nan = np.full(len(self.dogs), np.nan)
            speeds = np.array([self.speeds.get(k, nan) for k in self.keys[:-1]])
            try:
                plots = plot_run(
                    self.out,
                    self.scenario,
                    self.t,
                    x[:, :m],
                    x[:, m:],
                    self.h,
                    speeds,
                    "  (BREACHED)" if summary["breached"] else "",
                )
                yaw = np.array(self.yaws)[:, m:] if self.yaws else None
                plots.append(plot_snapshots(self.out, self.scenario, self.t, x[:, :m], x[:, m:], yaw))
                if self.animate:
                    plots.append(animate_run(self.out, self.scenario, self.t, x[:, :m], x[:, m:]))
                outputs += [p.name for p in plots]
            except Exception as e:  # a plot must never cost the recorded data
                summary["plot_error"] = str(e)
        summary["outputs"] = outputs
        write_summary(self.out / "summary.json", summary)


def main() -> None:
    run_node(Monitor)


if __name__ == "__main__":
    main()
