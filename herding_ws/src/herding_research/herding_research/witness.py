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

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from herding_core.engine import Run, simulate
from herding_core.scenario import Scenario, parse_scenario
from herding_core.starts import Ranges, random_scenario
from herding_research.winnable import WitnessSearch, search_witness

__all__ = ["SEARCHES", "Witness", "find_witness", "search_starts"]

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


# one start of a sweep to search: its ranges, seed, controller, and the folder that keeps a held
# witness's velocities (FOLDER/SEED.npy, for `herd run --nominal` and the figures), or None
StartJob = tuple[Ranges, int, str, Path | None]


def search_start(job: StartJob) -> dict:
    """A witness searched for on one start of a sweep: its record, with ``seed`` and ``from`` (the
    controller whose run it starts from). Pure in the job, so it runs the same on any executor."""
    ranges, seed, controller, folder = job
    w = find_witness(parse_scenario(random_scenario(ranges, controller, seed), f"seed {seed}"))
    if folder is not None and w.held and w.by == "search":
        folder.mkdir(parents=True, exist_ok=True)
        np.save(folder / f"{seed}.npy", start_trajectory(w.run))
    return {"seed": seed, "from": controller, **w.record()}


def search_failed(job: StartJob, error: BaseException) -> dict:
    """The record of a search that raised (or whose worker kept dying): not a verdict, kept out of
    the caches so that the next call searches that start again."""
    _ranges, seed, controller, _folder = job
    return {"seed": seed, "from": controller, "held": False, "failed": f"{type(error).__name__}: {error}"[:300]}


def search_starts(
    jobs: Sequence[StartJob], executor, record: Callable[[dict], None], desc: str = "witness"
) -> list[dict]:
    """Search every start of ``jobs`` on ``executor`` (herding_research.executor); ``record`` is given
    each start's record as its search ends (a caller appends it to its cache there, so an interrupted
    search keeps every finished start). Returns the failed ones' records."""
    from herding_sim.progress import bar

    failed = []
    with bar(len(jobs), desc, unit="start") as shown:
        held = 0
        for rec in executor.map(search_start, jobs, search_failed):
            if rec.get("failed"):
                failed.append(rec)
                shown.write(
                    f"{desc}: seed {rec['seed']} ({rec['from']}): search failed: {rec['failed']}", file=sys.stderr
                )
            else:
                record(rec)
                held += bool(rec["held"])
            shown.set_postfix(held=held, failed=len(failed), refresh=False)
            shown.update()
    return failed
