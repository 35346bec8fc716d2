"""dog_node: one dog's controller as its own process.

Subscribes to every body's mocap pose, and on each complete frame asks the core
(``HerdingController``, the same object the in-process simulator drives) for this dog's command,
then publishes /<dog>/velocity_setpoint stamped with the frame's time, and /herding/status.
For approach 2 the core's agent does the rounds; this node only moves its messages between it
and /herding/dual. Its parameters are ``dog_params.DOG``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from geometry_msgs.msg import TwistStamped
from std_msgs.msg import Empty

from herding_control.dog_params import dog_parameters
from herding_control.herd_start import HerdStart
from herding_control.multiplier_exchange import MultiplierExchange
from herding_control.nominals import NominalInbox, NominalWait
from herding_control.step import StepContext, frame_positions
from herding_core.controllers import DogCommand, QPStatus
from herding_core.estimation import VelocityEstimator
from herding_core.graph import graph_event
from herding_core.herding import HerdingController, Liveness, Pacer
from herding_core.registry import controller_class, distributed
from herding_msgs.msg import DogStatus
from herding_ros.cdr import MocapPose, WholeFrame, parse_twist, serialize_status, serialize_twist
from herding_ros.frames import Frame
from herding_ros.node_runtime import HerdingNode, run_node
from herding_ros.qos import COMMAND_PUB_QOS, COMMAND_QOS, QUIET_PUB, QUIET_SUB, STATUS_QOS, liveliness_qos
from herding_ros.subscriptions import all_matched, subscribe_mocap, watch_dogs
from herding_ros.topics import STATUS_TOPIC, WORLD_FRAME, alive_topic, nominal_topic, setpoint_topic

READY_TIMEOUT = 10.0  # s a new dog waits for its readers to match before it answers anyway


class DogNode(HerdingNode):
    """One dog: frames in, the core's command out; approach 2's multipliers over /herding/dual."""

    def __init__(self, node_name: str = "dog_node", **node_options: Any) -> None:
        super().__init__(node_name, **node_options)
        common, self.scenario, p = dog_parameters(self)
        s, settings = self.scenario, self.scenario.dual
        self.liveness_timeout, self.pose_wait = p["liveness_timeout"], p["pose_wait"]
        self.stale_timeout, self.drop_dual = p["stale_timeout"], p["fault_drop_dual"]
        self.drop_rng = np.random.default_rng(p["seed"])
        self.nominal_external = p["nominal.external"]
        self.name, self.sheep, self.dogs = common.name, [b.name for b in s.sheep], [b.name for b in s.dogs]
        self.k = self.dogs.index(self.name)
        # the nominals this dog's QP takes: every dog's where the controller solves them jointly
        senders = controller_class(self.scenario.controller).nominals_read([self.k], len(self.dogs))
        self.nominals = NominalInbox(len(self.dogs), senders, p["nominal.timeout"])
        self.nominal_wait: NominalWait[Frame] = NominalWait(self.nominals, p["nominal.wait"])
        self.frames = common.frame_assembler()
        self.dropped = 0  # garbage poses the assembler dropped, as last warned of
        self.ctrl: HerdingController | None = None  # built from the first frame (poles, assignment)
        self.estimator = VelocityEstimator(len(self.dogs), s.estimation.dog_velocity_frames)
        self.liveness = Liveness(self.dogs, self.k, self.liveness_timeout)
        self.pending_events: list[str] = []
        self.graph_pieces = 1  # approach 2: pieces of the communication graph at the last command
        self.step: StepContext | None = None
        self.h_labels: list[str] = []  # "sheep/zone_z" of each barrier row
        self.ready = False  # its readers have matched (see matched)
        self.created = time.monotonic()
        self.waiting_frame: Frame | None = None
        self.pacer: Pacer[Frame] = Pacer()  # which frames to act on (once per control period)
        self.answered: tuple[int, bytes] | None = None  # the last frame answered, and its setpoint (CDR)
        self.setpoint_pub = self.create_publisher(
            TwistStamped, setpoint_topic(self.name), COMMAND_PUB_QOS, event_callbacks=QUIET_PUB
        )
        self.status_pub = self.create_publisher(DogStatus, STATUS_TOPIC, STATUS_QOS, event_callbacks=QUIET_PUB)
        self.herd_start = HerdStart(self, self.sheep, self.dogs)  # a dog that starts late builds from it
        # Never written: DDS asserts its liveliness; the other dogs (and the simulator) watch it.
        self.alive_pub = self.create_publisher(
            Empty, alive_topic(self.name), liveliness_qos(self.liveness_timeout), event_callbacks=QUIET_PUB
        )
        for r in watch_dogs(self, self.dogs, self.k, p["colocated_dogs"], self.on_liveliness, self.liveness_timeout):
            self.liveness.report(r, True)  # the same process: they live and die together
        subscribe_mocap(self, common, self.frames.names, self.on_pose, self.on_whole_frame)
        for r in senders if self.nominal_external else ():
            self.create_subscription(
                TwistStamped, nominal_topic(self.dogs[r]), lambda raw, r=r: self.on_nominal(r, raw), COMMAND_QOS,
                raw=True, event_callbacks=QUIET_SUB,
            )  # fmt: skip
        # A partial frame is completed within pose_wait / 2 of its due time. The timer runs only
        # while there is one, or a frame waits for the graph (arm_flush): every wake of a process
        # costs about as much as a message, and whole sound frames leave nothing to flush.
        self.flush_timer = self.create_timer(min(0.05, self.pose_wait / 2), self.flush_partial_frame)
        self.flush_timer.cancel()
        # approach 2's messages between this dog's agent and /herding/dual
        self.dual = MultiplierExchange(self) if distributed(self.scenario.controller) else None
        self.get_logger().info(
            f"{self.name}: {self.scenario.controller} ({self.scenario.mode}) on {s.name} ({len(self.dogs)} dogs, "
            f"{len(self.sheep)} sheep), poses from {common.frame_topic or common.mocap_prefix} "
            f"({common.frame_sync} frames), dual K_max {settings.K_max}"
        )

    # -- frames -------------------------------------------------------------------------
    def answer_again(self, key: int) -> bool:
        """The frame ``key`` sent again after this dog answered it: the answer may have been
        lost, so it is sent again (and the frame is not taken twice)."""
        if self.answered is None or key != self.answered[0]:
            return False
        self.setpoint_pub.publish(self.answered[1])
        return True

    def on_pose(self, body: str, msg: MocapPose | None) -> None:
        if msg is not None and body == self.frames.names[0] and self.answer_again(msg.key):
            return
        self.take(self.frames.add(body, msg), lambda: body)

    def on_whole_frame(self, whole: WholeFrame) -> None:
        """A whole mocap frame (``frame_topic``): what ``on_pose`` does for each of its bodies."""
        if not self.answer_again(whole.key):
            names = self.frames.names
            bad = lambda: ", ".join(n for n, ok in zip(whole.names, whole.ok, strict=True) if not ok and n in names)  # noqa: E731
            self.take(self.frames.add_frame(whole), bad)

    def take(self, frames: Frame | list[Frame] | None, bodies: Callable[[], str]) -> None:
        """Act on the frames the assembler completed; warn of the poses it dropped as garbage."""
        if self.frames.dropped_nonfinite > self.dropped:
            self.get_logger().warning(
                f"dropped a non-finite or out-of-range pose of {bodies()}", throttle_duration_sec=1.0
            )
        self.dropped = self.frames.dropped_nonfinite
        for frame in [frames] if isinstance(frames, Frame) else frames or []:
            self.on_frame(frame)
        self.arm_flush()

    def pending(self) -> bool:
        """A partial frame, or a frame waiting for the graph or for its nominals."""
        return self.waiting_frame is not None or self.nominal_wait.held is not None or self.frames.has_partial()

    def arm_flush(self) -> None:
        """Start the flush timer if a frame is pending (``pending``)."""
        if self.flush_timer.is_canceled() and self.pending():
            self.flush_timer.reset()

    def flush_partial_frame(self) -> None:
        frame = self.frames.flush_partial(self.pose_wait)
        if frame is None and self.waiting_frame is not None and self.matched():
            frame, self.waiting_frame = self.waiting_frame, None
        if frame is not None:
            self.on_frame(frame)
        if (held := self.nominal_wait.expired(time.monotonic())) is not None:
            self.on_frame(held, nominals_waited=True)  # waited long enough: on with the nominals at hand
        if not self.pending():
            self.flush_timer.cancel()

    # -- nominals from outside (nominal.external) ------------------------------------------
    def on_nominal(self, r: int, raw: bytes) -> None:
        if not self.nominals.put(r, parse_twist(raw)):
            self.get_logger().warning(
                f"dropped a malformed or non-finite nominal of {self.dogs[r]}", throttle_duration_sec=1.0
            )
            return
        if (held := self.nominal_wait.stamped(self.alive())) is not None:
            self.on_frame(held, nominals_waited=True)

    def alive(self) -> np.ndarray | None:
        """Which dogs this dog counts alive (None before its first frame)."""
        return self.ctrl.alive if self.ctrl is not None else None

    def external_nominal(self, frame: Frame) -> tuple[np.ndarray, list[str]]:
        """``NominalInbox.matrix`` for the frame, and the late senders by name (with a warning)."""
        u, late = self.nominals.matrix(frame.key, self.alive())
        if warning := self.nominals.late_warning(late, frame.t, self.dogs):
            self.get_logger().warning(warning, throttle_duration_sec=1.0)
        return u, [self.dogs[r] for r in late]

    def on_liveliness(self, r: int, alive: bool) -> None:
        self.get_logger().info(f"DDS: {self.dogs[r]} {'alive' if alive else 'gone (its liveliness lapsed)'}")
        self.liveness.report(r, alive)

    def matched(self) -> bool:
        """The setpoint (and Algorithm 1's rounds, ``MultiplierExchange.matched``) has matched in DDS every
        reader the graph knows of, and DDS has reported every other dog alive (so that its loss,
        later, is reported too)."""
        if self.ready:
            return True
        ok = all_matched(self, self.setpoint_pub)
        ok = ok and all(self.liveness.reported.get(r) is True for r in range(len(self.dogs)) if r != self.k)
        ok = ok and (self.dual is None or self.dual.matched())
        ok = ok and self.herd_start.ready(len(self.dogs) - 1)
        waited = time.monotonic() - self.created
        if not ok and waited > READY_TIMEOUT:
            self.get_logger().warning(f"answering although not every reader matched after {waited:.1f} s")
            ok = True
        self.ready = ok
        return ok

    def due(self, frame: Frame) -> bool:
        """Once per control period (``herding.Pacer``): approach 2's rounds are never cut short
        by a new frame, and a step that overran joins the neighbours on their later frame."""
        agent = self.ctrl.controller.agent(self.k) if self.ctrl is not None and self.ctrl.distributed else None
        given_up = self.pacer.abandoned
        ok = self.pacer.due(self.scenario.period(frame.t), frame, agent)
        if self.pacer.abandoned > given_up:
            self.get_logger().warning(
                f"{self.pacer.abandoned} steps given up to join the neighbours on a later frame "
                "(approach 2's rounds take longer than the control period)",
                throttle_duration_sec=2.0,
            )
        return ok

    def on_frame(self, frame: Frame, nominals_waited: bool = False) -> None:
        if not self.matched():  # the first frames wait (lockstep: the simulator waits too)
            self.waiting_frame = frame
            self.arm_flush()
            return
        if self.nominal_external and not nominals_waited:  # a newer frame takes a held one's place
            if self.nominal_wait.hold(frame, frame.key, self.alive(), time.monotonic()):
                self.arm_flush()
                return
        if not self.due(frame):
            return
        started = time.perf_counter()
        for key, body, jump in self.frames.take_glitches():
            self.event(f"a pose of {body} at t = {key * 1e-9:.2f} s lay {jump:.2f} m from its last, out of its reach: "
                       "dropped as a glitch (the body taken as stale)")  # fmt: skip
        x_S, x_D, stopped = frame_positions(frame, self.sheep, self.stale_timeout, self.ctrl and self.ctrl.model)
        if stopped:
            age = max(frame.stale.values())
            warn = f"poses of {sorted(frame.stale)} are {age:.2f} s old (> stale_timeout): stopping"
            self.get_logger().warning(warn, throttle_duration_sec=1.0)
        if self.ctrl is None:
            self.build(frame, x_S, x_D)
        self.event(self.liveness.update(self.ctrl, x_S, x_D))
        u_est = self.estimator.update(frame.t, x_D)
        self.ctrl.observe(frame.t, x_S, x_D, np.array([b not in frame.stale for b in self.sheep]))
        u_nom, own = self.external_nominal(frame) if self.nominal_external else (None, [])
        problem = self.ctrl.problem(x_S, x_D, u_est, [self.k], u_nom=u_nom)
        rows = problem.rows
        if len(self.h_labels) != rows.h.size:  # the rows are the same pairs every frame (barrier.py)
            self.h_labels = [f"{self.sheep[i]}/zone_{z}" for i, z in zip(rows.sheep, rows.zone, strict=True)]
        self.step = StepContext(frame, started, self.h_labels, rows.h.tolist(), sorted(frame.stale), stopped)
        if self.ctrl.learner is not None:
            value, std = self.ctrl.learner.readable()
            self.step.herd = (value.tolist(), std.tolist())
        if u_nom is not None:
            self.step.external_nominals = [self.dogs[r] for r in np.flatnonzero(~np.isnan(u_nom[:, 0]))]
            self.step.own_nominals = own
        if stopped:
            self.publish(self.ctrl.controller.command(np.zeros(2), QPStatus.FAILED, started))
        elif self.dual is not None:
            self.dual.start(frame, problem)
        else:
            self.publish(self.ctrl.command(problem, [self.k])[0])

    def build(self, frame: Frame, x_S: np.ndarray, x_D: np.ndarray) -> None:
        """The controller, from the herd's start where another dog wrote one (this dog comes late:
        restarted), else from this first frame, which it then writes as the herd's."""
        start = self.herd_start.start
        key, x_S0, x_D0 = (frame.key, x_S, x_D) if start is None else start
        self.ctrl = HerdingController(self.scenario, x_S0, x_D0)
        self.herd_start.publish(key, x_S0, x_D0)
        if key != frame.key:
            self.event(
                f"{self.name} joins at t = {frame.t:.2f} s: poles and assignment from the herd's start "
                f"(t = {key * 1e-9:.2f} s)"
            )
        self.get_logger().info(
            f"poles p1 = {self.ctrl.poles.p1:.4g}, p2 = {self.ctrl.poles.p2:.4g}"
            + (f"; holds {self.assigned()}" if self.ctrl.dog_of is not None else "")
        )

    def event(self, what: str | None) -> None:
        """An event for the next status (DogStatus.events), and the log."""
        if what:
            self.pending_events.append(what)
            self.get_logger().warning(what)

    def assigned(self) -> list[str]:
        return [] if self.ctrl is None else [self.sheep[i] for i in self.ctrl.assigned(self.k)]

    # -- output ---------------------------------------------------------------------------
    def publish(self, cmd: DogCommand) -> None:
        """The setpoint (speed-limited, as the core says) and the status of this frame's command."""
        step = self.step
        assert step is not None
        if cmd.nonfinite:
            self.get_logger().error("non-finite command replaced by zero", throttle_duration_sec=1.0)
        raw = serialize_twist(step.frame.key, WORLD_FRAME, float(cmd.u_sent[0]), float(cmd.u_sent[1]), 0.0)
        self.setpoint_pub.publish(raw)
        self.answered = (step.frame.key, raw)
        alive = self.ctrl.alive if self.ctrl is not None else np.ones(len(self.dogs), dtype=bool)
        if cmd.graph_pieces != self.graph_pieces and self.ctrl is not None:
            if cmd.graph_pieces > 1 or self.graph_pieces > 1:
                self.event(graph_event(self.ctrl.controller.pieces, self.dogs))
            self.graph_pieces = cmd.graph_pieces
        st = step.status(
            self.name, self.scenario, cmd, self.assigned(), [d for d, a in zip(self.dogs, alive, strict=True) if a],
            self.pending_events, [self.dogs[r] for r in cmd.neighbours],
        )  # fmt: skip
        self.pending_events = []
        self.status_pub.publish(serialize_status(st))


def main() -> None:
    run_node(DogNode)


if __name__ == "__main__":
    main()
