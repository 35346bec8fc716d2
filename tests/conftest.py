"""Shared fixtures: random herding states, and paths of the repository."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from herding_control.barrier import Zones
from herding_control.dynamics import SheepGains

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "herding_ws" / "src" / "herding_sim" / "scenarios"
PAPER_GAINS = SheepGains(k_S=0.5, k_G=1.0, k_D=0.1, R_S=0.4)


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
