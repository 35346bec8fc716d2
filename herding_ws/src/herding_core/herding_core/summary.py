"""The run summary (summary.json): one type, filled the same way by the in-process engine and by
the monitor of a ROS graph.

Both hand over the frames they saw (time and every body's position) and one ``CommandRecord``
per dog command; every number of the summary is computed here from those, once:

- **clearance**: ``barrier.clearance``, a sheep's distance to a zone's edge (negative inside),
  Problem 1's measure. ``min_zone_clearance`` is its minimum over the frames and, where the
  engine sees between frames (the in-process integrator's accepted steps), over those too.
  ``breached`` is ``min_zone_clearance < 0``. ``breaches`` lists, per sheep the frames show
  inside a zone, when it was first seen in and how deep it went (``breaches``): a sheep inside
  only between two frames (seen by the in-process integrator alone) counts in ``breached`` but
  has no entry.
- **dog path length**: the length of each dog's polyline through the recorded frames, summed
  over the dogs (metres).
- **steps**: control periods simulated (``frames - 1`` when the mocap runs at the control rate).
- counts named ``*_commands`` count dog commands (one per dog per step), ``*_steps`` count steps
  in which at least one dog's command had the property.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from herding_core.barrier import clearance, hdef
from herding_core.controllers import DogCommand
from herding_core.qp import QPStatus
from herding_core.registry import distributed
from herding_core.scenario import Scenario

KNOWN_STATUS = {int(st) for st in QPStatus}
# A row's slack above this counts as a softened barrier row.
SLACK_EPS = 1e-6


@dataclass
class CommandRecord:
    """What the summary needs of one dog's command for one frame (a DogCommand, or a DogStatus)."""

    step: int  # the frame it answers, counted from the first
    dog: int
    status: int  # QPStatus
    speed_asked: float  # |u| the controller asked for, m/s
    saturated: bool
    slack: float = 0.0  # -1: not known to the dog
    barrier_met: bool | None = None
    fallback: bool | None = None  # None: not reported (the monitor's status messages do not carry it)
    nonfinite: bool = False
    stopped_stale: bool = False
    solve_time: float = 0.0
    iterations: int = 0
    graph_pieces: int = 0  # approach 2: pieces of the communication graph (0: no graph)
    # A nominal from outside (a planner's): how many of the nominals this command was to take from
    # outside were missing, so that dog's own stood. None: the command takes none from outside.
    own_nominals: int | None = None

    @classmethod
    def of(cls, step: int, dog: int, c: DogCommand, own_nominals: int | None = None) -> CommandRecord:
        return cls(
            step,
            dog,
            int(c.status),
            float(np.hypot(*c.u)),
            c.saturated,
            c.slack,
            c.barrier_met,
            c.fallback,
            c.nonfinite,
            False,
            c.solve_time,
            c.iterations,
            c.graph_pieces,
            own_nominals,
        )


def describe_graph(s: Scenario) -> str:
    """Approach 2's communication graph in words, e.g. 'ring, comm_radius 1.5 m'."""
    d = s.dual
    kind = d.graph_kind if d.graph_kind != "edges" else f"edges {[list(e) for e in d.graph or ()]}"
    return kind + (f", comm_radius {d.comm_radius:g} m" if d.comm_radius is not None else "")


def dog_path_length(x_D: np.ndarray) -> float:
    """Sum over dogs of the length of their polyline through the frames; ``x_D`` (K, n, 2)."""
    x_D = np.asarray(x_D, float)
    if x_D.shape[0] < 2:
        return 0.0
    with np.errstate(over="ignore", invalid="ignore"):  # a runaway run's path may be inf: recorded as such
        return float(np.hypot(*np.moveaxis(np.diff(x_D, axis=0), -1, 0)).sum())


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


