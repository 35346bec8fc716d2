"""What every herding node shares: QoS, topic names, pose conversion, parameters, lifecycle.

This module imports rclpy; the core modules never do.
"""

from __future__ import annotations

import faulthandler
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy._rclpy_pybind11 import RCLError
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.signals import SignalHandlerOptions

from herding_control.cdr import MocapPose, WholeFrame, parse_pose, pose_is_finite, read_frame
from herding_control.executor import CallbackAccount, LeanExecutor, poll_only
from herding_control.scenario import Scenario, ScenarioError, load_scenario, with_mode

# docs/INTERFACES.md: mocap poses are sensor data (best effort, depth 1); commands reliable, depth 1.
# Best effort asks nothing of a writer: no QoS is incompatible with it, so the pose readers and
# writers go without rclpy's default QoS-event handlers (each costs every executor wake-up: 16
# per dog node, 240 in a process of 10 composed dogs and bridges). The herding nodes' own
# publishers go without them too: a reader with an incompatible QoS still says so itself (its
# own subscription's handler), so only the writer's duplicate of that warning is given up.
QUIET_SUB = SubscriptionEventCallbacks(use_default_callbacks=False)
QUIET_PUB = PublisherEventCallbacks(use_default_callbacks=False)
POSE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=qos_profile_sensor_data.reliability,
    durability=qos_profile_sensor_data.durability,
)
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)
# Whole mocap frames (frame_topic): the simulator's writer is reliable with a deep history. The
# dogs' best-effort readers match it and take the latest frame, as from any mocap; the recorder
# (the monitor, a reliable reader) gets every frame, even seconds after it fell behind, where a
# best-effort reader that falls behind loses what its transport's queue cannot hold.
FRAME_HISTORY = 1000  # frames: 10 s at 100 Hz
FRAME_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=FRAME_HISTORY, reliability=ReliabilityPolicy.RELIABLE)

# Liveliness (DDS, not messages): every dog controller has a writer on /<dog>/alive that is never
# written; DDS asserts its liveliness from its own threads, so a busy Python executor cannot make
# a healthy dog look dead, and a reader learns within the lease that a writer's process (or its
# link) is gone. The commands' publishers (setpoints, cmd_vel) offer the same lease, so that the
# simulator can watch its bridges; any reader with a longer lease (the default: infinite) is
# compatible with them.
LIVENESS_LEASE = 2.0  # s: a controller silent for longer counts as dead (shorter lapsed under start-up load)


def liveliness_qos(lease: float = LIVENESS_LEASE, base: QoSProfile | None = None) -> QoSProfile:
    """``base`` (default: reliable, keep last 1) with automatic liveliness and this lease."""
    base = base or COMMAND_QOS
    return QoSProfile(
        history=base.history,
        depth=base.depth,
        reliability=base.reliability,
        durability=base.durability,
        liveliness=LivelinessPolicy.AUTOMATIC,
        liveliness_lease_duration=Duration(seconds=lease),
    )


COMMAND_PUB_QOS = liveliness_qos()  # what a setpoint or cmd_vel publisher offers
# Dual rounds: every round of every neighbour matters, so keep a deeper reliable queue.
# Transient local: a dog whose reader matches another's writer a moment late (the start of a run)
# still gets the rounds sent before, instead of waiting out a round timeout for them.
DUAL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
# dual.reliability: best_effort. No acknowledgements, no resends by DDS: a round's message costs
# its writer and each reader less (scripts/bench dual_qos); one lost is sent again by the dog
# after round_timeout (DualAgent), so a loss costs time, not agreement. Volatile: a best-effort
# reader gets no history anyway.
DUAL_QOS_BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)


def dual_qos(reliability: str) -> QoSProfile:
    """The QoS of /herding/dual for the scenario's ``dual.reliability``."""
    if reliability == "reliable":
        return DUAL_QOS
    if reliability == "best_effort":
        return DUAL_QOS_BEST_EFFORT
    raise ValueError(f"dual.reliability must be reliable or best_effort, got {reliability!r}")


