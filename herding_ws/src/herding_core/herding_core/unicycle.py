"""From a world-frame velocity to a unicycle and to Khepera IV wheel speeds.

The near-identity (look-ahead point) map: the point p = x + d (cos th, sin th) of a unicycle
moves with velocity u when v = [cos th, sin th] . u and omega = [-sin th, cos th] . u / d.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Khepera:
    """Khepera IV drive geometry."""

    wheel_base: float = 0.1054  # m, distance between the wheels
    wheel_radius: float = 0.021  # m
    speed_unit: float = 0.6781e-3  # m/s of rim speed per Khepera speed unit
    max_wheel_speed: float = 0.8  # m/s of rim speed


def si_to_unicycle(u: np.ndarray, theta: np.ndarray, d: float) -> tuple[np.ndarray, np.ndarray]:
    """World velocity u (n, 2) and heading theta (n,) to (v, omega), the near-identity map."""
    c, s = np.cos(theta), np.sin(theta)
    v = c * u[..., 0] + s * u[..., 1]
    omega = (-s * u[..., 0] + c * u[..., 1]) / d
    return v, omega


def unicycle_to_wheels(
    v: np.ndarray, omega: np.ndarray, robot: Khepera = Khepera()
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(v, omega) to rim speeds (left, right), m/s, scaled down together to the wheel limit.

    omega > 0 turns left (counter-clockwise, REP-103), so the right wheel runs faster.
    Scaling both wheels by one factor keeps the curvature omega / v. Returns
    (left, right, v, omega, saturated) with v, omega those of the limited wheels.
    """
    half = 0.5 * robot.wheel_base * np.asarray(omega, float)
    left, right = np.asarray(v, float) - half, np.asarray(v, float) + half
    peak = np.maximum(np.abs(left), np.abs(right))
    scale = np.where(peak > robot.max_wheel_speed, robot.max_wheel_speed / np.where(peak > 0, peak, 1.0), 1.0)
    left, right = left * scale, right * scale
    v_out = 0.5 * (left + right)
    omega_out = (right - left) / robot.wheel_base
    return left, right, v_out, omega_out, scale < 1.0


def wheel_units(speed: np.ndarray, robot: Khepera = Khepera()) -> np.ndarray:
    """Rim speed, m/s, to Khepera IV speed units (rounded to the nearest unit)."""
    return np.rint(np.asarray(speed) / robot.speed_unit).astype(int)


def saturate(u: np.ndarray, max_speed: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Scale each velocity of u (..., 2) down to |u| <= max_speed, keeping its direction (a dog's command,
    or a batch of trajectories: the witness search)."""
    if max_speed is None:
        return u, np.zeros(u.shape[:-1], dtype=bool)
    speed = np.sqrt((u * u).sum(axis=-1))  # |u|, as np.linalg.norm computes it, without its checks
    over = speed > max_speed
    scale = np.where(over, max_speed / np.where(speed > 0, speed, 1.0), 1.0)
    return u * scale[..., None], over
