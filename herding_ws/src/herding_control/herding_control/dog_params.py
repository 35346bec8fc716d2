"""Every parameter of the dog-side nodes, one table a node (``herding_ros.param_spec.Param``), and a
dog node's reading of them (``dog_parameters``): docs/INTERFACES.md documents the same rows, and
tests/nodes/test_contract.py holds the two together.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from rclpy.node import Node

from herding_core.estimation import STALE_TIMEOUT
from herding_core.registry import CONTROLLERS
from herding_core.scenario import DUAL_STEPS, Scenario
from herding_core.unicycle import Khepera
from herding_ros.param_spec import COMMON, LIVENESS_LEASE, Param, scenario_value
from herding_ros.params import Common, ParameterError, common_parameters, declare_table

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


def dog_parameters(node: Node) -> tuple[Common, Scenario, dict[str, Any]]:
    """A dog node's parameters (``DOG`` on top of ``param_spec.COMMON``): its common ones, the
    scenario with the dog's overrides (the controller; Algorithm 1's settings, the graph and the QoS
    staying the scenario's, which every dog and the recorder must share), and the values by name."""
    common = common_parameters(node)
    s = common.scenario
    p = declare_table(node, DOG, s)
    dual = replace(s.dual, **{k: p[f"dual.{k}"] for k in ("K_max", "tol", "step", "gamma0", "round_timeout")})
    s = s.with_(controller=p["controller"] or s.controller, dual=dual)
    if p["nominal.external"] and s.mode != "robust":
        raise ParameterError(
            "parameter 'nominal.external': a nominal from outside is the robust QP's; the scenario's "
            f"mode is {s.mode} (set mode: robust)"
        )
    dogs = [b.name for b in s.dogs]
    if common.name not in dogs:
        raise ParameterError(f"parameter 'name': {common.name!r} is not a dog of the scenario ({', '.join(dogs)})")
    return common, s, p
