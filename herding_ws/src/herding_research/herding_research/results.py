#!/usr/bin/env python3
"""docs/RESULTS.md and docs/results.json: what the paper's controllers do here, as printed and in
robust mode, and faults through the ROS graph.

Two halves: ``collect`` computes every number (a JSON-able mapping; the sweeps are cached in
runs/results) and ``render`` writes the document from it. Every sentence of the document that
states a number reads it from the data.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from herding_core.catalog import LIBRARY as SCEN
from herding_core.registry import distributed
from herding_research.executor import Executor
from herding_research.modes import PREDICT_MODES, predict_ranges
from herding_research.paths import FIGURES, ROOT
from herding_research.prose import prose


def reproduces(name: str, summary: dict) -> str:
    """The paper reports no breach in every figure (Fig. 1 simulations and the arena runs)."""
    if not name.startswith(("paper_", "arena_")):
        return "(not a paper figure)"
    return "no: breached" if summary["breached"] else "yes"


# --------------------------------------------------------------------------------------
# Data
# --------------------------------------------------------------------------------------


def library_data() -> list[dict]:
    """Every library scenario at its own dt and at 0.01 s, and without dogs."""
    from herding_core.engine import clearance_without_dogs, simulate
    from herding_core.scenario import load_scenario

    rows = []
    for f in sorted(SCEN.glob("*.yaml")):
        s = load_scenario(f)
        nodog = clearance_without_dogs(s)
        for dt in (s.dt, 0.01):
            x = simulate(s.with_(dt=dt)).summary()
            rows.append(
                {
                    "scenario": s.name,
                    "description": s.description,
                    "controller": s.controller,
                    "mode": s.mode,
                    "dt": dt,
                    "without_dogs_clearance": nodog,
                    "breached": x["breached"],
                    "reproduces": reproduces(s.name, x),
                    "min_zone_clearance": x["min_zone_clearance"],
                    "max_commanded_speed": x["max_commanded_speed"],
                    "dog_path_length": x["dog_path_length"],
                    "steps_over_100_m_s": x["steps_over_100_m_s"],
                }
            )
    return rows


def sweep_data(title: str, ranges, controllers, runs: int, out: Path, ex: Executor) -> dict:
    from dataclasses import asdict

    from herding_research.sweep import sweep

    summ = sweep(ranges, controllers, runs, 0, out, ex)
    FIGURES.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(out / "comparison.png", FIGURES / f"sweep_{out.name}.png")
    return {"title": title, "runs": runs, "ranges": asdict(ranges), "summary": summ, "figure": f"sweep_{out.name}.png"}


def budget_data(out: Path) -> dict:
    """Centralized against approach 1's dog path length on the same starts (where both held)."""
    import csv

    rows = list(csv.DictReader((out / "runs.csv").open()))
    by: dict[int, dict] = {}
    for r in rows:
        by.setdefault(int(r["seed"]), {})[r["controller"]] = r
    pairs = [
        (float(v["centralized"]["dog_path_length"]), float(v["one_to_one"]["dog_path_length"]))
        for v in by.values()
        if "centralized" in v
        and "one_to_one" in v
        and v["centralized"]["breached"] == "False"
        and v["one_to_one"]["breached"] == "False"
    ]
    if not pairs:
        return {"pairs": 0}
    c, o = np.array(pairs).T
    return {
        "pairs": len(pairs),
        "centralized_median": float(np.median(c)),
        "one_to_one_median": float(np.median(o)),
        "ratio_median": float(np.median(c / np.maximum(o, 1e-9))),
        "centralized_shorter": float(np.mean(c < o)),
    }


# Robust mode against faithful on the same seeds: (label, controller, n_dogs, n_sheep, dt, dog speed,
# sheep speed, runs). The first row is the issue's headline: 1000 starts at 20 Hz, Khepera-like speeds.
ROBUST_CONFIGS = [
    ("A1", "one_to_one", 3, 3, 0.05, 0.8, 0.2, 1000),
    ("A2", "one_to_one", 3, 3, 0.05, 0.4, 0.1, 300),
    ("A3", "one_to_one", 3, 3, 0.05, 0.8, 0.4, 300),
    ("A4", "one_to_one", 3, 3, 0.05, 0.4, 0.2, 300),
    ("A5", "one_to_one", 3, 3, 0.01, 0.8, 0.2, 100),
    ("C1", "centralized", 2, 4, 0.05, 0.8, 0.2, 300),
    ("D1", "dual_subgradient", 2, 4, 0.05, 0.8, 0.2, 300),
]


def race_lost(ranges, controller: str, seed: int) -> bool:
    """True when, at the start, some sheep walking straight at its nearest zone at top speed reaches
    the zone's edge before any dog, driving straight at top speed, gets within the guard distance
    of where that sheep started. A crude bound: such starts are likely lost to any controller."""
    from herding_core.starts import random_scenario

    sc = random_scenario(ranges, controller, seed)
    x_S = np.array([b["position"] for b in sc["sheep"]])
    x_D = np.array([b["position"] for b in sc["dogs"]])
    t_sheep = (np.linalg.norm(x_S, axis=1) - ranges.zone_radius) / ranges.sheep_max_speed
    d = np.linalg.norm(x_S[:, None] - x_D[None], axis=-1).min(axis=1)
    t_dog = np.maximum(d - 0.2, 0.0) / ranges.max_speed
    return bool(np.any(t_dog > t_sheep))


def breach_anatomy(ranges, controller: str, seeds: list[int]) -> dict:
    """Re-run breached robust starts and look at the moment a sheep first enters a zone: how far
    its nearest dog was, and whether that dog was driving at its top speed. A dog at the sheep
    that cannot push it out has no authority left; a far dog at full speed arrived too late."""
    from herding_core.barrier import clearance
    from herding_core.engine import simulate
    from herding_core.scenario import parse_scenario
    from herding_core.starts import random_scenario

    t_b, d_b, full = [], [], []
    for seed in seeds:
        s = parse_scenario(random_scenario(ranges, controller, seed))
        run = simulate(s)
        zones = s.zones
        for k, x_S in enumerate(run.x_S):
            c = clearance(x_S, zones)
            if c.min() < 0:
                i = int(np.unravel_index(np.argmin(c), c.shape)[0])
                d = np.linalg.norm(run.x_D[k] - x_S[i], axis=1)
                t_b.append(run.t[k])
                d_b.append(float(d.min()))
                j = int(np.argmin(d))
                speeds = [np.hypot(*run.u_cmd[q][j]) for q in range(max(0, k - 20), min(k, len(run.u_cmd)))]
                full.append(bool(speeds) and np.median(speeds) > 0.95 * ranges.max_speed)
                break
    return {"n": len(t_b), "t": t_b, "d": d_b, "full": full}


def robust_data(work: Path, ex: Executor, scale: float) -> dict:
    """Each robust configuration in both modes on the same seeds, and the anatomy of the breaches left."""
    import csv

    from herding_core.starts import Ranges
    from herding_research.sweep import sweep

    t0 = time.monotonic()
    rows, anatomy, run_s = [], [], 0.0
    for label, controller, n, m, dt, v_D, v_S, runs in ROBUST_CONFIGS:
        runs = max(int(runs * scale), 10)
        for mode in ("faithful", "robust"):
            r = Ranges(n_dogs=n, n_sheep=m, dt=dt, max_speed=v_D, sheep_max_speed=v_S, mode=mode)
            out = work / "robust" / f"{label}_{mode}"
            summ = sweep(r, [controller], runs, 0, out, ex)[0]
            runs_csv = list(csv.DictReader((out / "runs.csv").open()))
            breached = [int(x["seed"]) for x in runs_csv if x["breached"] == "True" and int(x["seed"]) < runs]
            run_s += sum(float(x["wall_time"] or 0.0) for x in runs_csv if int(x["seed"]) < runs)
            lost = sum(race_lost(r, controller, sd) for sd in breached)
            rows.append(
                {
                    "id": label,
                    "controller": controller,
                    "n_dogs": n,
                    "n_sheep": m,
                    "dt": dt,
                    "dog_speed": v_D,
                    "sheep_speed": v_S,
                    "mode": mode,
                    "summary": summ,
                    "breached": len(breached),
                    "race_lost": lost,
                }
            )
            if mode == "robust" and breached:
                a = breach_anatomy(r, controller, breached[:20])
                if a["n"]:
                    anatomy.append(
                        {
                            "id": label,
                            "controller": controller,
                            "n_dogs": n,
                            "n_sheep": m,
                            "dog_speed": v_D,
                            "sheep_speed": v_S,
                            "runs": a["n"],
                            "t_median": float(np.median(a["t"])),
                            "nearest_dog_median": float(np.median(a["d"])),
                            "nearest_within_0_35": int(sum(d < 0.35 for d in a["d"])),
                            "at_top_speed": int(sum(a["full"])),
                        }
                    )
    # the wall time of this measurement (the rows it swept; rows resumed from WORK cost nothing), and
    # the runs' own time summed, which is what one core would take
    return {
        "rows": rows,
        "anatomy": anatomy,
        "scale": scale,
        "wall_s": round(time.monotonic() - t0, 1),
        "run_s": round(run_s, 1),
        "executor": ex.name,
        "date": time.strftime("%Y-%m-%d"),
    }