# Statuses go to the recorder only: a deep history, like the frames', so that a monitor that fell
# seconds behind still gets every one (the run summary's solve times and speeds come from them).
STATUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=FRAME_HISTORY, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

DUAL_TOPIC = "/herding/dual"
STATUS_TOPIC = "/herding/status"
MARKERS_TOPIC = "/herding/markers"
WORLD_FRAME = "world"


def pose_topic(prefix: str, body: str) -> str:
    return f"{prefix.rstrip('/')}/{body}/pose"


def setpoint_topic(robot: str) -> str:
    return f"/{robot}/velocity_setpoint"


def nominal_topic(robot: str) -> str:
    """A planner's nominal velocity for this dog's robust QP (``nominal.external``)."""
    return f"/{robot}/nominal_velocity"


def cmd_vel_topic(robot: str) -> str:
    return f"/{robot}/cmd_vel"


def wheel_topic(robot: str) -> str:
    return f"/{robot}/wheel_speeds"


def subscribe_poses(
    node: Node, prefix: str, bodies: list[str], on_pose: Callable[[str, MocapPose | None], None], qos: QoSProfile
) -> list[Any]:
    """A raw subscription per body's mocap topic, read without rclpy's deserializer."""
    return [
        node.create_subscription(
            PoseStamped,
            pose_topic(prefix, body),
            lambda raw, b=body: on_pose(b, parse_pose(raw)),
            qos,
            raw=True,
            event_callbacks=QUIET_SUB,
        )
        for body in bodies
    ]


def subscribe_mocap(
    node: Node,
    common: Common,
    bodies: list[str],
    on_pose: Callable[[str, MocapPose | None], None],
    on_whole: Callable[[WholeFrame], None] | None = None,
    qos: QoSProfile = POSE_QOS,
) -> list[Any]:
    """The mocap poses of ``bodies``, each as ``on_pose(body, pose)``: from a PoseStamped topic per
    body under ``common.mocap_prefix`` (``subscribe_poses``), or, when ``common.frame_topic`` is
    set, from one herding_msgs/NamedPoseArray per frame on it (one callback per frame, not one
    per body; bodies of the frame not in ``bodies`` are skipped, a body absent from it is not
    called). With ``on_whole``, a frame message goes to it whole instead (``WholeFrame``).
    ``qos``: best effort, of any depth (a reader's depth is its own). Returns the subscriptions."""
    if not common.frame_topic:
        return subscribe_poses(node, common.mocap_prefix, bodies, on_pose, qos)
    wanted = set(bodies)

    def on_frame(raw: bytes) -> None:
        frame = read_frame(raw)
        if frame is None:
            node.get_logger().warning(f"dropped a malformed frame on {common.frame_topic}", throttle_duration_sec=1.0)
            return
        if on_whole is not None:
            on_whole(frame)
            return
        for body, pose in zip(frame.names, frame.poses, strict=True):
            if body in wanted:
                on_pose(body, pose)

    from herding_msgs.msg import NamedPoseArray

    return [
        node.create_subscription(NamedPoseArray, common.frame_topic, on_frame, qos, raw=True, event_callbacks=QUIET_SUB)
    ]


def alive_topic(robot: str) -> str:
    return f"/{robot}/alive"


class _LivelinessWatch:
    """One liveliness subscription of a process, and the callbacks of every node that watches it."""

    def __init__(self) -> None:
        self.callbacks: list[Callable[[bool], None]] = []
        self.alive: bool | None = None  # the last state DDS reported
        self.subscription: Any = None

    def changed(self, alive: bool) -> None:
        self.alive = alive
        for callback in list(self.callbacks):
            callback(alive)

    def valid(self) -> bool:
        try:
            return self.subscription is not None and self.subscription.handle.pointer is not None
        except InvalidHandle:
            return False


_watches: dict[tuple[int, str, float], _LivelinessWatch] = {}