@dataclass
class RunSummary:
    """summary.json. Keys that one engine cannot know are None there."""

    scenario: str
    source: str
    controller: str
    mode: str
    engine: str  # in_process | ros
    ended: str
    breached: bool
    min_h: float | None
    min_zone_clearance: float | None
    breaches: list[dict[str, Any]]  # per sheep seen inside a zone: when first, how deep (``breaches``)
    dog_path_length: float
    sim_time: float
    wall_time: float
    steps: int
    frames: int
    dt: float
    n_dogs: int
    n_sheep: int
    n_zones: int
    kinematics: str
    max_speed: float | None
    sheep_model: str
    max_commanded_speed: float
    steps_over_1_m_s: int
    steps_over_100_m_s: int
    speed_saturated_steps: int
    speed_saturated_commands: int
    saturated_commands_violating_barrier: int
    qp_status_counts: dict[str, int]
    infeasible_steps: int
    fallback_steps: int | None
    fallback_commands: int | None
    slack_steps: int
    slack_commands: int
    max_slack: float
    nonfinite_command_steps: int
    stopped_stale_commands: int
    solve_time_median_us: float
    solve_time_p99_us: float
    iterations_median: float
    dual_graph: str | None  # approach 2's communication graph (dual.graph, dual.comm_radius); None otherwise
    graph_pieces_max: int  # most pieces the graph fell into (1: always connected; 0: no graph)
    graph_split_steps: int  # steps in which some dog's graph was in more than one piece
    # A nominal from outside (herd run --nominal, dog_node nominal.external): commands / steps in
    # which some nominal was missing and a dog's own stood in its place; None: no nominal from outside
    own_nominal_steps: int | None
    own_nominal_commands: int | None
    extra: dict[str, Any] = field(default_factory=dict)  # engine-specific keys, merged into the top level

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.update(d.pop("extra"))
        return d