def robust_figure(data: dict) -> str:
    """Breach rate per configuration, faithful beside robust, the value on every bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ids = list(dict.fromkeys(r["id"] for r in data["rows"]))
    rate = {(r["id"], r["mode"]): r["summary"]["breach_rate"] for r in data["rows"]}
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 3.8), dpi=110)
    x = np.arange(len(ids))
    for off, mode, label, color in (
        (-0.2, "faithful", "faithful (paper)", "tab:red"),
        (0.2, "robust", "robust", "tab:blue"),
    ):
        vals = [rate[(i, mode)] for i in ids]
        ax.bar(x + off, vals, 0.4, label=label, color=color)
        for xi, v in zip(x, vals, strict=True):  # the value on every bar, zero included
            ax.text(xi + off, v + 0.02, f"{v:.0%}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x, ids)
    ax.set_ylabel("breach rate")
    ax.set_ylim(0, 1.15)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(loc="upper center", ncol=2, fontsize=8, frameon=False)
    ax.set_title("Same seeds, faithful v robust (ids: the table above)", fontsize=10)
    fig.tight_layout()
    fig.savefig(FIGURES / "robust_breach_rates.png")
    plt.close(fig)
    return "robust_breach_rates.png"


# Faults through the multi-process graph (robust mode, dogs 0.8 m/s, sheep 0.2 m/s, 20 Hz): per
# configuration the conditions run on the same seeds. kill: one dog at a random time in 1..4 s.
FAULT_CONFIGS = [
    ("3v3 one_to_one", "one_to_one", 3, 3, ["none", "kill", "delay"]),
    ("2v4 dual_subgradient", "dual_subgradient", 2, 4, ["none", "kill", "drop10", "drop30", "delay"]),
]
FAULT_SEEDS = 5
FAULT_DURATION = 8.0


def _fault_run(work: Path, label: str, controller: str, n: int, m: int, cond: str, seed: int) -> dict:
    """One graph run with a fault; cached as JSON (delete the folder to rerun)."""
    import json

    import yaml

    from herding_core.scenario import parse_scenario
    from herding_core.starts import Ranges, random_scenario
    from herding_sim.faults import parse_faults
    from herding_sim.launcher import run_graph

    cache = work / "faults" / label.replace(" ", "_") / f"{cond}_{seed}.json"
    if cache.exists():
        row = json.loads(cache.read_text())
        if distributed(controller) and "command_error" not in row:  # older cache: add it
            run_dir = cache.parent / f"{cond}_{seed}"
            s = parse_scenario(yaml.safe_load((run_dir / "scenario.yaml").read_text()))
            row["command_error"] = _command_error(s, run_dir / "out")
            cache.write_text(json.dumps(row, indent=2) + "\n")
        return row
    cache.parent.mkdir(parents=True, exist_ok=True)
    r = Ranges(n_dogs=n, n_sheep=m, mode="robust", max_speed=0.8, sheep_max_speed=0.2, duration=FAULT_DURATION)
    data = random_scenario(r, controller, seed)
    run_dir = cache.parent / f"{cond}_{seed}"
    run_dir.mkdir(exist_ok=True)
    f = run_dir / "scenario.yaml"
    f.write_text(yaml.safe_dump(data))
    s = parse_scenario(data, str(f))
    rng = np.random.default_rng(seed)
    kw = {}
    if cond == "kill":
        kw["kill"] = [f"dog_{int(rng.integers(n))}@{rng.uniform(1.0, 4.0):.2f}"]
    elif cond.startswith("drop"):
        kw["drop"] = [f"/herding/dual:{int(cond[4:]) / 100}"]
    elif cond == "delay":
        kw["delay"] = ["MOCAP:0.03"]
    faults = parse_faults(s, **kw)
    code, summary = run_graph(s, f, run_dir / "out", faults=faults, timeout=600)
    row = {
        "code": code,
        "ended": summary.get("ended"),
        "breached": summary.get("breached"),
        "min_zone_clearance": summary.get("min_zone_clearance"),
        "faults": summary.get("faults", []),
        "fault_events": len(summary.get("fault_events", [])),
    }
    if distributed(controller):  # loss-free too: the error of the rounds themselves
        row["command_error"] = _command_error(s, run_dir / "out")
    cache.write_text(json.dumps(row, indent=2) + "\n")
    return row


def _command_error(s, out: Path) -> list[float]:
    """|u - u_ref| (m/s) per dog and frame: the commands sent under message loss against the
    loss-free Algorithm 1 (in-process, converged) on the same recorded frame."""
    import csv
    from dataclasses import replace

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from herding_core.herding import HerdingController, velocities

    names = [b.name for b in s.sheep + s.dogs]
    frames: dict[str, dict[str, tuple[float, float]]] = {}
    for r in csv.DictReader((out / "trajectory.csv").open()):
        frames.setdefault(r["t"], {})[r["body"]] = (float(r["x"]), float(r["y"]))
    sent: dict[tuple[int, str], tuple[float, float]] = {}
    with (out / "run.mcap").open("rb") as fh:
        for _, ch, _, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            if ch.topic.endswith("/velocity_setpoint"):
                key = round((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec) / s.dt)
                sent[(key, ch.topic.split("/")[1])] = (msg.twist.linear.x, msg.twist.linear.y)
    ref = HerdingController(s.with_(dual=replace(s.dual, K_max=5000, tol=1e-6)))  # the same graph and step rule
    err = []
    m = len(s.sheep)
    for t, bodies in frames.items():
        if len(bodies) != len(names):
            continue
        x = np.array([bodies[nm] for nm in names])
        cmds, _ = ref.step(x[:m], x[m:], np.zeros((len(s.dogs), 2)))
        u_ref = velocities(cmds, sent=True)
        k = round(float(t) / s.dt)
        for j, d in enumerate(s.dogs):
            if (k, d.name) in sent:
                err.append(float(np.hypot(*(np.array(sent[(k, d.name)]) - u_ref[j]))))
    return err


def fault_data(work: Path) -> list[dict]:
    """Each fault configuration and condition over FAULT_SEEDS graph runs."""
    out = []
    for label, controller, n, m, conds in FAULT_CONFIGS:
        for cond in conds:
            rows = [_fault_run(work, label, controller, n, m, cond, 100 + i) for i in range(FAULT_SEEDS)]
            ok = [r for r in rows if r["ended"] == "completed"]
            clear = [r["min_zone_clearance"] for r in ok if r["min_zone_clearance"] is not None]
            err = [e for r in rows for e in r.get("command_error", [])]
            out.append(
                {
                    "configuration": label,
                    "controller": controller,
                    "condition": cond,
                    "runs": len(rows),
                    "completed": len(ok),
                    "breached": sum(bool(r["breached"]) for r in ok),
                    "clearance_median": float(np.median(clear)) if clear else None,
                    "clearance_worst": float(min(clear)) if clear else None,
                    "fault_events": sum(r["fault_events"] for r in rows),
                    "command_error_median": float(np.median(err)) if err else None,
                    "command_error_p95": float(np.percentile(err, 95)) if err else None,
                    "commands_off_0_1": float(np.mean(np.array(err) > 0.1)) if err else None,
                }
            )
    return out


def dual_rounds_data() -> dict:
    from herding_research.bench import bench_dual_rounds

    return bench_dual_rounds()


def sparse_data() -> dict:
    """Approach 2 on sparse graphs (scripts/bench sparse): rounds, loss, range limit, namespaces."""
    from herding_research import bench

    return {
        "floor": bench.bench_floor(),
        "rounds": bench.bench_sparse_rounds(),
        "loss": bench.bench_sparse_loss(),
        "radius": bench.bench_sparse_radius(),
        "netns": bench.bench_sparse_netns(),
    }


# The predictive guard (robust.predict) against the robust mode, on the same seeds (issue 14).
PREDICT_CONFIGS = [
    ("P1", "one_to_one", 3, 3, 0.8, 0.4),
    ("P2", "centralized", 2, 4, 0.8, 0.2),
    ("P3", "dual_subgradient", 2, 4, 0.8, 0.2),
    ("P4", "one_to_one", 3, 3, 0.8, 0.2),
]
# Configurations measured on more starts than --predict-runs: P4's claim is "none of 1000 breached".
PREDICT_RUNS = {"P4": 1000}
# Bins of a start's summed dog-free depth into the zones (m), winnable.dog_free_depths.
DEPTH_BINS: list[tuple[float, float | None]] = [
    (0.0, 0.5),
    (0.5, 1.0),
    (1.0, 1.25),
    (1.25, 1.5),
    (1.5, 1.75),
    (1.75, 2.0),
    (2.0, None),
]
PREDICT_ARENA = [
    "arena_robust_centralized_2v4",
    "arena_robust_centralized_3v5",
    "arena_robust_dual_2v4",
    "arena_robust_dual_2v3_goal_in_zone",
]
PREDICT_TITLE = "## The predictive guard, and what is winnable"


def in_bin(v: float, lo: float, hi: float | None) -> bool:
    return lo <= v and (hi is None or v < hi)


def predict_data(
    work: Path, ex: Executor, runs: int, modes: Sequence[str] = tuple(PREDICT_MODES), keep: dict | None = None
) -> dict:
    """Each configuration in every mode of PREDICT_MODES on the same seeds; every breached start put
    to the winnability bound (herding_research.winnable); the arena scenarios in every mode.

    Only ``modes`` are swept; the rows of the others are taken as they are from ``keep`` (an earlier
    predict section), so that a mode can be added or measured again without the predictive mode's
    hour of sweeps. The robust mode is always among ``modes``: the other modes' losses are taken
    against its runs."""
    import csv

    from herding_core.scenario import parse_scenario
    from herding_core.starts import random_scenario
    from herding_research.sweep import sweep
    from herding_research.winnable import dog_free_depths, race_bound

    unknown = [x for x in modes if x not in PREDICT_MODES]
    if unknown or "robust" not in modes:
        raise ValueError(
            f"predict modes {list(modes)}: known {', '.join(PREDICT_MODES)}, and robust must be among them "
            "(the other modes' losses are taken against it)"
        )
    kept = {(r["id"], r["mode"]): r for r in (keep or {}).get("rows", []) if r["mode"] not in modes}
    missing = [
        f"{label} {mode}"
        for label, *_ in PREDICT_CONFIGS
        for mode in PREDICT_MODES
        if mode not in modes and (label, mode) not in kept
    ]
    if missing:
        raise ValueError(
            f"predict modes {list(modes)}: no earlier rows to keep for {', '.join(missing)}: measure them too"
        )
    rows = []
    for label, controller, n, m, v_D, v_S in PREDICT_CONFIGS:
        runs_here = max(runs, PREDICT_RUNS.get(label, 0))
        per_mode, clear = {}, {}
        for mode in modes:
            r = predict_ranges(n, m, v_D, v_S, mode)
            out = work / "predict" / f"{label}_{mode}"
            t0 = time.perf_counter()
            summ = sweep(r, [controller], runs_here, 0, out, ex)[0]
            got = [x for x in csv.DictReader((out / "runs.csv").open()) if int(x["seed"]) < runs_here]
            breached = sorted(int(x["seed"]) for x in got if x["breached"] == "True")
            wall = [float(x["wall_time"]) for x in got]
            clear[mode] = {int(x["seed"]): float(x["min_zone_clearance"]) for x in got}
            per_mode[mode] = (r, summ, breached, float(np.median(wall)), time.perf_counter() - t0)
        r0 = per_mode["robust"][0]
        verdicts = {}
        for seed in sorted(set().union(*(v[2] for v in per_mode.values()))):
            s = parse_scenario(random_scenario(r0, controller, seed))
            verdicts[seed] = race_bound(s).describe([b.name for b in s.sheep])
        lost = {seed for seed, text in verdicts.items() if text.startswith("lost")}
        # the work each start sets its dogs: how far its sheep walk into a zone without dogs, summed
        depth = {
            seed: float(dog_free_depths(parse_scenario(random_scenario(r0, controller, seed)), 0.02).sum())
            for seed in range(runs_here)
        }
        robust_breached = set(per_mode["robust"][2])
        for mode in PREDICT_MODES:
            if (label, mode) in kept:
                rows.append(kept[(label, mode)])
                continue
            _, summ, breached, wall_median, _ = per_mode[mode]
            held_by_robust = sorted(set(breached) - robust_breached)
            rows.append(
                {
                    "id": label,
                    "controller": controller,
                    "n_dogs": n,
                    "n_sheep": m,
                    "dog_speed": v_D,
                    "sheep_speed": v_S,
                    "mode": mode,
                    "ranges": {
                        "n_dogs": n,
                        "n_sheep": m,
                        "max_speed": v_D,
                        "sheep_max_speed": v_S,
                        "mode": "robust",
                        "robust": [list(x) for x in PREDICT_MODES[mode]],
                    },
                    "runs": summ["runs"],
                    "failed": summ["failed"],
                    "breached": len(breached),
                    "breach_rate": summ["breach_rate"],
                    "lost": len(lost & set(breached)),
                    "gap": len(set(breached) - lost),
                    "run_wall_median_s": wall_median,
                    "breached_seeds": breached,
                    "depth_bins": [
                        {
                            "from": lo,
                            "to": hi,
                            "starts": sum(in_bin(v, lo, hi) for v in depth.values()),
                            "breached": sum(in_bin(depth[sd], lo, hi) for sd in breached),
                        }
                        for lo, hi in DEPTH_BINS
                    ],
                    "held_max_depth": max((v for sd, v in depth.items() if sd not in breached), default=None),
                    "breached_min_depth": min((depth[sd] for sd in breached), default=None),
                    # starts the robust mode holds and this mode loses, with the bound's word on each
                    "lost_against_robust": [
                        {
                            "seed": sd,
                            "bound": verdicts[sd],
                            "robust_min_clearance": clear["robust"][sd],
                            "min_clearance": clear[mode][sd],
                        }
                        for sd in held_by_robust
                    ],
                }
            )
    arena, arena_bound = predict_arena_data()
    runs_for = {k: v for k, v in PREDICT_RUNS.items() if v > runs}
    return {
        "runs": runs,
        "runs_for": runs_for,
        "rows": rows,
        "arena": arena,
        "arena_bound": arena_bound,
        "step": predict_step_times(),
    }


def _row_ranges(ranges: dict):
    """A predict row's ``ranges`` (results.json: robust as lists) as herd sweep's Ranges."""
    from herding_core.starts import Ranges

    return Ranges(**{**ranges, "robust": tuple(tuple(x) for x in ranges["robust"])})


def _arena_witness_job(name: str) -> dict:
    """A library scenario's witness search, for an executor."""
    from herding_core.scenario import load_scenario
    from herding_research.witness import find_witness

    return {"scenario": name, **find_witness(load_scenario(SCEN / f"{name}.yaml")).record()}


