"""The benchmarks' scenarios: n dogs v n sheep around a zone (scripts/bench, the soak)."""

from __future__ import annotations

import numpy as np


def nvn_scenario(n: int, controller: str, duration: float) -> dict:
    """n dogs v n sheep on an arc around a zone that holds the sheep's goal, each dog between
    its sheep and the zone (a layout the centralized QP and Algorithm 1 hold at 20 Hz; the
    faithful approach 1 breaches it from n = 5, see the in-process figures)."""
    if n > 10:  # all around the zone, so that bodies stay apart
        ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    else:
        ang = np.linspace(-np.pi / 3, np.pi / 3, n) if n > 1 else np.zeros(1)

    def at(r: float, a: float) -> list[float]:
        return [round(float(r * np.cos(a)), 4), round(float(r * np.sin(a)), 4)]

    sheep = [{"name": f"sheep_{i}", "position": at(1.5, a)} for i, a in enumerate(ang)]
    dogs = [{"name": f"dog_{i}", "position": at(1.15, a), "heading": 0.0} for i, a in enumerate(ang)]
    return {
        "name": f"bench_{n}v{n}",
        "description": f"benchmark: {n} dogs v {n} sheep",
        "controller": controller,
        "duration": duration,
        "dt": 0.05,
        "goal": [0.0, 0.0],
        "zones": [{"center": [0.0, 0.0], "radius": 0.6}],
        "sheep": sheep,
        "dogs": dogs,
    }


def make_robust(data: dict, **extra) -> None:
    """The benchmarks' robust configuration of a scenario: robust mode, dogs 0.8, sheep 0.2 m/s."""
    data.update(mode="robust", robot={"max_speed": 0.8, "sheep_max_speed": 0.2}, **extra)
