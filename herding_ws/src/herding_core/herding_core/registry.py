"""The controllers a scenario can name (scenario key ``controller``), and where each lives.

Adding a controller is one class (a ``controllers.Controller``) and one line here. The classes
are imported when first used, so reading a scenario does not load the solver. A scenario keeps
its ``controller`` as a string; ``check_controller`` is where a name no class answers to is
refused, naming the file and the key. What the graph's nodes need to know of a controller before
(or without) loading it, the simulator and the monitor never solving, is asked here
(``distributed``, ``one_dog_per_sheep``), never of its name: each line says it beside the class,
and a test holds the two together.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

from herding_core.scenario import Scenario, ScenarioError

if TYPE_CHECKING:
    from herding_core.controllers import Controller


@dataclass(frozen=True)
class Entry:
    """Where a controller's class lives ("module:Class"), and what it asks of the graph, as its
    class says (``Controller.distributed``, ``Controller.one_dog_per_sheep``)."""

    where: str
    distributed: bool = False  # the dogs exchange messages during a step (/herding/dual)
    one_dog_per_sheep: bool = False  # every sheep needs a dog of its own


# name -> its Entry, or the class itself (e.g. one registered by a test or a plugin)
CONTROLLERS: dict[str, Entry | type[Controller]] = {
    "centralized": Entry("herding_core.controllers:Centralized"),  # eq. (12)
    "one_to_one": Entry("herding_core.controllers:OneToOne", one_dog_per_sheep=True),  # approach 1, eq. (14)
    "dual_subgradient": Entry("herding_core.dual_subgradient:DualSubgradient", distributed=True),  # Algorithm 1
}


def controller_class(name: str) -> type[Controller]:
    """The class registered as ``name``; KeyError naming the known ones otherwise."""
    entry = _known(name)
    if isinstance(entry, Entry):
        module, _, cls = entry.where.partition(":")
        return getattr(importlib.import_module(module), cls)
    return entry


def _known(name: str) -> Entry | type[Controller]:
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise KeyError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})") from None


def distributed(name: str) -> bool:
    """Whether the dogs of controller ``name`` exchange messages during a step (/herding/dual).
    Loads no class."""
    return _known(name).distributed


def one_dog_per_sheep(name: str) -> bool:
    """Whether controller ``name`` needs a dog for every sheep. Loads no class."""
    return _known(name).one_dog_per_sheep


def check_controller(s: Scenario) -> Scenario:
    """``s``, if its ``controller`` is registered; ScenarioError naming its file and the key
    otherwise. Loads no controller class (nor the solver): nodes that never solve check it too."""
    if s.controller not in CONTROLLERS:
        known = ", ".join(CONTROLLERS)
        raise ScenarioError(f"{s.source}: key 'controller': must be one of {known}; got {s.controller!r}")
    if one_dog_per_sheep(s.controller) and len(s.dogs) < len(s.sheep):
        raise ScenarioError(
            f"{s.source}: key 'controller': {s.controller} gives every sheep its own dog, but there are "
            f"{len(s.dogs)} dogs for {len(s.sheep)} sheep"
        )
    return s


def scenario_controller(s: Scenario) -> type[Controller]:
    """The class of the scenario's ``controller`` (``check_controller`` first)."""
    return controller_class(check_controller(s).controller)