def _arena_failed(name: str, error: BaseException) -> dict:
    raise RuntimeError(f"witness: the search on {name} failed: {type(error).__name__}: {error}") from error


def witness_data(predict: dict, work: Path, ex: Executor, figures: Path | None = None) -> dict:
    """A witness searched for (herding_research.witness) on every start that every mode of a
    configuration breached, from the robust mode's run; the arena scenarios too. The starts of
    configurations that differ only in their controller are the same, and searched once. Each
    answer is kept in WORK/witness/ (delete it to redo). Needs the predict section's rows."""
    from dataclasses import asdict

    from herding_research.witness import SEARCHES, search_starts

    folder = work / "witness"
    folder.mkdir(parents=True, exist_ok=True)
    rows = {(r["id"], r["mode"]): r for r in predict["rows"]}
    configs_here = []  # (id, controller, the cache key of its starts, the starts every mode breached)
    for label, controller, n, m, v_D, v_S in PREDICT_CONFIGS:
        if (label, "robust") in rows:
            every = set.intersection(*(set(r["breached_seeds"]) for (i, _), r in rows.items() if i == label))
            configs_here.append((label, controller, f"{n}v{m}_{v_D:g}_{v_S:g}", sorted(every)))
    by_start: dict[str, dict[int, dict]] = {}
    for key in {c[2] for c in configs_here}:
        cache = folder / f"{key}.jsonl"
        by_start[key] = (
            {int(x["seed"]): x for x in map(json.loads, cache.read_text().splitlines())} if cache.exists() else {}
        )
    todo, queued = [], set()
    for label, controller, key, both in configs_here:
        ranges = rows[(label, "robust")]["ranges"]
        todo += [(ranges, sd, controller, key) for sd in both if sd not in by_start[key] and (key, sd) not in queued]
        queued |= {(key, sd) for sd in both}
    keys = {(j[1], j[2]): j[3] for j in todo}

    def keep(rec: dict) -> None:
        key = keys[(rec["seed"], rec["from"])]
        by_start[key][rec["seed"]] = rec
        with (folder / f"{key}.jsonl").open("a") as fh:
            fh.write(json.dumps(rec) + "\n")

    jobs = [(_row_ranges(j[0]), j[1], j[2], folder / j[3]) for j in todo]
    failed = search_starts(jobs, ex, keep, "witness")
    if failed:
        raise RuntimeError(f"witness: {len(failed)} searches failed (the others are kept): {failed[0]['failed']}")
    configs = {}
    for label, _controller, key, both in configs_here:
        found = by_start[key]
        configs[label] = {
            "searched": both,
            "held": [sd for sd in both if found[sd]["held"]],
            "min_clearance": {str(sd): found[sd]["min_clearance"] for sd in both},
            # each held witness as the robust QP's nominal (the barrier with the last word): its min clearance
            "through_barrier": {
                str(sd): found[sd]["through_barrier"]
                for sd in both
                if found[sd]["held"] and "through_barrier" in found[sd]
            },
            "wall_median_s": float(np.median([found[sd]["wall_time"] for sd in both])) if both else None,
        }
    shown = None
    if figures is not None and configs.get("P2", {}).get("held"):
        key = next(c[2] for c in configs_here if c[0] == "P2")
        shown = witness_figure(configs["P2"], rows[("P2", "robust")], figures / "witness_2v4.png", folder / key)
    cache = folder / "arena.jsonl"
    arena = {x["scenario"]: x for x in map(json.loads, cache.read_text().splitlines())} if cache.exists() else {}
    missing = [name for name in PREDICT_ARENA if name not in arena]
    for rec in ex.map(_arena_witness_job, missing, _arena_failed):
        arena[rec["scenario"]] = rec
        with cache.open("a") as fh:
            fh.write(json.dumps(rec) + "\n")
        print(f"  {rec['scenario']}: {rec['verdict']}", file=sys.stderr)
    arena = {name: arena[name] for name in PREDICT_ARENA}
    return {"configs": configs, "arena": arena, "searches": [asdict(x) for x in SEARCHES], "figure": shown}


def witness_figure(config: dict, robust_row: dict, path: Path, saved: Path) -> dict:
    """The robust mode's run and its witness side by side, on the witnessed start the witness
    holds by the widest margin: its velocities replayed from ``saved``/SEED.npy where the search
    kept them (``_witness_job``), else searched for again."""
    from herding_core.engine import simulate
    from herding_core.scenario import parse_scenario
    from herding_core.starts import random_scenario
    from herding_research.witness import find_witness
    from herding_sim.outputs import plot_paths

    seed = max(config["held"], key=lambda sd: config["min_clearance"][str(sd)])
    r = _row_ranges(robust_row["ranges"])
    s = parse_scenario(random_scenario(r, robust_row["controller"], seed), f"seed {seed}")
    robust = simulate(s)
    kept = saved / f"{seed}.npy"
    witness = simulate(s, replay=np.load(kept)) if kept.exists() else find_witness(s, start=robust).run
    plot_paths(
        path,
        s,
        [
            (f"robust mode ({robust_row['controller']}): min clearance {robust.min_clearance:+.2f} m", robust),
            (f"a witness: min clearance {witness.min_clearance:+.2f} m", witness),
        ],
        f"{robust_row['n_dogs']} dogs v {robust_row['n_sheep']} sheep, dogs {robust_row['dog_speed']:g} m/s, sheep "
        f"{robust_row['sheep_speed']:g} m/s, seed {seed}: the same start, {s.duration:g} s",
    )
    return {"seed": seed, "file": path.name, "robust": robust.min_clearance, "witness": witness.min_clearance}


def predict_arena_data() -> tuple[list[dict], dict[str, str]]:
    """The arena scenarios of the predict section in every mode of PREDICT_MODES, and the bound's
    word on each. A mode the scenario refuses (herd_turn with the goal inside a zone) is a row
    with the refusal's message."""
    from herding_core.engine import simulate
    from herding_core.scenario import ScenarioError, load_scenario, parse_scenario, scenario_data
    from herding_research.winnable import race_bound

    arena, arena_bound = [], {}
    for name in PREDICT_ARENA:
        path = SCEN / f"{name}.yaml"
        s = load_scenario(path)
        arena_bound[name] = race_bound(s).describe([b.name for b in s.sheep])
        for mode, keys in PREDICT_MODES.items():
            data = scenario_data(path)
            data["robust"] = {**dict(data.get("robust") or {}), **dict(keys)}
            row = {"scenario": name, "mode": mode, "dt": s.dt}
            try:
                summ = simulate(parse_scenario(data, str(path))).summary()
            except ScenarioError as e:
                if "robust.herd_turn" not in str(e):  # only the turn's own refusal is a row; the rest is a bug
                    raise
                arena.append({**row, "refused": "goal inside the zone", "message": str(e)})
                continue
            arena.append({**row, "breached": summ["breached"], "min_zone_clearance": summ["min_zone_clearance"]})
    return arena, arena_bound


def predict_step_times() -> list[dict]:
    """A dog's whole step (rows, plan, QP) as a dog node computes it, per controller and mode: the
    p50 and p99 over the frames of a 15 s predictive run, in every mode of PREDICT_MODES."""
    from herding_core.engine import simulate
    from herding_core.herding import HerdingController
    from herding_core.scenario import parse_scenario
    from herding_core.starts import random_scenario

    out = []
    for label, controller, n, m, v_D, v_S in PREDICT_CONFIGS:

        def start(mode: str, config=(n, m, v_D, v_S), controller=controller):
            return parse_scenario(random_scenario(predict_ranges(*config, mode), controller, 1))

        run = simulate(start("predictive"))
        for mode in PREDICT_MODES:
            ctrl = HerdingController(start(mode), run.x_S[0], run.x_D[0])
            times = []
            for x_S, x_D in zip(run.x_S[:-1], run.x_D[:-1], strict=True):
                t0 = time.perf_counter()
                p = ctrl.problem(x_S, x_D, np.zeros((n, 2)), [0])
                ctrl.command(p, [0])
                times.append(time.perf_counter() - t0)
            out.append(
                {
                    "id": label,
                    "controller": controller,
                    "mode": mode,
                    "p50_ms": 1e3 * float(np.percentile(times, 50)),
                    "p99_ms": 1e3 * float(np.percentile(times, 99)),
                }
            )
    return out


