"""`herd sweep`: seeded random initial conditions, the same seeds for every controller.

Each run is one row of DIR/runs.csv, appended as soon as it finishes, so an interrupted sweep
keeps every finished row and a second call with the same DIR resumes (done rows are skipped).
A run that fails is recorded as failed with its reason and does not stop the sweep. At the end:
DIR/summary.csv (one line per controller), DIR/comparison.png, and the table on the terminal;
each breach rate with its 95 % interval (``breach_interval``), so that two rates the seeds cannot
tell apart are seen to be so.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
import traceback
from dataclasses import asdict
from pathlib import Path

import numpy as np

from herding_core.scenario import parse_scenario
from herding_core.starts import Ranges, random_scenario
from herding_research.executor import Executor, InProcess
from herding_sim.progress import bar

FIELDS = [
    "seed",
    "controller",
    "status",
    "reason",
    "breached",
    "breaches",  # sheep that got in (summary.json's breaches)
    "first_t_in",  # s: when the first of them was first seen inside
    "first_sheep_in",
    "min_zone_clearance",
    "min_h",
    "dog_path_length",
    "max_commanded_speed",
    "infeasible_steps",
    "fallback_steps",
    "slack_steps",
    "max_slack",
    "steps",
    "solve_time_median_us",
    "iterations_median",
    "wall_time",
]


def run_one(job: tuple[Ranges, str, int, str]) -> dict:
    """One run; never raises: a failure is a row with status 'failed' and its reason."""
    ranges, controller, seed, engine = job
    row = dict.fromkeys(FIELDS, "")
    row.update(seed=seed, controller=controller)
    t0 = time.perf_counter()
    try:
        s = parse_scenario(random_scenario(ranges, controller, seed), f"sweep seed {seed}")
        if engine == "ros":
            import tempfile

            import yaml

            from herding_sim.launcher import run_graph

            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "scenario.yaml"
                path.write_text(yaml.safe_dump(random_scenario(ranges, controller, seed)))
                code, summary = run_graph(s, path, Path(tmp) / "out")
                if code != 0:
                    raise RuntimeError(f"graph run ended {summary.get('ended')}: {summary.get('events')}")
        else:
            from herding_core.engine import simulate

            summary = simulate(s).summary()
        ended = summary.get("ended")
        row.update(
            status="ok" if ended == "completed" else ended,
            reason="" if ended == "completed" else "; ".join(summary.get("notes") or summary.get("events") or [])[:300],
            breached=summary["breached"],
            breaches=len(summary["breaches"]),
            first_t_in=summary["breaches"][0]["t_in"] if summary["breaches"] else "",
            first_sheep_in=summary["breaches"][0]["sheep"] if summary["breaches"] else "",
            min_zone_clearance=summary["min_zone_clearance"],
            min_h=summary["min_h"],
            dog_path_length=summary["dog_path_length"],
            max_commanded_speed=summary.get("max_commanded_speed"),
            infeasible_steps=summary["infeasible_steps"],
            fallback_steps=summary["fallback_steps"],  # null through the ROS graph (not reported there)
            slack_steps=summary["slack_steps"],
            max_slack=summary["max_slack"],
            steps=summary["steps"],
            solve_time_median_us=summary.get("solve_time_median_us"),
            iterations_median=summary.get("iterations_median"),
        )
    except Exception as e:  # recorded, never fatal to the sweep
        row.update(status="failed", reason=f"{type(e).__name__}: {e}"[:300])
        if os.environ.get("HERD_SWEEP_TRACEBACK"):
            traceback.print_exc()
    row["wall_time"] = round(time.perf_counter() - t0, 3)
    return row


def read_ranges(folder: Path) -> Ranges:
    """The Ranges a sweep folder was swept with (its ranges.json), named if it has none."""
    path = folder / "ranges.json"
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: not a herd sweep's ranges ({e})") from e

    def frozen(v):  # JSON's lists as the tuples Ranges holds (robust, world_scale: pairs)
        return tuple(frozen(x) for x in v) if isinstance(v, list) else v

    return Ranges.from_mapping({k: frozen(v) for k, v in data.items()}, str(path))


def _done(path: Path) -> set[tuple[int, str]]:
    """The (seed, controller) rows ``path`` holds. A file of an earlier herd sweep, with fewer
    columns, is rewritten with today's (its rows kept, the new columns empty); one with columns
    this sweep does not write is refused, named, rather than appended to out of line."""
    if not path.exists():
        return set()
    with path.open() as fh:
        reader = csv.DictReader(fh)
        header, rows = list(reader.fieldnames or []), list(reader)
    if header != FIELDS:
        extra = [f for f in header if f not in FIELDS]
        if extra:
            raise ValueError(
                f"{path}: columns {', '.join(extra)} are not written by this herd sweep (another version's?): "
                "sweep into another --out, or move the file away"
            )
        tmp = path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=FIELDS)
            w.writeheader()
            w.writerows({**dict.fromkeys(FIELDS, ""), **r} for r in rows)
        tmp.replace(path)
        print(
            f"herd sweep: {path}: rewritten with the columns {', '.join(f for f in FIELDS if f not in header)}, "
            f"empty for its {len(rows)} earlier rows",
            file=sys.stderr,
        )
    return {(int(r["seed"]), r["controller"]) for r in rows}


def _set_failed_aside(path: Path) -> int:
    """Move the failed rows of ``path`` to runs_failed.csv beside it (appended); how many."""
    if not path.exists():
        return 0
    _done(path)  # today's columns
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    failed = [r for r in rows if r["status"] == "failed"]
    if not failed:
        return 0
    aside = path.with_name("runs_failed.csv")
    new = not aside.exists()
    with aside.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        if new:
            w.writeheader()
        w.writerows(failed)
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(r for r in rows if r["status"] != "failed")
    tmp.replace(path)
    print(f"herd sweep: {path}: {len(failed)} failed runs set aside in {aside.name}, to run again", file=sys.stderr)
    return len(failed)


def _num(v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x


def breach_interval(breached: int, runs: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval (95 % by default) of a breach rate of ``breached`` in ``runs``
    starts: where the rate of a controller on such starts lies, given the seeds drawn. Two rates
    whose intervals overlap widely are not told apart by the sweep. (nan, nan) for no runs."""
    if runs <= 0:
        return math.nan, math.nan
    p, z2 = breached / runs, z * z
    centre = (p + z2 / (2 * runs)) / (1 + z2 / runs)
    half = z * math.sqrt(p * (1 - p) / runs + z2 / (4 * runs * runs)) / (1 + z2 / runs)
    # no breach (every start breached): the interval starts (ends) at the rate itself, exactly
    low = 0.0 if breached == 0 else max(0.0, centre - half)
    high = 1.0 if breached == runs else min(1.0, centre + half)
    return low, high


