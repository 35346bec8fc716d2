"""The `herd` commands of the research tooling: `herd sweep` (seeded starts for each controller)
and `herd winnable` (the bound, and with --search a witness). herding_sim.cli finds them through the
``herding.commands`` entry points of this package (setup.py): the product never imports research.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from herding_sim.cli import DEFAULT_SCENARIO

# herd sweep: a flag for every key of sweep.Ranges but `robust` (give that one with --ranges)
RANGE_FLAGS: dict[str, tuple[object, str]] = {
    "n_dogs": (int, "dogs per start"),
    "n_sheep": (int, "sheep per start"),
    "sheep_radius": ("pair", "sheep's distance from the zone's centre (m)"),
    "sheep_angle": ("pair", "sheep's bearing from the zone's centre (degrees, 0 = +x)"),
    "dog_radius": ("pair", "dogs' distance from the zone's centre (m)"),
    "dog_angle": ("pair", "dogs' bearing (degrees)"),
    "goal": ("pair", "the sheep's goal, x y (m)"),
    "zone_radius": (float, "the zone's radius R_p (m)"),
    "min_separation": (float, "no two bodies closer at the start (m)"),
    "duration": (float, "simulated seconds per start"),
    "dt": (float, "control period (s)"),
    "kinematics": ("single_integrator", "dogs' kinematics"),
    "max_speed": (float, "dogs' top speed (m/s)"),
    "sheep_max_speed": (float, "sheep's top speed (m/s)"),
    "mode": ("faithful", "faithful (the paper) or robust"),
    "world_scale": ("gains", "the world's herd: the model's gains times these factors, e.g. k_S=2,k_D=0.3"),
    "sheep_lag": (float, "the world's sheep lag their eq. (1) velocity by this many seconds"),
    "pose_noise": (float, "the mocap's noise on positions, std in metres (seeded by each start's seed)"),
    "latency": (float, "each frame's poses are this many seconds old when the dogs get it"),
    "latency_jitter": (float, "the latency's Gaussian jitter, std in seconds (seeded by each start's seed)"),
    "dropout": (float, "the probability that a body is missing from a frame (seeded by each start's seed)"),
    "world_scale_range": (
        "pair",
        "each of k_S, k_G, k_D of the world's herd times a factor drawn log-uniformly per start",
    ),
    "herd": (
        "fixed",
        "what the controllers know of the herd: fixed (the scenario's gains), online (learnt from the frames, "
        "estimation.herd), oracle (the world's gains)",
    ),
}


def cmd_sweep(args: argparse.Namespace) -> int:
    import yaml

    from herding_core.registry import CONTROLLERS
    from herding_core.scenario import ScenarioError, parse_gain_scale
    from herding_core.starts import Ranges, draw_world_scale
    from herding_research.executor import ExecutorError, open_executor
    from herding_research.sweep import print_table, sweep

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    bad = [c for c in controllers if c not in CONTROLLERS]
    if bad:
        print(f"herd: --controllers: unknown {', '.join(bad)} (known: {', '.join(CONTROLLERS)})", file=sys.stderr)
        return 2
    data = {}
    if args.ranges:
        try:
            data = yaml.safe_load(Path(args.ranges).read_text()) or {}
        except (OSError, yaml.YAMLError) as e:
            print(f"herd: --ranges {args.ranges}: {e}", file=sys.stderr)
            return 2
    for key in RANGE_FLAGS:
        v = getattr(args, key)
        if v is not None:
            data[key] = v
    if isinstance(data.get("world_scale"), str):
        try:
            data["world_scale"] = tuple(parse_gain_scale(data["world_scale"]).items())
        except ScenarioError as e:
            print(f"herd: {e}", file=sys.stderr)
            return 2
    if args.predict:
        if data.get("mode") != "robust":
            print("herd: --predict is a layer of the robust mode: give --mode robust too", file=sys.stderr)
            return 2
        data["robust"] = {**dict(data.get("robust") or {}), "predict": True}
    if args.herd_turn is not None:
        if data.get("mode") != "robust":
            print("herd: --herd-turn is a setting of the robust mode: give --mode robust too", file=sys.stderr)
            return 2
        data["robust"] = {**dict(data.get("robust") or {}), "herd_turn": args.herd_turn}
    if isinstance(data.get("robust"), dict):
        data["robust"] = tuple(data["robust"].items())
    try:
        ranges = Ranges.from_mapping(data, args.ranges or "command line")
        if ranges.world_scale_range is not None:
            draw_world_scale(*ranges.world_scale_range, 0)  # a bad range is refused before any run
    except (ScenarioError, TypeError) as e:
        print(f"herd: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        executor = open_executor(args.jobs, args.scheduler)
    except ValueError as e:
        print(f"herd: {e}", file=sys.stderr)
        return 2
    where = "one at a time (graph runs)" if args.engine == "ros" else executor.name
    print(
        f"herd: sweep of {args.runs} seeded starts x {len(controllers)} controllers ({ranges.n_dogs} dogs v "
        f"{ranges.n_sheep} sheep, {args.engine}, {where}) -> {out}",
        file=sys.stderr,
    )
    try:
        with executor:
            summ = sweep(ranges, controllers, args.runs, args.seed, out, executor, args.engine, None, args.retry_failed)
    except ExecutorError as e:
        print(f"herd: {e}", file=sys.stderr)
        return 2
    except ValueError as e:  # an out folder whose runs.csv this sweep cannot append to
        print(f"herd: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\nherd: interrupted; every finished run is in {out / 'runs.csv'}: run again to resume", file=sys.stderr)
        return 130
    print_table(summ)
    return 0


def cmd_winnable(args: argparse.Namespace) -> int:
    import json

    if args.sweep is not None:
        if not args.search or args.scenario or args.mode or args.max_speed is not None or args.out:
            print(
                "herd: --sweep DIR searches the breached starts of a sweep: give it with --search, and without a "
                "scenario, --mode, --max-speed or --out (the sweep's ranges set them; the records go in DIR)",
                file=sys.stderr,
            )
            return 2
        return winnable_sweep(Path(args.sweep), args.jobs, args.scheduler)
    args.scenario = args.scenario or DEFAULT_SCENARIO

    from herding_core.catalog import resolve
    from herding_core.registry import check_controller
    from herding_core.scenario import ScenarioError, load_scenario, with_mode
    from herding_research.winnable import race_bound

    try:
        s = with_mode(check_controller(load_scenario(resolve(args.scenario))), args.mode, args.max_speed)
        bound = race_bound(s)
    except (FileNotFoundError, ScenarioError, ValueError) as e:
        print(f"herd: {e}", file=sys.stderr)
        return 2
    names = [b.name for b in s.sheep]
    print(f"herd: {s.name}: the bound: {bound.describe(names)}", file=sys.stderr)
    if not args.search:
        return 0
    import numpy as np

    from herding_core.engine import simulate
    from herding_research.witness import find_witness, start_trajectory
    from herding_sim.outputs import write_run

    out = Path(args.out) if args.out else Path("runs") / f"{s.name}-witness-{time.strftime('%Y%m%d-%H%M%S')}"
    start = simulate(s)
    held = "held" if start.min_clearance > 0 else "BREACHED"
    print(
        f"herd: {s.name}: its controller ({s.controller}, {s.mode}, in-process): {held}, min clearance "
        f"{start.min_clearance:+.3f} m",
        file=sys.stderr,
    )
    if start.min_clearance <= 0:
        print("herd: searching for a witness over the whole run (about half a minute a 15 s run)", file=sys.stderr)
    w = find_witness(s, start=start)
    print(f"herd: {s.name}: {w.describe()}", file=sys.stderr)
    summary = write_run(w.run, out, plots=args.plots)
    np.save(out / "velocities.npy", start_trajectory(w.run))  # herd run --nominal / replay takes it
    record = {"scenario": s.name, "bound": bound.describe(names), **w.record()}
    (out / "witness.json").write_text(json.dumps(record, indent=2) + "\n")
    what = "the controller's own run" if w.by == "controller" else "the witness" if w.held else "the best run found"
    print(
        f"herd: {what}, its velocities.npy and witness.json in {out} ({len(summary['outputs'])} outputs)",
        file=sys.stderr,
    )
    return 0


def winnable_sweep(folder: Path, jobs: int, scheduler: str | None) -> int:
    """`herd winnable --search --sweep DIR`: a witness searched for on every start the sweep in DIR
    breached, each record appended to DIR/witness.jsonl as its search ends (resumed: the starts it
    holds are not searched again); a held witness's velocities in DIR/witness/CONTROLLER/SEED.npy."""
    import csv
    import json

    from herding_research.executor import ExecutorError, open_executor
    from herding_research.sweep import read_ranges
    from herding_research.witness import search_starts

    try:
        ranges = read_ranges(folder)
        with (folder / "runs.csv").open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, ValueError) as e:
        print(f"herd: --sweep {folder}: {e}", file=sys.stderr)
        return 2
    if ranges.max_speed is None:
        print(
            f"herd: --sweep {folder}: its ranges give the dogs no top speed (max_speed), and a witness is a dog "
            "trajectory within one: sweep with --max-speed",
            file=sys.stderr,
        )
        return 2
    breached = sorted(
        {
            (int(r["seed"]), r["controller"])
            for r in rows
            if r["status"] in ("ok", "completed") and r["breached"] == "True"
        }
    )
    cache = folder / "witness.jsonl"
    found = {}
    if cache.exists():
        for line in cache.read_text().splitlines():
            rec = json.loads(line)
            found[(int(rec["seed"]), rec["from"])] = rec
    todo = [(ranges, sd, c, folder / "witness" / c) for sd, c in breached if (sd, c) not in found]
    print(
        f"herd: {folder}: {len(breached)} breached starts, {len(breached) - len(todo)} searched before, "
        f"{len(todo)} to search (about half a minute each)",
        file=sys.stderr,
    )

    def keep(rec: dict) -> None:
        found[(rec["seed"], rec["from"])] = rec
        with cache.open("a") as fh:
            fh.write(json.dumps(rec) + "\n")

    try:
        with open_executor(jobs, scheduler) as ex:
            failed = search_starts(todo, ex, keep)
    except ExecutorError as e:
        print(f"herd: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\nherd: interrupted; every finished search is in {cache}: run again to resume", file=sys.stderr)
        return 130
    for c in sorted({c for _, c in breached}):
        mine = [found[k] for k in breached if k[1] == c and k in found]
        held = [r for r in mine if r["held"]]
        print(
            f"{c}: {len(mine)} breached starts searched: {len(held)} winnable (a witness holds them: the "
            f"controller's failures), {len(mine) - len(held)} undecided"
        )
    if failed:
        print(f"herd: {len(failed)} searches failed (named above); run again to search them again", file=sys.stderr)
    print(f"herd: the records in {cache}", file=sys.stderr)
    return 1 if failed else 0


