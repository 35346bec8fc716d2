"""dog_node: one dog's controller as its own process.

Subscribes to every body's mocap pose, and on each complete frame computes this dog's
velocity with the scenario's controller (the same core as the in-process simulator), then
publishes /<dog>/velocity_setpoint stamped with the frame's time, and /herding/status.

- centralized: every dog solves the whole QP (eq. 12) from the same frame and applies its own
  block: the centralized algorithm with no central computer.
- one_to_one: the assignment is computed identically on every dog from the first frame.
- dual_subgradient: Algorithm 1 in rounds over /herding/dual (see DualRounds).
"""

from __future__ import annotations

import time

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.node import Node

from herding_control.controllers import (
    FEAS_TOL,
    DualState,
    QPStatus,
    dual_round,
    dual_step,
    one_to_one_dog,
    violation,
)
from herding_control.estimation import VelocityEstimator
from herding_control.herding import HerdingController, communication_weights, predict_sheep
from herding_control.robust import RobustQP, robust_dual_round, robust_one_to_one_dog, speed_polygon
from herding_control.ros_common import (
    COMMAND_QOS,
    DUAL_QOS,
    DUAL_TOPIC,
    POSE_QOS,
    STATUS_QOS,
    STATUS_TOPIC,
    WORLD_FRAME,
    FrameAssembler,
    ParameterError,
    common_parameters,
    declare,
    pose_topic,
    run_node,
    setpoint_topic,
    stamp_key,
    stamp_to_sec,
)
from herding_control.scenario import CONTROLLERS, DUAL_STEPS, DualSettings
from herding_control.unicycle import saturate
from herding_msgs.msg import DogStatus, DualMultipliers

# Algorithm 1 over topics: rounds a neighbour may miss in a row before its last residual stops
# holding up the stopping test (with 30 % loss, five losses in a row happen in 0.2 % of rounds).
ABSENT_ROUNDS = 5


