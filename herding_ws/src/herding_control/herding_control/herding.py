"""One object that turns a scenario into dog commands: poles, rows, assignment, controller.

The in-process simulator uses it for all dogs at once; a dog process builds the same object
from the same scenario and first frame, so every dog computes the same rows and assignment.
"""

from __future__ import annotations

import warnings

import numpy as np

from herding_control.assignment import assign_sheep_to_dogs
from herding_control.barrier import HerdingRows, PoleChoice, choose_poles, herding_rows
from herding_control.controllers import (
    CentralizedQP,
    ControlResult,
    DualSubgradient,
    complete_graph,
    metropolis_weights,
    one_to_one,
)
from herding_control.scenario import Scenario


def communication_weights(scenario: Scenario) -> np.ndarray:
    """Metropolis weights on the scenario's dog graph (complete unless ``dual.graph`` is set)."""
    names = [d.name for d in scenario.dogs]
    n = len(names)
    if scenario.dual.graph is None:
        adj = complete_graph(n)
    else:
        adj = np.zeros((n, n), dtype=bool)
        for a, b in scenario.dual.graph:
            i, j = names.index(a), names.index(b)
            adj[i, j] = adj[j, i] = True
    return metropolis_weights(adj)


class HerdingController:
    """The configured controller of a scenario, for all dogs.

    ``x_S0``/``x_D0`` are the positions at the first frame: p1, p2 ("auto") and approach 1's
    assignment are fixed from them, as the paper does.
    """

    def __init__(self, scenario: Scenario, x_S0: np.ndarray | None = None, x_D0: np.ndarray | None = None):
        self.scenario = s = scenario
        x_S0 = s.x_S0 if x_S0 is None else x_S0
        x_D0 = s.x_D0 if x_D0 is None else x_D0
        self.zones = s.zones
        self.poles: PoleChoice = choose_poles(x_S0, x_D0, s.x_G, s.gains, self.zones, s.r, s.p1, s.p2)
        for problem in self.poles.problems():
            warnings.warn(f"{s.source}: {problem}", stacklevel=2)
        n, M = x_D0.shape[0], x_S0.shape[0] * len(self.zones)
        self.dog_of: np.ndarray | None = None
        self._qp: CentralizedQP | None = None
        self._dual: DualSubgradient | None = None
        if s.controller == "one_to_one":
            self.dog_of = assign_sheep_to_dogs(x_D0, x_S0)
        elif s.controller == "centralized":
            self._qp = CentralizedQP(n, M)
        elif s.controller == "dual_subgradient":
            d = s.dual
            self._dual = DualSubgradient(
                communication_weights(s), K_max=d.K_max, tol=d.tol, step=d.step, gamma0=d.gamma0
            )
        else:
            raise ValueError(f"unknown controller {s.controller!r}")

    def rows(self, x_S: np.ndarray, x_D: np.ndarray) -> HerdingRows:
        s = self.scenario
        return herding_rows(x_S, x_D, s.x_G, s.gains, self.zones, s.r, self.poles.alpha, self.poles.beta)

    def step(self, x_S: np.ndarray, x_D: np.ndarray, u_est: np.ndarray) -> tuple[ControlResult, HerdingRows]:
        """Commands for every dog at one frame. ``u_est`` are the dogs' estimated velocities."""
        rows = self.rows(x_S, x_D)
        if self.dog_of is not None:
            result = one_to_one(rows, self.dog_of, u_est)
        elif self._qp is not None:
            result = self._qp.solve(rows)
        else:
            assert self._dual is not None
            result = self._dual.solve(rows)
        return result, rows