def add_executor_flags(p: argparse.ArgumentParser) -> None:
    """--jobs and --scheduler: where the runs run (herding_research.executor)."""
    p.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="runs at once, on a local Dask cluster of this many worker processes; 1 runs them in this "
        "process (default: the cores, %(default)s)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask scheduler at ADDRESS (tcp://HOST:8786) instead, whose workers run this project "
        "(default: $HERDING_SCHEDULER, if set)",
    )


def add_sweep(sub: argparse._SubParsersAction) -> None:
    """`herd sweep`."""
    sw = sub.add_parser("sweep", help="seeded random starts for each controller (resumable)")
    sw.add_argument("--out", required=True, help="sweep folder (runs.csv there is resumed)")
    sw.add_argument("--controllers", default="centralized,one_to_one,dual_subgradient")
    sw.add_argument("--runs", type=int, default=20, help="seeded starts per controller")
    sw.add_argument("--seed", type=int, default=0, help="first seed (seeds are SEED .. SEED+RUNS-1)")
    sw.add_argument("--ranges", help="YAML file of the ranges (herding_research/sweep.py: Ranges); flags override it")
    for key, (kind, help_text) in RANGE_FLAGS.items():
        flag = "--" + key.replace("_", "-")
        if kind == "pair":
            names = ("X", "Y") if key == "goal" else ("LO", "HI")
            sw.add_argument(flag, dest=key, type=float, nargs=2, metavar=names, help=help_text)
        elif key == "herd":
            sw.add_argument(flag, dest=key, metavar="{fixed,online,oracle}", help=help_text)  # Ranges checks it
        elif kind in ("faithful", "single_integrator"):
            choices = ("faithful", "robust") if kind == "faithful" else ("single_integrator", "unicycle")
            sw.add_argument(flag, dest=key, choices=choices, help=help_text)
        elif kind == "gains":
            sw.add_argument(flag, dest=key, metavar="GAINS", help=help_text)
        else:
            sw.add_argument(flag, dest=key, type=kind, help=help_text)
    sw.add_argument(
        "--predict", action="store_true", help="robust mode with the predictive guard (robust.predict: true)"
    )
    sw.add_argument(
        "--herd-turn",
        type=float,
        metavar="DEG",
        help="robust mode with every guard direction turned DEG degrees towards the herd's side of the zone "
        "(robust.herd_turn)",
    )
    sw.add_argument("--learn", dest="herd", action="store_const", const="online", help="the same as --herd online")
    add_executor_flags(sw)
    sw.add_argument("--engine", choices=("in_process", "ros"), default="in_process")
    sw.add_argument(
        "--retry-failed",
        action="store_true",
        help="run again the starts whose run failed (their rows are kept in runs_failed.csv)",
    )
    sw.set_defaults(func=cmd_sweep)


def add_winnable(sub: argparse._SubParsersAction) -> None:
    """`herd winnable`."""
    wn = sub.add_parser(
        "winnable",
        help="whether a scenario's start is lost to any policy within the speed limits (the bound), and "
        "with --search whether a dog trajectory holds it (a witness)",
    )
    wn.add_argument("scenario", nargs="?", help=f"library name or path (default: {DEFAULT_SCENARIO})")
    wn.add_argument("--search", action="store_true", help="search for a witness and write its run (needs max_speed)")
    wn.add_argument("--out", help="with --search: output folder (default: runs/NAME-witness-TIMESTAMP)")
    wn.add_argument("--mode", choices=("faithful", "robust"), help="override the scenario's mode")
    wn.add_argument("--max-speed", dest="max_speed", type=float, metavar="M_S", help="override robot.max_speed (m/s)")
    wn.add_argument("--no-plots", dest="plots", action="store_false", help="with --search: write no figures")
    wn.add_argument(
        "--sweep",
        metavar="DIR",
        help="with --search: search every start the herd sweep in DIR breached (resumable; DIR/witness.jsonl)",
    )
    add_executor_flags(wn)
    wn.set_defaults(func=cmd_winnable)
