"""`scripts/bench sweep`: what the Dask executor costs a sweep (issue 37).

One 200-start sweep (RESULTS' row A1: 3 v 3 approach 1, robust, dogs 0.8 / sheep 0.2 m/s, 15 s a
run) three ways in one sitting, through ``sweep.sweep`` each time, into folders of their own:

- ``--jobs 1``: in this process, the floor (what one core takes);
- the process pool as it was before the executor (``multiprocessing`` fork pool, ``imap_unordered``);
- a local Dask cluster of as many workers, started and closed inside the measurement;

the last two in turn, a few times over (``repeat``).

The rows of the three must be the same (timings aside). The scheduler's own cost per run is measured
apart, on tasks that do nothing.
"""

from __future__ import annotations

import csv
import multiprocessing as mp
import os
import statistics
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from herding_core.starts import Ranges
from herding_research.executor import Dask, InProcess
from herding_research.sweep import sweep

RANGES = Ranges(n_dogs=3, n_sheep=3, max_speed=0.8, sheep_max_speed=0.2, mode="robust")
TIMING = ("wall_time", "solve_time_median_us")


class ForkPool:
    """The pool `herd sweep` used before the executor: a fork pool, results as they finish."""

    name = "process pool (as it was)"

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def map(self, fn: Callable, jobs: Sequence, on_error: Callable) -> Iterator:
        with mp.get_context("fork").Pool(self.workers) as pool:
            yield from pool.imap_unordered(fn, jobs)

    def close(self) -> None:
        pass


def _nothing(x: int) -> int:
    return x


def _rows(folder: Path) -> tuple[dict, float]:
    with (folder / "runs.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    same = {(r["seed"], r["controller"]): {k: v for k, v in r.items() if k not in TIMING} for r in rows}
    return same, sum(float(r["wall_time"]) for r in rows)


def _timed(key: str, make: Callable, folder: Path, starts: int) -> tuple[dict, dict]:
    """One sweep of ``starts`` through the executor ``make()`` into ``folder``: its figures, its rows."""
    t0 = time.perf_counter()
    ex = make()
    try:
        sweep(RANGES, ["one_to_one"], starts, 0, folder, ex, progress=False)
    finally:
        ex.close()
    wall = time.perf_counter() - t0
    rows, run_s = _rows(folder)
    print(f"  {key:>14}: {wall:6.1f} s wall, runs {run_s / starts * 1e3:.0f} ms each", flush=True)
    return {"wall_s": round(wall, 2), "run_s": round(run_s, 2), "run_mean_s": round(run_s / starts, 4)}, rows


def bench_sweep(starts: int = 200, workers: int | None = None, repeat: int = 3) -> dict:
    """``--jobs 1`` once (the floor), then the pool and the local cluster one after the other
    ``repeat`` times: this machine's speed drifts by several per cent over minutes (a virtual
    machine's neighbours), so the goal is judged on the median of the paired ratios, and their
    spread is printed beside it."""
    workers = workers or os.cpu_count() or 1
    out: dict = {
        "starts": starts,
        "workers": workers,
        "repeat": repeat,
        "ranges": "3 v 3 approach 1 robust 0.8 / 0.2, 15 s",
    }
    with tempfile.TemporaryDirectory() as tmp:
        out["jobs_1"], reference = _timed("jobs_1", InProcess, Path(tmp) / "jobs_1", starts)
        same = True
        for key in ("pool", "local_cluster"):
            out[key] = []
        for i in range(repeat):
            for key, make in (("pool", lambda: ForkPool(workers)), ("local_cluster", lambda: Dask(workers=workers))):
                figures, rows = _timed(key, make, Path(tmp) / f"{key}_{i}", starts)
                out[key].append(figures)
                same = same and rows == reference
    out["same_rows"] = same
    ratios = [c["wall_s"] / p["wall_s"] for p, c in zip(out["pool"], out["local_cluster"], strict=True)]
    run_ratios = [c["run_s"] / p["run_s"] for p, c in zip(out["pool"], out["local_cluster"], strict=True)]
    out["cluster_over_pool"] = round(statistics.median(ratios), 3)
    out["cluster_over_pool_each"] = [round(r, 3) for r in ratios]
    out["run_cluster_over_pool"] = round(statistics.median(run_ratios), 3)
    out["run_cluster_over_pool_each"] = [round(r, 3) for r in run_ratios]
    out["pool_over_jobs_1"] = round(statistics.median(p["wall_s"] for p in out["pool"]) / out["jobs_1"]["wall_s"], 3)
    # the scheduler's cost per task, apart from any run: a cluster's start, tasks that do nothing, its close
    t0 = time.perf_counter()
    ex = Dask(workers=workers)
    ex.client()
    t1 = time.perf_counter()
    n = 1000
    list(ex.map(_nothing, list(range(n)), lambda j, e: j))
    t2 = time.perf_counter()
    ex.close()
    t3 = time.perf_counter()
    out["scheduler"] = {
        "start_s": round(t1 - t0, 3),
        "per_task_ms": round((t2 - t1) / n * 1e3, 3),
        "close_s": round(t3 - t2, 3),
    }
    return out


def print_sweep(d: dict) -> None:
    print(
        f"\nsweep: {d['starts']} starts ({d['ranges']}), {d['workers']} workers, the pool and the cluster "
        f"{d['repeat']} times each, in turn; the same rows every way: {d['same_rows']}"
    )
    print(f"{'':>16} {'wall (s)':>9} {'x jobs 1':>9} {'run mean (ms)':>14}")
    floor = d["jobs_1"]["wall_s"]
    print(f"{'jobs_1':>16} {floor:>9.1f} {1.0:>9.2f} {d['jobs_1']['run_mean_s'] * 1e3:>14.0f}")
    for key in ("pool", "local_cluster"):
        for r in d[key]:
            print(f"{key:>16} {r['wall_s']:>9.1f} {r['wall_s'] / floor:>9.2f} {r['run_mean_s'] * 1e3:>14.0f}")
    ok = "met" if d["cluster_over_pool"] <= 1.10 else "MISSED"
    each = ", ".join(f"{r:.3f}" for r in d["cluster_over_pool_each"])
    runs = ", ".join(f"{r:.3f}" for r in d["run_cluster_over_pool_each"])
    print(
        f"local cluster / pool: {d['cluster_over_pool']:.3f} of the wall time, the median of {each} (goal <= 1.10: "
        f"{ok}); a run in a Dask worker takes {d['run_cluster_over_pool']:.3f} of its time in the pool ({runs})"
    )
    s = d["scheduler"]
    print(
        f"scheduler: {s['per_task_ms']:.2f} ms a task (tasks that do nothing), {s['start_s']:.2f} s to start the "
        f"cluster, {s['close_s']:.2f} s to close it"
    )