def fmt_m(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f} m"


def render_predict(d: dict) -> list[str]:
    from herding_research.sweep import breach_interval

    witness = d.get("witness") or {}

    lines = [
        PREDICT_TITLE,
        "",
        prose("predict/1", d=d)
        + "".join(f" ({k}: {v})" for k, v in sorted(d.get("runs_for", {}).items()))
        + prose("predict/2")
        + (
            prose(
                "predict/3",
                measured_rows=", ".join(sorted(d["measured_at"])),
                measured_commits=", ".join(sorted(set(d["measured_at"].values()))),
            )
            if d.get("measured_at")
            else ""
        ),
        "",
        prose("predict/4"),
        "",
        "| id | controller | dogs v sheep | dog / sheep top speed (m/s) | mode | runs | breached | breach rate | "
        "95 % interval | lost (bound) | gap | of it held by another mode | "
        + ("of it held by a witness | undecided | " if witness else "")
        + "median wall per run (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if witness else ""),
    ]
    breached_by = {(r["id"], r["mode"]): set(r["breached_seeds"]) for r in d["rows"]}
    cmds, regress, either, with_witness = [], [], [], []
    for r in d["rows"]:
        low, high = breach_interval(r["breached"], r["runs"])
        others = [v for (i, m), v in breached_by.items() if i == r["id"] and m != r["mode"]]
        mine = breached_by[(r["id"], r["mode"])]
        by_all = mine.intersection(*others) if others else None  # breached by every mode
        held_by_other = "-" if by_all is None else str(len(mine - by_all))
        found = set(witness["configs"][r["id"]]["held"]) if r["id"] in witness.get("configs", {}) else None
        proof = ""
        if witness:
            if found is None or by_all is None:
                proof = "- | - | "
            else:
                lost = r["breached"] - r["gap"]  # a lost start is breached by every mode
                proof = f"{len(found & by_all)} | {len(by_all) - lost - len(found & by_all)} | "
        lines.append(
            f"| {r['id']} | {r['controller']} | {r['n_dogs']} v {r['n_sheep']} | {r['dog_speed']:g} / "
            f"{r['sheep_speed']:g} | {r['mode']} | {r['runs']} | {r['breached']} | **{r['breach_rate']:.1%}** | "
            f"{low:.1%}-{high:.1%} | {r['lost']} | {r['gap']} | {held_by_other} | {proof}"
            f"{r['run_wall_median_s']:.2f} |"
        )
        if r["mode"] == "robust" and by_all is not None:
            either.append(
                prose(
                    "predict/5",
                    r=r,
                    r_runs_len_by_all=r["runs"] - len(by_all),
                    held_rate=1 - len(by_all) / r["runs"],
                    len_by_all=len(by_all),
                )
            )
            if found is not None:
                with_witness.append(
                    {
                        "id": r["id"],
                        "runs": r["runs"],
                        "winnable": r["runs"] - len(by_all) + len(found & by_all),
                        "witnessed": len(found & by_all),
                        "both": len(by_all),
                        "wall": witness["configs"][r["id"]].get("wall_median_s"),
                    }
                )
        ranges = {**r["ranges"], "robust": tuple(tuple(x) for x in r["ranges"]["robust"])}
        cmds.append(
            f"- {r['id']} {r['mode']}: `{sweep_command(ranges, [r['controller']], r['runs'], 'runs/' + r['id'])}`"
        )
        if r["lost_against_robust"]:
            seeds = ", ".join(
                f"{x['seed']} ({x['robust_min_clearance']:+.2f} / {x['min_clearance']:+.2f})"
                for x in r["lost_against_robust"]
            )
            winnable = sum(not x["bound"].startswith("lost") for x in r["lost_against_robust"])
            robust_breached = next(x["breached"] for x in d["rows"] if x["id"] == r["id"] and x["mode"] == "robust")
            won = len(r["lost_against_robust"]) - (r["breached"] - robust_breached)
            regress.append(
                prose(
                    "predict/6",
                    r=r,
                    winnable=winnable,
                    won=won,
                    seeds=seeds,
                    lost_count=len(r["lost_against_robust"]),
                    plural_s="s" if len(r["lost_against_robust"]) != 1 else "",
                )
            )
    step = [
        f"| {x['id']} | {x['controller']} | {x['mode']} | {x['p50_ms']:.1f} | {x['p99_ms']:.1f} |" for x in d["step"]
    ]
    arena = [
        f"| {a['scenario']} | {a['mode']} | {a['dt']:g} | "
        + (
            f"refused ({a['refused']}) | - |"
            if "refused" in a
            else f"{'breach' if a['breached'] else 'held'} | {a['min_zone_clearance']:.3f} |"
        )
        for a in d["arena"]
    ]
    bins = d["rows"][0].get("depth_bins") if d["rows"] else None
    depth_table = []
    if bins:
        depth_table = [
            "",
            prose("predict/7"),
            "",
            "| id | mode | "
            + " | ".join(f"{b['from']:g}-{b['to']:g} m" if b["to"] is not None else f">= {b['from']:g} m" for b in bins)
            + " | deepest held | shallowest breached |",
            "|---|---|" + "---|" * len(bins) + "---|---|",
            *(
                f"| {r['id']} | {r['mode']} | "
                + " | ".join(f"{b['breached']} / {b['starts']}" if b["starts"] else "-" for b in r["depth_bins"])
                + f" | {fmt_m(r['held_max_depth'])} | {fmt_m(r['breached_min_depth'])} |"
                for r in d["rows"]
            ),
        ]
    return [
        *lines,
        "",
        prose("predict/8") + "; ".join(either) + ".",
        *(render_witness(witness, with_witness) if witness else []),
        *depth_table,
        "",
        "Reproduce a row:",
        "",
        *cmds,
        "",
        prose("predict/9"),
        "",
        *(regress or ["- none."]),
        "",
        prose("predict/10"),
        "",
        prose("predict/11"),
        prose("predict/12"),
        prose("predict/13"),
        prose("predict/14"),
        prose("predict/15"),
        prose("predict/16"),
        prose("predict/17"),
        prose("predict/18"),
        prose("predict/19"),
        prose("predict/20"),
        prose("predict/21"),
        prose("predict/22"),
        "",
        prose("predict/23") + (prose("predict/24") if witness else prose("predict/25")),
        "",
        *render_turned(d),
        prose("predict/26"),
        "",
        "| scenario | mode | dt (s) | outcome | min clearance (m) |",
        "|---|---|---|---|---|",
        *arena,
        "",
        *(
            [
                "The winnability bound on these starts" + (", and the witness search" if witness else "") + ":",
                "",
                *(
                    f"- {name}: {text}"
                    + (f"; {witness['arena'][name]['verdict']}" if name in witness.get("arena", {}) else "")
                    for name, text in d["arena_bound"].items()
                ),
                "",
            ]
            if d.get("arena_bound")
            else []
        ),
        *ARENA_HOLD,
        prose("predict/27"),
        "",
        "| id | controller | mode | step p50 (ms) | step p99 (ms) |",
        "|---|---|---|---|---|",
        *step,
        "",
    ]


# Measured by hand on 2026-12-21 (prototypes on the same core, not in the repository).
ARENA_HOLD = [
    prose("arena_hold/1"),
    "",
    prose("arena_hold/2"),
    "",
]


def render_turned(d: dict) -> list[str]:
    """The turned mode (robust.herd_turn) against the robust mode, start by start, and on the arena twins."""
    from herding_research.sweep import breach_interval

    by = {(r["id"], r["mode"]): r for r in d["rows"]}
    parts = []
    for label, *_ in PREDICT_CONFIGS:
        turned, robust = by.get((label, "turned")), by.get((label, "robust"))
        if turned is None or robust is None:
            continue
        mine, theirs = set(turned["breached_seeds"]), set(robust["breached_seeds"])
        low, high = breach_interval(turned["breached"], turned["runs"])
        lost = [x["seed"] for x in turned["lost_against_robust"]]
        parts.append(
            prose(
                "turned/1",
                label=label,
                turned=turned,
                low=low,
                high=high,
                robust=robust,
                len_theirs_mine=len(theirs - mine),
                len_lost=len(lost),
            )
            + (f" (seed {', '.join(map(str, lost))})" if lost else "")
        )
    if not parts:
        return []
    arena = {(a["scenario"], a["mode"]): a for a in d["arena"]}
    twins = []
    for name in PREDICT_ARENA:
        a, r = arena.get((name, "turned")), arena.get((name, "robust"))
        if a is None or r is None:
            continue
        if "refused" in a:
            twins.append(prose("turned/2", name=name))
        else:
            twins.append(prose("turned/3", name=name, a=a, r=r, verdict="breached" if a["breached"] else "held"))
    return [
        "**Turned** against the robust mode on the same seeds: "
        + "; ".join(parts)
        + "."
        + (f" The arena twins: {'; '.join(twins)}." if twins else "")
        + prose("turned/4"),
        "",
    ]


def render_witness(witness: dict, counts: list[dict]) -> list[str]:
    """The witness columns' explanation and the winnable counts (witness_data's numbers)."""
    st = witness["searches"][0]
    winnable = "; ".join(
        prose("witness/1", c=c, c_winnable_c_runs=c["winnable"] / c["runs"])
        + (f" (median {c['wall']:.0f} s a start)" if c["wall"] else "")
        for c in counts
    )
    at_most = ", ".join(f"{c['id']} {(c['runs'] - c['winnable']) / c['runs']:.1%}" for c in counts)
    return [
        "",
        prose("witness/2", st=st, winnable=winnable, at_most=at_most),
        *(
            [
                "",
                f"![the robust mode and a witness on 2 v 4 seed {fig['seed']}](figures/{fig['file']})",
                "",
                prose("witness/3", fig=fig),
            ]
            if (fig := witness.get("figure"))
            else []
        ),
        "",
        *render_through_barrier(witness, counts),
    ]


