"""Whether a start is winnable: a witness searched for offline and checked on the world.

A witness is a dog trajectory within the speed limits under which no sheep gets into a zone.
``herding_research.winnable.search_witness`` looks for one on the sheep model, with the whole
run in view, starting from the velocities the scenario's controller sent; here each candidate is
replayed on the simulator's own world (``engine.simulate(replay=...)``: the same integrator,
the same path to the world as a controller's commands), and only that replay decides. A held
replay proves the start winnable; a start the controller breached is then its failure, not a
lost one. No witness found proves nothing (``winnable.race_bound`` is the other side).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from herding_core.engine import Run, simulate
from herding_core.scenario import Scenario
from herding_research.winnable import WitnessSearch, search_witness

__all__ = ["SEARCHES", "Witness", "find_witness"]

# The searches tried in turn until one holds. One: on the first 15 undecided 2 v 4 starts, two
# more (corrections held 0.25 s, sigma 0.5; 1 s, sigma 0.6) held none that this one had not.
SEARCHES: tuple[WitnessSearch, ...] = (WitnessSearch(),)


@dataclass
class Witness:
    """The answer for one start."""

    held: bool  # some trajectory within the speed limits kept every sheep out, on the world
    by: str  # "controller" (its own run held) or "search"
    min_clearance: float  # of the best run found (the witness where held), on the world, m
    controller_min_clearance: float  # of the scenario's controller run, m
    run: Run  # the best run found: the witness where held
    searches: int = 0  # searches made
    tried: list[float] = field(default_factory=list)  # each search's min clearance on the world, m
    wall_time: float = 0.0  # s, the searches and their replays
    # robust mode, a witness found: the min clearance (m) of the run whose robust QP takes the
    # witness's velocities as its nominal (engine.simulate(nominal=...)), the barrier with the last word
    through_barrier: float | None = None

    def describe(self) -> str:
        if self.held and self.by == "controller":
            return f"winnable: the controller's own run holds it (min clearance {self.min_clearance:+.3f} m)"
        if self.held:
            through = ""
            if self.through_barrier is not None:
                verb = "still holds" if self.through_barrier > 0 else "breaches"
                through = f"; as the robust QP's nominal it {verb} ({self.through_barrier:+.3f} m)"
            return (
                f"winnable: a witness holds it (min clearance {self.min_clearance:+.3f} m); the "
                f"controller's breach ({self.controller_min_clearance:+.3f} m) is its failure{through}"
            )
        return (
            f"undecided: no witness found (best {self.min_clearance:+.3f} m, the controller "
            f"{self.controller_min_clearance:+.3f} m)"
        )

    def record(self) -> dict:
        """witness.json's fields."""
        return {
            "held": self.held,
            "by": self.by,
            "min_clearance": self.min_clearance,
            "controller_min_clearance": self.controller_min_clearance,
            "searches": self.searches,
            "tried": self.tried,
            "wall_time": round(self.wall_time, 3),
            "through_barrier": self.through_barrier,
            "verdict": self.describe(),
        }


def start_trajectory(run: Run) -> np.ndarray:
    """The velocities a run's dogs sent (steps, n, 2); zero after an early end."""
    s = run.scenario
    U = np.zeros((s.steps, len(s.dogs), 2))
    sent = run.u_cmd
    if sent:
        U[: len(sent)] = np.nan_to_num(np.array(sent), nan=0.0, posinf=0.0, neginf=0.0)
    return U


def find_witness(scenario: Scenario, searches: Sequence[WitnessSearch] = SEARCHES, start: Run | None = None) -> Witness:
    """Look for a witness of ``scenario``: its controller's run (``start``, or run here) if that
    holds; else each search in turn, from that run's velocities, until a replay holds. A witness
    found in robust mode is also given to the robust QP as its nominal (``through_barrier``)."""
    t0 = time.perf_counter()
    base = simulate(scenario) if start is None else start
    c0 = float(base.min_clearance)
    if c0 > 0.0:
        return Witness(True, "controller", c0, c0, base)
    U0 = start_trajectory(base)
    best, tried = base, []
    for st in searches:
        U, _ = search_witness(scenario, U0, st)
        run = simulate(scenario, replay=U)
        tried.append(float(run.min_clearance))
        if run.min_clearance > best.min_clearance:
            best = run
        if run.min_clearance > 0.0:
            break
    held = best.min_clearance > 0.0
    through = None
    if held and scenario.mode == "robust":
        through = float(simulate(scenario, nominal=start_trajectory(best)).min_clearance)
    return Witness(
        held, "search", float(best.min_clearance), c0, best, len(tried), tried, time.perf_counter() - t0, through
    )
