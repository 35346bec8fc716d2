"""The in-process closed loop: the same core as the ROS graph, with no transport.

Every dt the controller sees the frame, its commands are held for the period, and the world
is integrated accurately over it (``World``). The result is a ``Run``: every frame, command,
barrier value and solver outcome, ready for ``outputs.write_run``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from herding_control.barrier import hdef
from herding_control.controllers import QPStatus
from herding_control.estimation import VelocityEstimator
from herding_control.herding import HerdingController
from herding_control.scenario import Scenario
from herding_control.unicycle import Khepera, saturate, si_to_unicycle, unicycle_to_wheels
from herding_sim.integrate import IntegrationError
from herding_sim.world import World


@dataclass
class Run:
    scenario: Scenario
    t: list[float] = field(default_factory=list)
    x_S: list[np.ndarray] = field(default_factory=list)
    x_D: list[np.ndarray] = field(default_factory=list)
    theta: list[np.ndarray] = field(default_factory=list)
    h: list[np.ndarray] = field(default_factory=list)  # (m, Z) per frame
    u_cmd: list[np.ndarray] = field(default_factory=list)  # (n, 2) world velocity sent, per step
    speed_asked: list[np.ndarray] = field(default_factory=list)  # (n,) |u| the controller asked for
    status: list[int] = field(default_factory=list)
    solve_time: list[float] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    fallback: list[bool] = field(default_factory=list)
    slack: list[float] = field(default_factory=list)  # robust mode: largest barrier-row slack per step
    path_length: float = 0.0
    min_clearance: float = np.inf
    substeps: int = 0
    nonfinite_commands: int = 0
    wall_time: float = 0.0
    ended: str = "completed"
    notes: list[str] = field(default_factory=list)
    poles: dict = field(default_factory=dict)
    assignment: dict = field(default_factory=dict)

    def summary(self) -> dict:
        s = self.scenario
        h = np.array(self.h)
        asked = np.array(self.speed_asked) if self.speed_asked else np.zeros((0, len(s.dogs)))
        status = np.array(self.status, dtype=int)
        breached = bool(self.min_clearance < 0.0)
        return {
            "scenario": s.name,
            "source": s.source,
            "controller": s.controller,
            "engine": "in_process",
            "ended": self.ended,
            "breached": breached,
            "min_h": float(h.min()) if h.size else None,
            "min_zone_clearance": float(self.min_clearance),
            "dog_path_length": float(self.path_length),
            "sim_time": float(self.t[-1]) if self.t else 0.0,
            "wall_time": float(self.wall_time),
            "steps": len(self.status),
            "dt": s.dt,
            "n_dogs": len(s.dogs),
            "n_sheep": len(s.sheep),
            "n_zones": len(s.zone_radii),
            "kinematics": s.kinematics,
            "max_speed": s.max_speed,
            "poles": self.poles,
            "assignment": self.assignment,
            "max_commanded_speed": float(asked.max()) if asked.size else 0.0,
            "steps_over_1_m_s": int((asked.max(axis=1) > 1.0).sum()) if asked.size else 0,
            "steps_over_100_m_s": int((asked.max(axis=1) > 100.0).sum()) if asked.size else 0,
            "speed_saturated_steps": int((asked.max(axis=1) > s.max_speed).sum()) if asked.size and s.max_speed else 0,
            "qp_status_counts": {st.name.lower(): int((status == st).sum()) for st in QPStatus},
            "fallback_steps": int(np.sum(self.fallback)),
            "mode": s.mode,
            "slack_steps": int(np.sum(np.array(self.slack) > 1e-6)),
            "max_slack": float(max(self.slack, default=0.0)),
            "nonfinite_command_steps": int(self.nonfinite_commands),
            "solve_time_median_us": float(np.median(self.solve_time) * 1e6) if self.solve_time else 0.0,
            "solve_time_p99_us": float(np.percentile(self.solve_time, 99) * 1e6) if self.solve_time else 0.0,
            "iterations_median": float(np.median(self.iterations)) if self.iterations else 0.0,
            "integrator_substeps": int(self.substeps),
            "notes": self.notes,
        }


def simulate(scenario: Scenario, progress=None) -> Run:
    """Run a scenario in-process. ``progress(t)`` is called after every step, if given."""
    s = scenario
    wall0 = time.perf_counter()
    run = Run(s)
    theta0 = np.array([d.heading for d in s.dogs], float)
    world = World(s.x_S0, s.x_D0, theta0, s.x_G, s.gains, s.zone_centers, s.zone_radii, s.kinematics, s.sheep_max_speed)
    ctrl = HerdingController(s)
    run.poles = {
        "p1": ctrl.poles.p1,
        "p2": ctrl.poles.p2,
        "alpha": ctrl.poles.alpha,
        "beta": ctrl.poles.beta,
        "p1_bound": ctrl.poles.p1_bound,
        "p2_bound": ctrl.poles.p2_bound,
        "problems": ctrl.poles.problems(),
    }
    if ctrl.dog_of is not None:
        run.assignment = {s.sheep[i].name: s.dogs[k].name for i, k in enumerate(ctrl.dog_of)}
    estimator = VelocityEstimator(len(s.dogs))
    robot = Khepera()
    zones = ctrl.zones

    def record_frame(t: float) -> None:
        st = world.state
        run.t.append(t)
        run.x_S.append(st.x_S.copy())
        run.x_D.append(st.x_D.copy())
        run.theta.append(st.theta.copy())
        run.h.append(hdef(st.x_S, zones, s.r))

    record_frame(0.0)
    for k in range(s.steps):
        t = k * s.dt
        st = world.state
        u_est = estimator.update(t, st.x_D)
        # The faithful controllers can ask for speeds near the float range (runaway feedback);
        # overflow then shows up as a non-finite command, which is recorded below.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            result, _rows = ctrl.step(st.x_S, st.x_D, u_est)
        u = result.u
        if not np.all(np.isfinite(u)):
            run.nonfinite_commands += 1
            if run.nonfinite_commands == 1:
                run.notes.append(f"t={t:.3f}: first non-finite command (replaced by zero; see nonfinite_command_steps)")
            u = np.where(np.isfinite(u), u, 0.0)
        run.speed_asked.append(np.hypot(u[:, 0], u[:, 1]))
        u_sent, _ = saturate(u, s.max_speed)
        if s.kinematics == "unicycle":
            v, w = si_to_unicycle(u_sent, st.theta, s.lookahead)
            _, _, v, w, _ = unicycle_to_wheels(v, w, robot)
            command = np.stack([v, w], axis=1)
            run.path_length += float(np.abs(v).sum() * s.dt)
        else:
            command = u_sent
            with np.errstate(over="ignore"):  # a runaway run's path length may be inf; recorded as such
                run.path_length += float(np.hypot(u_sent[:, 0], u_sent[:, 1]).sum() * s.dt)
        run.u_cmd.append(u_sent.copy())
        run.status.append(int(result.status))
        run.solve_time.append(result.solve_time)
        run.iterations.append(result.iterations)
        run.fallback.append(bool(result.fallback))
        run.slack.append(float(result.extra.get("slack", 0.0)))
        try:
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                world.advance(s.dt, command)
        except IntegrationError as e:
            run.ended = "integration_failed"
            run.notes.append(f"t={t:.3f}: integrator stopped: {e}")
            break
        if not (np.all(np.isfinite(world.state.x_S)) and np.all(np.isfinite(world.state.x_D))):
            run.ended = "diverged"
            run.notes.append(f"t={t:.3f}: state became non-finite")
            break
        record_frame((k + 1) * s.dt)
        if progress is not None:
            progress((k + 1) * s.dt)
    run.min_clearance = float(world.min_clearance)
    run.substeps = world.substeps
    run.wall_time = time.perf_counter() - wall0
    return run