def watch_liveliness(
    node: Node, msg_type: Any, topic: str, on_change: Callable[[bool], None], lease: float = LIVENESS_LEASE
) -> None:
    """Subscribe to ``topic`` only to learn whether its writer is alive: ``on_change(alive)`` when
    its DDS liveliness is gained or lost. Messages on the topic, if any, are taken raw and dropped.

    The nodes of one process (compose) share one subscription per topic and lease: ten dogs of
    a process that each watch the 49 others of a 50-dog run hold 49 subscriptions, not 490 (each
    costs every wake-up of the executor). A node that joins a watch learns its last state."""
    key = (id(node.context), topic, lease)
    watch = _watches.get(key)
    if watch is None or not watch.valid():
        watch = _watches[key] = _LivelinessWatch()
        best_effort = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        watch.subscription = poll_only(  # there for its liveliness events, not for messages
            node.create_subscription(
                msg_type,
                topic,
                lambda _raw: None,
                liveliness_qos(lease, best_effort),  # Fast DDS times a writer out by the reader's lease: the same
                raw=True,
                event_callbacks=SubscriptionEventCallbacks(
                    liveliness=lambda info: watch.changed(info.alive_count > 0), use_default_callbacks=False
                ),
            )
        )
    elif watch.alive is not None:
        on_change(watch.alive)
    watch.callbacks.append(on_change)


def all_matched(node: Node, publisher: Any, at_least: int = 1) -> bool:
    """``publisher`` has matched (DDS, not just seen in the graph) every subscription the graph
    knows of on its topic, and at least ``at_least``: a reliable message sent now reaches them all."""
    known = node.count_subscribers(publisher.topic_name)
    return publisher.get_subscription_count() >= max(at_least, known)


def descriptor(
    description: str,
    *,
    read_only: bool = False,
    lo: float | None = None,
    hi: float | None = None,
    integer: bool = False,
) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only)
    if lo is not None or hi is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


class ParameterError(ValueError):
    """A parameter the node cannot start with; the message names it."""


def declare(node: Node, name: str, default: Any, description: str, **kw) -> Any:
    """Declare a parameter with a descriptor (and range); an out-of-range value is refused by name."""
    try:
        return node.declare_parameter(name, default, descriptor(description, **kw)).value
    except Exception as e:  # rclpy raises InvalidParameterValueException and friends
        raise ParameterError(f"parameter '{name}': {e}") from None


@dataclass
class Common:
    scenario: Scenario
    name: str
    mocap_prefix: str
    frame_sync: str
    frame_topic: str = ""  # whole frames (NamedPoseArray) in place of the per-body topics; "": those


def common_parameters(node: Node, need_name: bool = True) -> Common:
    """The parameters every node takes: ``scenario`` (file), ``name`` (body), ``mocap_prefix``."""
    path = declare(node, "scenario", "", "Path of the scenario YAML file (docs/INTERFACES.md).", read_only=True)
    name = declare(node, "name", "", "Body this node serves, e.g. dog_0.", read_only=True)
    prefix = declare(node, "mocap_prefix", "/vrpn_mocap", "Prefix of the mocap pose topics: PREFIX/<body>/pose.")
    if not path:
        raise ParameterError("parameter 'scenario': required (e.g. -p scenario:=paper_2v2.yaml)")
    mode = declare(node, "mode", "", "Override the scenario's mode (faithful | robust); empty: the scenario's.")
    max_speed = declare(
        node, "max_speed", 0.0, "Override the dogs' top speed robot.max_speed (m/s); 0: the scenario's.", lo=0.0, hi=1e3
    )
    try:
        scenario = load_scenario(path)
    except ScenarioError as e:
        raise ParameterError(f"parameter 'scenario': {e}") from None
    try:
        scenario = with_mode(scenario, mode, max_speed or None)
    except ScenarioError as e:
        raise ParameterError(f"parameters 'mode'/'max_speed': {e}") from None
    if need_name:
        bodies = [b.name for b in scenario.sheep + scenario.dogs]
        if name not in bodies:
            raise ParameterError(f"parameter 'name': {name!r} is not a body of {path} (bodies: {', '.join(bodies)})")
    if not prefix.startswith("/"):
        raise ParameterError(f"parameter 'mocap_prefix': must be an absolute topic prefix, got {prefix!r}")
    sync = declare(
        node,
        "frame_sync",
        "exact",
        "How poses form a frame: exact (one stamp per frame, the simulator) | latest (per-body stamps).",
    )
    if sync not in FRAME_SYNC:
        raise ParameterError(f"parameter 'frame_sync': must be one of {', '.join(FRAME_SYNC)}; got {sync!r}")
    frame_topic = declare(
        node,
        "frame_topic",
        "",
        "Topic of whole mocap frames (herding_msgs/NamedPoseArray, one message per frame) to read in "
        "place of a PoseStamped topic per body; empty: the per-body topics under mocap_prefix.",
        read_only=True,
    )
    if frame_topic and not frame_topic.startswith("/"):
        raise ParameterError(f"parameter 'frame_topic': must be an absolute topic name, got {frame_topic!r}")
    return Common(scenario, name, prefix, sync, frame_topic)