class DualRounds:
    """This dog's part of Algorithm 1 for one control step, driven by messages.

    Round 0 sends the multipliers this dog ended the previous step with (warm start). A dog
    computes round t+1 once it holds round t from every neighbour, or once ``round_timeout``
    passed (then a missing neighbour's last multipliers and residual stand in, and the miss is
    counted). It stops when its own residual and its neighbours' latest are all under the
    tolerance, or after K_max rounds.
    """

    def __init__(self, node: DogNode, key: int, stamp, rows_n, settings: DualSettings, started: float, u_nom=None):
        self.node, self.key, self.stamp, self.settings = node, key, stamp, settings
        self.rows = rows_n
        k = node.k
        self.A_k = rows_n.A[:, k][None]  # (1, M, 2)
        self.W_row = node.W[k : k + 1]
        self.n_D = int(node.alive.sum())  # the live dogs share b
        self.msgs = node.warm.copy()  # (n, M) last known message of every dog
        self.robust = node.ctrl.robust
        self.u_nom = u_nom
        hi = self.robust.slack_weight if self.robust else np.inf
        self.state = DualState(mu_prev=np.clip(self.msgs[k : k + 1], 0.0, hi), u_out=np.zeros((1, 2)))
        self.gamma = dual_step(settings.step, settings.gamma0, 1, rows_n)
        self.round = 0
        self.received: dict[int, dict[int, tuple[np.ndarray, float]]] = {}
        self.residual_own = np.inf
        self.residual_of = dict.fromkeys(node.neighbours, np.inf)
        self.round_started = time.monotonic()
        self.started = started
        self.misses = 0
        self.done = False
        self._send(self.msgs[k], np.inf)

    def _send(self, mu: np.ndarray, residual: float) -> None:
        m = DualMultipliers(dog=self.node.name, round=self.round, mu=mu.tolist(), residual=float(residual))
        m.header.stamp = self.stamp
        m.header.frame_id = WORLD_FRAME
        self.node.dual_pub.publish(m)

    def offer(self, sender: int, rnd: int, mu: np.ndarray, residual: float) -> None:
        if mu.shape != self.msgs.shape[1:]:
            return
        self.node.absent.pop(sender, None)  # heard from: waited for again
        if rnd < self.round:
            return
        self.received.setdefault(rnd, {})[sender] = (mu, residual)

    def advance(self, timed_out: bool = False) -> None:
        """Compute as many rounds as the held messages allow. A neighbour that missed a round's
        timeout is not waited for again (its last values stand in) until a message of it arrives:
        a dead or cut-off dog costs one round timeout, not one per round."""
        absent = self.node.absent
        while not self.done:
            got = self.received.get(self.round, {})
            missing = [r for r in self.node.neighbours if r not in got]
            if any(r not in absent for r in missing) and not timed_out:
                return
            for r in missing:  # rounds in a row this neighbour has been missing
                absent[r] = absent.get(r, 0) + 1
            self.misses += len(missing)
            timed_out = False
            for r, (mu, res) in got.items():
                self.msgs[r] = mu
                self.residual_of[r] = res
            # A neighbour not heard from this round counts with its last residual (inf before
            # its first): one lost message must not hold every dog to K_max rounds.
            # A neighbour not heard from counts with its last residual, so that a lost message does
            # not end the step early; one missing ABSENT_ROUNDS rounds in a row no longer holds the
            # others up (it is gone, or cut off: liveness will tell).
            residuals = [self.residual_own] + [
                self.residual_of[r] for r in self.node.neighbours if absent.get(r, 0) < ABSENT_ROUNDS
            ]
            if self.round >= 1 and max(residuals) <= self.settings.tol:
                self._finish(QPStatus.SOLVED)
                return
            if self.round >= self.settings.K_max:
                self._finish(QPStatus.MAX_ITER)
                return
            if self.settings.step == "diminishing":
                self.gamma = dual_step("diminishing", self.settings.gamma0, self.round + 1, self.rows)
            if self.robust:
                out, self.residual_own = robust_dual_round(
                    self.settings.step,
                    self.state,
                    self.A_k,
                    self.rows.b,
                    self.W_row,
                    self.msgs,
                    self.gamma,
                    self.robust,
                    *self.node.polygon,
                    self.u_nom,
                    n_D=self.n_D,
                )
            else:
                out, self.residual_own = dual_round(
                    self.settings.step, self.state, self.A_k, self.rows.b, self.W_row, self.msgs, self.gamma, self.n_D
                )
            self.received.pop(self.round, None)
            self.round += 1
            self.msgs[self.node.k] = out[0]
            self.round_started = time.monotonic()
            self._send(out[0], self.residual_own)

    def _finish(self, status: QPStatus) -> None:
        self.done = True
        self.node.warm = self.msgs.copy()
        residual = float(self.residual_own) if np.isfinite(self.residual_own) else -1.0
        self.node.publish_command(
            self.key,
            self.stamp,
            self.state.u_out[0],
            status,
            self.started,
            self.round,
            residual,
            self.rows,
            self.misses,
            slack=-1.0 if self.robust else 0.0,  # a row's slack needs every dog's velocity: not known here
        )


