"""dog_node: one dog's controller as its own process.

Subscribes to every body's mocap pose, and on each complete frame asks the core
(``HerdingController``, the same object the in-process simulator drives) for this dog's command,
then publishes /<dog>/velocity_setpoint stamped with the frame's time, and /herding/status.
For approach 2 the core's ``DualAgent`` does the rounds; this node only moves its messages
between it and /herding/dual.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from geometry_msgs.msg import TwistStamped
from std_msgs.msg import Empty

from herding_control.cdr import (
    MocapPose,
    PlanarTwist,
    StatusFields,
    WholeFrame,
    header_and_name,
    parse_dual,
    parse_twist,
    sender_prefix,
    serialize_dual,
    serialize_status,
    serialize_twist,
)
from herding_control.controllers import DogCommand, QPStatus
from herding_control.dual import DualMessage
from herding_control.estimation import VelocityEstimator
from herding_control.graph import graph_event
from herding_control.herding import HerdingController, Liveness, Pacer, predict_sheep
from herding_control.registry import controller_class
from herding_control.ros_common import (
    COMMAND_PUB_QOS,
    COMMAND_QOS,
    DUAL_TOPIC,
    LIVENESS_LEASE,
    QUIET_PUB,
    QUIET_SUB,
    STATUS_QOS,
    STATUS_TOPIC,
    WORLD_FRAME,
    Frame,
    FrameAssembler,
    HerdingNode,
    ParameterError,
    alive_topic,
    all_matched,
    common_parameters,
    declare,
    dual_qos,
    liveliness_qos,
    nominal_topic,
    run_node,
    setpoint_topic,
    subscribe_mocap,
    watch_liveliness,
)
from herding_control.scenario import CONTROLLERS, DUAL_STEPS, DualSettings
from herding_msgs.msg import DogStatus, DualMultipliers

READY_TIMEOUT = 10.0  # s a new dog waits for its readers to match before it answers anyway


@dataclass
class StepContext:
    """What the status of one frame's command says beside the command itself."""

    frame: Frame
    started: float  # perf_counter when the frame arrived
    h_labels: list[str]
    h: list[float]
    stale_bodies: list[str] = field(default_factory=list)
    stopped_stale: bool = False
    external_nominals: list[str] = field(default_factory=list)  # whose nominal came from outside
    own_nominals: list[str] = field(default_factory=list)  # whose was to, had none fresh, took its own