# Set by the launcher (scripts/herd) to its own pid: a node whose launcher is gone (SIGKILL,
# a crash) ends itself cleanly instead of running on as an orphan.
PARENT_ENV = "HERDING_PARENT_PID"


class HerdingNode(Node):
    """Base of this stack's nodes: ``close`` (called once at the end, however the node ends)
    and ``ended_by``, how it ended when it did not complete ("interrupted" or "launcher_died")."""

    ended_by: str = "interrupted"
    # LeanExecutor.min_wake_interval of the process that spins this node (the largest of its
    # nodes'): a node that only records can take what arrives over a few ms in one wake-up.
    min_wake_interval: float = 0.0

    def close(self) -> None:
        """Release what the node holds (files, bags); called once before the node is destroyed."""


class LauncherGoneError(Exception):
    """The launcher that started this node has died."""


def watch_parent(node: HerdingNode) -> None:
    """End the process cleanly (LauncherGoneError from its spin) once its launcher is gone."""
    pid = os.environ.get(PARENT_ENV)
    if not pid or not pid.isdigit():
        return

    def check() -> None:
        if os.getppid() != int(pid):
            node.get_logger().error(f"the launcher (pid {pid}) is gone: shutting down cleanly")
            node.ended_by = "launcher_died"
            raise LauncherGoneError

    node.create_timer(0.5, check)


# rclpy's SingleThreadedExecutor in place of LeanExecutor (executor.py), for comparison or to
# rule it out: HERDING_EXECUTOR=rclpy.
EXECUTOR_ENV = "HERDING_EXECUTOR"
EXECUTORS = ("lean", "rclpy")


def make_executor() -> Executor:
    """The executor of a node process: LeanExecutor, or rclpy's SingleThreadedExecutor when
    HERDING_EXECUTOR=rclpy; any other value is refused by name."""
    which = os.environ.get(EXECUTOR_ENV, "lean") or "lean"
    if which not in EXECUTORS:
        raise ParameterError(
            f"environment variable {EXECUTOR_ENV}: must be one of {', '.join(EXECUTORS)}; got {which!r}"
        )
    if which == "rclpy":
        return SingleThreadedExecutor()
    return LeanExecutor(account=CallbackAccount() if os.environ.get(CALLBACK_CPU_ENV) else None)


# A folder: each node process writes there a cProfile of its spin in CPU time (process_time, so
# that a wait or a preemption does not count), NODE.prof, read with `python -m pstats`.
PROFILE_ENV = "HERDING_PROFILE"
# A folder: each node process on a LeanExecutor writes there NODE.callbacks.json, the CPU time
# (its executor thread's) and the calls of each callback and each part of a wake-up. Unlike a
# cProfile, it adds two clock reads a callback, so the figures stand as they are.
CALLBACK_CPU_ENV = "HERDING_CALLBACK_CPU"