class DogNode(Node):
    def __init__(self) -> None:
        super().__init__("dog_node")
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
            0.5,
            "Mocap seconds a dog's last status may lag the current frame before it counts as dead.",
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
        self.name = common.name
        self.sheep = [b.name for b in s.sheep]
        self.dogs = [b.name for b in s.dogs]
        if self.name not in self.dogs:
            raise ParameterError(
                f"parameter 'name': {self.name!r} is not a dog of the scenario ({', '.join(self.dogs)})"
            )
        self.k = self.dogs.index(self.name)
        self.frames = FrameAssembler(self.sheep + self.dogs, common.frame_sync)
        self.ctrl: HerdingController | None = None
        self.estimator = VelocityEstimator(len(self.dogs))
        self.setpoint_pub = self.create_publisher(TwistStamped, setpoint_topic(self.name), COMMAND_QOS)
        self.status_pub = self.create_publisher(DogStatus, STATUS_TOPIC, STATUS_QOS)
        for body in self.frames.names:
            self.create_subscription(
                PoseStamped, pose_topic(common.mocap_prefix, body), lambda m, b=body: self.on_pose(b, m), POSE_QOS
            )
        self.dual: DualRounds | None = None
        self.future: dict[int, list[DualMultipliers]] = {}
        # Liveness: every dog publishes a status per step; silence beyond liveness_timeout = dead.
        self.alive = np.ones(len(self.dogs), dtype=bool)
        self.heard: dict[int, float] = {}
        self.first_frame_t: float | None = None
        self.pending_events: list[str] = []
        self.create_subscription(DogStatus, STATUS_TOPIC, self.on_status, STATUS_QOS)
        self.create_timer(0.02, self.flush_partial_frame)
        if self.scenario.controller == "dual_subgradient":
            self.W = communication_weights(self.scenario)
            self.graph_W = self.W
            self.neighbours = [r for r in range(len(self.dogs)) if r != self.k and self.W[self.k, r] > 0]
            self.warm = np.zeros((len(self.dogs), len(self.sheep) * len(s.zone_radii)))
            self.dual_pub = self.create_publisher(DualMultipliers, DUAL_TOPIC, DUAL_QOS)
            self.create_subscription(DualMultipliers, DUAL_TOPIC, self.on_dual, DUAL_QOS)
            self.create_timer(min(0.05, settings.round_timeout / 4), self.check_round_timeout)
            self.dropped_dual = 0
            self.injected_drops = 0
            self.absent: dict[int, int] = {}  # neighbours not waited for -> rounds missed in a row
        self.get_logger().info(
            f"{self.name}: {self.scenario.controller} ({s.mode}) on {s.name} "
            f"({len(self.dogs)} dogs, {len(self.sheep)} sheep), "
            f"poses from {common.mocap_prefix} ({common.frame_sync} frames), dual K_max {settings.K_max}"
        )

    # -- frames -------------------------------------------------------------------------
    def on_pose(self, body: str, msg: PoseStamped) -> None:
        before = self.frames.dropped_nonfinite
        frame = self.frames.add(body, msg)
        if self.frames.dropped_nonfinite > before:
            self.get_logger().warning(f"dropped a non-finite or out-of-range pose of {body}", throttle_duration_sec=1.0)
        if frame is not None:
            self.on_frame(frame)

    def flush_partial_frame(self) -> None:
        frame = self.frames.flush_partial(self.pose_wait)
        if frame is not None:
            self.on_frame(frame)

    def on_status(self, msg: DogStatus) -> None:
        if msg.dog in self.dogs and msg.dog != self.name:
            r = self.dogs.index(msg.dog)
            self.heard[r] = max(self.heard.get(r, -np.inf), stamp_to_sec(msg.header.stamp))

    def check_liveness(self, t: float, x_S: np.ndarray, x_D: np.ndarray) -> None:
        """A dog is dead when its last status answers a frame more than liveness_timeout before
        this one (mocap time: a stalled simulator or a slow round does not make anyone dead)."""
        if self.first_frame_t is None:
            self.first_frame_t = t
        alive = self.alive.copy()
        for r in range(len(self.dogs)):
            if r == self.k:
                continue
            last = self.heard.get(r, self.first_frame_t)
            alive[r] = t - last <= self.liveness_timeout
        if np.array_equal(alive, self.alive):
            return
        gone = [self.dogs[r] for r in np.flatnonzero(self.alive & ~alive)]
        back = [self.dogs[r] for r in np.flatnonzero(~self.alive & alive)]
        self.alive = alive
        what = self.ctrl.set_alive(alive, x_S, x_D)
        if self.scenario.controller == "dual_subgradient":
            self.W = communication_weights(self.scenario, alive)
            self.neighbours = [r for r in range(len(self.dogs)) if r != self.k and self.W[self.k, r] > 0]
            self.warm = np.zeros_like(self.warm)
        head = f"{', '.join(gone)} silent for more than {self.liveness_timeout:g} s: counted dead" if gone else ""
        head += ("; " if head and back else "") + (f"{', '.join(back)} heard again" if back else "")
        event = f"{head}; {'; '.join(what)}"
        self.pending_events.append(event)
        self.get_logger().warning(event)

    def on_frame(self, frame) -> None:
        started = time.perf_counter()
        m = len(self.sheep)
        x_S, x_D = frame.x[:m].copy(), frame.x[m:].copy()
        stale = dict(frame.stale)
        self.stopped_stale = False
        if stale:
            age_S = np.array([stale.get(n, 0.0) for n in self.sheep])
            if max(stale.values()) > self.stale_timeout:
                self.stopped_stale = True
                self.get_logger().warning(
                    f"poses of {sorted(stale)} are {max(stale.values()):.2f} s old (> stale_timeout): stopping",
                    throttle_duration_sec=1.0,
                )
            elif self.ctrl is not None:
                x_S = predict_sheep(x_S, x_D, age_S > 0, age_S, self.scenario)  # stale dogs: held
        self.stale_now = sorted(stale)
        if self.ctrl is None:
            self.ctrl = HerdingController(self.scenario, x_S, x_D)
            if self.ctrl.robust:
                self.own_qp = RobustQP(self.ctrl.robust)
                self.polygon = speed_polygon(self.ctrl.robust.max_speed, self.ctrl.robust.sides)
            self.get_logger().info(
                f"poles p1 = {self.ctrl.poles.p1:.4g}, p2 = {self.ctrl.poles.p2:.4g}"
                + (f"; holds {self.assigned()}" if self.ctrl.dog_of is not None else "")
            )
        self.check_liveness(frame.t, x_S, x_D)
        u_est = self.estimator.update(frame.t, x_D)
        rows = self.ctrl.rows(x_S, x_D)
        if self.stopped_stale:
            self.publish_command(frame.key, frame.stamp, np.zeros(2), QPStatus.FAILED, started, 0, 0.0, rows)
            return
        c = self.scenario.controller
        robust = self.ctrl.robust
        u_nom = self.ctrl.nominal(x_S, x_D, rows) if robust else None
        if c == "centralized":  # every dog solves the whole problem and applies its own block
            r = self.ctrl.solve(rows, x_S, x_D, u_est)
            slack = r.extra.get("slack", 0.0)
            u_all, _ = saturate(np.nan_to_num(r.u), self.scenario.max_speed)  # what every dog sends
            met = bool(violation(rows, u_all) <= FEAS_TOL * max(1.0, float(np.max(np.abs(rows.b), initial=0.0))))
            self.publish_command(
                frame.key, frame.stamp, r.u[self.k], r.status, started, r.iterations, 0.0, rows, slack=slack, met=met
            )
        elif c == "one_to_one" and robust:
            u, slacks, status, iters = robust_one_to_one_dog(
                self.own_qp, rows, self.k, self.ctrl.dog_of, u_est, u_nom[self.k]
            )
            slack = float(np.max(slacks, initial=0.0))
            met = self.own_rows_met(rows, u, u_est)
            self.publish_command(frame.key, frame.stamp, u, status, started, iters, 0.0, rows, slack=slack, met=met)
        elif c == "one_to_one":
            u, feasible = one_to_one_dog(rows, self.k, self.ctrl.dog_of, u_est)
            status = QPStatus.SOLVED if feasible else QPStatus.INFEASIBLE
            met = self.own_rows_met(rows, u, u_est)
            self.publish_command(frame.key, frame.stamp, u, status, started, 0, 0.0, rows, met=met)
        else:
            if self.dual is not None and not self.dual.done:
                self.get_logger().warning("a new frame arrived before the dual rounds finished; starting over")
            u_nom_k = u_nom[self.k : self.k + 1] if robust else None
            self.dual = DualRounds(
                self, frame.key, frame.stamp, rows.normalized(), self.scenario.dual, started, u_nom_k
            )
            for msg in self.future.pop(frame.key, []):
                self._offer(msg)
            self.future = {k: v for k, v in self.future.items() if k > frame.key}
            self.dual.advance()

    def own_rows_met(self, rows, u: np.ndarray, u_est: np.ndarray) -> bool:
        """Approach 1: this dog's rows (b^H, eq. 13) with the command it sends (speed-limited)."""
        mine = np.flatnonzero(self.ctrl.dog_of[rows.sheep] == self.k)
        if mine.size == 0:
            return True
        u_sent, _ = saturate(np.nan_to_num(np.asarray(u, float))[None], self.scenario.max_speed)
        b = rows.b_H(self.k, u_est)[mine]
        return bool(np.all(rows.A[mine, self.k] @ u_sent[0] - b <= FEAS_TOL * np.maximum(1.0, np.abs(b))))

    def assigned(self) -> list[str]:
        if self.ctrl is None or self.ctrl.dog_of is None:
            return []
        return [self.sheep[i] for i in np.flatnonzero(self.ctrl.dog_of == self.k)]

    # -- dual rounds ----------------------------------------------------------------------
    def on_dual(self, msg: DualMultipliers) -> None:
        if msg.dog == self.name or msg.dog not in self.dogs:
            return
        if self.drop_dual > 0 and self.drop_rng.random() < self.drop_dual:
            self.injected_drops += 1  # fault injection: this message is lost
            return
        key = stamp_key(msg.header.stamp)
        current = self.dual.key if self.dual is not None else -1
        if key > current:
            self.future.setdefault(key, []).append(msg)  # a neighbour already on the next frame
            return
        if key < current or self.dual.done:
            self.dropped_dual += 1  # late: a finished step's round
            return
        self._offer(msg)
        self.dual.advance()

    def _offer(self, msg: DualMultipliers) -> None:
        r = self.dogs.index(msg.dog)
        if r in self.neighbours:
            self.dual.offer(r, msg.round, np.asarray(msg.mu, dtype=float), msg.residual)

    def check_round_timeout(self) -> None:
        d = self.dual
        if d is not None and not d.done and time.monotonic() - d.round_started > self.scenario.dual.round_timeout:
            d.advance(timed_out=True)

    # -- output ---------------------------------------------------------------------------
    def publish_command(
        self,
        key,
        stamp,
        u,
        status,
        started,
        iterations,
        residual,
        rows,
        missed: int = 0,
        slack: float = 0.0,
        met: bool | None = None,
    ) -> None:
        u = np.asarray(u, dtype=float)
        if not np.all(np.isfinite(u)):
            self.get_logger().error("non-finite command replaced by zero", throttle_duration_sec=1.0)
            u = np.zeros(2)
            status = QPStatus.FAILED
        u_sent, saturated = saturate(u[None], self.scenario.max_speed)
        msg = TwistStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = WORLD_FRAME
        msg.twist.linear.x, msg.twist.linear.y = float(u_sent[0, 0]), float(u_sent[0, 1])
        self.setpoint_pub.publish(msg)
        st = DogStatus(
            dog=self.name,
            controller=self.scenario.controller,
            assigned_sheep=self.assigned(),
            h_labels=[f"{self.sheep[i]}/zone_{z}" for i, z in zip(rows.sheep, rows.zone, strict=True)],
            h=[float(v) for v in rows.h],
            qp_status=int(status),
            qp_status_text=QPStatus(status).name.lower(),
            solve_time=time.perf_counter() - started,
            iterations=int(iterations),
            residual=float(residual),
            missed_rounds=int(missed),
            commanded_speed=float(np.hypot(*u)),
            saturated=bool(saturated[0]),
            mode=self.scenario.mode,
            slack=float(slack),
            stale_bodies=list(getattr(self, "stale_now", [])),
            stopped_stale=bool(getattr(self, "stopped_stale", False)),
            alive_dogs=[d for d, a in zip(self.dogs, self.alive, strict=True) if a],
            events=self.pending_events,
            barrier_met=DogStatus.BARRIER_UNKNOWN if met is None else int(met),
        )
        self.pending_events = []
        st.header.stamp = stamp
        st.header.frame_id = WORLD_FRAME
        self.status_pub.publish(st)


def main() -> None:
    run_node(DogNode)


if __name__ == "__main__":
    main()
