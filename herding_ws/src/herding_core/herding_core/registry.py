"""The controllers a scenario can name (scenario key ``controller``), and where each lives.

Adding a controller is one class (a ``controllers.Controller``) and one line here. The classes
are imported when first used, so reading a scenario does not load the solver. A scenario keeps
its ``controller`` as a string; ``check_controller`` is where a name no class answers to is
refused, naming the file and the key.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from herding_core.scenario import Scenario, ScenarioError

if TYPE_CHECKING:
    from herding_core.controllers import Controller

# name -> "module:Class", or the class itself (e.g. one registered by a test or a plugin)
CONTROLLERS: dict[str, str | type[Controller]] = {
    "centralized": "herding_core.controllers:Centralized",  # eq. (12)
    "one_to_one": "herding_core.controllers:OneToOne",  # approach 1, eq. (14)
    "dual_subgradient": "herding_core.dual:DualSubgradient",  # approach 2, Algorithm 1
}


def controller_class(name: str) -> type[Controller]:
    """The class registered as ``name``; KeyError naming the known ones otherwise."""
    try:
        entry = CONTROLLERS[name]
    except KeyError:
        raise KeyError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})") from None
    if isinstance(entry, str):
        module, _, cls = entry.partition(":")
        entry = getattr(importlib.import_module(module), cls)
        CONTROLLERS[name] = entry
    return entry


def check_controller(s: Scenario) -> Scenario:
    """``s``, if its ``controller`` is registered; ScenarioError naming its file and the key
    otherwise. Loads no controller class (nor the solver): nodes that never solve check it too."""
    if s.controller not in CONTROLLERS:
        known = ", ".join(CONTROLLERS)
        raise ScenarioError(f"{s.source}: key 'controller': must be one of {known}; got {s.controller!r}")
    return s


def scenario_controller(s: Scenario) -> type[Controller]:
    """The class of the scenario's ``controller`` (``check_controller`` first)."""
    return controller_class(check_controller(s).controller)