@contextmanager
def cpu_profile(name: str):
    """Profile the body in CPU time into $HERDING_PROFILE/NAME.prof, when that is set."""
    folder = os.environ.get(PROFILE_ENV)
    if not folder:
        yield
        return
    import cProfile

    profile = cProfile.Profile(time.process_time)
    profile.enable()
    try:
        yield
    finally:
        profile.disable()
        os.makedirs(folder, exist_ok=True)
        profile.dump_stats(os.path.join(folder, f"{name}.prof"))


@contextmanager
def callback_account(executor: Executor, name: str):
    """Write the executor's CallbackAccount to $HERDING_CALLBACK_CPU/NAME.callbacks.json at the
    end, with the process's whole CPU time (every thread: DDS's too) beside it."""
    account = getattr(executor, "account", None)
    try:
        yield
    finally:
        folder = os.environ.get(CALLBACK_CPU_ENV)
        if folder and account is not None:
            os.makedirs(folder, exist_ok=True)
            data = {"process_cpu_ms": round(time.process_time() * 1e3, 1), "callbacks": account.to_dict()}
            with open(os.path.join(folder, f"{name}.callbacks.json"), "w") as fh:
                json.dump(data, fh, indent=1)


STACK_SIGNAL = signal.SIGUSR1  # a node process writes its threads' stacks to stderr on it
TEARDOWN_TIMEOUT = 3.0  # s the DDS teardown may take at the end before the process leaves without it
STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def stop_on_signals(node: Node) -> None:
    """SIGINT and SIGTERM end the spin (KeyboardInterrupt, through a guard condition of ``node``)
    with the ROS context still up, so that each node's close() can still publish: a bridge's stop
    command, the monitor's last scene. rclpy's own handlers (off: ``run_node``) shut every context
    down on the signal, before close() runs, and a bridge stopped by Ctrl-C left its robot on its
    last wheel speeds. Python's handlers run only when the main thread runs Python, not while it
    waits in rcl; the signal's byte on the wakeup fd wakes a thread that triggers the guard."""

    def stop() -> None:
        raise KeyboardInterrupt

    wake = node.create_guard_condition(stop)
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    for sig in STOP_SIGNALS:
        signal.signal(sig, lambda *_: None)  # the guard ends the spin; no KeyboardInterrupt mid-callback

    def take() -> None:
        while not set(os.read(read_fd, 64)) & {int(s) for s in STOP_SIGNALS}:
            pass
        wake.trigger()

    threading.Thread(target=take, name="stop-signals", daemon=True).start()


def run_node(factory: Callable[[], HerdingNode | list[HerdingNode]]) -> None:
    """The whole lifecycle of a process's node (or nodes, on one executor: compose): init,
    build, spin, and a clean end on SIGINT or SIGTERM, or when the launcher that started it dies
    (``PARENT_ENV``).

    A ParameterError at construction ends the process with status 2 and a message naming it.
    SIGUSR1 writes every thread's Python stack to stderr (the launcher sends it to a process
    that has not stopped within its grace, before killing it).
    """
    faulthandler.register(STACK_SIGNAL, all_threads=True)
    try:
        rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as e:  # e.g. a params file rcl cannot parse
        print(f"[FATAL] could not start: {e}", file=sys.stderr, flush=True)
        sys.exit(2)
    nodes: list[HerdingNode] = []
    code = 0
    try:
        built = factory()
        nodes = built if isinstance(built, list) else [built]
        watch_parent(nodes[0])
        stop_on_signals(nodes[0])
        executor = make_executor()
        if isinstance(executor, LeanExecutor):
            executor.min_wake_interval = max(n.min_wake_interval for n in nodes)
        for n in nodes:
            executor.add_node(n)
        with cpu_profile(nodes[0].get_name()), callback_account(executor, nodes[0].get_name()):
            executor.spin()
    except ParameterError as e:
        print(f"[FATAL] {e}", file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException, LauncherGoneError):
        pass
    except RCLError:
        if rclpy.ok():
            raise
        # SIGINT/SIGTERM shut the context down while the executor was building its wait set
    finally:
        for n in nodes:
            n.close()
        # Fast DDS 2.14 can deadlock while its threads process other participants leaving (a
        # receive thread that holds the participant's mutex waits for the event thread, whose
        # liveliness assertion waits for that mutex; seen about 1 run in 10 at 10 v 10), and
        # the destroy calls then block for ever, holding the GIL. Past TEARDOWN_TIMEOUT a C
        # watchdog (faulthandler: no GIL needed) writes every thread's stack and exits with 1;
        # close() has already written everything the node owes.
        faulthandler.dump_traceback_later(TEARDOWN_TIMEOUT, exit=True)
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
    sys.exit(code)


