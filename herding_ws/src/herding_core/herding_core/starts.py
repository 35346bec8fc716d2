"""Seeded random starts: where they are drawn from (``Ranges``), and the scenario of one seed.

A start is a pure function of (ranges, controller, seed): `herd sweep`, the tests and the research
tools draw the same start from the same seed, on any machine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from herding_core.dynamics import SheepGains
from herding_core.scenario import ScenarioError

HERDS = ("fixed", "online", "oracle")  # Ranges.herd


@dataclass(frozen=True)
class Ranges:
    """Where random starts are drawn from (metres, around zone 0 at the origin)."""

    n_dogs: int = 3
    n_sheep: int = 3
    sheep_radius: tuple[float, float] = (1.2, 2.0)  # distance of a sheep from the zone's centre
    sheep_angle: tuple[float, float] = (-60.0, 60.0)  # degrees, 0 = +x
    dog_radius: tuple[float, float] = (0.9, 2.4)
    dog_angle: tuple[float, float] = (-90.0, 90.0)
    goal: tuple[float, float] = (-1.5, 0.0)
    zone_radius: float = 0.6
    min_separation: float = 0.25
    duration: float = 15.0
    dt: float = 0.05
    kinematics: str = "single_integrator"
    max_speed: float | None = None
    sheep_max_speed: float | None = None
    mode: str = "faithful"
    robust: tuple[tuple[str, object], ...] = ()  # scenario key 'robust' as (key, value) pairs
    world_scale: tuple[tuple[str, float], ...] = ()  # the world's herd: each gain of the model times a factor
    sheep_lag: float = 0.0  # s: the world's sheep lag their eq. (1) velocity (scenario key world.sheep_lag)
    pose_noise: float = 0.0  # m: std of the mocap's noise on positions (world.pose_noise.position; seeded per start)
    latency: float = 0.0  # s: how old each frame's poses are when the dogs get it (world.latency.mean)
    latency_jitter: float = 0.0  # s: its jitter (world.latency.jitter; seeded per start)
    dropout: float = 0.0  # the probability that a body is missing from a frame (world.dropout; seeded per start)
    world_scale_range: tuple[float, float] | None = None  # each gain of the world's herd times a factor drawn per start
    # what the controllers know of the herd: the scenario's gains (fixed), learnt from the frames
    # (online: estimation.herd), or the world's own gains (oracle: the scenario's gains are the world's)
    herd: str = "fixed"

    @classmethod
    def from_mapping(cls, data: dict, source: str = "ranges") -> Ranges:
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ScenarioError(f"{source}: key '{unknown[0]}': unknown key (known: {', '.join(sorted(known))})")
        conv: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        if isinstance(conv.get("world_scale"), dict):  # {k_S: 2, k_D: 0.3} in a ranges file
            conv["world_scale"] = tuple(conv["world_scale"].items())
        if conv.get("herd", "fixed") not in HERDS:
            raise ScenarioError(f"{source}: key 'herd': must be one of {', '.join(HERDS)}; got {conv['herd']!r}")
        return cls(**conv)


def random_scenario(r: Ranges, controller: str, seed: int) -> dict:
    """A scenario mapping drawn from the ranges; checked like any scenario file."""
    rng = np.random.default_rng(seed)

    def draw(n: int, radius: tuple[float, float], angle: tuple[float, float]) -> np.ndarray:
        rad = rng.uniform(radius[0], radius[1], n)
        ang = np.radians(rng.uniform(angle[0], angle[1], n))
        return np.c_[rad * np.cos(ang), rad * np.sin(ang)]

    for _ in range(1000):
        x_S = draw(r.n_sheep, r.sheep_radius, r.sheep_angle)
        x_D = draw(r.n_dogs, r.dog_radius, r.dog_angle)
        pts = np.vstack([x_S, x_D])
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(len(pts)) * 1e9
        if d.min() >= r.min_separation:
            break
    else:
        raise ValueError(f"seed {seed}: no start with bodies {r.min_separation} m apart in 1000 draws")
    world = _world(r, seed)
    known = {}
    if r.herd == "online":
        known["estimation"] = {"herd": "online"}
    elif r.herd == "oracle" and "gains" in world:
        known["gains"] = dict(world["gains"])
    return {
        "name": f"sweep_{controller}_{seed}",
        "description": f"random start, seed {seed}",
        "controller": controller,
        "duration": r.duration,
        "dt": r.dt,
        "goal": list(r.goal),
        "zones": [{"center": [0.0, 0.0], "radius": r.zone_radius}],
        "sheep": [{"name": f"sheep_{i}", "position": [float(x), float(y)]} for i, (x, y) in enumerate(x_S)],
        "dogs": [{"name": f"dog_{i}", "position": [float(x), float(y)]} for i, (x, y) in enumerate(x_D)],
        "robot": {"kinematics": r.kinematics, "max_speed": r.max_speed, "sheep_max_speed": r.sheep_max_speed},
        "mode": r.mode,
        "robust": dict(r.robust),
        **({"world": world} if world else {}),
        **known,
    }


SCALED_GAINS = ("k_S", "k_G", "k_D")  # the gains of eq. (1) a world scale range draws (R_S is a radius)


def draw_world_scale(lo: float, hi: float, seed: int) -> dict[str, float]:
    """A factor for each of k_S, k_G, k_D, log-uniform in [lo, hi], drawn from the seed alone (a
    stream of its own: the start's positions are the same with and without it)."""
    if not (0 < lo <= hi and math.isfinite(hi)):
        raise ScenarioError(f"world scale range: must be 0 < LO <= HI, got {lo:g} {hi:g}")
    rng = np.random.default_rng([seed, 35])
    return {k: float(f) for k, f in zip(SCALED_GAINS, np.exp(rng.uniform(np.log(lo), np.log(hi), 3)), strict=True)}


def _world(r: Ranges, seed: int) -> dict:
    """The scenario key ``world`` of the ranges' starts; {} where the world is the model."""
    out: dict = {}
    scale = dict(r.world_scale)
    if r.world_scale_range is not None:
        scale.update(draw_world_scale(*r.world_scale_range, seed))
    if scale:
        g = SheepGains()
        out["gains"] = {k: getattr(g, k) * float(f) for k, f in scale.items()}
    if r.sheep_lag:
        out["sheep_lag"] = r.sheep_lag
    if r.pose_noise:
        out["pose_noise"] = {"position": r.pose_noise}
    if r.latency or r.latency_jitter:
        out["latency"] = {"mean": r.latency, "jitter": r.latency_jitter}
    if r.dropout:
        out["dropout"] = r.dropout
    if r.pose_noise or r.latency_jitter or r.dropout:
        out["seed"] = seed  # each start its own noise, jitter and dropout
    return out
