"""Scenario files (INTERFACES.md): load, check every key, and fill documented defaults.

A scenario is refused before anything runs, with a message naming the file, the key and
what is wrong. The result is a frozen ``Scenario`` that every node and the simulator share.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from herding_core.barrier import Zones, clearance
from herding_core.dynamics import SHEEP_MODELS, SheepGains, SheepModel
from herding_core.learn import CAP_MODELS, GUARD_MODELS, HERD_MODES, EstimationSettings

MODES = ("faithful", "robust")
KINEMATICS = ("single_integrator", "unicycle")
DUAL_STEPS = ("diminishing", "accelerated", "relay")
DUAL_RELIABILITY = ("reliable", "best_effort")  # QoS of /herding/dual (herding_ros.qos.dual_qos)
GRAPH_KINDS = ("complete", "ring", "path", "star")
GAINS = tuple(f.name for f in fields(SheepGains))  # eq. (1)'s: k_S, k_G, k_D, R_S
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
# Bodies closer than this at the start are "on top of each other" (1/d^3 couplings blow up).
MIN_SEPARATION = 0.05
# A goal or body further than this from the origin is not an arena coordinate (metres).
MAX_COORDINATE = 1000.0


class ScenarioError(ValueError):
    """A scenario file that cannot be run; the message names the file and the key."""


@dataclass(frozen=True)
class Body:
    name: str
    position: tuple[float, float]
    heading: float = 0.0


@dataclass(frozen=True)
class DualSettings:
    """Approach 2 (Algorithm 1) settings."""

    K_max: int = 500  # rounds per control step at most
    tol: float = 1e-4  # stop when no dog's output moves more than this in a round, m/s
    step: str = "accelerated"  # the paper's 'diminishing' (gamma0 / t), or 'relay' (any graph, exact)
    gamma0: float = 1.0
    graph: tuple[tuple[str, str], ...] | None = None  # communication edges; None = complete graph
    graph_kind: str = "complete"  # how the edges were given: complete | ring | path | star | edges
    comm_radius: float | None = None  # m: only dogs this close talk (recomputed every frame)
    round_timeout: float = 0.25  # s to wait for a neighbour's round before using its last value
    # /herding/dual's QoS: 'reliable' (the contract's default) or 'best_effort' (no acknowledgements:
    # cheaper on one computer; a lost round costs a round_timeout, never agreement)
    reliability: str = "reliable"


@dataclass(frozen=True)
class PredictSettings:
    """Scenario key ``robust.predict``: the predictive guard above the barrier (predict.py)."""

    horizon: float = 3.0  # s of look-ahead, at most
    step: float = 0.1  # s, the rollout's Euler step
    directions: int = 8  # headings of the top-speed legs sampled per dog
    holds: tuple[float, ...] = (0.3, 0.8, 1.5)  # s each leg is held before the guard nominal takes over
    turns: tuple[float, ...] = (30.0, 60.0)  # degrees the guard direction is turned, both ways
    clearance: float = 0.15  # m: a predicted sheep nearer a zone's edge than this costs (squared)
    margin: float = 1.0e-6  # m^2: a plan replaces the guard nominal only when it costs this much less


@dataclass(frozen=True)
class RobustSettings:
    """Scenario key ``robust`` (used when ``mode: robust``; see robust.py). ``max_speed`` is the
    dogs' top speed, robot.max_speed, filled in by ``Scenario.robust_settings``."""

    max_speed: float | None = None  # m/s
    slack_weight: float = 1.0e3  # L1 weight on a barrier row's slack (normalized rows, m/s)
    margin: float = 0.0  # tightening of every normalized row, m/s
    sides: int = 16  # sides of the speed polygon inscribed in the speed disc
    guard_distance: float = 0.2  # m; 0 = the paper's min-norm objective, else the guard nominal
    guard_gain: float = 2.0  # 1/s
    # degrees every dog's guard direction is turned round its sheep, towards the side of the zone
    # the herd is on (robust.herd_side): the dogs push the herd as one round that side; 0: off
    herd_turn: float = 0.0
    predict: PredictSettings | None = None  # the predictive guard; None (default): off