class DogNode(HerdingNode):
    """One dog: frames in, the core's command out; approach 2's multipliers over /herding/dual."""

    def __init__(self, node_name: str = "dog_node", **node_options: Any) -> None:
        super().__init__(node_name, **node_options)
        common = common_parameters(self)
        s = common.scenario
        controller = declare(self, "controller", "", f"Override the scenario's controller ({' | '.join(CONTROLLERS)}).")
        if controller and controller not in CONTROLLERS:
            raise ParameterError(f"parameter 'controller': must be one of {', '.join(CONTROLLERS)}; got {controller!r}")
        d = s.dual
        step = declare(self, "dual.step", d.step, f"Algorithm 1 step rule ({' | '.join(DUAL_STEPS)}).")
        if step not in DUAL_STEPS:
            raise ParameterError(f"parameter 'dual.step': must be one of {', '.join(DUAL_STEPS)}; got {step!r}")
        settings = DualSettings(
            K_max=declare(
                self, "dual.K_max", d.K_max, "Rounds per control step at most.", lo=1, hi=100000, integer=True
            ),
            tol=declare(
                self, "dual.tol", d.tol, "Stop when no dog's output moves more than this (m/s).", lo=1e-12, hi=10.0
            ),
            step=step,
            gamma0=declare(self, "dual.gamma0", d.gamma0, "Step scale of the multiplier update.", lo=1e-6, hi=100.0),
            graph=d.graph,
            graph_kind=d.graph_kind,
            comm_radius=d.comm_radius,
            reliability=d.reliability,  # the scenario's: every dog and the recorder must agree
            round_timeout=declare(
                self,
                "dual.round_timeout",
                d.round_timeout,
                "Seconds to wait for a neighbour's round before using its last value.",
                lo=1e-4,
                hi=10.0,
            ),
        )
        self.scenario = s.with_(controller=controller or s.controller, dual=settings)
        self.liveness_timeout = declare(
            self,
            "liveness_timeout",
            LIVENESS_LEASE,
            "Seconds a dog's process (or link) may be gone before it counts as dead: the DDS liveliness "
            "lease of /<dog>/alive, offered and watched (give every dog the same).",
            lo=0.01,
            hi=600.0,
        )
        self.pose_wait = declare(
            self, "pose_wait", 0.1, "Seconds to wait for a body's pose before using its last one.", lo=0.001, hi=10.0
        )
        self.stale_timeout = declare(
            self, "stale_timeout", 1.0, "Age (s) of a predicted pose beyond which the dog stops.", lo=0.0, hi=600.0
        )
        self.drop_dual = declare(
            self,
            "fault_drop_dual",
            0.0,
            "Fault injection: ignore each multiplier message with this probability.",
            lo=0.0,
            hi=1.0,
        )
        self.drop_rng = np.random.default_rng(
            declare(self, "seed", 0, "Seed of the injected message loss.", lo=0, hi=2**31 - 1, integer=True)
        )
        self.nominal_external = declare(
            self,
            "nominal.external",
            False,
            "Robust mode: the QP's nominal from /<dog>/nominal_velocity (a planner above the barrier) in "
            "place of the guard's; the barrier rows, their slack and the speed limit keep the last word.",
            read_only=True,
        )
        self.nominal_timeout = declare(
            self,
            "nominal.timeout",
            0.25,
            "A nominal stamped further than this (s, mocap time) from the frame is not used: the dog's own "
            "nominal stands.",
            lo=0.0,
            hi=60.0,
        )
        self.nominal_wait = declare(
            self,
            "nominal.wait",
            0.0,
            "Seconds a frame waits for the nominals stamped with its own time (0: the freshest at hand).",
            lo=0.0,
            hi=10.0,
        )
        if self.nominal_external and self.scenario.mode != "robust":
            raise ParameterError(
                "parameter 'nominal.external': a nominal from outside is the robust QP's; the scenario's "
                f"mode is {self.scenario.mode} (set mode: robust)"
            )
        self.name = common.name
        self.sheep = [b.name for b in s.sheep]
        self.dogs = [b.name for b in s.dogs]
        if self.name not in self.dogs:
            raise ParameterError(
                f"parameter 'name': {self.name!r} is not a dog of the scenario ({', '.join(self.dogs)})"
            )
        self.k = self.dogs.index(self.name)
        # the nominals this dog's QP takes: every dog's where the controller solves them jointly
        self.nominal_dogs = controller_class(self.scenario.controller).nominals_read([self.k], len(self.dogs))
        self.nominals: dict[int, PlanarTwist] = {}  # the latest of each, by dog
        self.nominal_frame: tuple[Frame, float] | None = None  # a frame waiting for them, since when
        self.frames = FrameAssembler(self.sheep + self.dogs, common.frame_sync)
        self.ctrl: HerdingController | None = None  # built from the first frame (poles, assignment)
        self.estimator = VelocityEstimator(len(self.dogs))
        self.liveness = Liveness(self.dogs, self.k, self.liveness_timeout)
        self.pending_events: list[str] = []
        self.graph_pieces = 1  # approach 2: pieces of the communication graph at the last command
        self.step: StepContext | None = None
        self.h_labels: list[str] = []  # "sheep/zone_z" of each barrier row
        self.round_started = 0.0  # when this dog last sent a round (round_timeout counts from it)
        self.ready = False  # its readers have matched (see matched)
        self.created = time.monotonic()
        self.waiting_frame: Frame | None = None
        self.pacer: Pacer[Frame] = Pacer()  # which frames to act on (once per control period)
        self.answered: tuple[int, bytes] | None = None  # the last frame answered, and its setpoint (CDR)
        self.published_key = -1  # control period of the last dual command published
        self.setpoint_pub = self.create_publisher(
            TwistStamped, setpoint_topic(self.name), COMMAND_PUB_QOS, event_callbacks=QUIET_PUB
        )
        self.status_pub = self.create_publisher(DogStatus, STATUS_TOPIC, STATUS_QOS, event_callbacks=QUIET_PUB)
        # Never written: DDS asserts its liveliness; the other dogs (and the simulator) watch it.
        self.alive_pub = self.create_publisher(
            Empty, alive_topic(self.name), liveliness_qos(self.liveness_timeout), event_callbacks=QUIET_PUB
        )
        colocated = set(
            declare(self, "colocated_dogs", [""], "Dogs in this process (compose): not watched.", read_only=True)
        )
        for r, other in enumerate(self.dogs):
            if other in colocated and r != self.k:
                self.liveness.report(r, True)  # the same process: they live and die together
            elif r != self.k:
                watch_liveliness(
                    self, Empty, alive_topic(other), lambda a, r=r: self.on_liveliness(r, a), self.liveness_timeout
                )
        subscribe_mocap(self, common, self.frames.names, self.on_pose, self.on_whole_frame)
        if self.nominal_external:
            for r in self.nominal_dogs:
                self.create_subscription(
                    TwistStamped,
                    nominal_topic(self.dogs[r]),
                    lambda raw, r=r: self.on_nominal(r, raw),
                    COMMAND_QOS,
                    raw=True,
                    event_callbacks=QUIET_SUB,
                )
        # A partial frame is completed within pose_wait / 2 of its due time. The timer runs only
        # while there is one, or a frame waits for the graph (arm_flush): every wake of a process
        # costs about as much as a message here, and whole sound frames leave nothing to flush.
        self.flush_timer = self.create_timer(min(0.05, self.pose_wait / 2), self.flush_partial_frame)
        self.flush_timer.cancel()
        if self.scenario.controller == "dual_subgradient":
            qos = dual_qos(settings.reliability)
            self.dual_pub = self.create_publisher(DualMultipliers, DUAL_TOPIC, qos, event_callbacks=QUIET_PUB)
            # Raw: a message's sender is read from its first bytes, and only a neighbour's is
            # deserialized (one topic carries every dog's rounds, this dog's own included).
            self.dual_sub = self.create_subscription(DualMultipliers, DUAL_TOPIC, self.on_dual, qos, raw=True)
            # This dog's own rounds come back to it (one topic for all): known by their first
            # bytes after the stamp, the frame_id and sender as ``serialize_dual`` writes them.
            self.own_dual = sender_prefix(WORLD_FRAME, self.name)
            self.dog_index = {d: r for r, d in enumerate(self.dogs)}
            # The relay sends what is new: what the received messages allow is computed once per
            # batch the executor delivers (a guard condition runs after the subscriptions that
            # were ready with it), so that news from several neighbours goes out in one message,
            # not one each. Algorithm 1 sends only when a round is complete: it advances at once
            # and spares the wake-up that a guard costs.
            self.dual_ready = self.create_guard_condition(self.advance_dual) if settings.step == "relay" else None
            # A poll, not a watchdog reset by every round sent: rcl's timer reset wakes the
            # executor, an empty wake-up a round.
            self.create_timer(min(0.05, settings.round_timeout / 4), self.check_round_timeout)
        self.get_logger().info(
            f"{self.name}: {self.scenario.controller} ({self.scenario.mode}) on {s.name} "
            f"({len(self.dogs)} dogs, {len(self.sheep)} sheep), "
            f"poses from {common.frame_topic or common.mocap_prefix} ({common.frame_sync} frames), "
            f"dual K_max {settings.K_max}"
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
        before = self.frames.dropped_nonfinite
        frame = self.frames.add(body, msg)
        if self.frames.dropped_nonfinite > before:
            self.get_logger().warning(f"dropped a non-finite or out-of-range pose of {body}", throttle_duration_sec=1.0)
        if frame is not None:
            self.on_frame(frame)
        self.arm_flush()

    def on_whole_frame(self, whole: WholeFrame) -> None:
        """A whole mocap frame (``frame_topic``): what ``on_pose`` does for each of its bodies."""
        if self.answer_again(whole.key):
            return
        before = self.frames.dropped_nonfinite
        frames = self.frames.add_frame(whole)
        if self.frames.dropped_nonfinite > before:
            bad = [n for n, ok in zip(whole.names, whole.ok, strict=True) if not ok and n in self.frames.names]
            self.get_logger().warning(
                f"dropped a non-finite or out-of-range pose of {', '.join(bad)}", throttle_duration_sec=1.0
            )
        for frame in frames:
            self.on_frame(frame)
        self.arm_flush()

    def pending(self) -> bool:
        """A partial frame, or a frame waiting for the graph or for its nominals."""
        return self.waiting_frame is not None or self.nominal_frame is not None or self.frames.has_partial()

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
        waiting = self.nominal_frame
        if waiting is not None and time.monotonic() - waiting[1] >= self.nominal_wait:
            self.nominal_frame = None  # waited long enough: on with the nominals at hand
            self.on_frame(waiting[0], nominals_waited=True)
        if not self.pending():
            self.flush_timer.cancel()

    # -- nominals from outside (nominal.external) ------------------------------------------
    def on_nominal(self, r: int, raw: bytes) -> None:
        msg = parse_twist(raw)
        if msg is None or not (math.isfinite(msg.vx) and math.isfinite(msg.vy)):
            self.get_logger().warning(
                f"dropped a malformed or non-finite nominal of {self.dogs[r]}", throttle_duration_sec=1.0
            )
            return
        self.nominals[r] = msg
        waiting = self.nominal_frame
        if waiting is not None and self.nominals_stamped(waiting[0]):
            self.nominal_frame = None
            self.on_frame(waiting[0], nominals_waited=True)

    def nominal_senders(self) -> list[int]:
        """The dogs whose nominals this dog's QP takes, but the dead ones (they are commanded zero)."""
        alive = self.ctrl.alive if self.ctrl is not None else None
        return [r for r in self.nominal_dogs if alive is None or alive[r]]

    def nominals_stamped(self, frame: Frame) -> bool:
        """Every nominal this dog's QP takes has come, stamped with this frame's time."""
        return all(r in self.nominals and self.nominals[r].key == frame.key for r in self.nominal_senders())

    def external_nominal(self, frame: Frame) -> tuple[np.ndarray, list[str]]:
        """(n, 2): the nominals at hand stamped within nominal.timeout of the frame; NaN rows (the
        dog's own nominal, ``HerdingController.problem``) for the dogs without one. And the senders
        whose nominal was late or missing (their own stands: DogStatus.own_nominals)."""
        u = np.full((len(self.dogs), 2), np.nan)
        late = []
        for r in self.nominal_senders():
            msg = self.nominals.get(r)
            if msg is not None and abs(frame.key - msg.key) <= self.nominal_timeout * 1e9 + 1.0:
                u[r] = msg.vx, msg.vy
            else:
                late.append(self.dogs[r])
        if late:
            self.get_logger().warning(
                f"no nominal within nominal.timeout ({self.nominal_timeout:g} s) of the frame at t = {frame.t:.2f} s "
                f"from {', '.join(late)}: the own nominal stands",
                throttle_duration_sec=1.0,
            )
        return u, late

    def on_liveliness(self, r: int, alive: bool) -> None:
        self.get_logger().info(f"DDS: {self.dogs[r]} {'alive' if alive else 'gone (its liveliness lapsed)'}")
        self.liveness.report(r, alive)

    def matched(self) -> bool:
        """Every reliable topic this dog answers on has matched (in DDS) every reader the graph
        knows of: the setpoint, and for Algorithm 1 the rounds of every other dog (else a round
        sent now would be lost to a dog that joins later, and the step would wait for it); and
        DDS has reported every other dog alive (so that its loss, later, is reported too)."""
        if self.ready:
            return True
        ok = all_matched(self, self.setpoint_pub)
        # every other dog seen alive once (a later loss is then an event) ...
        ok = ok and all(self.liveness.reported.get(r) is True for r in range(len(self.dogs)) if r != self.k)
        if self.scenario.controller == "dual_subgradient":
            n = len(self.dogs)
            ok = ok and all_matched(self, self.dual_pub, n) and self.dual_sub.get_publisher_count() >= n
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
        if self.nominal_external and self.nominal_wait > 0 and not nominals_waited:
            if not self.nominals_stamped(frame):  # waits for them (a newer frame takes its place)
                self.nominal_frame = (frame, time.monotonic())
                self.arm_flush()
                return
            self.nominal_frame = None
        if not self.due(frame):
            return
        started = time.perf_counter()
        m = len(self.sheep)
        x_S, x_D = frame.x[:m].copy(), frame.x[m:].copy()
        stale = dict(frame.stale)
        stopped = bool(stale) and max(stale.values()) > self.stale_timeout
        if stopped:
            self.get_logger().warning(
                f"poses of {sorted(stale)} are {max(stale.values()):.2f} s old (> stale_timeout): stopping",
                throttle_duration_sec=1.0,
            )
        elif stale and self.ctrl is not None:  # stale sheep predicted by their model; stale dogs held
            age_S = np.array([stale.get(n, 0.0) for n in self.sheep])
            x_S = predict_sheep(x_S, x_D, age_S > 0, age_S, self.ctrl.model)
        if self.ctrl is None:
            self.ctrl = HerdingController(self.scenario, x_S, x_D)
            self.get_logger().info(
                f"poles p1 = {self.ctrl.poles.p1:.4g}, p2 = {self.ctrl.poles.p2:.4g}"
                + (f"; holds {self.assigned()}" if self.ctrl.dog_of is not None else "")
            )
        event = self.liveness.update(self.ctrl, x_S, x_D)
        if event:
            self.pending_events.append(event)
            self.get_logger().warning(event)
        u_est = self.estimator.update(frame.t, x_D)
        u_nom, own = self.external_nominal(frame) if self.nominal_external else (None, [])
        problem = self.ctrl.problem(x_S, x_D, u_est, [self.k], u_nom=u_nom)
        rows = problem.rows
        if len(self.h_labels) != rows.h.size:  # the rows are the same pairs every frame (barrier.py)
            self.h_labels = [f"{self.sheep[i]}/zone_{z}" for i, z in zip(rows.sheep, rows.zone, strict=True)]
        self.step = StepContext(frame, started, self.h_labels, rows.h.tolist(), sorted(stale), stopped)
        if u_nom is not None:
            self.step.external_nominals = [self.dogs[r] for r in np.flatnonzero(~np.isnan(u_nom[:, 0]))]
            self.step.own_nominals = own
        if stopped:
            self.publish(self.ctrl.controller.command(np.zeros(2), QPStatus.FAILED, started))
        elif self.ctrl.distributed:
            dual = self.ctrl.controller
            self.send(dual.start(self.k, self.scenario.period(frame.t), problem))
            self.send(dual.agent(self.k).advance())
            self.finish_dual()
        else:
            self.publish(self.ctrl.command(problem, [self.k])[0])

    def assigned(self) -> list[str]:
        return [] if self.ctrl is None else [self.sheep[i] for i in self.ctrl.assigned(self.k)]

    # -- approach 2: the agent's messages over /herding/dual --------------------------------
    def send(self, messages: list[DualMessage]) -> None:
        if messages:
            self.round_started = time.monotonic()
        key = self.step.frame.key
        for d in messages:
            relay = d.blocks is not None
            self.dual_pub.publish(
                serialize_dual(
                    key,
                    WORLD_FRAME,
                    self.dogs[d.dog],
                    d.round,
                    d.mu.tolist(),
                    float(d.residual),
                    [self.dogs[k] for k in d.blocks] if relay else (),
                    np.concatenate(list(d.blocks.values())).tolist() if relay else (),
                    d.complete,
                    [self.dogs[k] for k in d.stand_ins] if relay else (),
                    d.resent,
                )
            )

    def on_dual(self, raw: bytes) -> None:
        if raw[12 : 12 + len(self.own_dual)] == self.own_dual or self.ctrl is None:
            return  # this dog's own round, back from the topic; or no frame yet
        msg = parse_dual(raw)
        if msg is None:
            head = header_and_name(raw)
            if head is not None:
                self.get_logger().warning(
                    f"malformed multiplier message from {head[1]}: dropped", throttle_duration_sec=1.0
                )
            return
        r = self.dog_index.get(msg.dog)
        if r is None or r == self.k:
            return
        if not self.ctrl.controller.adjacency[self.k, r]:
            return  # not a neighbour on the scenario's graph (comm_radius only removes edges)
        if self.drop_dual > 0 and self.drop_rng.random() < self.drop_dual:
            return  # fault injection: this message is lost
        agent = self.ctrl.controller.agent(self.k)
        sec, nanosec = divmod(msg.key, 1_000_000_000)
        key = self.scenario.period(sec + nanosec * 1e-9)  # stamp_to_sec of its header
        blocks = None
        if msg.block_dogs:
            flat = msg.blocks
            if flat.size % len(msg.block_dogs) or any(d not in self.dog_index for d in msg.block_dogs):
                self.get_logger().warning(f"malformed relay message from {msg.dog}: dropped", throttle_duration_sec=1.0)
                return
            parts = np.split(flat, len(msg.block_dogs))
            blocks = {self.dog_index[d]: p for d, p in zip(msg.block_dogs, parts, strict=True)}
        later = tuple(self.dog_index[d] for d in msg.stand_in_dogs if d in self.dog_index)
        agent.receive(DualMessage(r, key, msg.round, msg.mu, msg.residual, blocks, msg.complete, later, msg.resent))
        if self.dual_ready is not None:
            self.dual_ready.trigger()
        else:
            self.advance_dual()
        join = self.pacer.join(agent)
        if join is not None:
            self.on_frame(join)  # join the neighbours on the frame they are on

    def advance_dual(self, timed_out: bool = False) -> None:
        """The rounds the messages received so far allow (a stopped agent may answer a
        neighbour still on its step), and the command once they end; ``timed_out``: the
        neighbours were silent for round_timeout (``DualAgent.advance``)."""
        if self.ctrl is None:
            return
        agent = self.ctrl.controller.agent(self.k)
        messages = agent.advance(timed_out=timed_out)
        if messages:
            self.send(messages)
        if agent.done:
            self.finish_dual()

    def check_round_timeout(self) -> None:
        if self.ctrl is None:
            return
        agent = self.ctrl.controller.agent(self.k)
        if not agent.done and time.monotonic() - self.round_started > self.scenario.dual.round_timeout:
            self.advance_dual(timed_out=True)

    def finish_dual(self) -> None:
        """Publish the command once the agent has stopped on the current frame (once per frame)."""
        agent = self.ctrl.controller.agent(self.k)
        step = self.step
        if (
            agent.done
            and agent.result is not None  # not a step given up
            and step is not None
            and agent.key == self.scenario.period(step.frame.t)
            and self.published_key != agent.key
        ):
            self.published_key = agent.key
            self.publish(self.ctrl.controller.result_command(self.k, step.started))
            frame = self.pacer.after_step()
            if frame is not None:  # a frame came due during the rounds: act on it now
                self.on_frame(frame)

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
                event = graph_event(self.ctrl.controller.pieces, self.dogs)
                self.pending_events.append(event)
                self.get_logger().warning(event)
            self.graph_pieces = cmd.graph_pieces
        st = StatusFields(
            key=step.frame.key,
            frame_id=WORLD_FRAME,
            dog=self.name,
            controller=self.scenario.controller,
            assigned_sheep=self.assigned(),
            h_labels=step.h_labels,
            h=step.h,
            qp_status=int(cmd.status),
            qp_status_text=cmd.status.name.lower(),
            solve_time=time.perf_counter() - step.started,
            iterations=int(cmd.iterations),
            residual=float(cmd.residual),
            missed_rounds=int(cmd.missed_rounds),
            commanded_speed=float(np.hypot(*cmd.u)),
            saturated=cmd.saturated,
            mode=self.scenario.mode,
            slack=float(cmd.slack),
            stale_bodies=step.stale_bodies,
            stopped_stale=step.stopped_stale,
            alive_dogs=[d for d, a in zip(self.dogs, alive, strict=True) if a],
            events=self.pending_events,
            barrier_met=DogStatus.BARRIER_UNKNOWN if cmd.barrier_met is None else int(cmd.barrier_met),
            neighbours=[self.dogs[r] for r in cmd.neighbours],
            graph_pieces=int(cmd.graph_pieces),
            external_nominals=step.external_nominals,
            own_nominals=step.own_nominals,
        )
        self.pending_events = []
        self.status_pub.publish(serialize_status(st))  # a DogStatus, serialized here (about 60 us in rclpy)


def main() -> None:
    run_node(DogNode)


if __name__ == "__main__":
    main()
