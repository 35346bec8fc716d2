"""The in-process closed loop: the same core as the ROS graph, with no transport.

Every dt the controller sees the frame, its commands are held for the period, and the world
is integrated accurately over it (``World``). The result is a ``Run``: every frame, command,
barrier value and solver outcome, ready for ``outputs.write_run``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from herding_core.barrier import hdef
from herding_core.controllers import DogCommand
from herding_core.estimation import STALE_TIMEOUT, VelocityEstimator, stamp_ns, stamp_time
from herding_core.herding import HerdingController, positions_seen, velocities
from herding_core.integrate import IntegrationError
from herding_core.pose import heading_read_back
from herding_core.qp import QPStatus
from herding_core.scenario import Scenario
from herding_core.summary import CommandRecord, summarize
from herding_core.unicycle import Khepera, si_to_unicycle, unicycle_to_wheels
from herding_core.world import World, mocap_dropout, mocap_noise, scenario_world


@dataclass
class Run:
    scenario: Scenario
    t: list[float] = field(default_factory=list)
    x_S: list[np.ndarray] = field(default_factory=list)
    x_D: list[np.ndarray] = field(default_factory=list)
    theta: list[np.ndarray] = field(default_factory=list)
    yaw: list[np.ndarray] = field(default_factory=list)  # (m + n,) every body's yaw as reported, per frame
    x_seen: list[np.ndarray] = field(default_factory=list)  # (m + n, 2) the mocap's noisy poses (world.pose_noise)
    h: list[np.ndarray] = field(default_factory=list)  # (m, Z) per frame
    commands: list[list[DogCommand]] = field(default_factory=list)  # every dog's command, per step
    min_clearance: float = np.inf  # over every accepted integrator step (between frames too)
    substeps: int = 0
    wall_time: float = 0.0
    ended: str = "completed"
    notes: list[str] = field(default_factory=list)
    poles: dict = field(default_factory=dict)
    assignment: dict = field(default_factory=dict)
    nominal_from_outside: bool = False  # simulate(nominal=...): every step's nominal was given
    # estimation.herd: online: (t, value, std) of the learnt herd (learn.NAMES) after each frame acted on
    herd: list[tuple[float, np.ndarray, np.ndarray]] = field(default_factory=list)

    @property
    def u_cmd(self) -> list[np.ndarray]:
        """(n, 2) world velocities sent (speed-limited), per step."""
        return [velocities(c, sent=True) for c in self.commands]

    @property
    def speed_asked(self) -> list[np.ndarray]:
        """(n,) |u| the controller asked for, per step."""
        return [np.hypot(*velocities(c).T) for c in self.commands]

    def summary(self) -> dict:
        own = 0 if self.nominal_from_outside else None  # a given nominal is finite at every step
        records = [CommandRecord.of(k, j, c, own) for k, step in enumerate(self.commands) for j, c in enumerate(step)]
        return summarize(
            self.scenario,
            "in_process",
            self.t,
            self.x_S,
            self.x_D,
            records,
            self.ended,
            self.wall_time,
            between_frames_clearance=self.min_clearance,
            poles=self.poles,
            assignment=self.assignment,
            integrator_substeps=int(self.substeps),
            notes=self.notes,
        ).to_dict()


def simulate(
    scenario: Scenario,
    progress: Callable[[float], None] | None = None,
    replay: np.ndarray | None = None,
    nominal: np.ndarray | None = None,
) -> Run:
    """Run a scenario in-process. ``progress(t)`` is called after every step, if given.

    ``replay`` (steps, n, 2): world velocities the dogs send, one per control period, in place
    of the controller's (a witness, herding_research/witness.py); each within robot.max_speed. They
    take the same path to the world as a controller's (a unicycle's map and wheel limits).

    ``nominal`` (steps, n, 2), robust mode: the nominal of each control period's QP, in place of
    the guard's (a plan made elsewhere, with the barrier rows, their slack and the speed polygons
    keeping the last word)."""
    s = scenario
    if replay is not None and nominal is not None:
        raise ValueError(f"{s.source}: a replay sends its velocities as they are; give a replay or a nominal")
    if replay is not None:
        replay = _checked_replay(s, replay)
    if nominal is not None:
        if s.mode != "robust":
            raise ValueError(f"{s.source}: a nominal is the robust QP's (mode: robust); got mode {s.mode}")
        nominal = _checked_steps(s, nominal, "nominal")
    wall0 = time.perf_counter()
    run = Run(s, nominal_from_outside=nominal is not None)
    theta0 = np.array([d.heading for d in s.dogs], float)
    world = scenario_world(s, theta0, s.dt)
    zones = s.zones
    m = len(s.sheep)
    # the dogs do not see the truth: the mocap's noise, its latency, or bodies it lost (world.dropout)
    noisy = any(s.world.pose_noise) or world.latency is not None or s.world.dropout > 0
    last = np.full((m + len(s.dogs), 2), np.nan)  # each body's last pose the mocap published, and its stamp
    last_key = np.zeros(m + len(s.dogs), dtype=np.int64)

    def record_frame(t: float) -> None:
        """The frame at t: the truth, and every body's pose as the mocap publishes it (with
        world.pose_noise and world.latency), which the dogs act on at the step that starts at t."""
        st = world.state
        run.t.append(t)
        run.x_S.append(st.x_S.copy())
        run.x_D.append(st.x_D.copy())
        run.theta.append(st.theta.copy())
        seen = world.seen(t)  # with world.latency, the state at the frame's capture time
        yaw = world.yaws(seen)
        if noisy:
            key = stamp_ns(t)
            dx, dyaw = mocap_noise(s.world.seed, key, m + len(s.dogs), *s.world.pose_noise)
            x, yaw = np.vstack([seen.x_S, seen.x_D]) + dx, yaw + dyaw
            present = mocap_dropout(s.world.seed, key, m + len(s.dogs), s.world.dropout)
            last[present], last_key[present] = x[present], key
            x[~present], yaw[~present] = np.nan, np.nan  # not in the frame (trajectory.csv has no row)
            run.x_seen.append(x)
        run.yaw.append(yaw)
        run.h.append(hdef(st.x_S, zones, s.r))

    record_frame(0.0)
    # the poles and approach 1's assignment are fixed from the first frame as the dogs see it (a dog
    # node builds its controller from the first frame it receives: with world.pose_noise, a noisy one)
    ctrl = HerdingController(s, run.x_seen[0][:m], run.x_seen[0][m:]) if noisy else HerdingController(s)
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
    estimator = VelocityEstimator(len(s.dogs), s.estimation.dog_velocity_frames)
    robot = Khepera()
    theta_last = run.yaw[0][m:]
    for k in range(s.steps):
        t = k * s.dt
        st = world.state
        # what the dogs see of the frame just recorded: the truth, or the mocap's poses of it (a body
        # it lost: its last pose, a sheep's predicted over its age, as a dog node takes a frame)
        stopped = False
        age: np.ndarray = np.zeros(m + len(s.dogs))
        if noisy:
            age = (stamp_ns(t) - last_key) * 1e-9
            x_S, x_D, stopped = positions_seen(last[:m].copy(), last[m:].copy(), age, STALE_TIMEOUT, ctrl.model)
        else:
            x_S, x_D = st.x_S, st.x_D
        u_est = estimator.update(stamp_time(t), x_D)  # the frame's time as its stamp gives it
        ctrl.observe(stamp_time(t), x_S, x_D, age[:m] == 0)  # the herd learnt from it (estimation.herd: online)
        if ctrl.learner is not None:
            run.herd.append((t, *ctrl.learner.readable()))
        # The faithful controllers can ask for speeds near the float range (runaway feedback);
        # overflow then shows up as a non-finite command, replaced by zero and recorded.
        if replay is not None:
            commands = [DogCommand(u, u, False, QPStatus.SOLVED) for u in replay[k]]
        else:
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                commands, _ = ctrl.step(x_S, x_D, u_est, None if nominal is None else nominal[k])
            if stopped:  # a pose older than the stale timeout: every dog stops (a dog node does so)
                commands = [ctrl.controller.command(np.zeros(2), QPStatus.FAILED, 0.0) for _ in commands]
        if any(c.nonfinite for c in commands) and not any(c.nonfinite for step in run.commands for c in step):
            run.notes.append(f"t={t:.3f}: first non-finite command (replaced by zero; see nonfinite_command_steps)")
        run.commands.append(commands)
        u_sent = velocities(commands, sent=True)
        if s.kinematics == "unicycle":
            # each dog's heading as its bridge reads it from the mocap pose (yaw, as a quaternion)
            yaw_seen = np.where(np.isnan(run.yaw[-1][m:]), theta_last, run.yaw[-1][m:])  # a lost pose: the last
            theta_last = yaw_seen
            theta_read = np.array([heading_read_back(float(a)) for a in yaw_seen])
            v, w = si_to_unicycle(u_sent, theta_read, s.lookahead)
            _, _, v, w, _ = unicycle_to_wheels(v, w, robot)
            command = np.stack([v, w], axis=1)
        else:
            command = u_sent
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


def _checked_steps(s: Scenario, U: np.ndarray, what: str) -> np.ndarray:
    """``U`` as (steps, n, 2) finite velocities, or ValueError naming ``what`` it was to be."""
    U = np.asarray(U, float)
    if U.shape != (s.steps, len(s.dogs), 2) or not np.all(np.isfinite(U)):
        raise ValueError(f"{s.source}: a {what} is {s.steps} finite velocities of {len(s.dogs)} dogs; got {U.shape}")
    return U


def load_velocities(s: Scenario, path: str | Path, what: str = "nominal") -> np.ndarray:
    """A file of the dogs' velocities, one per control period: a .npy of shape (steps, dogs, 2)
    (m/s, the world frame; what ``herd winnable --search`` writes as velocities.npy), checked as
    ``simulate`` checks its ``nominal``/``replay``. ValueError naming the file and the problem."""
    path = Path(path)
    try:
        U = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: not a .npy array of velocities ({e})") from None
    try:
        return _checked_steps(s, U, what)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def _checked_replay(s: Scenario, replay: np.ndarray) -> np.ndarray:
    U = _checked_steps(s, replay, "replay")
    if s.max_speed is not None and np.hypot(U[..., 0], U[..., 1]).max() > s.max_speed * (1 + 1e-9):
        raise ValueError(f"{s.source}: a replayed velocity exceeds robot.max_speed ({s.max_speed} m/s)")
    return U


def clearance_without_dogs(scenario: Scenario, distance: float = 60.0) -> float:
    """The smallest clearance the sheep reach with the dogs taken away: every dog parked
    ``distance`` m off, standing still, the world integrated as in ``simulate``. Negative: the
    sheep walk into a zone by themselves (every library scenario must be such a case)."""
    s = scenario
    far = np.array([[distance + 3.0 * i, distance] for i in range(len(s.dogs))])
    world = World(s.x_S0, far, np.zeros(len(s.dogs)), s.world_sheep_model(), s.zones, s.kinematics, s.world.sheep_lag)
    command = np.zeros((len(s.dogs), 2))
    for _ in range(s.steps):
        world.advance(s.dt, command)
    return float(world.min_clearance)