@dataclass
class Frame:
    """One complete mocap frame: every body's latest pose, all newer than the previous frame."""

    key: int  # stamp in ns (the newest body stamp)
    t: float
    x: np.ndarray  # (N, 2) in the order of the assembler's names
    yaw: np.ndarray  # (N,)
    stale: dict[str, float] = field(default_factory=dict)  # body -> age (s) of the pose used for it

    @property
    def stamp(self) -> Time:
        """builtin_interfaces/Time of the frame (what an answer to it is stamped with)."""
        return Time(sec=self.key // 1_000_000_000, nanosec=self.key % 1_000_000_000)


FRAME_SYNC = ("exact", "latest")


class FrameAssembler:
    """Collects poses per body (``MocapPose``, or PoseStamped) and yields complete frames.

    - ``exact`` (the simulator, or a driver that stamps a whole mocap frame once): a frame is
      the set of poses that carry the same stamp, yielded once every body has one, in stamp
      order, even when callbacks arrive interleaved across frames.
    - ``latest`` (a driver whose bodies' stamps differ): a frame is every body's latest pose,
      yielded once every body has a pose newer than the previous frame; the newest stamp names it.

    Non-finite poses and poses not newer than the body's last one are dropped and counted.
    """

    MAX_PENDING = 64

    def __init__(self, names: list[str], sync: str = "exact"):
        if sync not in FRAME_SYNC:
            raise ValueError(f"frame sync must be one of {', '.join(FRAME_SYNC)}; got {sync!r}")
        self.names = list(names)
        self.sync = sync
        self._latest: dict[str, MocapPose] = {}
        self._latest_whole: tuple[WholeFrame, np.ndarray] | None = None  # poses not yet in _latest
        self._key = {n: -1 for n in self.names}
        self._pending: dict[int, dict[str, MocapPose]] = {}
        self._since: dict[int, float] = {}  # wall time the first pose of each stamp arrived
        self.last_frame_key = -1
        self.dropped_nonfinite = 0
        self.dropped_old = 0
        self._named = set(self.names)
        self._index: dict[tuple[str, ...], np.ndarray] = {}  # a frame's names -> where each of ours is in it

    @property
    def latest(self) -> dict[str, MocapPose]:
        """Each body's latest pose. Those of a whole frame go in when first asked for: a frame
        complete and sound needs none of them (``add_frame``)."""
        if self._latest_whole is not None:
            whole, idx = self._latest_whole
            self._latest_whole = None
            poses = whole.poses
            self._latest.update(zip(self.names, [poses[i] for i in idx], strict=True))
        return self._latest

    def add(self, name: str, msg: MocapPose | PoseStamped | None) -> Frame | None:
        """A body's pose (None: a message that could not be read, counted as garbage)."""
        if msg is not None and not isinstance(msg, MocapPose):
            msg = MocapPose.of(msg)
        if msg is None or not pose_is_finite(msg):
            self.dropped_nonfinite += 1
            return None
        key = msg.key
        if key == self._key[name]:
            return None  # the same pose again (a simulator re-sends frame 0 until everyone has it)
        if key < self._key[name]:
            self.dropped_old += 1
            return None
        self._key[name] = key
        self.latest[name] = msg
        self._since.setdefault(key, time.monotonic())
        if len(self._since) > self.MAX_PENDING:
            self._since.pop(min(self._since))
        if self.sync == "exact":
            if key <= self.last_frame_key:
                return None
            bucket = self._pending.setdefault(key, {})
            bucket[name] = msg
            if len(bucket) < len(self.names):
                if len(self._pending) > self.MAX_PENDING:
                    self._pending.pop(min(self._pending))
                return None
            self._forget_through(key)
            return self._frame(key, [bucket[n] for n in self.names])
        if len(self.latest) < len(self.names) or min(self._key.values()) <= self.last_frame_key:
            return None
        newest = max(self.names, key=lambda n: self._key[n])
        return self._frame(self._key[newest], [self.latest[n] for n in self.names])

    def add_frame(self, whole: WholeFrame) -> list[Frame]:
        """A whole mocap frame (NamedPoseArray) at once: the frames that ``add`` would yield for
        its bodies in turn. Where it holds every body, each sound and newer than the last frame,
        in ``exact`` sync (the simulator's), that takes no Python call per body."""
        idx = self._index.get(whole.names)
        if idx is None:
            where = {n: i for i, n in enumerate(whole.names)}
            idx = self._index[whole.names] = np.array([where.get(n, -1) for n in self.names], dtype=int)
        key = whole.key
        if (
            self.sync == "exact"
            and key > self.last_frame_key
            and key not in self._pending
            and idx.min() >= 0
            and bool(whole.ok[idx].all())
            and max(self._key.values()) < key
        ):
            self._key.update(dict.fromkeys(self.names, key))
            self._latest_whole = (whole, idx)
            if self._pending or self._since:
                self._forget_through(key)
            self.last_frame_key = key
            return [Frame(key, key * 1e-9, whole.xy[idx], whole.yaw[idx])]
        out = []
        for body, pose in zip(whole.names, whole.poses, strict=True):
            if body in self._named:
                frame = self.add(body, pose)
                if frame is not None:
                    out.append(frame)
        return out

    def has_partial(self) -> bool:
        """Some body's pose of a frame not yet yielded is here, and the frame is not complete: what
        ``flush_partial`` may complete later (a whole sound frame leaves nothing partial)."""
        if self.sync == "exact":
            return any(k > self.last_frame_key for k in self._pending)
        fresh = sum(self._key[n] > self.last_frame_key for n in self.names)
        return 0 < fresh < len(self.names)

    def flush_partial(self, wait: float) -> Frame | None:
        """The oldest pending frame, once it has waited ``wait`` s (wall) for bodies that have not
        come (a frozen or dropped marker): completed with those bodies' last poses, which the
        frame lists in ``stale`` with their age. None when nothing is due, or a body was never seen."""
        if self.sync == "exact":
            now = time.monotonic()
            due = [k for k in self._pending if k > self.last_frame_key and now - self._since.get(k, -np.inf) >= wait]
            if not due:
                return None
            key = min(due)
            bucket = self._pending[key]
            missing = [n for n in self.names if n not in bucket]
            if any(n not in self.latest for n in missing):
                return None
            poses = [bucket.get(n) or self.latest[n] for n in self.names]
            self._forget_through(key)
        else:
            if len(self.latest) < len(self.names):
                return None
            fresh = [n for n in self.names if self._key[n] > self.last_frame_key]
            if not fresh or len(fresh) == len(self.names):
                return None
            key = max(self._key[n] for n in fresh)
            if time.monotonic() - self._since.get(key, time.monotonic()) < wait:
                return None
            poses = [self.latest[n] for n in self.names]
        frame = self._frame(key, poses)
        frame.stale = {n: (key - p.key) * 1e-9 for n, p in zip(self.names, poses, strict=True) if p.key != key}
        return frame

    def _forget_through(self, key: int) -> None:
        """Pending frames up to ``key`` are done (yielded, or overtaken by it)."""
        self._pending = {k: v for k, v in self._pending.items() if k > key}
        self._since = {k: v for k, v in self._since.items() if k > key}

    def _frame(self, key: int, poses: list[MocapPose]) -> Frame:
        self.last_frame_key = key
        x = np.array([[p.x, p.y] for p in poses])
        yaw = np.array([p.yaw for p in poses])
        newest = max(p.key for p in poses)
        return Frame(newest, newest * 1e-9, x, yaw)
