"""One object that turns a scenario into dog commands: poles, rows, assignment, controller.

The in-process simulator uses it for all dogs at once; a dog process builds the same object
from the same scenario and first frame, so every dog computes the same rows and assignment.
"""

from __future__ import annotations

import warnings

import numpy as np

from herding_control.assignment import assign_by_arrival, assign_sheep_to_dogs
from herding_control.barrier import HerdingRows, PoleChoice, choose_poles, clearance, herding_rows
from herding_control.controllers import (
    CentralizedQP,
    ControlResult,
    DualSubgradient,
    complete_graph,
    metropolis_weights,
    one_to_one,
)
from herding_control.dynamics import sheep_dynamics
from herding_control.robust import RobustCentralized, RobustDual, RobustOneToOne, guard_targets, guard_velocity
from herding_control.scenario import Scenario
from herding_control.unicycle import saturate


def communication_weights(scenario: Scenario, alive: np.ndarray | None = None) -> np.ndarray:
    """Metropolis weights on the scenario's dog graph (complete unless ``dual.graph`` is set).

    With ``alive`` (n,) bool, the weights of the graph of the live dogs only (dead dogs' rows and
    columns zero): the consensus goes on among the others. Raises ValueError if that graph is
    not connected.
    """
    names = [d.name for d in scenario.dogs]
    n = len(names)
    if scenario.dual.graph is None:
        adj = complete_graph(n)
    else:
        adj = np.zeros((n, n), dtype=bool)
        for a, b in scenario.dual.graph:
            i, j = names.index(a), names.index(b)
            adj[i, j] = adj[j, i] = True
    if alive is None or alive.all():
        return metropolis_weights(adj)
    idx = np.flatnonzero(alive)
    W = np.zeros((n, n))
    W[np.ix_(idx, idx)] = metropolis_weights(adj[np.ix_(idx, idx)])
    return W


