"""The row type of every node's parameter table (``Param``), and the parameters every node of the
stack takes in common (``COMMON``): name, type, default, range, description.

A node declares its table (``params.declare_table``) and reads the values back; docs/INTERFACES.md
documents the same rows, and tests/nodes/test_contract.py holds the two together. Plain Python:
the tables are read without rclpy. A default is a value, or a function of the scenario and the
values declared before it (``Param.default_for``), for a default the scenario gives.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from herding_core.scenario import Scenario
from herding_ros.frames import FRAME_SYNC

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