def summarize(rows: list[dict], controllers: list[str]) -> list[dict]:
    out = []
    for c in controllers:
        mine = [r for r in rows if r["controller"] == c]
        ok = [r for r in mine if r["status"] in ("ok", "completed")]
        breached = [r for r in ok if str(r["breached"]) == "True"]
        infeasible = [r for r in ok if _num(r["infeasible_steps"]) > 0 or _num(r["fallback_steps"]) > 0]
        clear = np.array([_num(r["min_zone_clearance"]) for r in ok])
        path = np.array([_num(r["dog_path_length"]) for r in ok])
        step_us = np.array([_num(r["solve_time_median_us"]) for r in ok])
        peak = np.array([_num(r["max_commanded_speed"]) for r in ok])
        slack = [r for r in ok if _num(r.get("slack_steps")) > 0]
        low, high = breach_interval(len(breached), len(ok))
        out.append(
            {
                "controller": c,
                "runs": len(mine),
                "failed": len(mine) - len(ok),
                "breach_rate": len(breached) / len(ok) if ok else math.nan,
                "breach_rate_low": low,  # its 95 % interval (breach_interval)
                "breach_rate_high": high,
                "breached_seeds": " ".join(str(r["seed"]) for r in breached[:20]),
                "infeasible_rate": len(infeasible) / len(ok) if ok else math.nan,
                "min_clearance_median": float(np.nanmedian(clear)) if clear.size else math.nan,
                "min_clearance_worst": float(np.nanmin(clear)) if clear.size else math.nan,
                "dog_path_median": float(np.nanmedian(path[np.isfinite(path)]))
                if np.isfinite(path).any()
                else math.nan,
                "step_time_median_us": float(np.nanmedian(step_us)) if step_us.size else math.nan,
                "slack_rate": len(slack) / len(ok) if ok else math.nan,
                "peak_speed_median": float(np.nanmedian(peak)) if peak.size else math.nan,
                "peak_speed_max": float(np.nanmax(peak)) if peak.size else math.nan,
            }
        )
    return out