def render_through_barrier(witness: dict, counts: list[dict]) -> list[str]:
    """What the held witnesses do as the robust QP's nominal (witness_data's through_barrier), and
    so what is known to be held with the barrier's last word (``counts``: render_witness's). The
    configurations that share their starts share their witnesses (searched once, from the first
    one's controller), and are given together."""
    groups: dict[str, list] = {}
    for label, c in witness.get("configs", {}).items():
        through = c.get("through_barrier") or {}
        if through:
            groups.setdefault(json.dumps(through, sort_keys=True), [[], through, c])[0].append(label)
    parts = []
    for labels, through, c in groups.values():
        kept = [c["min_clearance"][sd] for sd, v in through.items() if v > 0]
        lost = [c["min_clearance"][sd] for sd, v in through.items() if v <= 0]
        parts.append(
            f"{' and '.join(labels)} {len(kept)} of {len(through)}"
            + (f" (the witnesses that still hold had held by a median of {np.median(kept):+.2f} m" if kept else " (")
            + (f"{', ' if kept else ''}those that breach by {np.median(lost):+.2f} m)" if lost else ")")
        )
    if not parts:
        return []
    known = []
    for c in counts:
        through = witness["configs"].get(c["id"], {}).get("through_barrier") or {}
        if not through:
            continue
        held = c["runs"] - c["both"] + sum(v > 0 for v in through.values())
        known.append(
            f"{c['id']} {held} of {c['runs']} (a policy that held just these would breach {1 - held / c['runs']:.1%})"
        )
    return [
        "",
        prose("through_barrier/1") + "; ".join(parts) + prose("through_barrier/2") + "; ".join(known) + ". " + REPAIR,
    ]


# Measured by hand on 2026-12-21 (a prototype on the same core, not in the repository).
REPAIR = prose("repair")