@dataclass(frozen=True)
class WorldSettings:
    """Scenario key ``world``: where the simulated world is not the controllers' model. Only the
    simulator reads it (the in-process world and sheep_sim alike); the controllers never do, so
    that a herd unlike the model can be tried against them. Each default is the model itself."""

    gains: SheepGains | None = None  # the herd's true eq. (1) gains; None: the scenario's
    goal: tuple[float, float] | None = None  # the herd's true goal x_G; None: the scenario's
    sheep_max_speed: float | None = None  # the sheep robots' true top speed (m/s); None: robot.sheep_max_speed
    sheep_lag: float = 0.0  # s: each sheep's velocity follows its eq. (1) velocity through a first-order lag
    pose_noise: tuple[float, float] = (0.0, 0.0)  # std of the mocap's Gaussian noise: position (m), yaw (rad)
    seed: int = 0  # of the noise and latency: a frame's are drawn from (seed, its stamp), the same in every engine
    latency: tuple[float, float] = (0.0, 0.0)  # s: how old a frame's poses are when the dogs get it: mean, jitter (std)
    dropout: float = 0.0  # the probability that a body is missing from a frame (after frame 0; seeded per frame)
    # (t, ((gain, factor), ...)): at t (s) the herd's gains are multiplied by these factors
    change: tuple[float, tuple[tuple[str, float], ...]] | None = None
    # (every, ((x, y), ...)): every `every` s the herd's goal moves to the next of these points, in
    # turn and round again (a long run whose herd keeps working: scripts/bench soak)
    goal_moves: tuple[float, tuple[tuple[float, float], ...]] | None = None

    @property
    def is_model(self) -> bool:
        """The world is exactly the controllers' model."""
        return self == WorldSettings()


@dataclass(frozen=True)
class Scenario:
    name: str
    controller: str
    duration: float
    dt: float
    gains: SheepGains
    r: float  # barrier buffer, eq. (3)
    p1: float | None  # None = auto from the initial state, eqs. (5), (7)
    p2: float | None
    goal: tuple[float, float]
    zone_centers: tuple[tuple[float, float], ...]
    zone_radii: tuple[float, ...]
    sheep: tuple[Body, ...]
    dogs: tuple[Body, ...]
    kinematics: str = "single_integrator"
    max_speed: float | None = None  # dogs' top speed, m/s; None = unlimited (the paper)
    lookahead: float = 0.05  # near-identity map distance d for unicycles, m
    sheep_max_speed: float | None = None  # sheep top speed, m/s; None = eq. (1) unsaturated
    description: str = ""
    snapshots: tuple[float, ...] = ()  # times (s) of the snapshot panels; () = four, evenly spaced
    dual: DualSettings = field(default_factory=DualSettings)
    mode: str = "faithful"  # the paper's controllers as printed, or with the speed limit inside (robust.py)
    robust: RobustSettings = field(default_factory=RobustSettings)
    sheep_model: str = "boids"  # the herd model (dynamics.SHEEP_MODELS); eq. (1) by default
    world: WorldSettings = field(default_factory=WorldSettings)  # the simulated herd, where not the model
    estimation: EstimationSettings = field(default_factory=EstimationSettings)  # the herd learnt online (learn.py)
    source: str = "<memory>"

    def make_sheep_model(self) -> SheepModel:
        """The herd model of this scenario, with the sheep's top speed (robot.sheep_max_speed): what
        the controllers know of the herd."""
        return SHEEP_MODELS[self.sheep_model](self.gains, self.x_G, self.sheep_max_speed)

    def world_sheep_model(self, changed: bool = False, goal: Sequence[float] | None = None) -> SheepModel:
        """The herd the simulator moves: the model, with what ``world`` says differs; with
        ``changed``, after world.change; with ``goal``, walking there (world.goal_moves)."""
        w = self.world
        gains = w.gains or self.gains
        if changed and w.change is not None:
            gains = replace(gains, **{k: getattr(gains, k) * f for k, f in w.change[1]})
        if goal is None:
            goal = w.goal if w.goal is not None else self.goal
        return SHEEP_MODELS[self.sheep_model](
            gains,
            np.array(goal, dtype=float),
            w.sheep_max_speed if w.sheep_max_speed is not None else self.sheep_max_speed,
        )

    def world_models(self) -> list[tuple[float, SheepModel]]:
        """The herd's changes within the run, in time order: (t, the herd the simulator moves from
        t on), from world.change (its gains) and world.goal_moves (its goal); [] for a steady herd."""
        w = self.world
        times = set()
        if w.change is not None:
            times.add(w.change[0])
        if w.goal_moves is not None:
            every = w.goal_moves[0]
            times.update(j * every for j in range(1, math.ceil(self.duration / every)) if j * every < self.duration)
        out = []
        for t in sorted(times):
            goal = None
            if w.goal_moves is not None and t >= w.goal_moves[0] - 1e-9:
                every, points = w.goal_moves
                goal = points[(math.floor(t / every + 1e-9) - 1) % len(points)]
            out.append((t, self.world_sheep_model(w.change is not None and t >= w.change[0], goal)))
        return out

    def with_world_scale(self, scale: dict[str, float]) -> Scenario:
        """The scenario whose world's herd has the model's gains times ``scale`` (gain name ->
        factor; ``herd run --world-scale k_S=2,k_D=0.3``). ScenarioError names a bad gain or factor."""
        base = self.world.gains or self.gains
        for k, f in scale.items():
            if k not in GAINS:
                raise ScenarioError(f"{self.source}: world scale: unknown gain {k!r} (known: {', '.join(GAINS)})")
            if not (math.isfinite(f) and f > 0):
                raise ScenarioError(f"{self.source}: world scale: {k} must be scaled by a number > 0, got {f!r}")
        gains = replace(base, **{k: getattr(base, k) * f for k, f in scale.items()})
        return self.with_(world=replace(self.world, gains=gains))

    def with_world(self, via: str = "", **changes: Any) -> Scenario:
        """The scenario with these ``world`` keys set (sheep_lag, dropout, latency as (mean, jitter),
        pose_noise as (position, yaw)), each checked as the scenario file's is. ScenarioError names
        the key, and ``via`` (the command-line flag that set it, say) in place of the file."""
        for key, value in changes.items():
            if key not in _WORLD_OVERRIDES:
                raise ScenarioError(f"{via or self.source}: world key {key!r} cannot be set here")
            if why := _WORLD_OVERRIDES[key](value, self.duration):
                raise ScenarioError(f"{via or self.source}: key 'world.{key}': {why}")
        return self.with_(world=replace(self.world, **changes))

    def robust_settings(self) -> RobustSettings:
        """The robust controllers' settings (mode: robust); the top speed is robot.max_speed."""
        if self.max_speed is None:
            raise ValueError(f"{self.source}: mode robust needs robot.max_speed")
        return replace(self.robust, max_speed=self.max_speed)

    @property
    def zones(self) -> Zones:
        return Zones.of(self.zone_centers, self.zone_radii)

    @property
    def x_S0(self) -> np.ndarray:
        return np.array([b.position for b in self.sheep], dtype=float).reshape(-1, 2)

    @property
    def x_D0(self) -> np.ndarray:
        return np.array([b.position for b in self.dogs], dtype=float).reshape(-1, 2)

    @property
    def x_G(self) -> np.ndarray:
        return np.array(self.goal, dtype=float)

    @property
    def steps(self) -> int:
        return round(self.duration / self.dt)

    def period(self, t: float) -> int:
        """The control period of mocap time t (s): k for k dt <= t < (k + 1) dt, the one grid of
        every dog and of a planner's nominals. Algorithm 1's messages are grouped by it, so dogs
        that acted on different frames of one period (the mocap faster than control) still run
        one step together; nominal_player sends the file's row k for every frame of period k."""
        return math.floor(t / self.dt + 1e-6)

    def with_(self, **changes: Any) -> Scenario:
        return replace(self, **changes)