def predict_sheep(
    x_S: np.ndarray, x_D: np.ndarray, stale: np.ndarray, age: np.ndarray, scenario: Scenario, step: float = 0.01
) -> np.ndarray:
    """Positions of the sheep whose pose is ``age`` (m,) seconds old (``stale`` (m,) bool):
    eq. (1) (capped at the sheep's top speed) integrated forward from their last pose, the other
    bodies where they are now. The others are returned unchanged."""
    x = np.array(x_S, float)
    if not stale.any():
        return x
    s = scenario
    remaining = np.where(stale, age, 0.0)
    while np.any(remaining > 1e-12):
        h = np.minimum(remaining, step)
        f = saturate(sheep_dynamics(x, x_D, s.x_G, s.gains), s.sheep_max_speed)[0]
        x = x + h[:, None] * f
        remaining = remaining - h
    return x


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
        self.robust = s.robust_settings() if s.mode == "robust" else None
        # Both modes take the poles of the paper's rule on eq. (1) as printed (robust mode too: the
        # capped model's smaller |h'| gives poles near P_FLOOR, and those breached more, RESULTS.md).
        self.poles: PoleChoice = choose_poles(x_S0, x_D0, s.x_G, s.gains, self.zones, s.r, s.p1, s.p2)
        for problem in self.poles.problems():
            warnings.warn(f"{s.source}: {problem}", stacklevel=2)
        n, M = x_D0.shape[0], x_S0.shape[0] * len(self.zones)
        self.dog_of: np.ndarray | None = None
        self._qp: CentralizedQP | None = None
        self._dual: DualSubgradient | None = None
        self._robust = None
        d = s.dual
        if s.controller == "one_to_one":
            if self.robust:  # on arrival time: which dog can reach which sheep before it reaches a zone
                f0 = sheep_dynamics(x_S0, x_D0, s.x_G, s.gains)
                v_S = np.hypot(f0[:, 0], f0[:, 1])
                if s.sheep_max_speed is not None:
                    v_S = np.minimum(v_S, s.sheep_max_speed)
                clear = clearance(x_S0, self.zones).min(axis=1)
                self.dog_of = assign_by_arrival(x_D0, x_S0, clear, self.robust.max_speed, np.maximum(v_S, 1e-6))
            else:
                self.dog_of = assign_sheep_to_dogs(x_D0, x_S0)
            if self.robust:
                self._robust = RobustOneToOne(self.robust, self.dog_of, n)
        elif s.controller == "centralized":
            self._qp = CentralizedQP(n, M)
            if self.robust:
                self._robust = RobustCentralized(self.robust)
        elif s.controller == "dual_subgradient":
            W = communication_weights(s)
            self._dual = DualSubgradient(W, K_max=d.K_max, tol=d.tol, step=d.step, gamma0=d.gamma0)
            if self.robust:
                self._robust = RobustDual(self.robust, W, d.K_max, d.tol, d.step, d.gamma0)
        else:
            raise ValueError(f"unknown controller {s.controller!r}")
        self.alive = np.ones(n, dtype=bool)
        self._n = n

    def set_alive(self, alive: np.ndarray, x_S: np.ndarray, x_D: np.ndarray) -> list[str]:
        """Go on without the dogs that are not ``alive`` (n,) bool. Returns what changed, in words.

        - one_to_one: each orphaned sheep goes to the live dog that can reach it soonest (a dog may
          then hold several sheep: it solves the min-norm QP over all their rows, eq. 14 with
          several half-planes);
        - centralized: the QP is solved over the live dogs' columns (a dead robot stands still);
        - dual_subgradient: Metropolis weights on the live dogs' graph, b shared among them.
        """
        alive = np.asarray(alive, dtype=bool)
        if np.array_equal(alive, self.alive):
            return []
        if not alive.any():
            raise ValueError("no dog is alive")
        s = self.scenario
        names = [d.name for d in s.dogs]
        sheep = [b.name for b in s.sheep]
        out = [f"dogs alive: {', '.join(n for n, a in zip(names, alive, strict=True) if a)}"]
        self.alive = alive
        if self.dog_of is not None:
            v = self.robust.max_speed if self.robust else 1.0
            for i in np.flatnonzero(~alive[self.dog_of]):
                d = np.linalg.norm(x_D - x_S[i], axis=1) / v
                d[~alive] = np.inf
                k = int(np.argmin(d))
                out.append(f"{sheep[i]} (of {names[self.dog_of[i]]}) goes to {names[k]}")
                self.dog_of[i] = k
            if self._robust is not None:
                self._robust.dog_of = self.dog_of
        if self._dual is not None:  # solved over the live dogs' columns (see solve)
            idx = np.flatnonzero(alive)
            self._dual.W = communication_weights(s, alive)[np.ix_(idx, idx)]
            self._dual.msgs = None
            if self._robust is not None:
                self._robust.W = self._dual.W
                self._robust.msgs = None
        if self._qp is not None:
            self._qp = CentralizedQP(int(alive.sum()), self._qp.M)
        return out

    def _live_rows(self, rows: HerdingRows) -> HerdingRows:
        a = self.alive
        return HerdingRows(rows.A[:, a], rows.b, rows.h, rows.sheep, rows.zone, rows.f)

    def nominal(self, x_S: np.ndarray, x_D: np.ndarray, rows: HerdingRows) -> np.ndarray:
        """Robust mode's nominal velocities: each dog toward the guard point of its sheep."""
        assert self.robust is not None
        targets = guard_targets(x_S, x_D, self.zones, self.dog_of)
        return guard_velocity(x_S, x_D, rows.f, self.zones, targets, self.robust)

    def rows(self, x_S: np.ndarray, x_D: np.ndarray) -> HerdingRows:
        s = self.scenario
        v_S = s.sheep_max_speed if self.robust else None  # robust mode knows the sheep's top speed
        return herding_rows(x_S, x_D, s.x_G, s.gains, self.zones, s.r, self.poles.alpha, self.poles.beta, v_S)

    def step(self, x_S: np.ndarray, x_D: np.ndarray, u_est: np.ndarray) -> tuple[ControlResult, HerdingRows]:
        """Commands for every dog at one frame. ``u_est`` are the dogs' estimated velocities."""
        rows = self.rows(x_S, x_D)
        return self.solve(rows, x_S, x_D, u_est), rows

    def solve(self, rows: HerdingRows, x_S: np.ndarray, x_D: np.ndarray, u_est: np.ndarray) -> ControlResult:
        """The configured controller on this frame's rows, for every dog (dead dogs: zero)."""
        if not self.alive.all() and self.dog_of is None:
            live = self._live_rows(rows)
            x_live = x_D[self.alive]
            result = self._solve(live, x_S, x_live, u_est[self.alive])
            u = np.zeros((self._n, 2))
            u[self.alive] = result.u
            result.u = u
            return result
        return self._solve(rows, x_S, x_D, u_est)

    def _solve(self, rows: HerdingRows, x_S: np.ndarray, x_D: np.ndarray, u_est: np.ndarray) -> ControlResult:
        if self._robust is not None:
            u_nom = self.nominal(x_S, x_D, rows)
            if self.dog_of is not None:
                result = self._robust.solve(rows, u_est, u_nom)
            else:
                result = self._robust.solve(rows, u_nom)
        elif self.dog_of is not None:
            result = one_to_one(rows, self.dog_of, u_est)
        elif self._qp is not None:
            result = self._qp.solve(rows)
        else:
            assert self._dual is not None
            result = self._dual.solve(rows)
        return result