def plot_comparison(rows: list[dict], controllers: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summ = summarize(rows, controllers)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), dpi=110)
    rate = np.array([s["breach_rate"] for s in summ])
    spread = np.array([[r - s["breach_rate_low"], s["breach_rate_high"] - r] for r, s in zip(rate, summ, strict=True)])
    spread = np.maximum(spread, 0.0)  # matplotlib refuses an error bar of -1e-17
    axes[0].bar(
        controllers,
        rate,
        yerr=spread.T,
        capsize=6,
        error_kw={"lw": 1.2},
        color=["tab:blue", "tab:orange", "tab:green"][: len(summ)],
    )
    for i, (r, s) in enumerate(zip(rate, summ, strict=True)):
        axes[0].annotate(
            f"{r:.0%}\n({s['breach_rate_low']:.0%}-{s['breach_rate_high']:.0%})",
            (i, s["breach_rate_high"]),
            textcoords="offset points",
            xytext=(0, 4),
            ha="center",
            fontsize=8,
        )
    axes[0].set_ylabel("breach rate (bars: 95 % Wilson interval)")
    axes[0].set_ylim(0, 1)
    for ax, key, label in (
        (axes[1], "min_zone_clearance", "min clearance to a zone (m)"),
        (axes[2], "dog_path_length", "log10 of dog path length (m)"),
    ):
        data = []
        for c in controllers:
            v = np.array([_num(r[key]) for r in rows if r["controller"] == c and r["status"] in ("ok", "completed")])
            v = v[np.isfinite(v)]
            if key == "dog_path_length":  # runaway runs reach 1e300 m: compare orders of magnitude
                v = np.log10(np.maximum(v, 1e-3))
            data.append(v)
        ax.boxplot(data, tick_labels=controllers, showfliers=True)
        ax.set_ylabel(label)
        if key == "min_zone_clearance":
            ax.axhline(0.0, color="k", lw=1)
    n = max((s["runs"] for s in summ), default=0)
    fig.suptitle(f"{n} seeded starts per controller (same seeds)", fontsize=10)
    for ax in axes:
        ax.tick_params(axis="x", labelsize=8)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def failed_row(job: tuple[Ranges, str, int, str], error: BaseException) -> dict:
    """The row of a run that never returned one: its worker kept dying, or it raised past Dask's retries."""
    _ranges, controller, seed, _engine = job
    row = dict.fromkeys(FIELDS, "")
    row.update(seed=seed, controller=controller, status="failed", reason=f"{type(error).__name__}: {error}"[:300])
    return row


def sweep(
    ranges: Ranges,
    controllers: list[str],
    runs: int,
    seed: int,
    out: Path,
    executor: Executor,
    engine: str = "in_process",
    progress: bool | None = None,
    retry_failed: bool = False,
) -> list[dict]:
    """Run the starts ``seed`` .. ``seed + runs - 1`` of ``ranges`` for each controller into
    OUT/runs.csv, those it does not hold yet, on ``executor`` (herding_research.executor); each row is
    written as its run finishes. ``retry_failed``: the rows of runs that failed (an exception: a bug
    since fixed, a machine that ran out of something) are moved to OUT/runs_failed.csv, kept there, and
    run again. Runs through the ROS graph run one at a time here (each is a graph of processes)."""
    out.mkdir(parents=True, exist_ok=True)
    rows_path = out / "runs.csv"
    if retry_failed:
        _set_failed_aside(rows_path)
    done = _done(rows_path)
    (out / "ranges.json").write_text(json.dumps(asdict(ranges), indent=2) + "\n")
    todo = [(ranges, c, seed + i, engine) for i in range(runs) for c in controllers if (seed + i, c) not in done]
    new_file = not rows_path.exists()
    if engine == "ros":
        executor = InProcess()
    with rows_path.open("a", newline="") as fh, bar(len(todo), out.name, enabled=progress) as shown:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        if new_file:
            w.writeheader()
            fh.flush()
        if done:
            shown.write(f"herd sweep: {out}: {len(done)} runs done earlier, {len(todo)} to run", file=sys.stderr)
        breached = failed = 0
        for row in executor.map(run_one, todo, failed_row):
            w.writerow(row)
            fh.flush()
            breached += str(row["breached"]) == "True"
            failed += row["status"] == "failed"
            shown.set_postfix(breached=breached, failed=failed, refresh=False)
            shown.update()
    with rows_path.open() as fh:
        rows = [r for r in csv.DictReader(fh) if int(r["seed"]) < seed + runs and int(r["seed"]) >= seed]
    summ = summarize(rows, controllers)
    with (out / "summary.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(summ[0]))
        w.writeheader()
        w.writerows(summ)
    plot_comparison(rows, controllers, out / "comparison.png")
    return summ


def print_table(summ: list[dict]) -> None:
    print(
        f"{'controller':>17} {'runs':>5} {'failed':>6} {'breach':>7} {'95 % interval':>13} {'infeas.':>7} "
        f"{'clear. med':>10} {'clear. min':>10} {'path med':>9} {'step us':>8}"
    )
    for s in summ:
        print(
            f"{s['controller']:>17} {s['runs']:>5} {s['failed']:>6} {s['breach_rate']:>7.1%} "
            f"{s['breach_rate_low']:>6.1%}-{s['breach_rate_high']:<6.1%} "
            f"{s['infeasible_rate']:>7.1%} {s['min_clearance_median']:>10.3f} {s['min_clearance_worst']:>10.3f} "
            f"{s['dog_path_median']:>9.3g} {s['step_time_median_us']:>8.0f}"
        )
