"""Declaring a node's parameter table (``param_spec.Param`` rows): descriptors with ranges, refusal by
name, and the parameters every node takes."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from herding_core.registry import check_controller
from herding_core.scenario import Scenario, ScenarioError, load_scenario, with_mode
from herding_ros.frames import FrameAssembler
from herding_ros.param_spec import COMMON, Param


def descriptor(
    description: str,
    *,
    read_only: bool = False,
    lo: float | None = None,
    hi: float | None = None,
    integer: bool = False,
) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only)
    if lo is not None or hi is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


class ParameterError(ValueError):
    """A parameter the node cannot start with; the message names it."""


def declare(node: Node, p: Param, scenario: Scenario | None = None, values: dict[str, Any] | None = None) -> Any:
    """Declare one parameter of a table with its descriptor (and range); a value out of its range
    or its choices is refused by name."""
    default = p.default_for(scenario, values or {})
    d = descriptor(p.description, read_only=p.read_only, lo=p.lo, hi=p.hi, integer=p.integer)
    try:
        value = node.declare_parameter(p.name, default, d).value
    except Exception as e:  # rclpy raises InvalidParameterValueException and friends
        raise ParameterError(f"parameter '{p.name}': {e}") from None
    why = p.refusal(value)
    if why:
        raise ParameterError(f"parameter '{p.name}': {why}")
    return value


def declare_table(node: Node, table: Sequence[Param], scenario: Scenario | None = None) -> dict[str, Any]:
    """Declare every parameter of ``table`` in order (a default may read the scenario and the values
    before it); their values by name."""
    values: dict[str, Any] = {}
    for p in table:
        values[p.name] = declare(node, p, scenario, values)
    return values


@dataclass
class Common:
    scenario: Scenario
    name: str
    mocap_prefix: str
    frame_sync: str
    frame_topic: str = ""  # whole frames (NamedPoseArray) in place of the per-body topics; "": those
    glitch_tolerance: float = 0.1  # m beyond a body's reach before its pose is a glitch

    def frame_assembler(self, keep_overtaken: bool = False) -> FrameAssembler:
        """The frames of every body (sheep, then dogs) as this node reads them: its frame sync, and
        each body's pose within its reach (its kind's top speed in the scenario; none: any)."""
        s = self.scenario
        reach = [s.sheep_max_speed or math.inf for _ in s.sheep] + [s.max_speed or math.inf for _ in s.dogs]
        names = [b.name for b in s.sheep + s.dogs]
        return FrameAssembler(names, self.frame_sync, keep_overtaken, reach, self.glitch_tolerance)


def common_parameters(node: Node, need_name: bool = True) -> Common:
    """The parameters every node takes (``param_spec.COMMON``): ``scenario`` (file), ``name``
    (body), how it reads the mocap, and the scenario's mode and top speed overridden."""
    v = declare_table(node, COMMON)
    path, name, prefix = v["scenario"], v["name"], v["mocap_prefix"]
    if not path:
        raise ParameterError("parameter 'scenario': required (e.g. -p scenario:=paper_2v2.yaml)")
    try:
        scenario = load_scenario(path)
        check_controller(scenario)
    except ScenarioError as e:
        raise ParameterError(f"parameter 'scenario': {e}") from None
    try:
        scenario = with_mode(scenario, v["mode"], v["max_speed"] or None)
    except ScenarioError as e:
        raise ParameterError(f"parameters 'mode'/'max_speed': {e}") from None
    if need_name:
        bodies = [b.name for b in scenario.sheep + scenario.dogs]
        if name not in bodies:
            raise ParameterError(f"parameter 'name': {name!r} is not a body of {path} (bodies: {', '.join(bodies)})")
    if not prefix.startswith("/"):
        raise ParameterError(f"parameter 'mocap_prefix': must be an absolute topic prefix, got {prefix!r}")
    frame_topic = v["frame_topic"]
    if frame_topic and not frame_topic.startswith("/"):
        raise ParameterError(f"parameter 'frame_topic': must be an absolute topic name, got {frame_topic!r}")
    return Common(scenario, name, prefix, v["frame_sync"], frame_topic, v["glitch_tolerance"])