class _Reader:
    """Reads one mapping, remembering which keys were used, and names keys in errors."""

    def __init__(self, source: str, where: str, data: Any):
        self.source, self.where = source, where
        if not isinstance(data, dict):
            self.fail(f"must be a mapping, got {type(data).__name__}")
        self.data = data
        self.used: set[str] = set()

    def key(self, k: str) -> str:
        return f"{self.where}.{k}" if self.where else k

    def fail(self, msg: str, key: str | None = None) -> None:
        where = key if key is not None else (self.where or "(top level)")
        raise ScenarioError(f"{self.source}: key '{where}': {msg}")

    def has(self, k: str) -> bool:
        return k in self.data

    def raw(self, k: str, default: Any = ..., required: bool = False) -> Any:
        self.used.add(k)
        if k not in self.data:
            if required or default is ...:
                self.fail("missing (required)", self.key(k))
            return default
        return self.data[k]

    def number(self, k: str, default: Any = ..., *, positive: bool = False, nonneg: bool = False) -> float:
        return _number(self, self.key(k), self.raw(k, default), positive=positive, nonneg=nonneg)

    def optional_number(self, k: str, *, positive: bool = False) -> float | None:
        """A number, or None where the key is absent or null."""
        v = self.raw(k, None)
        return None if v is None else _number(self, self.key(k), v, positive=positive)

    def string(self, k: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        v = self.raw(k, default)
        if not isinstance(v, str):
            self.fail(f"must be a string, got {v!r}", self.key(k))
        if choices and v not in choices:
            self.fail(f"must be one of {', '.join(choices)}; got {v!r}", self.key(k))
        return v

    def point(self, k: str, default: Any = ...) -> tuple[float, float]:
        v = self.raw(k, default)
        return _point(self, self.key(k), v)

    def done(self) -> None:
        unknown = sorted(set(map(str, self.data)) - self.used)
        if unknown:
            self.fail(f"unknown key (known: {', '.join(sorted(self.used))})", self.key(unknown[0]))


def _number(r: _Reader, key: str, v: Any, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        r.fail(f"must be a number, got {v!r}", key)
    v = float(v)
    if not math.isfinite(v):
        r.fail(f"must be finite, got {v}", key)
    if positive and v <= 0:
        r.fail(f"must be > 0, got {v:g}", key)
    if nonneg and v < 0:
        r.fail(f"must be >= 0, got {v:g}", key)
    return v


def _point(r: _Reader, key: str, v: Any) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        r.fail(f"must be a list [x, y] in metres, got {v!r}", key)
    p = (_number(r, f"{key}[0]", v[0]), _number(r, f"{key}[1]", v[1]))
    if max(abs(p[0]), abs(p[1])) > MAX_COORDINATE:
        r.fail(f"{list(p)} is more than {MAX_COORDINATE:g} m from the origin", key)
    return p


def _bodies(top: _Reader, k: str, with_heading: bool) -> tuple[Body, ...]:
    items = top.raw(k, required=True)
    if not isinstance(items, list) or not items:
        top.fail("must be a non-empty list", k)
    out = []
    for idx, item in enumerate(items):
        r = _Reader(top.source, f"{k}[{idx}]", item)
        name = r.string("name")
        if not _NAME.match(name):
            r.fail(f"{name!r} is not a valid ROS name (letters, digits, _; starts with a letter)", r.key("name"))
        pos = r.point("position")
        heading = r.number("heading", 0.0) if with_heading else 0.0
        r.done()
        out.append(Body(name, pos, float(heading)))
    return tuple(out)


def parse_scenario(data: Any, source: str = "<memory>") -> Scenario:
    """Check a scenario mapping (as read from YAML) and build the Scenario."""
    top = _Reader(source, "", data)
    top.used.add("base")  # an overlay's base file, merged underneath by scenario_data
    name = top.string("name")
    controller = top.string("controller")  # a name of registry.CONTROLLERS: registry.check_controller checks it
    mode = top.string("mode", "faithful", choices=MODES)
    sheep_model = top.string("sheep_model", "boids", choices=tuple(SHEEP_MODELS))
    duration = top.number("duration", positive=True)
    dt = top.number("dt", positive=True)
    if dt > duration:
        top.fail(f"dt = {dt:g} s is longer than duration = {duration:g} s", "dt")
    description = top.string("description", "")
    snaps_raw = top.raw("snapshots", [])
    if not isinstance(snaps_raw, list):
        top.fail(f"must be a list of times in seconds, got {snaps_raw!r}", "snapshots")
    snapshots = tuple(_number(top, f"snapshots[{i}]", v, nonneg=True) for i, v in enumerate(snaps_raw))
    for i, v in enumerate(snapshots):
        if v > duration:
            top.fail(f"{v:g} s is after the end of the run ({duration:g} s)", f"snapshots[{i}]")

    gains = _gains(_Reader(source, "gains", top.raw("gains", {})), SheepGains())

    b = _Reader(source, "barrier", top.raw("barrier", {}))
    r = b.number("r", 0.1, nonneg=True)
    poles = []
    for p in ("p1", "p2"):
        v = b.raw(p, "auto")
        poles.append(None if v == "auto" else _number(b, b.key(p), v, positive=True))
    b.done()

    goal = top.point("goal")
    zones_raw = top.raw("zones", required=True)
    if not isinstance(zones_raw, list) or not zones_raw:
        top.fail("must be a non-empty list of {center: [x, y], radius: R_p}", "zones")
    centers, radii = [], []
    for idx, z in enumerate(zones_raw):
        zr = _Reader(source, f"zones[{idx}]", z)
        centers.append(zr.point("center"))
        radii.append(zr.number("radius", positive=True))
        zr.done()

    sheep = _bodies(top, "sheep", with_heading=False)
    dogs = _bodies(top, "dogs", with_heading=True)

    rb = _Reader(source, "robot", top.raw("robot", {}))
    kinematics = rb.string("kinematics", "single_integrator", choices=KINEMATICS)
    max_speed = rb.optional_number("max_speed", positive=True)
    lookahead = rb.number("lookahead", 0.05, positive=True)
    sheep_max_speed = rb.optional_number("sheep_max_speed", positive=True)
    rb.done()

    world = _world(_Reader(source, "world", top.raw("world", {})), gains, duration)
    estimation = _estimation(_Reader(source, "estimation", top.raw("estimation", {})), duration)

    dr = _Reader(source, "dual", top.raw("dual", {}))
    K_max = dr.number("K_max", 500, positive=True)
    if K_max != int(K_max):
        dr.fail(f"must be a whole number, got {K_max:g}", "dual.K_max")
    graph_raw = dr.raw("graph", "complete")
    graph = _graph(dr, graph_raw, [d.name for d in dogs])
    comm_radius = dr.optional_number("comm_radius", positive=True)
    sparse = graph is not None or comm_radius is not None
    dual = DualSettings(
        K_max=int(K_max),
        tol=dr.number("tol", 1e-4, positive=True),
        # on a graph other than the complete one the default is the exact relay
        step=dr.string("step", "relay" if sparse else "accelerated", choices=DUAL_STEPS),
        gamma0=dr.number("gamma0", 1.0, positive=True),
        graph=graph,
        graph_kind=graph_raw if isinstance(graph_raw, str) else "edges",
        comm_radius=comm_radius,
        round_timeout=dr.number("round_timeout", 0.25, positive=True),
        reliability=dr.string("reliability", "reliable", choices=DUAL_RELIABILITY),
    )
    dr.done()
    robust = _robust(_Reader(source, "robust", top.raw("robust", {})))
    if mode == "robust" and max_speed is None:
        rb.fail("mode: robust puts the dogs' top speed inside the controller: set it (m/s)", "robot.max_speed")
    if sparse and dual.step == "accelerated":
        dr.fail(
            "the 'accelerated' step is exact only on the complete graph (it projects after the consensus "
            "step); with a communication graph set dual.step: relay (exact on any graph) or diminishing "
            "(the paper's rule)",
            "dual.step",
        )
    top.done()

    scenario = Scenario(
        name=name,
        controller=controller,
        duration=duration,
        dt=dt,
        gains=gains,
        r=r,
        p1=poles[0],
        p2=poles[1],
        goal=goal,
        zone_centers=tuple(centers),
        zone_radii=tuple(radii),
        sheep=sheep,
        dogs=dogs,
        kinematics=kinematics,
        max_speed=max_speed,
        lookahead=lookahead,
        sheep_max_speed=sheep_max_speed,
        description=description,
        snapshots=snapshots,
        dual=dual,
        mode=mode,
        robust=robust,
        sheep_model=sheep_model,
        world=world,
        estimation=estimation,
        source=source,
    )
    _check_geometry(scenario)
    return scenario


def _gains(g: _Reader, defaults: SheepGains) -> SheepGains:
    """Eq. (1)'s gains from a mapping (scenario key ``gains``, or ``world.gains``); the ones not
    given are ``defaults``."""
    gains = SheepGains(
        k_S=g.number("k_S", defaults.k_S, nonneg=True),
        k_G=g.number("k_G", defaults.k_G, nonneg=True),
        k_D=g.number("k_D", defaults.k_D, positive=True),
        R_S=g.number("R_S", defaults.R_S, nonneg=True),
    )
    g.done()
    return gains


def _lag_refusal(lag: float, duration: float) -> str | None:
    return f"{lag:g} s is longer than the run ({duration:g} s)" if lag > duration else None


def _dropout_refusal(p: float) -> str | None:
    return f"a probability below 1, got {p:g}" if p >= 1.0 else None


def _latency_refusal(latency: tuple[float, float], duration: float) -> str | None:
    reach = latency[0] + 4.0 * latency[1]
    return f"mean + 4 jitter = {reach:g} s is longer than the run ({duration:g} s)" if reach > duration else None


# world keys that a command line may set over a scenario's (Scenario.with_world), each checked as the
# file's is: the value's refusal, or None
_WORLD_OVERRIDES = {
    "sheep_lag": lambda v, d: "must be >= 0" if v < 0 else _lag_refusal(v, d),
    "dropout": lambda v, d: "must be >= 0" if v < 0 else _dropout_refusal(v),
    "latency": lambda v, d: "mean and jitter must be >= 0" if min(v) < 0 else _latency_refusal(v, d),
    "pose_noise": lambda v, d: "the stds must be >= 0" if min(v) < 0 else None,
}


def _world(w: _Reader, model_gains: SheepGains, duration: float) -> WorldSettings:
    """Scenario key ``world``: the simulated herd where it is not the model (``WorldSettings``)."""
    gains = _gains(_Reader(w.source, "world.gains", w.raw("gains")), model_gains) if w.has("gains") else None
    goal = w.point("goal") if w.has("goal") else None
    sheep_max_speed = w.optional_number("sheep_max_speed", positive=True)
    lag = w.number("sheep_lag", 0.0, nonneg=True)
    if why := _lag_refusal(lag, duration):
        w.fail(why, "world.sheep_lag")
    pn = _Reader(w.source, "world.pose_noise", w.raw("pose_noise", {}))
    noise = (pn.number("position", 0.0, nonneg=True), pn.number("yaw", 0.0, nonneg=True))
    pn.done()
    seed = w.number("seed", 0, nonneg=True)
    if seed != int(seed):
        w.fail(f"must be a whole number, got {seed:g}", "world.seed")
    change = None
    if w.has("change"):
        c = _Reader(w.source, "world.change", w.raw("change"))
        at = c.number("t", positive=True)
        if at >= duration:
            c.fail(f"{at:g} s is not within the run ({duration:g} s)", "world.change.t")
        sc = _Reader(w.source, "world.change.scale", c.raw("scale", required=True))
        scale = tuple((k, sc.number(k, positive=True)) for k in GAINS if sc.has(k))
        sc.done()
        c.done()
        change = (at, scale)
    goal_moves = None
    if w.has("goal_moves"):
        g = _Reader(w.source, "world.goal_moves", w.raw("goal_moves"))
        every = g.number("every", positive=True)
        if every >= duration:
            g.fail(
                f"every {every:g} s: the goal would never move within the run ({duration:g} s)",
                "world.goal_moves.every",
            )
        points = g.raw("to", required=True)
        if not isinstance(points, list) or not points:
            g.fail("a list of points [x, y], at least one", "world.goal_moves.to")
        pts = []
        for j, p in enumerate(points):
            ok = isinstance(p, (list, tuple)) and len(p) == 2
            ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in p)
            if not ok:
                g.fail(f"point {j}: expected [x, y] of finite numbers, got {p!r}", "world.goal_moves.to")
            pts.append((float(p[0]), float(p[1])))
        g.done()
        goal_moves = (every, tuple(pts))
    dropout = w.number("dropout", 0.0, nonneg=True)
    if why := _dropout_refusal(dropout):
        w.fail(why, "world.dropout")
    lt = _Reader(w.source, "world.latency", w.raw("latency", {}))
    latency = (lt.number("mean", 0.0, nonneg=True), lt.number("jitter", 0.0, nonneg=True))
    lt.done()
    if why := _latency_refusal(latency, duration):
        w.fail(why, "world.latency")
    w.done()
    return WorldSettings(gains, goal, sheep_max_speed, lag, noise, int(seed), latency, dropout, change, goal_moves)


def _estimation(e: _Reader, duration: float) -> EstimationSettings:
    """Scenario key ``estimation``: how the dogs know the herd (``learn.EstimationSettings``)."""
    d = EstimationSettings()
    out = EstimationSettings(
        herd=e.string("herd", d.herd, choices=HERD_MODES),
        window=e.number("window", d.window, positive=True),
        forget=e.number("forget", d.forget, positive=True),
        prior=e.number("prior", d.prior, positive=True),
        prior_R_S=e.number("prior_R_S", d.prior_R_S, positive=True),
        prior_goal=e.number("prior_goal", d.prior_goal, positive=True),
        pose_noise=e.number("pose_noise", d.pose_noise, positive=True),
        model_error=e.number("model_error", d.model_error, positive=True),
        cap_fraction=e.number("cap_fraction", d.cap_fraction, positive=True),
        cap_model=e.string("cap_model", d.cap_model, choices=CAP_MODELS),
        floor=e.number("floor", d.floor, positive=True),
        tighten=e.number("tighten", d.tighten, nonneg=True),
        dog_velocity_frames=int(e.number("dog_velocity_frames", d.dog_velocity_frames, positive=True)),
        guard_model=e.string("guard_model", d.guard_model, choices=GUARD_MODELS),
        guard_prior=e.number("guard_prior", d.guard_prior, nonneg=True),
    )
    if out.dog_velocity_frames != e.data.get("dog_velocity_frames", out.dog_velocity_frames):
        e.fail("must be a whole number of frames", "estimation.dog_velocity_frames")
    if out.window > duration and (out.online or e.has("window")):
        e.fail(f"{out.window:g} s is longer than the run ({duration:g} s)", "estimation.window")
    for k in ("cap_fraction", "floor"):
        if getattr(out, k) > 1:
            e.fail(f"must be a fraction in (0, 1], got {getattr(out, k):g}", f"estimation.{k}")
    e.done()
    return out


def _robust(r: _Reader) -> RobustSettings:
    d = RobustSettings()
    sides = r.number("sides", d.sides)
    if sides != int(sides) or sides < 4:
        r.fail(f"must be a whole number >= 4, got {sides:g}", "robust.sides")
    out = RobustSettings(
        slack_weight=r.number("slack_weight", d.slack_weight, positive=True),
        margin=r.number("margin", d.margin, nonneg=True),
        sides=int(sides),
        guard_distance=r.number("guard_distance", d.guard_distance, nonneg=True),
        guard_gain=r.number("guard_gain", d.guard_gain, positive=True),
        herd_turn=r.number("herd_turn", d.herd_turn),
        predict=_predict(r),
    )
    if not -90.0 <= out.herd_turn <= 90.0:
        r.fail(f"must be within [-90, 90] degrees, got {out.herd_turn:g}", "robust.herd_turn")
    if out.herd_turn and out.predict is not None:
        r.fail(
            "does not combine with robust.predict (its rollouts take the guard nominal unturned)", "robust.herd_turn"
        )
    r.done()
    return out


def _list(r: _Reader, k: str, default: tuple[float, ...], empty_ok: bool = False) -> list[Any]:
    v = r.raw(k, list(default))
    if not isinstance(v, list) or not (v or empty_ok):
        r.fail(f"must be a {'' if empty_ok else 'non-empty '}list of numbers, got {v!r}", r.key(k))
    return v


def _predict(top: _Reader) -> PredictSettings | None:
    """``robust.predict``: false/absent (off), true (the defaults), or a mapping of PredictSettings."""
    raw = top.raw("predict", False)
    if raw is False or raw is None:
        return None
    if raw is True:
        return PredictSettings()
    r = _Reader(top.source, "robust.predict", raw)
    d = PredictSettings()
    directions = r.number("directions", d.directions, positive=True)
    if directions != int(directions) or directions < 2:
        r.fail(f"must be a whole number >= 2, got {directions:g}", "robust.predict.directions")
    holds = _list(r, "holds", d.holds)
    out = PredictSettings(
        horizon=r.number("horizon", d.horizon, positive=True),
        step=r.number("step", d.step, positive=True),
        directions=int(directions),
        holds=tuple(_number(r, "robust.predict.holds", h, positive=True) for h in holds),
        turns=tuple(_number(r, "robust.predict.turns", a) for a in _list(r, "turns", d.turns, empty_ok=True)),
        clearance=r.number("clearance", d.clearance, nonneg=True),
        margin=r.number("margin", d.margin, nonneg=True),
    )
    if out.step > out.horizon:
        r.fail(f"must be at most the horizon ({out.horizon:g} s), got {out.step:g}", "robust.predict.step")
    r.done()
    return out


def named_edges(kind: str, dogs: Sequence[str]) -> tuple[tuple[str, str], ...] | None:
    """The edges of a named communication graph over the dogs in scenario order (None: complete).
    ring: each dog talks to the next, the last to the first; path: the same without the last
    edge; star: the first dog talks to every other."""
    n = len(dogs)
    if kind == "complete":
        return None
    if kind == "ring":
        return tuple((dogs[i], dogs[(i + 1) % n]) for i in range(n if n > 2 else n - 1))
    if kind == "path":
        return tuple((dogs[i], dogs[i + 1]) for i in range(n - 1))
    if kind == "star":
        return tuple((dogs[0], d) for d in dogs[1:])
    raise ValueError(f"unknown graph {kind!r} (one of {', '.join(GRAPH_KINDS)}, or a list of edges)")


def _graph(r: _Reader, raw: Any, dogs: list[str]) -> tuple[tuple[str, str], ...] | None:
    if isinstance(raw, str):
        if raw not in GRAPH_KINDS:
            r.fail(
                f"must be one of {', '.join(GRAPH_KINDS)} or a list of [dog_a, dog_b] edges, got {raw!r}", "dual.graph"
            )
        return named_edges(raw, dogs)
    if not isinstance(raw, list) or not all(isinstance(e, list) and len(e) == 2 for e in raw):
        r.fail(f"must be one of {', '.join(GRAPH_KINDS)} or a list of [dog_a, dog_b] edges", "dual.graph")
    for e in raw:
        for d in e:
            if d not in dogs:
                r.fail(f"edge {e} names {d!r}, which is not a dog", "dual.graph")
        if e[0] == e[1]:
            r.fail(f"edge {e} joins {e[0]} to itself", "dual.graph")
    return tuple((str(a), str(b)) for a, b in raw)


def _check_geometry(s: Scenario) -> None:
    src = s.source
    names = [b.name for b in s.sheep + s.dogs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ScenarioError(f"{src}: key 'sheep'/'dogs': duplicate body name {dup[0]!r}")
    zones = s.zones
    if s.robust.herd_turn and clearance(np.asarray(s.goal, float)[None], zones).min() <= 0.0:
        raise ScenarioError(
            f"{src}: key 'robust.herd_turn': the herd's side of a zone is taken against the line from the zone's "
            f"centre to the goal, and the goal {list(s.goal)} is inside a zone: leave herd_turn at 0"
        )
    for i, body in enumerate(s.sheep):
        gap = np.linalg.norm(np.asarray(body.position) - zones.x_P, axis=1) - (zones.R_p + s.r)
        z = int(np.argmin(gap))
        if gap[z] <= 0:
            raise ScenarioError(
                f"{src}: key 'sheep[{i}].position': {body.name} at {list(body.position)} starts inside "
                f"zone {z} plus its buffer r = {s.r:g} m (the barrier needs h(0) > 0)"
            )
    bodies = list(s.sheep + s.dogs)
    pos = np.array([b.position for b in bodies])
    dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.diag(np.full(len(bodies), np.inf))
    i, j = (int(v) for v in np.unravel_index(np.argmin(dist), dist.shape))
    if dist[i, j] < MIN_SEPARATION:
        raise ScenarioError(
            f"{src}: key 'sheep'/'dogs': {bodies[i].name} and {bodies[j].name} start "
            f"{dist[i, j]:.3g} m apart (less than {MIN_SEPARATION:g} m: on top of each other)"
        )


def _read_yaml(path: Path) -> Any:
    try:
        text = path.read_text()
    except OSError as e:
        raise ScenarioError(f"{path}: cannot read scenario file: {e.strerror}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"{path}: not valid YAML: {e}") from None


def _merge(base: dict, over: dict) -> dict:
    """``over`` on top of ``base``: mappings merge key by key, anything else is replaced."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def scenario_data(path: str | Path, _seen: tuple[Path, ...] = ()) -> Any:
    """The mapping of a scenario file, with its ``base:`` file (a path relative to it) underneath:
    an overlay names only what differs from its base (mappings merge key by key)."""
    path = Path(path)
    data = _read_yaml(path)
    if not isinstance(data, dict) or "base" not in data:
        return data
    base = data["base"]
    if not isinstance(base, str):
        raise ScenarioError(f"{path}: key 'base': must be the path of a scenario file, got {base!r}")
    base_path = (path.parent / base).resolve()
    if base_path in _seen or base_path == path.resolve():
        raise ScenarioError(f"{path}: key 'base': {base} is already an overlay above it (a cycle)")
    under = scenario_data(base_path, (*_seen, path.resolve()))
    if not isinstance(under, dict):
        raise ScenarioError(f"{path}: key 'base': {base_path} is not a scenario mapping")
    return _merge(under, {k: v for k, v in data.items() if k != "base"})


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a scenario file (an overlay on its ``base:`` file, if it names one)."""
    return parse_scenario(scenario_data(path), str(path))


def parse_gain_scale(text: str, source: str = "--world-scale") -> dict[str, float]:
    """``k_S=2,k_G=2,k_D=0.3`` (``herd run --world-scale``): gain name -> factor; ScenarioError
    names a part that is not NAME=NUMBER (the names and factors are checked by ``with_world_scale``)."""
    out: dict[str, float] = {}
    for part in filter(None, (x.strip() for x in text.split(","))):
        name, eq, value = part.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            eq = ""
        if not eq:
            raise ScenarioError(f"{source}: {part!r} is not GAIN=FACTOR (e.g. k_S=2,k_D=0.3)")
    return out


def world_overlay(s: Scenario) -> dict[str, Any]:
    """The scenario key ``world`` that gives ``s``'s world (an overlay on its file, for the nodes
    of a graph run whose world was changed on the command line); {} where it is the model."""
    w = s.world
    out: dict[str, Any] = {}
    if w.gains is not None:
        out["gains"] = {k: getattr(w.gains, k) for k in GAINS}
    if w.goal is not None:
        out["goal"] = list(w.goal)
    if w.sheep_max_speed is not None:
        out["sheep_max_speed"] = w.sheep_max_speed
    if w.sheep_lag:
        out["sheep_lag"] = w.sheep_lag
    if any(w.pose_noise):
        out["pose_noise"] = {"position": w.pose_noise[0], "yaw": w.pose_noise[1]}
    if any(w.latency):
        out["latency"] = {"mean": w.latency[0], "jitter": w.latency[1]}
    if w.dropout:
        out["dropout"] = w.dropout
    if w.change is not None:
        out["change"] = {"t": w.change[0], "scale": dict(w.change[1])}
    if w.goal_moves is not None:
        out["goal_moves"] = {"every": w.goal_moves[0], "to": [list(p) for p in w.goal_moves[1]]}
    if w.seed:
        out["seed"] = w.seed
    return out


def estimation_overlay(s: Scenario) -> dict[str, Any]:
    """The scenario key ``estimation`` that gives ``s``'s (an overlay on its file): the settings
    that differ from the defaults; {} where they are all the defaults."""
    default = EstimationSettings()
    return {
        f.name: getattr(s.estimation, f.name)
        for f in fields(EstimationSettings)
        if getattr(s.estimation, f.name) != getattr(default, f.name)
    }


def with_mode(s: Scenario, mode: str | None, max_speed: float | None = None) -> Scenario:
    """The scenario in another mode (``herd run --mode``, the nodes' ``mode`` parameter), and with
    another dogs' top speed if given. ScenarioError names what is missing."""
    if max_speed is not None:
        if not (math.isfinite(max_speed) and max_speed > 0):
            raise ScenarioError(f"{s.source}: robot.max_speed must be > 0, got {max_speed:g}")
        s = s.with_(max_speed=float(max_speed))
    if not mode:
        return s
    if mode not in MODES:
        raise ScenarioError(f"{s.source}: mode must be one of {', '.join(MODES)}; got {mode!r}")
    if mode == "robust" and s.max_speed is None:
        raise ScenarioError(
            f"{s.source}: mode robust puts the dogs' top speed inside the controller, and robot.max_speed is "
            "not set: give it in the scenario or with --max-speed"
        )
    return s.with_(mode=mode)