def collect(runs: int, ex: Executor, work: Path, robust_scale: float) -> dict[str, Any]:
    """Every number of docs/RESULTS.md."""
    from herding_core.starts import Ranges

    t0 = time.time()
    data: dict[str, Any] = {"date": time.strftime("%Y-%m-%d"), "runs": runs, "library": library_data(), "sweeps": []}
    for title, ranges, controllers, n, name in (
        (
            "Approach 1 with n = m (Theorem 1's case), against the centralized QP, goal beyond the zone",
            Ranges(n_dogs=3, n_sheep=3),
            ["one_to_one", "centralized"],
            runs,
            "3v3",
        ),
        (
            "Approach 1 with n = m at dt = 0.01 s",
            Ranges(n_dogs=3, n_sheep=3, dt=0.01),
            ["one_to_one"],
            max(runs // 4, 10),
            "3v3_dt001",
        ),
        (
            "Underactuated: 2 dogs v 4 sheep, goal beyond the zone",
            Ranges(n_dogs=2, n_sheep=4),
            ["centralized", "dual_subgradient"],
            runs,
            "2v4",
        ),
        (
            "Adversarial sheep: goal at the zone's centre, 3 v 3",
            Ranges(n_dogs=3, n_sheep=3, goal=(0.0, 0.0)),
            ["centralized", "one_to_one", "dual_subgradient"],
            runs,
            "3v3_goal_in_zone",
        ),
    ):
        data["sweeps"].append(sweep_data(title, ranges, controllers, n, work / name, ex))
    data["budget"] = budget_data(work / "3v3")
    data["robust"] = robust_data(work, ex, robust_scale)
    data["robust"]["figure"] = robust_figure(data["robust"])
    data["faults"] = fault_data(work)
    data["dual_rounds"] = dual_rounds_data()
    data["sparse"] = sparse_data()
    bench_path = ROOT / "bench" / "results.json"
    measured = json.loads(bench_path.read_text()) if bench_path.exists() else {}
    if all(k in measured for k in GRAPH_PARTS):  # what scripts/bench measured: rendered here
        data["graph"] = graph_data(bench_path)
    data["seconds"] = time.time() - t0
    return data


# --------------------------------------------------------------------------------------
# The document
# --------------------------------------------------------------------------------------


def _g(v: float | None, fmt: str, none: str = "overflow") -> str:
    return none if v is None else format(v, fmt)


LIBRARY_TITLE = "## The scenario library"


def render_library(rows: list[dict], when: str | None = None) -> list[str]:
    lines = [
        LIBRARY_TITLE,
        "",
        prose("library/1") + (f" Measured on {when} (`scripts/results --section library`)." if when else ""),
        "",
        "| scenario | stands for | controller | mode | dt (s) | without dogs | breached | reproduces the paper | "
        "min clearance (m) | peak commanded speed (m/s) | dog path (m) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['description']} | {r['controller']} | {r['mode']} | {r['dt']:g} | "
            f"breach ({r['without_dogs_clearance']:.2f} m) | {'**yes**' if r['breached'] else 'no'} | "
            f"{r['reproduces']} | {_g(r['min_zone_clearance'], '.3f')} | {_g(r['max_commanded_speed'], '.3g')} | "
            f"{_g(r['dog_path_length'], '.3g')} |"
        )
    return [*lines, ""]


def sweep_command(ranges: dict, controllers: list[str], runs: int, out: str) -> str:
    """The `herd sweep` command that reproduces a table row (the flags that differ from the defaults)."""
    from dataclasses import asdict

    from herding_core.starts import Ranges

    default = asdict(Ranges())
    flags = []
    for key, v in ranges.items():
        if key == "robust":
            continue
        v = list(v) if isinstance(v, (list, tuple)) else v
        d = list(default[key]) if isinstance(default[key], (list, tuple)) else default[key]
        if v == d:
            continue
        if key == "world_scale":
            text = ",".join(f"{k}={f:g}" for k, f in v)
        elif isinstance(v, list):
            text = " ".join(f"{x:g}" for x in v)
        else:
            text = f"{v:g}" if isinstance(v, float) else str(v)
        flags.append(f"--{key.replace('_', '-')} {text}")
    robust = dict(ranges.get("robust") or ())
    if robust.get("predict"):
        flags.append("--predict")
    if robust.get("herd_turn"):
        flags.append(f"--herd-turn {robust['herd_turn']:g}")
    head = f"scripts/herd sweep --out {out} --runs {runs} --controllers {','.join(controllers)}"
    return " ".join([head, *flags])


def summary_interval(s: dict) -> str:
    """A `herd sweep` summary row's 95 % breach interval (sweep.breach_interval), as text. Rows
    stored before the summary carried it give it from their rate and completed runs."""
    from herding_research.sweep import breach_interval

    ok = s["runs"] - s["failed"]
    if "breach_rate_low" in s:
        low, high = s["breach_rate_low"], s["breach_rate_high"]
    else:
        breached = round(s["breach_rate"] * ok)
        if abs(breached - s["breach_rate"] * ok) > 1e-6:
            raise ValueError(f"{s['controller']}: breach rate {s['breach_rate']} is no count of {ok} runs")
        low, high = breach_interval(breached, ok)
    return f"{low:.1%}-{high:.1%}"


def render_sweep(d: dict) -> list[str]:
    r = d["ranges"]
    lines = [
        f"### {d['title']}",
        "",
        prose("sweep/1", d=d, r=r, d_runs_1=d["runs"] - 1, list_r_goal=list(r["goal"])),
        "",
        "| controller | runs | failed | breach rate | 95 % interval | runs with an infeasible/failed step "
        "| median min clearance (m) | worst (m) | median dog path (m) | median step (us) | first breached seeds |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in d["summary"]:
        lines.append(
            f"| {s['controller']} | {s['runs']} | {s['failed']} | {s['breach_rate']:.1%} | {summary_interval(s)} | "
            f"{s['infeasible_rate']:.1%} | {s['min_clearance_median']:.3f} | {s['min_clearance_worst']:.3f} | "
            f"{s['dog_path_median']:.3g} | {s['step_time_median_us']:.0f} | "
            f"{' '.join(s['breached_seeds'].split()[:10])} |"
        )
    controllers = [x["controller"] for x in d["summary"]]
    cmd = sweep_command(r, controllers, d["runs"], f"runs/{d['figure'][6:-4]}")
    return [*lines, "", f"Reproduce: `{cmd}`", "", f"![{d['title']}](figures/{d['figure']})", ""]


def render_budget(b: dict) -> list[str]:
    lines = [prose("budget/1"), ""]
    if not b["pairs"]:
        return [*lines, prose("budget/2"), ""]
    return [
        *lines,
        prose("budget/3", b=b),
        "",
    ]


ROBUST_TITLE = "## Robust mode against the paper's (faithful) mode"


def render_robust(d: dict) -> list[str]:
    lines = [
        ROBUST_TITLE,
        "",
        prose("robust/1"),
        "",
        "| id | controller | dogs v sheep | dt (s) | dog / sheep top speed (m/s) | mode | runs | breach rate | "
        "95 % interval | runs using slack | median min clearance (m) | worst (m) | median dog path (m) | median / "
        "max peak commanded speed (m/s) | median step (us) | breached starts lost at the start (race) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    cmds = []
    for r in d["rows"]:
        s = r["summary"]
        ranges = {
            "n_dogs": r["n_dogs"],
            "n_sheep": r["n_sheep"],
            "dt": r["dt"],
            "max_speed": r["dog_speed"],
            "sheep_max_speed": r["sheep_speed"],
            "mode": r["mode"],
        }
        out = "runs/" + r["id"] + "_" + r["mode"]
        cmds.append(f"- {r['id']} {r['mode']}: `{sweep_command(ranges, [r['controller']], s['runs'], out)}`")
        lines.append(
            f"| {r['id']} | {r['controller']} | {r['n_dogs']} v {r['n_sheep']} | {r['dt']:g} | "
            f"{r['dog_speed']:g} / {r['sheep_speed']:g} | {r['mode']} | {s['runs']} | **{s['breach_rate']:.1%}** | "
            f"{summary_interval(s)} | {s['slack_rate']:.0%} | {s['min_clearance_median']:.3f} | "
            f"{s['min_clearance_worst']:.3f} | "
            f"{s['dog_path_median']:.3g} | {s['peak_speed_median']:.3g} / {s['peak_speed_max']:.3g} | "
            f"{s['step_time_median_us']:.0f} | {r['race_lost']} of {r['breached']} |"
        )
    why = [prose("robust/2", a=a) for a in d["anatomy"]]
    when = []
    if d.get("wall_s") is not None:
        when = [
            "",
            f"Measured on {d['date']} ({d['executor']}, "
            + ("the full counts" if d["scale"] == 1 else f"{d['scale']:g} of the full counts")
            + f"): {d['wall_s'] / 60:.0f} min of wall time; the runs' own times add up to {d['run_s'] / 3600:.1f} h.",
        ]
    return [
        *lines,
        *when,
        "",
        "Reproduce a row:",
        "",
        *cmds,
        "",
        f"![faithful v robust](figures/{d['figure']})",
        "",
        prose("robust/3"),
        "",
        *(why or ["- nowhere in these sweeps."]),
        "",
        prose("robust/4"),
        "",
    ]


def render_faults(rows: list[dict]) -> list[str]:
    lines = [
        "## Faults through the ROS graph",
        "",
        prose("faults/1", FAULT_DURATION=FAULT_DURATION, v_100_fault_seeds_1=100 + FAULT_SEEDS - 1),
        "",
        "| configuration | condition | runs | completed | breach rate | median / worst min clearance (m) | "
        "fault events | command error median / p95 (m/s) | commands off by > 0.1 m/s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        err = (
            f"{r['command_error_median']:.2g} / {r['command_error_p95']:.2g} | {r['commands_off_0_1']:.0%}"
            if r["command_error_median"] is not None
            else "- | -"
        )
        clear = (
            f"{r['breached'] / max(r['completed'], 1):.0%} | {r['clearance_median']:.3f} / {r['clearance_worst']:.3f}"
            if r["clearance_median"] is not None
            else "- | -"
        )
        lines.append(
            f"| {r['configuration']} | {r['condition']} | {r['runs']} | {r['completed']} | {clear} | "
            f"{r['fault_events']} | {err} |"
        )
    drops = [r for r in rows if r["condition"].startswith("drop") and r["command_error_median"] is not None]
    if drops:
        lines += [
            "",
            "Under multiplier loss the median command error is "
            + ", ".join(f"{r['command_error_median']:.2g} m/s ({r['condition']})" for r in drops)
            + ", and "
            + ", ".join(f"{r['commands_off_0_1']:.0%} ({r['condition']})" for r in drops)
            + " of commands are more than 0.1 m/s off"
            + (
                prose("faults/2")
                if max(r["commands_off_0_1"] for r in drops) > 0.01 + lossless_off(rows, drops)
                else prose("faults/3")
            ),
        ]
    return [*lines, ""]


def lossless_off(rows: list[dict], drops: list[dict]) -> float:
    """The share of commands > 0.1 m/s off in the loss-free runs of the drop rows' configuration."""
    none = [r for r in rows if r["condition"] == "none" and r["configuration"] == drops[0]["configuration"]]
    return float(none[0]["commands_off_0_1"] or 0.0) if none else 0.0


def render_dual_rounds(rounds: dict) -> list[str]:
    lines = [
        "## Approach 2 against the centralized command",
        "",
        prose("dual_rounds/1"),
        "",
        "| n = m | step rule | tol | cold rounds | warm rounds |",
        "|---|---|---|---|---|",
    ]
    for key, row in rounds.items():
        _, size, step, tol = key.split("/")
        cold = f">{row['cap']}" if row["cold_median"] >= row["cap"] else f"{row['cold_median']:.0f}"
        warm = f">{row['cap']}" if row["warm_median"] >= row["cap"] else f"{row['warm_median']:.0f}"
        lines.append(f"| {size} | {step} | {tol.split('=')[1]} | {cold} | {warm} |")
    return [*lines, ""]


SPARSE_TITLE = "## Approach 2 on sparse graphs, lossy links and hosts of their own"


def render_sparse(d: dict) -> list[str]:
    """The issue-12 figures: the relay against the paper's rule on ring and path graphs."""

    def rounds(v: float, cap: int | None) -> str:
        return f">{cap}" if cap and v >= cap else f"{v:.0f}"

    lines = [
        SPARSE_TITLE,
        "",
        prose("sparse/1"),
        "",
        "| graph | method | states | warm median | warm p95 | cold median | largest relative error |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, row in d["rounds"].items():
        graph, method = key.split("/")
        cap = row.get("cap")
        err = f"{row['max_rel_err']:.1e}" if "max_rel_err" in row else "-"
        lines.append(
            f"| {graph} | {method} | {row['states']} | {rounds(row['warm_median'], cap)} | "
            f"{rounds(row['warm_p95'], cap)} | {rounds(row['cold_median'], cap)} | {err} |"
        )
    lines += [
        "",
        prose("sparse/2"),
        "",
        "| graph | method | commands | > 0.1 m/s off | median off (m/s) | missed messages per step |",
        "|---|---|---|---|---|---|",
    ]
    for key, row in d["loss"].items():
        graph, method, _ = key.split("/")
        lines.append(
            f"| {graph} | {method} | {row['commands']} | {row['share_off_0.1']:.1%} | {row['median_off']:.1e} | "
            f"{row['missed_per_step']:.0f} |"
        )
    lines += [
        "",
        prose("sparse/3"),
        "",
        "| run | radius (m) | steps | split steps | most pieces | connected: max abs difference (m/s) |",
        "|---|---|---|---|---|---|",
    ]
    for key, row in d["radius"].items():
        run, radius = key.split("/")
        lines.append(
            f"| {run} | {radius.removeprefix('radius')} | {row['steps']} | {row['split_steps']} | "
            f"{row['pieces_max']} | {row['connected_max_abs_diff']:.1e} |"
        )
    net = d["netns"]
    floor = d.get("floor", {})
    rtt50, rtt99 = floor.get("round_trip_p50_ms", float("nan")), floor.get("round_trip_p99_ms", float("nan"))
    shaped = net.get("netem") or prose("sparse/4")
    lines += [
        "",
        prose("sparse/5", shaped=shaped, rtt50=rtt50, rtt99=rtt99, net_get_duration_60=net.get("duration", 60)),
        "",
        "| drop | completed | late commands | latency p50 / p99 (ms) | step p99 (ms) | setpoint vs eq. (12), "
        "median / p95 (m/s) | exact steps |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, row in net.items():
        if not key.startswith("ring5"):
            continue
        e = row["setpoint_vs_eq12"]
        lines.append(
            f"| {key.split('drop')[1]} | {row['completed']} | {row['late_commands']} | {row['latency_p50_ms']:.1f} / "
            f"{row['latency_p99_ms']:.1f} | {row['step_p99_ms']:.0f} | {e.get('median_m_s', float('nan')):.1e} / "
            f"{e.get('p95_m_s', float('nan')):.1e} | {row['exact_share']:.0%} |"
        )
    return [*lines, ""]


GRAPH_TITLE = "## The ROS graph at the paper's scale: speed against issue 11's goals"
# Issue 11's lockstep goals: (n = m, controller, mode, frames/s at least).
GRAPH_FPS_GOALS = [
    (5, "one_to_one", "faithful", 150.0),
    (5, "one_to_one", "robust", 100.0),
    (5, "dual_subgradient", "faithful", 60.0),
    (5, "dual_subgradient", "robust", 60.0),
    (10, "one_to_one", "faithful", 60.0),
    (10, "one_to_one", "robust", 60.0),
    (10, "dual_subgradient", "faithful", 25.0),
    (10, "dual_subgradient", "robust", 25.0),
]
GRAPH_ROUND_GOAL_MS = 2.0  # approach 2 at 5 dogs, a round
GRAPH_WALL_RATIO_GOAL = 4.0  # graph over in-process wall time, 5 dogs
REALTIME_SETPOINT_P99_GOAL_MS = 10.0
REALTIME_DUAL_STEP_P99_GOAL_MS = 40.0
SCALE_FPS_GOAL = 10.0  # 50 v 50 composed, one_to_one lockstep
CPU_BOUND_SHARE = 0.8  # a run whose processes use this share of cores x frame time is taken as CPU-bound
GRAPH_CONTROLLERS = ("centralized", "one_to_one", "dual_subgradient")
GRAPH_PARTS = ("graph", "realtime", "scale")  # the scripts/bench parts the section renders


def graph_key(n: int, controller: str, mode: str) -> str:
    """A lockstep row's key in bench/results.json's graph figures (bench_graph)."""
    return f"{n}v{n}/{controller}" + ("/robust" if mode == "robust" else "")


def graph_data(bench_path: Path) -> dict:
    """The figures `scripts/bench graph realtime scale` measured (bench/results.json): this section
    renders them against issue 11's goals; it measures nothing itself."""
    b = json.loads(bench_path.read_text())
    missing = [k for k in GRAPH_PARTS if k not in b]
    if missing:
        raise SystemExit(f"{bench_path}: no {', '.join(missing)} figures: run scripts/bench {' '.join(missing)} first")

    def slim(row: dict) -> dict:  # a process's CPU is kept summed by kind, as the section shows it
        cpu = row.get("cpu_ms_per_frame")
        return {k: v for k, v in row.items() if k != "cpu_ms_per_frame"} | (
            {"cpu_by_kind": cpu_by_kind(cpu)} if cpu else {}
        )

    shown = {graph_key(n, c, mode) for n, c, mode, _ in GRAPH_FPS_GOALS}
    shown |= {graph_key(5, c, mode) for c in GRAPH_CONTROLLERS for mode in ("faithful", "robust")}
    graph = {"floor": b["graph"]["floor"]} | {k: slim(v) for k, v in b["graph"].items() if k in shown}
    return {
        "machine": b.get("machine", {}),
        "dates": b.get("dates", {}),
        "graph": graph,
        "realtime": {k: slim(v) for k, v in b["realtime"].items()},
        "scale": {k: slim(v) for k, v in b["scale"].items()},
        "callbacks": b.get("callbacks"),  # optional: scripts/bench callbacks
        "dual_qos": b.get("dual_qos"),  # optional: scripts/bench dual_qos
        "source": str(bench_path.relative_to(ROOT)),
    }


CALLBACKS_SHOWN = 4  # the costliest callbacks of each kind of process


def render_callbacks(d: dict | None, when: str) -> list[str]:
    """Where a frame's CPU goes, per callback (bench_callbacks), beside each kind's whole CPU."""
    if not d:
        return []
    floor = d["floor"]["round_trip_p50_ms"]
    lines = [
        "",
        prose("callbacks/1", d=d, when=when, floor=floor, CALLBACKS_SHOWN=CALLBACKS_SHOWN),
        "",
        "| run | kind | CPU a frame (ms) | executor thread (ms) | callback | ms a frame | calls a frame, each process "
        "| us a call |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in d.values():
        if not isinstance(row, dict) or "kinds" not in row:
            continue
        run = f"{row['clock']}, {row['mode']}" + ("" if row["ok"] else " (did not complete)")
        for kind, k in sorted(row["kinds"].items()):
            top = sorted(k["callbacks"].items(), key=lambda kv: -kv[1]["ms_per_frame"])[:CALLBACKS_SHOWN]
            for i, (name, c) in enumerate(top):
                per_call = 1e3 * c["ms_per_frame"] / max(c["calls_per_frame"] * k["processes"], 1e-12)
                head = (
                    f"| {run} | {kind} x {k['processes']} | {k.get('process_ms', float('nan')):.2f} | "
                    f"{k['thread_ms']:.2f} "
                    if i == 0
                    else "| | | | "
                )
                lines.append(
                    f"{head}| {name} | {c['ms_per_frame']:.3f} | {c['calls_per_frame']:.2f} | {per_call:.0f} |"
                )
            run = ""
    return lines


def render_dual_qos(d: dict | None, when: str) -> list[str]:
    """Approach 2's rounds reliable against best effort (bench_dual_qos), beside each QoS's floor."""
    if not d:
        return []
    floor = d["floor"]["round_trip_p50_ms"]
    lines = [
        "",
        prose("dual_qos/1", d=d, when=when, floor=floor),
        "",
        "| dual.reliability | bare round (ms) | frames/s (steady), each run | CPU a frame, all processes (ms) | "
        "fault-free |",
        "|---|---|---|---|---|",
    ]
    for name, row in d["runs"].items():
        fps = ", ".join("-" if v is None else f"{v:.1f}" for v in row.get("steady_fps", []))
        cpu = ", ".join("-" if v is None else f"{v:.1f}" for v in row.get("cpu_per_frame_ms", []))
        ok = "yes" if all(row.get("ok", [])) else "**no**"
        lines.append(f"| {name} | {row['round_floor_ms']:.3f} | {fps} | {cpu} | {ok} |")
    return lines


def cpu_by_kind(cpu: dict[str, float] | None) -> dict[str, float]:
    """A run's CPU a frame (ms, from /proc) summed by kind of process (launcher.process_kind):
    dogs, bridges, simulator, monitor."""
    from herding_sim.launcher import process_kind

    out = {"dogs": 0.0, "bridges": 0.0, "simulator": 0.0, "monitor": 0.0}
    column = {"dog": "dogs", "bridge": "bridges", "simulator": "simulator", "monitor": "monitor"}
    for name, ms in (cpu or {}).items():
        kind = column.get(process_kind(name))
        if kind is not None:
            out[kind] += ms
    return out


def render_graph(d: dict) -> list[str]:
    """Issue 11's figures, each beside its goal, the floor measured in the same bench run and, where
    a goal is missed, what the run's CPU says it would take."""
    g, rt, sc = d["graph"], d["realtime"], d["scale"]
    floor = g["floor"]
    cores = d["machine"]["cpus"]
    ok = lambda met: "yes" if met else "**no**"  # noqa: E731
    when = lambda part: d.get("dates", {}).get(part, "(date not recorded)")  # noqa: E731
    lines = [
        GRAPH_TITLE,
        "",
        prose(
            "graph/1",
            d=d,
            cores=cores,
            when_graph=when("graph"),
            when_realtime=when("realtime"),
            when_scale=when("scale"),
        ),
        "",
        prose("graph/2"),
        "",
        "| n = m | controller | mode | frames/s | goal | met | frame (ms) | bare frame (ms) | x floor | "
        "CPU a frame, all processes (ms) | of cores x frame time | the goal needs |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n, c, mode, goal in GRAPH_FPS_GOALS:
        row = g.get(graph_key(n, c, mode))
        if not row or not row.get("steady_fps"):
            lines.append(f"| {n} | {c} | {mode} | not measured | {goal:g} | - | | | | | | |")
            continue
        fps = row["steady_fps"]
        frame = 1e3 / fps
        bare = floor["lockstep_frame_ms"][str(n)]
        cpu = row.get("total_cpu_ms_per_frame")
        met = fps >= goal and row["ok"] and not row["fault_events"] and not row["missing_commands"]
        share = cpu / (cores * frame) if cpu else 0.0
        busy = f"{share:.0%}" if cpu else "-"
        if met or not cpu:
            need = "-"
        elif share < CPU_BOUND_SHARE:  # the frame waits on something else than the CPU
            need = f"not CPU-bound ({share:.0%} of the cores)"
        else:
            need = f"{cpu * fps / goal:.1f} ms of CPU a frame ({fps / goal - 1:+.0%})"
        note = " (runaway: dogs beyond the arena, poses dropped)" if row.get("runaway") else ""
        lines.append(
            f"| {n} | {c} | {mode} | {fps:.1f}{note} | {goal:g} | {ok(met)} | {frame:.2f} | {bare:.2f} | "
            f"{frame / bare:.1f} | {cpu if cpu else float('nan'):.1f} | {busy} | {need} |"
        )
    lines += [
        "",
        prose("graph/3", GRAPH_ROUND_GOAL_MS=GRAPH_ROUND_GOAL_MS),
        "",
        prose("graph/4"),
        "",
        "| mode | steps | rounds a step, median / most | ms a round | met | ms a step besides its rounds | "
        "bare round (ms) | x floor |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for mode in ("faithful", "robust"):
        row = g.get(graph_key(5, "dual_subgradient", mode))
        fit = (row or {}).get("dual_round_fit")
        if not fit:
            continue
        per, bare = fit["round_ms"], floor["dual_round_ms"]["5"]
        lines.append(
            f"| {mode} | {fit['steps']} | {row['dual_rounds_median']:.0f} / {fit['rounds_max']} | {per:.2f} | "
            f"{ok(per <= GRAPH_ROUND_GOAL_MS)} | {fit['fixed_ms']:.2f} | {bare:.2f} | {per / bare:.1f} |"
        )
    lines += [
        "",
        prose("graph/5", GRAPH_WALL_RATIO_GOAL=GRAPH_WALL_RATIO_GOAL),
        "",
        "| controller | mode | in-process frames/s | graph frames/s | ratio | met |",
        "|---|---|---|---|---|---|",
    ]
    for c in GRAPH_CONTROLLERS:
        for mode in ("faithful", "robust"):
            row = g.get(graph_key(5, c, mode))
            if not row or not row.get("steady_wall_ratio"):
                continue
            r = row["steady_wall_ratio"]
            lines.append(
                f"| {c} | {mode} | {row['in_process_fps']:.0f} | {row['steady_fps']:.1f} | {r:.1f} | "
                f"{ok(r <= GRAPH_WALL_RATIO_GOAL)} |"
            )
    rtt50 = floor["round_trip_p50_ms"]
    lines += [
        "",
        prose(
            "graph/6",
            REALTIME_SETPOINT_P99_GOAL_MS=REALTIME_SETPOINT_P99_GOAL_MS,
            REALTIME_DUAL_STEP_P99_GOAL_MS=REALTIME_DUAL_STEP_P99_GOAL_MS,
            rtt50=rtt50,
        ),
        "",
        "| n = m | controller | missed | fault events | setpoint p50 / p99 (ms) | met | loop p50 / p99 (ms) | "
        "step p99 (ms) | met | CPU a frame, all processes (ms) | over the cores (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    by_size = sorted(
        rt.items(), key=lambda kv: (int(kv[0].split("v")[0]), GRAPH_CONTROLLERS.index(kv[0].split("/")[1]))
    )
    for key, row in by_size:
        nm, c = key.split("/")[:2]
        loop = row.get("loop_latency_ms") or {}
        cpu = row.get("total_cpu_ms_per_frame")
        dual = distributed(c)
        met_lat = row["missed_commands"] == 0 and row["latency_p99_ms"] <= REALTIME_SETPOINT_P99_GOAL_MS
        step = "-" if not dual else ok(row["step_p99_ms"] <= REALTIME_DUAL_STEP_P99_GOAL_MS)
        lines.append(
            f"| {nm.split('v')[0]} | {c} | {row['missed_commands']} | {row['fault_events']} | "
            f"{row['latency_p50_ms']:.1f} / {row['latency_p99_ms']:.1f} | {ok(met_lat)} | "
            f"{loop.get('p50', float('nan')):.1f} / {loop.get('p99', float('nan')):.1f} | {row['step_p99_ms']:.1f} | "
            f"{step} | {cpu if cpu else float('nan'):.1f} | {cpu / cores if cpu else float('nan'):.1f} |"
        )
    lines += [
        "",
        prose("graph/7", SCALE_FPS_GOAL=SCALE_FPS_GOAL),
        "",
        "| n = m | completed | frames/s (steady) | met | processes | total memory (MB) | largest process (MB) |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, row in sc.items():
        nm = key.split("/")[0]
        fps = row.get("steady_fps") or float("nan")
        rss = row.get("peak_rss_mb") or {}
        met = "-" if nm != "50v50" else ok(row["completed"] and fps >= SCALE_FPS_GOAL)
        lines.append(
            f"| {nm.split('v')[0]} | {row['completed']} | {fps:.1f} | {met} | {row['processes']} | "
            f"{row['total_peak_rss_mb']:.0f} | {max(rss.values(), default=0):.0f} |"
        )
    lines += [
        "",
        prose("graph/8"),
        "",
        "| n = m | controller | mode | dogs | bridges | simulator | monitor | all | cores x frame time |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for n, c, mode, _ in GRAPH_FPS_GOALS:
        row = g.get(graph_key(n, c, mode))
        if not row or not row.get("cpu_by_kind") or not row.get("steady_fps"):
            continue
        k = row["cpu_by_kind"]
        lines.append(
            f"| {n} | {c} | {mode} | {k['dogs']:.1f} | {k['bridges']:.1f} | {k['simulator']:.1f} | "
            f"{k['monitor']:.1f} | {sum(k.values()):.1f} | {cores * 1e3 / row['steady_fps']:.1f} |"
        )
    lines += render_callbacks(d.get("callbacks"), when("callbacks"))
    lines += render_dual_qos(d.get("dual_qos"), when("dual_qos"))
    return [*lines, ""]


def render_reading(data: dict) -> list[str]:
    lib = data["library"]
    own_dt = [r for r in lib if r["dt"] == 0.05]
    runaway = [r["scenario"] for r in own_dt if r["steps_over_100_m_s"] > 0]
    arena_held = [r["scenario"] for r in own_dt if r["scenario"].startswith("arena_") and not r["breached"]]
    return [
        "## Reading these numbers",
        "",
        prose("reading/1"),
        prose(
            "reading/2",
            len_runaway=len(runaway),
            len_own_dt=len(own_dt),
            join_runaway_or_none=", ".join(runaway) or "none",
        ),
        prose("reading/3"),
        f"- Arena scenarios held at 20 Hz: {', '.join(arena_held) or 'none'}.",
        "",
    ]


def render(data: dict) -> str:
    doc = [
        "# Results",
        "",
        prose("render/1", data=data),
        "",
    ]
    doc += render_library(data["library"], data.get("library_date"))
    doc += [
        "## Seeded sweeps",
        "",
        prose("render/2"),
        "",
    ]
    for i, sw in enumerate(data["sweeps"]):
        doc += render_sweep(sw)
        if i == 0:
            doc += render_budget(data["budget"])
    doc += render_robust(data["robust"])
    doc += render_faults(data["faults"])
    doc += render_dual_rounds(data["dual_rounds"])
    if "sparse" in data:
        doc += render_sparse(data["sparse"])
    if "predict" in data:
        doc += render_predict(data["predict"])
    if "graph" in data:
        doc += render_graph(data["graph"])
    if "realism" in data:
        from herding_research.realism import render_realism

        doc += render_realism(data["realism"])
    if "soak" in data:
        from herding_research.soak import render_soak

        doc += render_soak(data["soak"])
    doc += render_reading(data)
    doc += [f"_Generated in {data['seconds']:.0f} s._", ""]
    return "\n".join(doc)


def _replace_section(doc: str, title: str, text: str) -> str:
    """``doc`` with its section ``title`` (up to the next "## ") replaced by ``text``."""
    head, rest = doc.split(title, 1)
    nxt = rest.find("\n## ")
    return head + text.rstrip("\n") + ("\n\n" + rest[nxt + 1 :] if nxt >= 0 else "\n")


def update_section(
    out: Path,
    section: str,
    work: Path,
    ex: Executor,
    runs: int,
    modes: Sequence[str] = (),
    realism_runs: int = 300,
    realism_rows: Sequence[str] | None = None,
    robust_scale: float = 1.0,
    realism_worlds: Sequence[str] | None = None,
    realism_known: Sequence[str] | None = None,
) -> int:
    """Measure ``section`` alone; its numbers go into results.json, its text replaces its own
    section of RESULTS.md (or goes before "Reading these numbers"). The rest is left as it is.
    ``modes``: the predict section's modes to sweep (default all); the others' rows are kept."""
    data_path, doc_path = out / "results.json", out / "RESULTS.md"
    data = json.loads(data_path.read_text()) if data_path.exists() else {}
    if section == "library":
        data[section], data["library_date"] = library_data(), time.strftime("%Y-%m-%d")
        render_one, title = (lambda rows: render_library(rows, data["library_date"])), LIBRARY_TITLE
    elif section == "sparse":
        data[section], render_one, title = sparse_data(), render_sparse, SPARSE_TITLE
    elif section == "graph":
        data[section], render_one, title = graph_data(ROOT / "bench" / "results.json"), render_graph, GRAPH_TITLE
    elif section == "soak":
        from herding_research import soak

        bench = json.loads((ROOT / "bench" / "results.json").read_text())
        if "soak" not in bench:
            print("results: --section soak renders scripts/bench soak's figures: run that first", file=sys.stderr)
            return 2
        data[section] = {**bench["soak"], "date": bench.get("dates", {}).get("soak")}
        render_one, title = soak.render_soak, soak.TITLE
    elif section == "robust":
        data[section] = robust_data(work, ex, robust_scale)
        data[section]["figure"] = robust_figure(data[section])
        render_one, title = render_robust, ROBUST_TITLE
    elif section == "realism":
        from herding_research import realism

        rows = list(realism_rows) if realism_rows else None
        data[section] = realism.realism_data(
            work,
            ex,
            realism_runs,
            rows,
            worlds=list(realism_worlds) if realism_worlds else None,
            recorded=data.get(section),
            known=list(realism_known) if realism_known else None,
        )
        render_one, title = realism.render_realism, realism.TITLE
    elif section == "witness":  # a part of the predict section: it needs that section's rows
        if "predict" not in data:
            print(f"results: --section witness needs the predict section in {data_path}: run it first", file=sys.stderr)
            return 2
        data["predict"]["witness"] = witness_data(data["predict"], work, ex, out / "figures")
        section, render_one, title = "predict", render_predict, PREDICT_TITLE
    else:
        witness = (data.get("predict") or {}).get("witness")
        data[section] = predict_data(work, ex, runs, modes or tuple(PREDICT_MODES), data.get("predict"))
        render_one, title = render_predict, PREDICT_TITLE
        if witness is not None:  # kept, and searched again for the starts now breached by every mode
            data[section]["witness"] = witness_data(data[section], work, ex, out / "figures")
    if section == "library" and "predict" in data:  # the predict section's arena rows are library runs
        data["predict"]["arena"], data["predict"]["arena_bound"] = predict_arena_data()
    data_path.write_text(json.dumps(data, indent=1, default=float) + "\n")
    text = "\n".join(render_one(data[section]))
    doc = doc_path.read_text() if doc_path.exists() else "# Results\n\n"
    if title in doc:
        doc = _replace_section(doc, title, text)
    elif "## Reading these numbers" in doc:
        doc = doc.replace("## Reading these numbers", text + "\n## Reading these numbers", 1)
    else:
        doc += "\n" + text
    if section == "library" and "predict" in data and PREDICT_TITLE in doc:
        doc = _replace_section(doc, PREDICT_TITLE, "\n".join(render_predict(data["predict"])))
    if section == "library" and "## Reading these numbers" in doc:  # it reads the library's numbers
        head, rest = doc.split("## Reading these numbers", 1)
        tail = rest[rest.find("\n_Generated") :] if "\n_Generated" in rest else "\n"
        doc = head + "\n".join(render_reading(data)).rstrip("\n") + "\n" + tail
    doc_path.write_text(doc)
    print(f"written: the {section} section of {doc_path} and {data_path}")
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--runs", type=int, default=200, help="seeded starts per controller")
    p.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="runs at once, on a local Dask cluster of this many workers; 1: in this process (default: the cores)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask scheduler at ADDRESS (tcp://HOST:8786) instead (default: $HERDING_SCHEDULER, if set)",
    )
    p.add_argument("--work", default=str(ROOT / "runs" / "results"), help="folder for the sweeps' rows")
    p.add_argument("--robust-scale", type=float, default=1.0, help="scale the robust sweeps' run counts")
    p.add_argument("--out", default=str(ROOT / "docs"), help="folder for RESULTS.md and results.json")
    p.add_argument("--render-only", action="store_true", help="write RESULTS.md from OUT/results.json")
    p.add_argument("--predict-runs", type=int, default=300, help="seeded starts per configuration, predict section")
    p.add_argument(
        "--section",
        choices=("library", "sparse", "robust", "predict", "witness", "graph", "realism", "soak"),
        help="measure one section only, keep it in OUT/results.json and put it in place in OUT/RESULTS.md "
        "(library: the scenario library's runs, and the reading of them at the end; robust: the robust mode "
        "against the faithful one, at --robust-scale of the full counts; witness: a witness searched "
        "for on every start every mode of a predict configuration breached, into the predict section; "
        "graph: render the figures scripts/bench measured into bench/results.json, against issue 11's goals; "
        "realism: worlds unlike the model, the herd fixed, learnt online or known, resumed from WORK/realism/; "
        "soak: render the figures scripts/bench soak measured into bench/results.json)",
    )
    p.add_argument("--realism-runs", type=int, default=300, help="realism section: starts per row (R2: a third)")
    p.add_argument("--rows", help="realism section: the rows to sweep now, comma-separated (R1, R2, R3; default all)")
    p.add_argument(
        "--worlds",
        help="realism section: the worlds to sweep now, comma-separated (exact, nudged, herd, drawn, arena, all; "
        "default all); the other cells are kept as results.json records them",
    )
    p.add_argument(
        "--known",
        help="realism section: what the controllers know in the cells to sweep now, comma-separated (fixed, "
        "online, oracle; default all): after a change to the estimator, --known online measures only its cells",
    )
    p.add_argument(
        "--modes",
        help="predict section: the modes to sweep, comma-separated (default: all of "
        + ", ".join(PREDICT_MODES)
        + "); the other modes' rows are kept from OUT/results.json; robust is always swept",
    )
    a = p.parse_args()
    warnings.filterwarnings("ignore")
    modes = tuple(x.strip() for x in (a.modes or "").split(",") if x.strip())
    if modes and a.section != "predict":
        p.error("--modes is a setting of --section predict")
    bad = [x for x in modes if x not in PREDICT_MODES]
    if bad:
        p.error(f"--modes: unknown {', '.join(bad)} (known: {', '.join(PREDICT_MODES)})")
    if modes and "robust" not in modes:
        modes = ("robust", *modes)
    if (a.rows or a.worlds or a.known) and a.section != "realism":
        p.error("--rows, --worlds and --known are settings of --section realism")
    if a.known:
        from herding_research.realism import KNOWN

        bad = [x for x in a.known.split(",") if x.strip() not in KNOWN]
        if bad:
            p.error(f"--known: unknown {', '.join(bad)} (known: {', '.join(KNOWN)})")
    if a.worlds:
        from herding_research.realism import WORLDS

        bad = [x for x in a.worlds.split(",") if x.strip() not in WORLDS]
        if bad:
            p.error(f"--worlds: unknown {', '.join(bad)} (known: {', '.join(WORLDS)})")
    if a.rows:
        from herding_research.realism import ROWS

        bad = [x for x in a.rows.split(",") if x.strip() not in {r[0] for r in ROWS}]
        if bad:
            p.error(f"--rows: unknown {', '.join(bad)} (known: {', '.join(r[0] for r in ROWS)})")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.render_only:
        data = json.loads((out / "results.json").read_text())
        (out / "RESULTS.md").write_text(render(data))
        print(f"written: {out / 'RESULTS.md'}")
        return 0
    from herding_research.executor import ExecutorError, open_executor

    try:
        with open_executor(a.jobs, a.scheduler) as ex:
            if a.section:
                rows = [x.strip() for x in (a.rows or "").split(",") if x.strip()] or None
                worlds = [x.strip() for x in (a.worlds or "").split(",") if x.strip()] or None
                known = [x.strip() for x in (a.known or "").split(",") if x.strip()] or None
                return update_section(
                    out,
                    a.section,
                    Path(a.work),
                    ex,
                    a.predict_runs,
                    modes,
                    a.realism_runs,
                    rows,
                    a.robust_scale,
                    worlds,
                    known,
                )
            data = collect(a.runs, ex, Path(a.work), a.robust_scale)
    except ExecutorError as e:
        print(f"results: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"\nresults: interrupted; every finished run is kept under {a.work}: run again to resume", file=sys.stderr
        )
        return 130
    (out / "results.json").write_text(json.dumps(data, indent=1, default=float) + "\n")
    (out / "RESULTS.md").write_text(render(data))
    print(f"written: {out / 'RESULTS.md'}, {out / 'results.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
