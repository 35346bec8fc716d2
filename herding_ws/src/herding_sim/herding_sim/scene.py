"""The scene of a run, as markers (``markers.Mark``): what the monitor publishes on /herding/markers,
records and serves live. Plain Python and numpy: no rclpy.

Zones and their buffers, the goal, every body (dogs with their heading; a sheep inside a zone
dark), short trails, a line from each dog to each sheep it holds, each dog's commanded velocity,
and where each sheep that got in was first seen inside.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from herding_core.scenario import Scenario
from herding_sim.markers import ARROW, CYLINDER, LINE_LIST, LINE_STRIP, SPHERE, Mark


def static_marks(s: Scenario) -> list[Mark]:
    """What does not move: the zones, their barrier buffers (h < 0 inside, eq. 3) and the goal."""
    marks: list[Mark] = []
    ring = np.linspace(0.0, 2.0 * np.pi, 49)
    for z, (c, R) in enumerate(zip(s.zone_centers, s.zone_radii, strict=True)):
        marks.append(Mark("zones", z, CYLINDER, (0.2, 0.7, 0.3, 0.4), (2 * R, 2 * R, 0.01), tuple(c)))
        rb = R + s.r
        buffer = np.column_stack([c[0] + rb * np.cos(ring), c[1] + rb * np.sin(ring)])
        marks.append(Mark("buffers", z, LINE_STRIP, (0.2, 0.7, 0.3, 0.8), (0.01, 0.0, 0.0), points=buffer))
    marks.append(Mark("goal", 0, SPHERE, (0.55, 0.0, 0.0, 0.9), (0.12, 0.12, 0.12), tuple(s.goal)))
    return marks


def body_marks(
    s: Scenario,
    names: Sequence[str],
    recent: Sequence[tuple],
    inside: np.ndarray,
    velocity: dict[str, tuple[float, float]],
    assigned: dict[str, list[str]],
    breaches: Sequence[dict],
) -> list[Mark]:
    """The bodies of the last frame of ``recent`` (RunLog.recent: (t, key, x, yaw) of the last
    seconds, sheep then dogs), their trails, the dogs' velocities (``velocity``, their last
    setpoints) and the sheep each holds (``assigned``), and where each of ``breaches``
    (BreachLog.entries) was first seen inside."""
    marks: list[Mark] = []
    sheep = [b.name for b in s.sheep]
    dogs = [b.name for b in s.dogs]
    m = len(sheep)
    x, yaw = recent[-1][2:]
    trail = np.array([r[2] for r in recent])[::-3][::-1]  # the last 3 s at 20 Hz, every 3rd
    for j, name in enumerate(names):
        rgba = (0.15, 0.4, 0.85, 1.0) if j >= m else (0.4, 0.0, 0.0, 1.0) if inside[j] else (0.85, 0.2, 0.2, 1.0)
        position = (float(x[j, 0]), float(x[j, 1]))
        marks.append(Mark("agents", j, SPHERE, rgba, (0.1, 0.1, 0.05), position, text=name))
        marks.append(Mark("trails", j, LINE_STRIP, (*rgba[:3], 0.6), (0.015, 0.0, 0.0), points=trail[:, j]))
    for k, dog in enumerate(dogs):
        p = x[m + k]
        if s.kinematics == "unicycle":  # shaft, head diameter and length
            tip = p + 0.15 * np.array([np.cos(yaw[m + k]), np.sin(yaw[m + k])])
            marks.append(Mark("headings", k, ARROW, (0.1, 0.2, 0.5, 1.0), (0.02, 0.05, 0.05), points=[p, tip]))
        v = velocity.get(dog, (0.0, 0.0))  # drawn 1 m per m/s
        arrow = [p, p + np.asarray(v, dtype=float)]
        marks.append(Mark("velocities", k, ARROW, (0.95, 0.6, 0.1, 1.0), (0.015, 0.04, 0.04), points=arrow))
        held = [q for one in assigned.get(dog, []) if one in sheep for q in (p, x[sheep.index(one)])]
        marks.append(Mark("assignment", k, LINE_LIST, (0.5, 0.5, 0.5, 0.7), (0.008, 0.0, 0.0), points=held))
    for n, e in enumerate(breaches):
        text = f"{e['sheep']} in at {e['t_in']:.2f} s"
        marks.append(
            Mark("breaches", n, SPHERE, (0.05, 0.05, 0.05, 0.9), (0.07, 0.07, 0.02), tuple(e["x_in"]), text=text)
        )
    return marks
