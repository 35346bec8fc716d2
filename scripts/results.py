#!/usr/bin/env python3
"""Generate docs/RESULTS.md: what the paper's controllers, as printed, do here.

Everything in the file is computed by this script from the scenario library and seeded
sweeps (in-process engine, which the graph tests show equals the multi-process graph).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SCEN = ROOT / "herding_ws" / "src" / "herding_sim" / "scenarios"


def reproduces(name: str, summary: dict) -> str:
    """The paper reports no breach in every figure (Fig. 1 simulations and the arena runs)."""
    if not name.startswith(("paper_", "arena_")):
        return "(not a paper figure)"
    return "no: breached" if summary["breached"] else "yes"


def library_table() -> list[str]:
    from herding_control.scenario import Body, load_scenario
    from herding_sim.engine import simulate

    lines = [
        "| scenario | stands for | controller | dt (s) | without dogs | breached | reproduces the paper | "
        "min clearance (m) | peak commanded speed (m/s) | dog path (m) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for f in sorted(SCEN.glob("*.yaml")):
        s = load_scenario(f)
        far = tuple(Body(d.name, (60.0 + 3 * i, 60.0), 0.0) for i, d in enumerate(s.dogs))
        nodog = simulate(s.with_(dogs=far)).min_clearance
        for dt in (s.dt, 0.01):
            x = simulate(s.with_(dt=dt)).summary()
            peak = x["max_commanded_speed"]
            path = x["dog_path_length"]
            lines.append(
                f"| {s.name} | {s.description} | {s.controller} | {dt:g} | breach ({nodog:.2f} m) | "
                f"{'**yes**' if x['breached'] else 'no'} | {reproduces(s.name, x)} | {x['min_zone_clearance']:.3f} | "
                f"{'overflow' if peak is None else f'{peak:.3g}'} | {'overflow' if path is None else f'{path:.3g}'} |"
            )
    return lines


def sweep_block(title: str, ranges, controllers, runs: int, out: Path, jobs: int) -> tuple[list[str], list[dict]]:
    from herding_sim.sweep import sweep

    summ = sweep(ranges, controllers, runs, 0, out, jobs, progress=sys.stderr.isatty())
    figures = ROOT / "docs" / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(out / "comparison.png", figures / f"sweep_{out.name}.png")
    lines = [
        f"### {title}",
        "",
        f"{runs} seeded starts (seeds 0..{runs - 1}), {ranges.n_dogs} dogs v {ranges.n_sheep} sheep, "
        f"dt = {ranges.dt} s, {ranges.duration:g} s, {ranges.kinematics}, max speed {ranges.max_speed}; "
        f"sheep {ranges.sheep_radius[0]}-{ranges.sheep_radius[1]} m from the zone, dogs "
        f"{ranges.dog_radius[0]}-{ranges.dog_radius[1]} m, goal {list(ranges.goal)}.",
        "",
        "| controller | runs | failed | breach rate | runs with an infeasible/failed step | median min clearance (m) "
        "| worst (m) | median dog path (m) | median step (us) | first breached seeds |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summ:
        lines.append(
            f"| {s['controller']} | {s['runs']} | {s['failed']} | {s['breach_rate']:.1%} | "
            f"{s['infeasible_rate']:.1%} | {s['min_clearance_median']:.3f} | {s['min_clearance_worst']:.3f} | "
            f"{s['dog_path_median']:.3g} | {s['step_time_median_us']:.0f} | "
            f"{' '.join(s['breached_seeds'].split()[:10])} |"
        )
    return [*lines, "", f"![{title}](figures/sweep_{out.name}.png)", ""], summ


def budget_lines(out: Path) -> list[str]:
    """Centralized against approach 1's dog path length on the same starts (where both held)."""
    import csv

    rows = list(csv.DictReader((out / "runs.csv").open()))
    by = {}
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
        return ["No start where both held: the budget claim cannot be compared on these starts.", ""]
    c, o = np.array(pairs).T
    ratio = c / np.maximum(o, 1e-9)
    return [
        f"On the {len(pairs)} starts where both held, the centralized dogs drove a median "
        f"{np.median(c):.2f} m against approach 1's {np.median(o):.2f} m (median ratio {np.median(ratio):.2f}; "
        f"centralized shorter in {np.mean(c < o):.0%} of them).",
        "",
    ]


