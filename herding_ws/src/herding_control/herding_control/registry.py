"""The controllers a scenario can name (scenario key ``controller``), and where each lives.

Adding a controller is one class (a ``controllers.Controller``) and one line here. The classes
are imported when first used, so reading a scenario does not load the solver.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from herding_control.controllers import Controller

# name -> "module:Class", or the class itself (e.g. one registered by a test or a plugin)
CONTROLLERS: dict[str, str | type[Controller]] = {
    "centralized": "herding_control.controllers:Centralized",  # eq. (12)
    "one_to_one": "herding_control.controllers:OneToOne",  # approach 1, eq. (14)
    "dual_subgradient": "herding_control.dual:DualSubgradient",  # approach 2, Algorithm 1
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
