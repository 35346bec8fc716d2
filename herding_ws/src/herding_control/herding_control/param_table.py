"""Every parameter of the dog-side nodes, one table a node: name, type, default, range, description.

A node declares its table (``params.declare_table``) and reads the values back; docs/INTERFACES.md
documents the same rows, and tests/nodes/test_contract.py holds the two together. Plain Python:
the tables are read without rclpy. A default is a value, or a function of the scenario and the
values declared before it (``Param.default_for``), for a default the scenario gives.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from herding_control.frames import FRAME_SYNC
from herding_core.estimation import STALE_TIMEOUT
from herding_core.registry import CONTROLLERS
from herding_core.scenario import DUAL_STEPS, Scenario
from herding_core.unicycle import Khepera

# s: a controller silent for longer counts as dead (shorter lapsed under start-up load); the
# default of liveness_timeout, and of the DDS liveliness lease a dog offers
LIVENESS_LEASE = 2.0

Default = Any | Callable[[Scenario, dict[str, Any]], Any]


@dataclass(frozen=True)
class Param:
    """One ROS parameter: what ``ros2 param describe`` shows, and what is refused by name."""

    name: str
    default: Default
    description: str
    lo: float | None = None  # a range: rclpy refuses a value outside it
    hi: float | None = None
    integer: bool = False
    choices: tuple[str, ...] = ()  # a string parameter takes one of these ("" too, where allowed)
    empty_ok: bool = False  # with choices: "" (the scenario's) is allowed as well
    read_only: bool = False

    def default_for(self, scenario: Scenario | None, values: dict[str, Any]) -> Any:
        """The default, given the scenario and the values declared before this parameter."""
        return self.default(scenario, values) if callable(self.default) else self.default

    def refusal(self, value: Any) -> str | None:
        """Why ``value`` is refused, or None."""
        if self.choices and value not in self.choices and not (self.empty_ok and value == ""):
            return f"must be one of {', '.join(self.choices)}; got {value!r}"
        return None


def scenario_value(path: str) -> Callable[[Scenario, dict[str, Any]], Any]:
    """A default read from the scenario, e.g. ``scenario_value("dual.K_max")``."""

    def read(s: Scenario, _values: dict[str, Any]) -> Any:
        v: Any = s
        for part in path.split("."):
            v = getattr(v, part)
        return v

    return read


# Every node: the shared problem, the body it serves, and how it reads the mocap (params.common_parameters).
COMMON = (
    Param("scenario", "", "Path of the scenario YAML file (docs/INTERFACES.md).", read_only=True),
    Param("name", "", "Body this node serves, e.g. dog_0.", read_only=True),
    Param("mocap_prefix", "/vrpn_mocap", "Prefix of the mocap pose topics: PREFIX/<body>/pose."),
    Param("mode", "", "Override the scenario's mode (faithful | robust); empty: the scenario's."),
    Param("max_speed", 0.0, "Override the dogs' top speed robot.max_speed (m/s); 0: the scenario's.", lo=0.0, hi=1e3),
    Param(
        "frame_sync",
        "exact",
        "How poses form a frame: exact (one stamp per frame, the simulator) | latest (per-body stamps).",
        choices=FRAME_SYNC,
    ),
    Param(
        "glitch_tolerance",
        0.1,
        "Metres a body's pose may lie beyond its reach (its top speed, robot.max_speed or "
        "robot.sheep_max_speed, times the time since its last accepted pose) before it is dropped as a "
        "glitch and the body taken as stale (the dogs and the monitor); a body without a top speed: no check.",
        lo=0.0,
        hi=1e3,
    ),
    Param(
        "frame_topic",
        "",
        "Topic of whole mocap frames (herding_msgs/NamedPoseArray, one message per frame) to read in "
        "place of a PoseStamped topic per body; empty: the per-body topics under mocap_prefix.",
        read_only=True,
    ),
)

DOG = (
    Param(
        "controller",
        "",
        f"Override the scenario's controller ({' | '.join(CONTROLLERS)}).",
        choices=tuple(CONTROLLERS),
        empty_ok=True,
    ),
    Param(
        "dual.step",
        scenario_value("dual.step"),
        f"Algorithm 1 step rule ({' | '.join(DUAL_STEPS)}).",
        choices=DUAL_STEPS,
    ),
    Param(
        "dual.K_max", scenario_value("dual.K_max"), "Rounds per control step at most.", lo=1, hi=100000, integer=True
    ),
    Param(
        "dual.tol",
        scenario_value("dual.tol"),
        "Stop when no dog's output moves more than this (m/s).",
        lo=1e-12,
        hi=10.0,
    ),
    Param("dual.gamma0", scenario_value("dual.gamma0"), "Step scale of the multiplier update.", lo=1e-6, hi=100.0),
    Param(
        "dual.round_timeout",
        scenario_value("dual.round_timeout"),
        "Seconds to wait for a neighbour's round before using its last value.",
        lo=1e-4,
        hi=10.0,
    ),
    Param(
        "liveness_timeout",
        LIVENESS_LEASE,
        "Seconds a dog's process (or link) may be gone before it counts as dead: the DDS liveliness "
        "lease of /<dog>/alive, offered and watched (give every dog the same).",
        lo=0.01,
        hi=600.0,
    ),
    Param("pose_wait", 0.1, "Seconds to wait for a body's pose before using its last one.", lo=0.001, hi=10.0),
    Param("stale_timeout", STALE_TIMEOUT, "Age (s) of a predicted pose beyond which the dog stops.", lo=0.0, hi=600.0),
    Param(
        "fault_drop_dual",
        0.0,
        "Fault injection: ignore each multiplier message with this probability.",
        lo=0.0,
        hi=1.0,
    ),
    Param("seed", 0, "Seed of the injected message loss.", lo=0, hi=2**31 - 1, integer=True),
    Param(
        "nominal.external",
        False,
        "Robust mode: the QP's nominal from /<dog>/nominal_velocity (a planner above the barrier) in "
        "place of the guard's; the barrier rows, their slack and the speed limit keep the last word.",
        read_only=True,
    ),
    Param(
        "nominal.timeout",
        0.25,
        "A nominal stamped further than this (s, mocap time) from the frame is not used: the dog's own nominal stands.",
        lo=0.0,
        hi=60.0,
    ),
    Param(
        "nominal.wait",
        0.0,
        "Seconds a frame waits for the nominals stamped with its own time (0: the freshest at hand).",
        lo=0.0,
        hi=10.0,
    ),
    Param("colocated_dogs", [""], "Dogs in this process (compose): not watched.", read_only=True),
)

BRIDGE = (
    Param("lookahead", scenario_value("lookahead"), "Near-identity map distance d, m.", lo=1e-3, hi=1.0),
    Param("timeout", 0.5, "Seconds without a setpoint before commanding zero.", lo=0.01, hi=60.0),
    Param("wheel_base", Khepera.wheel_base, "Distance between the wheels, m.", lo=0.01, hi=1.0),
    Param("speed_unit", Khepera.speed_unit, "m/s of rim speed per Khepera speed unit.", lo=1e-6, hi=1.0),
    Param("max_wheel_speed", Khepera.max_wheel_speed, "Rim speed limit, m/s.", lo=0.01, hi=5.0),
)

COMPOSE = (
    Param("dogs", "", "Dogs of this process, e.g. dog_0,dog_1."),
    Param("bridges", True, "Also run each dog's unicycle bridge here."),
)

TABLES = {"common": COMMON, "dog_node": DOG, "unicycle_bridge": BRIDGE, "compose": COMPOSE}