# Robust mode against faithful on the same seeds: (label, controller, n_dogs, n_sheep, dt, dog speed,
# sheep speed, runs). The first row is the headline: 1000 starts at 20 Hz, Khepera-like speeds.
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
    from herding_sim.sweep import random_scenario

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
    from herding_control.barrier import clearance
    from herding_control.scenario import parse_scenario
    from herding_sim.engine import simulate
    from herding_sim.sweep import random_scenario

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


def robust_section(work: Path, jobs: int, scale: float) -> list[str]:
    import csv

    from herding_sim.sweep import Ranges, sweep

    lines = [
        "## Robust mode against the paper's (faithful) mode",
        "",
        "`mode: robust` in a scenario (default `faithful`, the paper as printed) solves the same barrier rows "
        "with, for every controller: each dog's velocity inside the 16-gon inscribed in its speed disc "
        "(`robot.max_speed`), an exact L1 slack on every row (weight 1000: zero while the hard problem is "
        "feasible within the limit), the rows built on the speed-capped sheep model the simulator runs "
        "(`robot.sheep_max_speed`), and a guard nominal in place of the min-norm objective: each dog heads "
        "for the point 0.2 m from its sheep on the side of the nearest zone, going round the sheep rather "
        "than through it (`robust.guard_distance`, 0 gives the paper's min-norm objective). The same "
        "seeds for both modes; in the faithful mode the dogs' commands are cut to the top speed after the "
        "QP (what a robot would do), the sheep capped the same way.",
        "",
        "| id | controller | dogs v sheep | dt (s) | dog / sheep top speed (m/s) | mode | runs | breach rate | "
        "runs using slack | median min clearance (m) | worst (m) | median dog path (m) | median / max peak "
        "commanded speed (m/s) | median step (us) | breached starts lost at the start (race) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    bars = []
    why: list[str] = []
    for label, controller, n, m, dt, v_D, v_S, runs in ROBUST_CONFIGS:
        runs = max(int(runs * scale), 10)
        pair = {}
        for mode in ("faithful", "robust"):
            r = Ranges(n_dogs=n, n_sheep=m, dt=dt, max_speed=v_D, sheep_max_speed=v_S, mode=mode)
            out = work / "robust" / f"{label}_{mode}"
            summ = sweep(r, [controller], runs, 0, out, jobs, progress=sys.stderr.isatty())[0]
            rows = list(csv.DictReader((out / "runs.csv").open()))
            breached = [int(x["seed"]) for x in rows if x["breached"] == "True" and int(x["seed"]) < runs]
            lost = sum(race_lost(r, controller, sd) for sd in breached)
            pair[mode] = summ
            lines.append(
                f"| {label} | {controller} | {n} v {m} | {dt:g} | {v_D:g} / {v_S:g} | {mode} | {summ['runs']} | "
                f"**{summ['breach_rate']:.1%}** | {summ['slack_rate']:.0%} | {summ['min_clearance_median']:.3f} | "
                f"{summ['min_clearance_worst']:.3f} | {summ['dog_path_median']:.3g} | "
                f"{summ['peak_speed_median']:.3g} / {summ['peak_speed_max']:.3g} | {summ['step_time_median_us']:.0f} | "
                f"{lost} of {len(breached)} |"
            )
        bars.append((label, pair["faithful"]["breach_rate"], pair["robust"]["breach_rate"]))
        if pair["robust"]["breach_rate"] > 0:
            rows = list(csv.DictReader((work / "robust" / f"{label}_robust" / "runs.csv").open()))
            seeds = [int(x["seed"]) for x in rows if x["breached"] == "True" and int(x["seed"]) < runs][:20]
            r = Ranges(n_dogs=n, n_sheep=m, dt=dt, max_speed=v_D, sheep_max_speed=v_S, mode="robust")
            a = breach_anatomy(r, controller, seeds)
            if a["n"]:
                near = sum(d < 0.35 for d in a["d"])
                why.append(
                    f"- {label} ({controller}, {n} v {m}, dogs {v_D:g} / sheep {v_S:g} m/s): in {a['n']} breached "
                    f"starts re-run, the first sheep entered a zone at a median t = {np.median(a['t']):.1f} s; its "
                    f"nearest dog was then a median {np.median(a['d']):.2f} m away, within 0.35 m in {near} of them, "
                    f"and had been driving at its top speed over the second before in {sum(a['full'])}."
                )
    figures = ROOT / "docs" / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.8), dpi=110)
    x = np.arange(len(bars))
    for off, k, label, color in ((-0.2, 1, "faithful (paper)", "tab:red"), (0.2, 2, "robust", "tab:blue")):
        vals = [b[k] for b in bars]
        ax.bar(x + off, vals, 0.4, label=label, color=color)
        for xi, v in zip(x, vals, strict=True):  # the value on every bar, zero included
            ax.text(xi + off, v + 0.02, f"{v:.0%}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x, [b[0] for b in bars])
    ax.set_ylabel("breach rate")
    ax.set_ylim(0, 1.15)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(loc="upper center", ncol=2, fontsize=8, frameon=False)
    ax.set_title("Same seeds, faithful v robust (ids: the table above)", fontsize=10)
    fig.tight_layout()
    fig.savefig(figures / "robust_breach_rates.png")
    plt.close(fig)
    lines += ["", "![faithful v robust](figures/robust_breach_rates.png)", ""]
    lines += [
        "Where the robust mode still breaches, and why (from re-running the breached starts; a dog "
        "within 0.35 m of the sheep was there and could not push it out; one at top speed and far away "
        "was too late):",
        "",
        *(why or ["- nowhere in these sweeps."]),
        "",
        "'breached starts lost at the start (race)': starts where some sheep, walking straight at its zone "
        "at top speed, reaches it before any dog driving straight at top speed could come within 0.2 m of "
        "where that sheep started: a crude bound on starts no controller within these speeds could save. "
        "Breached starts outside it were lost on the way, not at the start.",
        "",
    ]
    return lines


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

    from herding_control.scenario import parse_scenario
    from herding_sim.faults import parse_faults
    from herding_sim.launcher import run_graph
    from herding_sim.sweep import Ranges, random_scenario

    cache = work / "faults" / label.replace(" ", "_") / f"{cond}_{seed}.json"
    if cache.exists():
        row = json.loads(cache.read_text())
        if controller == "dual_subgradient" and "command_error" not in row:  # older cache: add it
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
    if controller == "dual_subgradient":  # loss-free too: the error of the rounds themselves
        row["command_error"] = _command_error(s, run_dir / "out")
    cache.write_text(json.dumps(row, indent=2) + "\n")
    return row


def _command_error(s, out: Path) -> list[float]:
    """|u - u_ref| (m/s) per dog and frame: the commands sent under message loss against the
    loss-free Algorithm 1 (in-process, converged) on the same recorded frame."""
    import csv

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from herding_control.herding import HerdingController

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
    ref = HerdingController(s.with_(dual=s.dual.__class__(K_max=5000, tol=1e-6)))
    err = []
    m = len(s.sheep)
    for t, bodies in frames.items():
        if len(bodies) != len(names):
            continue
        x = np.array([bodies[nm] for nm in names])
        res, _ = ref.step(x[:m], x[m:], np.zeros((len(s.dogs), 2)))
        k = round(float(t) / s.dt)
        for j, d in enumerate(s.dogs):
            if (k, d.name) in sent:
                err.append(float(np.hypot(*(np.array(sent[(k, d.name)]) - res.u[j]))))
    return err


def fault_section(work: Path) -> list[str]:
    lines = [
        "## Faults through the ROS graph",
        "",
        f"`scripts/herd run` with fault options (herding_sim/faults.py), robust mode, dogs 0.8 m/s, sheep 0.2 m/s, "
        f"20 Hz, {FAULT_DURATION:g} s, seeds 100..{100 + FAULT_SEEDS - 1} of the sweep ranges, the multi-process "
        "graph in lockstep. kill: SIGKILL to one dog's controller at a random time in 1..4 s (its robot then "
        "stands still); dropN: every dog ignores each multiplier message with probability N %; delay: every "
        "mocap frame 30 ms late. Command error (Algorithm 1): the commands the dogs sent against Algorithm 1 "
        "converged in-process (tol 1e-6) on the same recorded frame; 'none' is the error of the rounds "
        "themselves (tolerance, warm start), the drop rows add the loss.",
        "",
        "| configuration | condition | runs | completed | breach rate | median / worst min clearance (m) | "
        "fault events | command error median / p95 (m/s) | commands off by > 0.1 m/s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, controller, n, m, conds in FAULT_CONFIGS:
        for cond in conds:
            rows = [_fault_run(work, label, controller, n, m, cond, 100 + i) for i in range(FAULT_SEEDS)]
            ok = [r for r in rows if r["ended"] == "completed"]
            clear = [r["min_zone_clearance"] for r in ok if r["min_zone_clearance"] is not None]
            br = sum(bool(r["breached"]) for r in ok)
            err = [e for r in rows for e in r.get("command_error", [])]
            err_txt = f"{np.median(err):.2g} / {np.percentile(err, 95):.2g}" if err else "-"
            err_txt += f" | {np.mean(np.array(err) > 0.1):.0%}" if err else " | -"
            lines.append(
                f"| {label} | {cond} | {len(rows)} | {len(ok)} | {br / max(len(ok), 1):.0%} | "
                f"{np.median(clear):.3f} / {min(clear):.3f} | {sum(r['fault_events'] for r in rows)} | {err_txt} |"
                if clear
                else f"| {label} | {cond} | {len(rows)} | {len(ok)} | - | - | - | {err_txt} |"
            )
    lines += [
        "",
        "Reading it: a killed dog is noticed by the others within the liveness timeout and its sheep handed "
        "on, but its robot then stands still, and a start that needed it can be lost (the kill rows). The 2 v 4 "
        "rows breach without any fault too (two dogs for four sheep, the robust table above). Under multiplier "
        "loss the median command stays within about 1e-6 m/s of the loss-free one, but in some runs a large "
        "share of commands is far off: a lost message lets the dogs' copies of the multipliers drift apart, and "
        "the stopping test, which sees only residuals, does not notice. That is not mended.",
        "",
    ]
    return lines


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--runs", type=int, default=200, help="seeded starts per controller")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--work", default=str(ROOT / "runs" / "results"), help="folder for the sweeps' rows")
    p.add_argument("--robust-only", action="store_true", help="run only the robust-mode sweeps (no document)")
    p.add_argument("--robust-scale", type=float, default=1.0, help="scale the robust sweeps' run counts")
    p.add_argument("--faults-only", action="store_true", help="run only the fault runs (no document)")
    a = p.parse_args()
    warnings.filterwarnings("ignore")
    from herding_sim.sweep import Ranges

    t0 = time.time()
    work = Path(a.work)
    if a.faults_only:
        print("\n".join(fault_section(work)))
        return 0
    if a.robust_only:
        print("\n".join(robust_section(work, a.jobs, a.robust_scale)))
        return 0
    doc = [
        "# Results",
        "",
        f"Generated by `scripts/results` on {time.strftime('%Y-%m-%d')} ({a.runs} runs per controller in the "
        "faithful sweeps); rerun it to regenerate (sweeps are cached in runs/results: delete a folder to redo it). "
        "First the paper's controllers as printed (faithful mode: no speed limit in the QP), then the robust "
        "mode against them on the same seeds, then faults through the ROS graph. Sweeps use the in-process "
        "engine (the graph tests show it equals the multi-process graph), the world integrated by adaptive "
        "Dormand-Prince between control steps.",
        "",
        "## The scenario library",
        "",
        "Each library scenario at its own dt and at dt = 0.01 s. 'without dogs' is the clearance the sheep "
        "reach with the dogs removed (negative: they breach, which every library scenario must).",
        "",
    ]
    doc += library_table()
    doc += ["", "## Seeded sweeps", ""]
    lines, _ = sweep_block(
        "Approach 1 with n = m (Theorem 1's case), against the centralized QP, goal beyond the zone",
        Ranges(n_dogs=3, n_sheep=3),
        ["one_to_one", "centralized"],
        a.runs,
        work / "3v3",
        a.jobs,
    )
    doc += lines
    doc += ["The paper's budget claim (centralized dogs move less than approach 1's):", ""]
    doc += budget_lines(work / "3v3")
    lines, _ = sweep_block(
        "Approach 1 with n = m at dt = 0.01 s",
        Ranges(n_dogs=3, n_sheep=3, dt=0.01),
        ["one_to_one"],
        max(a.runs // 4, 10),
        work / "3v3_dt001",
        a.jobs,
    )
    doc += lines
    lines, _ = sweep_block(
        "Underactuated: 2 dogs v 4 sheep, goal beyond the zone",
        Ranges(n_dogs=2, n_sheep=4),
        ["centralized", "dual_subgradient"],
        a.runs,
        work / "2v4",
        a.jobs,
    )
    doc += lines
    lines, _ = sweep_block(
        "Adversarial sheep: goal at the zone's centre, 3 v 3",
        Ranges(n_dogs=3, n_sheep=3, goal=(0.0, 0.0)),
        ["centralized", "one_to_one", "dual_subgradient"],
        a.runs,
        work / "3v3_goal_in_zone",
        a.jobs,
    )
    doc += lines
    doc += robust_section(work, a.jobs, a.robust_scale)
    doc += fault_section(work)
    doc += [
        "## Approach 2 against the centralized command",
        "",
        "Rounds of Algorithm 1 (complete graph, Metropolis weights) until its command is within 1e-2 / 1e-3 "
        "(relative) of eq. (12)'s, median over states of a closed-loop n v n run where the command is not zero. "
        "Cold: multipliers from zero; warm: from the previous control step's. 'diminishing' is the paper's rule "
        "(gamma0 / t, running average); 'accelerated' projects after the consensus step and adds Nesterov "
        "momentum with step 1/L. Capped at 20000 rounds.",
        "",
        "| n = m | step rule | tol | cold rounds | warm rounds |",
        "|---|---|---|---|---|",
    ]
    sys.path.insert(0, str(ROOT / "scripts"))
    from bench import bench_dual_rounds

    for key, row in bench_dual_rounds().items():
        _, size, step, tol = key.split("/")
        cold = f">{row['cap']}" if row["cold_median"] >= row["cap"] else f"{row['cold_median']:.0f}"
        warm = f">{row['cap']}" if row["warm_median"] >= row["cap"] else f"{row['warm_median']:.0f}"
        doc.append(f"| {size} | {step} | {tol.split('=')[1]} | {cold} | {warm} |")
    doc += [
        "",
        "## Reading these numbers",
        "",
        "- A breach here is the controller's: the world is integrated to a tolerance between control steps.",
        "- The paper's guarantees are continuous-time and assume the dogs can move as fast as the QP asks. Held "
        "at 20 Hz, the min-norm answer is often a huge speed for a whole period, and approach 1's b^H feeds the "
        "other dogs' last velocities back (Assumption 2), a loop that can diverge; summaries count the steps "
        "above 100 m/s.",
        "- The centralized QP has no feasibility guarantee when dogs are fewer than sheep (the paper's own "
        "caveat): infeasible steps get the slack fallback and are counted.",
        "- The arena scenarios run Khepera IV unicycles through the near-identity map, their wheels limited "
        "to 0.8 m/s, while the faithful QPs ask for up to thousands of m/s: the robots cannot follow, and the "
        "sheep walk in. The paper does not say how its robots' speed limits were handled; the robust "
        "mode of issue 5 is where speed limits enter the QP. The one arena outcome reproduced is the "
        "5 v 5 deadlock with the goal at the zone's centre (tests/test_closed_loop.py).",
        "",
        f"_Generated in {time.time() - t0:.0f} s._",
        "",
    ]
    out = ROOT / "docs" / "RESULTS.md"
    out.parent.mkdir(exist_ok=True)
    out.write_text("\n".join(doc))
    print(f"written: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