class BreachLog:
    """Breaches frame by frame, as ``breaches`` lists them: the monitor feeds it every frame it
    records and draws its entries in the live scene; ``breaches`` feeds it a run's frames."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self._entries: dict[int, dict[str, Any]] = {}  # sheep index -> its entry

    def add(self, t: float, x_S: np.ndarray) -> np.ndarray:
        """One frame (``x_S`` (m, 2); NaN where a sheep was not seen): which sheep it shows inside
        a zone (m,) bool."""
        with np.errstate(invalid="ignore"):
            clear = clearance(np.asarray(x_S, float), self.scenario.zones)  # (m, Z)
        nearest = np.nan_to_num(clear, nan=np.inf).min(axis=1)
        inside = nearest < 0.0
        for i in np.flatnonzero(inside):
            e = self._entries.get(int(i))
            if e is None:
                self._entries[int(i)] = {
                    "sheep": self.scenario.sheep[i].name,
                    "zone": int(np.argmin(np.nan_to_num(clear[i], nan=np.inf))),
                    "t_in": float(t),
                    "x_in": [float(v) for v in x_S[i]],
                    "frames_inside": 1,
                    "min_clearance": float(nearest[i]),
                }
            else:
                e["frames_inside"] += 1
                e["min_clearance"] = min(e["min_clearance"], float(nearest[i]))
        return inside

    def __len__(self) -> int:
        """How many sheep have been seen inside a zone so far."""
        return len(self._entries)

    def entries(self) -> list[dict[str, Any]]:
        """Each sheep seen inside a zone so far, in the order they got in (``breaches``)."""
        return sorted((dict(e) for e in self._entries.values()), key=lambda e: (e["t_in"], e["sheep"]))


def breaches(scenario: Scenario, t: Sequence[float], x_S: Sequence[np.ndarray] | np.ndarray) -> list[dict[str, Any]]:
    """Each sheep that the frames (``t`` (K,), ``x_S`` (K, m, 2)) show inside a protected zone, in
    the order they got in: its name, the zone it was first seen in, that frame's time ``t_in`` and
    position ``x_in``, how many frames showed it inside, and its deepest clearance over the frames
    (``barrier.clearance``, negative: metres past the zone's edge). summary.json, ``herd run``'s
    line, the trajectories plot and the monitor's live scene (``BreachLog``) all take it from here."""
    log = BreachLog(scenario)
    for k, x in enumerate(np.asarray(x_S, float).reshape(len(t), len(scenario.sheep), 2)):
        log.add(t[k], x)
    return log.entries()


def summarize(
    scenario: Scenario,
    engine: str,
    t: Sequence[float],
    x_S: Sequence[np.ndarray],
    x_D: Sequence[np.ndarray],
    commands: Sequence[CommandRecord],
    ended: str,
    wall_time: float,
    between_frames_clearance: float | None = None,
    **extra: Any,
) -> RunSummary:
    """The summary of a run from its frames (``t`` (K,), ``x_S`` (K, m, 2), ``x_D`` (K, n, 2);
    a missing body may be NaN) and its dog commands."""
    s = scenario
    zones = s.zones
    xs = np.asarray(x_S, float).reshape(len(t), len(s.sheep), 2)
    xd = np.asarray(x_D, float).reshape(len(t), len(s.dogs), 2)
    with np.errstate(invalid="ignore"):
        h = np.array([hdef(f, zones, s.r) for f in xs]) if len(t) else np.zeros(0)
        clear = np.array([clearance(f, zones) for f in xs]) if len(t) else np.zeros(0)
    min_clear = float(np.nanmin(clear)) if clear.size and np.isfinite(clear).any() else math.inf
    if between_frames_clearance is not None:
        min_clear = min(min_clear, float(between_frames_clearance))
    steps = {c.step for c in commands}

    def per_step(pred: Callable[[CommandRecord], bool]) -> int:
        return len({c.step for c in commands if pred(c)})

    def count(pred: Callable[[CommandRecord], bool]) -> int:
        return sum(1 for c in commands if pred(c))

    solve = [c.solve_time for c in commands]
    iters = [c.iterations for c in commands]
    asked = [c.speed_asked for c in commands]
    reported_fallback = any(c.fallback is not None for c in commands) or not commands
    from_outside = any(c.own_nominals is not None for c in commands)
    status_counts = {st.name.lower(): 0 for st in QPStatus}
    for c in commands:  # a number outside QPStatus counts as failed
        status_counts[QPStatus(c.status).name.lower() if c.status in KNOWN_STATUS else "failed"] += 1
    return RunSummary(
        scenario=s.name,
        source=s.source,
        controller=s.controller,
        mode=s.mode,
        engine=engine,
        ended=ended,
        breached=bool(min_clear < 0.0),
        min_h=float(np.nanmin(h)) if h.size and np.isfinite(h).any() else None,
        min_zone_clearance=_finite_or_none(min_clear),
        breaches=breaches(s, t, xs),
        dog_path_length=dog_path_length(xd),
        sim_time=float(t[-1]) if len(t) else 0.0,
        wall_time=float(wall_time),
        steps=round(float(t[-1]) / s.dt) if len(t) else 0,  # control periods (frames may come faster)
        frames=len(t),
        dt=s.dt,
        n_dogs=len(s.dogs),
        n_sheep=len(s.sheep),
        n_zones=len(s.zone_radii),
        kinematics=s.kinematics,
        max_speed=s.max_speed,
        sheep_model=s.sheep_model,
        max_commanded_speed=float(max(asked, default=0.0)),
        steps_over_1_m_s=per_step(lambda c: c.speed_asked > 1.0),
        steps_over_100_m_s=per_step(lambda c: c.speed_asked > 100.0),
        speed_saturated_steps=per_step(lambda c: c.saturated),
        speed_saturated_commands=count(lambda c: c.saturated),
        saturated_commands_violating_barrier=count(lambda c: c.saturated and c.barrier_met is False),
        qp_status_counts=status_counts,
        infeasible_steps=per_step(lambda c: c.status in (QPStatus.INFEASIBLE, QPStatus.FAILED)),
        fallback_steps=per_step(lambda c: bool(c.fallback)) if reported_fallback else None,
        fallback_commands=count(lambda c: bool(c.fallback)) if reported_fallback else None,
        slack_steps=per_step(lambda c: c.slack > SLACK_EPS),
        slack_commands=count(lambda c: c.slack > SLACK_EPS),
        max_slack=float(max((c.slack for c in commands), default=0.0)),
        nonfinite_command_steps=per_step(lambda c: c.nonfinite),
        stopped_stale_commands=count(lambda c: c.stopped_stale),
        solve_time_median_us=float(np.median(solve) * 1e6) if solve else 0.0,
        solve_time_p99_us=float(np.percentile(solve, 99) * 1e6) if solve else 0.0,
        iterations_median=float(np.median(iters)) if iters else 0.0,
        dual_graph=describe_graph(s) if distributed(s.controller) else None,
        graph_pieces_max=max((c.graph_pieces for c in commands), default=0),
        graph_split_steps=per_step(lambda c: c.graph_pieces > 1),
        own_nominal_steps=per_step(lambda c: bool(c.own_nominals)) if from_outside else None,
        own_nominal_commands=count(lambda c: bool(c.own_nominals)) if from_outside else None,
        extra={"commanded_steps": len(steps), **extra},
    )
