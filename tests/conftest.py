"""Shared fixtures: random herding states, and paths of the repository."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from herding_core.barrier import HerdingRows, Zones
from herding_core.controllers import Controller, DogCommand, Problem, Setup
from herding_core.dynamics import Boids, SheepGains
from herding_core.registry import controller_class
from herding_core.scenario import DualSettings, RobustSettings, Scenario, parse_scenario
from herding_core.world import World

ROOT = Path(__file__).resolve().parent.parent


def pytest_configure(config):
    """Under pytest-xdist, a worker's processes default to a ROS domain of its share, with localhost
    discovery: a test that starts DDS without ``rosgraph.isolated_env`` (a `herd run` through the
    graph) never meets another worker's."""
    if "PYTEST_XDIST_WORKER" in os.environ:
        from rosgraph import worker_domains

        os.environ.setdefault("ROS_DOMAIN_ID", str(worker_domains()[-1]))
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def pytest_collection_modifyitems(config, items):
    """A `stress` test runs only when -m names it (scripts/stress): it takes minutes."""
    if "stress" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="a stress test: scripts/stress (or -m stress) runs it")
    for item in items:
        if "stress" in item.keywords:
            item.add_marker(skip)


SCENARIOS = ROOT / "herding_ws" / "src" / "herding_core" / "herding_core" / "scenarios"
PAPER_GAINS = SheepGains(k_S=0.5, k_G=1.0, k_D=0.1, R_S=0.4)


def capped_frames(true: SheepGains, goal: np.ndarray):
    """Three sheep of eq. (1) with gains ``true`` and goal ``goal``, at their cap of 0.2 m/s, and a
    dog standing 0.4 m off: 3 s of exact frames at 20 Hz, (t, x_S, x_D). What a recording of a
    capped herd tells (and does not) of its gains."""
    world = World(
        [[1.5, 0.3], [1.8, -0.4], [2.2, 0.2]], [[2.6, 0.0]], [0.0], Boids(true, goal, 0.2), Zones.of([[0, 0]], [0.6])
    )
    for k in range(61):
        yield k * 0.05, world.state.x_S.copy(), world.state.x_D.copy()
        world.advance(0.05, np.zeros((1, 2)))


def random_state(rng: np.random.Generator, m: int, n: int, min_sep: float = 0.3):
    """Sheep around a zone at the origin and dogs around them, no two bodies closer than min_sep."""
    while True:
        ang = rng.uniform(0, 2 * np.pi, m)
        rad = rng.uniform(0.9, 2.0, m)
        x_S = np.c_[rad * np.cos(ang), rad * np.sin(ang)]
        x_D = rng.uniform(-2.5, 2.5, (n, 2))
        pts = np.vstack([x_S, x_D])
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(m + n) * 1e9
        if d.min() > min_sep:
            return x_S, x_D


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)


@pytest.fixture
def zones() -> Zones:
    return Zones.of([[0.0, 0.0], [2.5, 1.0]], [0.6, 0.4])


def synthetic_scenario(n: int, m: int, controller: str = "centralized", **over) -> Scenario:
    """A scenario with n dogs and m sheep on two lines (for controllers built on given rows)."""
    data = {
        "name": "synthetic",
        "controller": controller,
        "duration": 1.0,
        "dt": 0.05,
        "goal": [0.0, 0.0],
        "zones": [{"center": [0.0, 0.0], "radius": 0.6}],
        "sheep": [{"name": f"sheep_{i}", "position": [2.0 + 0.5 * i, 1.0]} for i in range(m)],
        "dogs": [{"name": f"dog_{k}", "position": [2.0 + 0.5 * k, -1.0]} for k in range(n)],
    }
    return parse_scenario(data).with_(**over)


def make_controller(
    name: str,
    n: int,
    m: int,
    robust: RobustSettings | None = None,
    dog_of=None,
    dual: DualSettings | None = None,
) -> Controller:
    """The registered controller ``name`` for n dogs and m sheep, to be fed rows directly."""
    over = {} if dual is None else {"dual": dual}
    s = synthetic_scenario(n, m, name, max_speed=robust.max_speed if robust else None, **over)
    dog_of = None if dog_of is None else np.asarray(dog_of)
    return controller_class(name)(Setup(s, s.make_sheep_model(), s.x_S0, s.x_D0, robust, dog_of))


def solve_rows(
    ctrl: Controller, rows: HerdingRows, u_est=None, u_nom=None, alive=None
) -> tuple[np.ndarray, list[DogCommand]]:
    """Every dog's command on these rows: the velocities asked (n, 2) and the commands."""
    n = rows.A.shape[1]
    u_est = np.zeros((n, 2)) if u_est is None else u_est
    alive = np.ones(n, dtype=bool) if alive is None else alive
    cmds = ctrl.solve(Problem(rows, u_est, alive, u_nom), list(range(n)))
    return np.array([c.u for c in cmds]), cmds
