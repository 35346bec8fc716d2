"""`herd`: run a scenario and write its outputs; recover a bag; print a layout; list the library.

Installed packages add commands of their own through the ``herding.commands`` entry points (as
ros2cli finds its verbs): herding_research adds `herd sweep` and `herd winnable`. Each entry point
is a function that adds its subparser; the product imports none of them by name."""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from herding_core.scenario import Scenario
    from herding_sim.faults import Faults

DEFAULT_SCENARIO = "paper_2v2"


def _breaches_line(breaches: list[dict], shown: int = 3) -> str:
    """summary.json's ``breaches`` in a few words: who got in, when, how deep."""
    parts = [f"{b['sheep']} in at t = {b['t_in']:.2f} s, {-b['min_clearance']:.2f} m deep" for b in breaches[:shown]]
    if len(breaches) > shown:
        parts.append(f"{len(breaches) - shown} more")
    return "; ".join(parts)


def _num(summary: dict, key: str, fmt: str) -> str:
    """A summary number for the CLI line; "unknown" where the summary has none (null or absent)."""
    v = summary.get(key)
    return "unknown" if v is None else format(v, fmt)


COMMANDS_GROUP = "herding.commands"


def add_plugin_commands(sub: argparse._SubParsersAction) -> None:
    """The commands other installed packages add (entry points of ``COMMANDS_GROUP``), by name."""
    from importlib.metadata import entry_points

    for ep in sorted(entry_points(group=COMMANDS_GROUP), key=lambda e: e.name):
        ep.load()(sub)


class UsageError(Exception):
    """A scenario, a flag or a combination of flags that `herd run` refuses (exit status 2)."""


@dataclass
class RunPlan:
    """What `herd run` runs, its flags checked: the scenario (its world and mode applied) and the
    file the nodes read it from, the faults, the parameters every node is given, a planner's
    nominals, and the output folder."""

    scenario: Scenario
    path: Path
    faults: Faults
    overrides: dict[str, object]
    nominal: np.ndarray | None
    out: Path


def check_run_flags(args: argparse.Namespace) -> RunPlan:
    """The run the flags ask for; UsageError naming what is refused."""
    from herding_core.catalog import resolve
    from herding_core.registry import check_controller
    from herding_core.scenario import ScenarioError, load_scenario, with_mode
    from herding_sim.faults import FaultError, parse_faults

    try:
        path = resolve(args.scenario)
        scenario = with_world(with_mode(check_controller(load_scenario(path)), args.mode, args.max_speed), args)
    except (FileNotFoundError, ScenarioError) as e:
        raise UsageError(str(e)) from None
    overrides: dict[str, object] = {}
    if args.mode:
        overrides["mode"] = args.mode
    if args.max_speed is not None:
        overrides["max_speed"] = args.max_speed
    try:
        faults = parse_faults(
            scenario, args.kill, args.drop, args.delay, args.freeze, args.nan, args.glitch, args.swap, args.restart
        )
    except FaultError as e:
        raise UsageError(str(e)) from None
    ros = args.engine == "ros"
    for refused, why in (
        (args.compose < 0, "--compose: dogs per process must be >= 0"),
        (args.animate and not args.plots, "--animate draws a figure: it does not combine with --no-plots"),
        (args.compose and faults.kill, "--kill and --restart need a process per dog (leave out --compose)"),
        (args.live is not None and not ros, "--live serves the ROS graph (--engine ros)"),
        (args.live is not None and not 0 < args.live < 65536, f"--live: a port is 1..65535, got {args.live}"),
        ((args.netns or args.netem) and not ros, "--netns and --netem need the ROS graph (--engine ros)"),
        (args.netem and not args.netns, "--netem shapes the links of --netns: give both"),
        (args.netns and args.compose, "--netns puts each dog on a host of its own: leave out --compose"),
        (faults and not ros, "fault options need the ROS graph (--engine ros)"),
    ):
        if refused:
            raise UsageError(why)
    nominal = None
    if args.nominal:
        from herding_core.engine import load_velocities

        if scenario.mode != "robust":
            raise UsageError(
                f"--nominal: a nominal is the robust QP's; {scenario.name} is in {scenario.mode} mode "
                "(add --mode robust)"
            )
        try:
            nominal = load_velocities(scenario, args.nominal)
        except ValueError as e:
            raise UsageError(f"--nominal: {e}") from None
    out = Path(args.out) if args.out else Path("runs") / f"{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    return RunPlan(scenario, path, faults, overrides, nominal, out)


def run_through_graph(plan: RunPlan, args: argparse.Namespace) -> tuple[int, dict]:
    """The run through the ROS graph (launcher.run_graph): (exit status, summary)."""
    from herding_sim.launcher import run_graph
    from herding_sim.netns import NetnsError

    if plan.faults:
        print(f"herd: faults: {'; '.join(plan.faults.describe())}", file=sys.stderr)
    extra: dict[str, dict] = {}
    if args.mocap_rate:
        extra["sheep_sim"] = {"mocap_rate": args.mocap_rate}
    if args.live is not None:
        from herding_sim.live import LiveViewError, check_port

        try:
            check_port("127.0.0.1", args.live)
        except LiveViewError as e:
            raise UsageError(f"--live: {e}") from None
        extra["monitor"] = {"live_port": args.live}
        print(
            f"herd: live view: connect Foxglove to ws://localhost:{args.live} "
            "(layout: docs/foxglove_layout.json, or `scripts/herd layout NAME`)",
            file=sys.stderr,
        )
    try:
        return run_graph(
            plan.scenario,
            plan.path,
            plan.out,
            clock=args.clock,
            animate=args.animate,
            faults=plan.faults,
            overrides=plan.overrides,
            extra_params=extra or None,
            compose=args.compose,
            netns=args.netns,
            netem=args.netem,
            poses=args.poses,
            plots=args.plots,
            nominal=Path(args.nominal) if plan.nominal is not None else None,
        )
    except NetnsError as e:
        raise UsageError(f"--netns: {e}") from None


def run_in_process(plan: RunPlan, args: argparse.Namespace) -> tuple[int, dict]:
    """The run in this process (engine.simulate, the same core objects): (exit status, summary)."""
    from herding_core.engine import simulate
    from herding_sim.outputs import write_run
    from herding_sim.progress import SimTime

    s = plan.scenario
    clock = SimTime(s.duration, f"{s.name} in-process")
    try:
        run = simulate(s, progress=clock, nominal=plan.nominal)
    finally:
        clock.close()
    summary = write_run(run, plan.out, animate=args.animate, plots=args.plots)
    return (0 if run.ended == "completed" else 1), summary


def report_run(summary: dict, code: int, out: Path) -> None:
    """The run's last lines: the verdict and its figures, warnings, and why it ended early."""
    if summary.get("breached") is None:
        verdict = "no result"
    else:
        verdict = "BREACHED" if summary["breached"] else "no breach"
        if summary.get("breaches"):
            verdict += f" ({_breaches_line(summary['breaches'])})"
    print(
        f"herd: {verdict}; min clearance {_num(summary, 'min_zone_clearance', '.3f')} m, "
        f"dog path {_num(summary, 'dog_path_length', '.2f')} m, peak commanded speed "
        f"{_num(summary, 'max_commanded_speed', '.3g')} m/s, {_num(summary, 'steps', 'd')} steps "
        f"in {_num(summary, 'wall_time', '.1f')} s"
        + (f" (after {summary['start_up_s']:.1f} s of start-up)" if summary.get("start_up_s") is not None else "")
        + f"; outputs in {out}",
        file=sys.stderr,
    )
    for warning in run_warnings(summary):
        print(f"herd: warning: {warning}", file=sys.stderr)
    if code != 0:
        events = summary.get("events") or summary.get("notes") or []
        print(f"herd: run ended {summary.get('ended')}: {'; '.join(events)}", file=sys.stderr)


def cmd_run(args: argparse.Namespace) -> int:
    """`herd run`: the flags checked, the run through the graph or in-process, its verdict."""
    try:
        plan = check_run_flags(args)
        s = plan.scenario
        print(
            f"herd: {s.name} ({s.controller}, {len(s.dogs)} dogs v {len(s.sheep)} sheep, "
            f"{s.duration:g} s, {s.mode}, {args.engine}) -> {plan.out}",
            file=sys.stderr,
        )
        if not s.world.is_model:
            print(f"herd: the world is not the model: {describe_world(s)}", file=sys.stderr)
        if args.learn:
            print("herd: the dogs learn the herd from the frames (estimation.herd: online)", file=sys.stderr)
        if args.engine == "ros":
            if not s.world.is_model or args.learn:  # the nodes read the scenario from a file: an overlay on it
                plan.path = write_overlay(s, plan.path, plan.out)
            code, summary = run_through_graph(plan, args)
        else:
            code, summary = run_in_process(plan, args)
    except UsageError as e:
        print(f"herd: {e}", file=sys.stderr)
        return 2
    report_run(summary, code, plan.out)
    return code


def cmd_fit(args: argparse.Namespace) -> int:
    import json

    import yaml

    from herding_core.catalog import resolve
    from herding_core.learn import NAMES, fit_herd
    from herding_core.scenario import ScenarioError, load_scenario
    from herding_sim.fit import FitError, describe, frames_of, overlay, read_bag, read_trajectory, recording_scenario
    from herding_sim.outputs import herd_truth

    run = Path(args.run)
    try:
        path = resolve(args.scenario) if args.scenario else recording_scenario(run)
        if path is None:
            raise FitError(
                f"{run}: the recording names no scenario (no scenario.yaml or summary.json): give --scenario"
            )
        s = load_scenario(path)
        sheep, dogs = [b.name for b in s.sheep], [b.name for b in s.dogs]
        if run.is_dir():
            run = run / "trajectory.csv" if (run / "trajectory.csv").is_file() else run / "run.mcap"
        if not run.is_file():
            raise FitError(f"{run}: no such file (a run folder, a trajectory.csv or a run.mcap)")
        recording = read_bag(run, sheep + dogs) if run.suffix == ".mcap" else read_trajectory(run)
        if not (0 < args.pose_noise <= 1.0):
            raise FitError(f"--pose-noise: the mocap's noise, > 0 and at most 1 m; got {args.pose_noise:g}")
        fit = fit_herd(frames_of(recording, sheep, dogs), s.gains, s.x_G, s.sheep_max_speed, args.pose_noise)
    except (FileNotFoundError, ScenarioError, ValueError) as e:
        print(f"herd: {e}", file=sys.stderr)
        return 2
    prior = herd_truth(s.with_(world=type(s.world)()))  # the scenario's own gains and goal
    print(f"herd: fit of {run} (scenario {path}):", file=sys.stderr)
    for line in describe(fit, prior):
        print(line)
    out = Path(args.out) if args.out else run.parent / "fit.yaml"
    out.write_text(yaml.safe_dump(overlay(fit, Path(path), prior["k_G"]), sort_keys=False))
    lo, hi = fit.interval()
    report = {
        name: {"value": float(fit.value[j]), "std": float(fit.std[j]), "interval_95": [float(lo[j]), float(hi[j])],
               "information": float(fit.information[j]), "identified": bool(fit.identified[j])}
        for j, name in enumerate(NAMES)
    }  # fmt: skip
    report["frames"], report["windows"], report["left_out"] = fit.frames, fit.windows, fit.left_out
    report["scale"] = {"information": fit.scale_information, "identified": fit.scale_identified}
    report["ratios"] = {
        name: {"value": r, "std": sd, "interval_95": [r - 1.959964 * sd, r + 1.959964 * sd]}
        for name, (r, sd) in zip(("k_S/k_G", "k_D/k_G"), fit.ratios, strict=True)
    }
    out.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"herd: the fitted herd as a scenario overlay: {out} (and {out.with_suffix('.json').name})", file=sys.stderr)
    return 0


def with_world(scenario, args: argparse.Namespace):
    """The scenario with the world of ``--world-scale``, ``--world-scale-range``, ``--sheep-lag`` and
    ``--pose-noise`` (scenario key ``world``), and with ``--learn`` the dogs learning the herd
    (``estimation.herd: online``)."""
    from dataclasses import replace

    from herding_core.scenario import parse_gain_scale
    from herding_core.starts import draw_world_scale

    if getattr(args, "learn", False):
        scenario = scenario.with_(estimation=replace(scenario.estimation, herd="online"))
    if args.world_scale:
        scenario = scenario.with_world_scale(parse_gain_scale(args.world_scale))
    if args.world_scale_range:
        scenario = scenario.with_world_scale(draw_world_scale(*args.world_scale_range, scenario.world.seed))
    w = scenario.world
    for flag, key, value in (
        ("--sheep-lag", "sheep_lag", args.sheep_lag),
        ("--dropout", "dropout", args.dropout),
        ("--pose-noise", "pose_noise", None if args.pose_noise is None else (args.pose_noise, w.pose_noise[1])),
    ):
        if value is not None:
            scenario = scenario.with_world(flag, **{key: value})
    if args.latency is not None or args.latency_jitter is not None:
        mean = w.latency[0] if args.latency is None else args.latency
        jitter = w.latency[1] if args.latency_jitter is None else args.latency_jitter
        scenario = scenario.with_world("--latency/--latency-jitter", latency=(mean, jitter))
    return scenario


def describe_world(s) -> str:
    """The world's herd where it is not the model, in a few words."""
    from herding_core.scenario import GAINS

    w, parts = s.world, []
    if w.gains is not None:
        parts.append(
            ", ".join(
                f"{k} {getattr(w.gains, k):g} (model {getattr(s.gains, k):g})"
                for k in GAINS
                if getattr(w.gains, k) != getattr(s.gains, k)
            )
            or "the model's gains"
        )
    if w.goal is not None:
        parts.append(f"goal {list(w.goal)} (model {list(s.goal)})")
    if w.sheep_max_speed is not None:
        parts.append(f"sheep top speed {w.sheep_max_speed:g} m/s")
    if w.sheep_lag:
        parts.append(f"sheep lag {w.sheep_lag:g} s")
    if any(w.pose_noise):
        parts.append(f"mocap noise {w.pose_noise[0]:g} m, {w.pose_noise[1]:g} rad (seed {w.seed})")
    if any(w.latency):
        parts.append(f"frames {w.latency[0]:g} s old (jitter {w.latency[1]:g} s, seed {w.seed})")
    if w.dropout:
        parts.append(f"each body lost from a frame with probability {w.dropout:g} (seed {w.seed})")
    if w.change is not None:
        parts.append(f"at {w.change[0]:g} s the herd's " + ", ".join(f"{k} x {f:g}" for k, f in w.change[1]))
    return "; ".join(parts)


def write_overlay(s, path: Path, out: Path) -> Path:
    """OUT/scenario.yaml: the scenario file with the command line's world and estimation on top
    (``base:``), the file every node of the graph reads."""
    import yaml

    from herding_core.scenario import estimation_overlay, world_overlay

    out.mkdir(parents=True, exist_ok=True)
    overlay = out / "scenario.yaml"
    data = {"base": str(Path(path).resolve()), "world": world_overlay(s), "estimation": estimation_overlay(s)}
    overlay.write_text(yaml.safe_dump(data, sort_keys=False))
    return overlay


def run_warnings(summary: dict) -> list[str]:
    """What a run's summary.json says that its user must not miss: frames the monitor did not record,
    and steps a planner's nominal (--nominal) was missing, so that a dog's own stood in for it."""
    out = []
    if summary.get("frames_not_recorded"):
        out.append(
            f"the monitor missed {summary['frames_not_recorded']} of {summary['simulator']['mocap_frames']} "
            "mocap frames (trajectory.csv, the breach check and the plots lack them; the simulator's own "
            "clearance check saw every one)"
        )
    if summary.get("own_nominal_commands"):
        out.append(
            f"at {summary['own_nominal_steps']} of {summary['steps']} steps a nominal from the planner was missing "
            f"and the dog's own stood in ({summary['own_nominal_commands']} commands; each step's "
            "DogStatus.own_nominals in run.mcap says whose): the run is not the plan's alone"
        )
    return out


def cmd_recover(args: argparse.Namespace) -> int:
    from herding_sim.bag import bag_is_complete, recover_bag

    path = Path(args.run)
    bag = path / "run.mcap" if path.is_dir() else path
    if not bag.exists():
        print(f"herd: {bag}: no such bag", file=sys.stderr)
        return 2
    if bag_is_complete(bag):
        print(f"herd: {bag} is complete; nothing to recover", file=sys.stderr)
        return 0
    info = recover_bag(bag)
    print(
        f"herd: {bag}: recovered {info['messages']} messages on {info['channels']} channels "
        f"(read until {info['read_until']}); the original is {bag.parent / info['original']}",
        file=sys.stderr,
    )
    return 0


def cmd_layout(args: argparse.Namespace) -> int:
    from herding_core.catalog import resolve
    from herding_core.scenario import ScenarioError, load_scenario
    from herding_sim.live import layout_text

    try:
        s = load_scenario(resolve(args.scenario))
    except (FileNotFoundError, ScenarioError) as e:
        print(f"herd: {e}", file=sys.stderr)
        return 2
    rows = [f"{b.name}/zone_{z}" for b in s.sheep for z in range(len(s.zone_radii))]
    text = layout_text([d.name for d in s.dogs], rows, herd=s.estimation.online or args.learn)
    if args.out:
        Path(args.out).write_text(text)
        print(f"herd: written {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def cmd_list(_args: argparse.Namespace) -> int:
    from herding_core.catalog import listing

    entries = listing()
    width = max((len(name) for name, _ in entries), default=0)
    for name, desc in entries:
        print(f"{name:{width}s}  {desc}")
    return 0


def add_world_flags(p: argparse.ArgumentParser) -> None:
    """The flags of a world that is not the model (scenario key ``world``; the controllers keep the model)."""
    p.add_argument(
        "--world-scale",
        metavar="GAINS",
        help="the world's herd: the model's gains times these factors, e.g. k_S=2,k_G=2,k_D=0.3 "
        "(the controllers keep the scenario's)",
    )
    p.add_argument(
        "--world-scale-range",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        help="the world's herd: each of k_S, k_G, k_D times a factor drawn log-uniformly in [LO, HI] from world.seed",
    )
    p.add_argument(
        "--sheep-lag",
        type=float,
        metavar="S",
        help="the world's sheep follow their eq. (1) velocity through a first-order lag of S seconds",
    )
    p.add_argument(
        "--pose-noise",
        type=float,
        metavar="M",
        help="the mocap's Gaussian noise on every position, std M metres (seeded: world.seed)",
    )
    p.add_argument(
        "--latency",
        type=float,
        metavar="S",
        help="each frame's poses are S seconds old when the dogs get it (world.latency.mean)",
    )
    p.add_argument(
        "--dropout",
        type=float,
        metavar="P",
        help="each body is missing from a frame with probability P (world.dropout; seeded: world.seed)",
    )
    p.add_argument(
        "--latency-jitter",
        type=float,
        metavar="S",
        help="the latency's Gaussian jitter, std S seconds (world.latency.jitter; seeded: world.seed)",
    )


def add_fit(sub: argparse._SubParsersAction) -> None:
    """`herd fit`."""
    f = sub.add_parser("fit", help="fit the herd's eq. (1) to a recording (a run folder, trajectory.csv or run.mcap)")
    f.add_argument("run", help="a run folder, its trajectory.csv, or a run.mcap")
    f.add_argument("--scenario", help="library name or path (default: the one the run folder names)")
    f.add_argument(
        "--pose-noise",
        type=float,
        default=0.002,
        metavar="M",
        help="the mocap's position noise, std in m (default 0.002)",
    )
    f.add_argument("--out", help="the overlay to write (default: fit.yaml beside the recording; fit.json beside it)")
    f.set_defaults(func=cmd_fit)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="herd", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scenario headless and write its outputs")
    r.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help="library name or path (default: %(default)s)")
    r.add_argument("--out", help="output folder (default: runs/NAME-TIMESTAMP)")
    r.add_argument(
        "--engine",
        choices=("ros", "in_process"),
        default="ros",
        help="ros: the multi-process ROS 2 graph (default); in_process: the same core, one process",
    )
    r.add_argument("--animate", action="store_true", help="also write run.gif, the run as an animation")
    r.add_argument(
        "--no-plots",
        dest="plots",
        action="store_false",
        help="write no figures: summary.json, trajectory.csv and run.mcap only (batches of runs)",
    )
    r.add_argument("--mode", choices=("faithful", "robust"), help="override the scenario's mode")
    r.add_argument("--max-speed", dest="max_speed", type=float, metavar="M_S", help="override robot.max_speed (m/s)")
    add_world_flags(r)
    r.add_argument(
        "--learn",
        action="store_true",
        help="the dogs learn the herd from the frames (estimation.herd: online; default: the scenario's gains)",
    )
    r.add_argument(
        "--compose",
        type=int,
        default=0,
        metavar="K",
        help="run K dogs (with their bridges) per process on one executor (default 0: a process each)",
    )
    r.add_argument(
        "--live",
        nargs="?",
        type=int,
        const=8765,
        metavar="PORT",
        help="serve the run live over the Foxglove WebSocket protocol (default port 8765; ROS graph only)",
    )
    r.add_argument(
        "--netns",
        action="store_true",
        help="each dog (controller and bridge) on a Linux network namespace of its own, DDS over UDP "
        "through a bridge, as between an arena's computers (root; removed at the end)",
    )
    r.add_argument(
        "--netem",
        metavar="SPEC",
        help="with --netns: tc netem on every link, e.g. 'delay 5ms 2ms loss 2%%' (a dog-to-dog message "
        "crosses two links; needs sch_netem in the kernel)",
    )
    r.add_argument(
        "--mocap-rate",
        dest="mocap_rate",
        type=float,
        metavar="HZ",
        help="pose frames per second of the simulator (default: one per control period); ROS graph only",
    )
    r.add_argument(
        "--poses",
        choices=("frame", "per_body"),
        default="frame",
        help="how the dogs read the mocap: frame, one herding_msgs/NamedPoseArray per frame on "
        "/herding/mocap_frames; per_body, a PoseStamped topic per body, as from vrpn_mocap "
        "(default: %(default)s; the bridges and the bag use the per-body topics either way); ROS graph only",
    )
    r.add_argument(
        "--clock",
        choices=("lockstep", "realtime"),
        default="lockstep",
        help="simulator clock of the ROS graph (default: %(default)s)",
    )
    r.add_argument(
        "--nominal",
        metavar="FILE",
        help="robust mode: a planner's nominal velocities (.npy, (steps, dogs, 2), m/s; e.g. the velocities.npy "
        "of `herd winnable --search`) in place of the guard's, the barrier with the last word; through the "
        "graph, nominal_player plays them to the dogs",
    )
    f = r.add_argument_group("faults (ROS graph only; times in simulated seconds; see herding_sim/faults.py)")
    f.add_argument("--kill", action="append", metavar="NAME@T", help="SIGKILL a dog's controller (or a bridge) at T")
    f.add_argument(
        "--restart",
        action="append",
        metavar="NAME@T1:T2",
        help="SIGKILL a dog's controller (or a bridge) at T1 and start it again at T2, as a respawn would",
    )
    f.add_argument("--drop", action="append", metavar="TOPIC:P", help="drop each /herding/dual message with P")
    f.add_argument("--delay", action="append", metavar="MOCAP:S", help="deliver every mocap frame S seconds late")
    f.add_argument("--freeze", action="append", metavar="BODY@T:D", help="stop publishing BODY's pose at T for D s")
    f.add_argument("--nan", action="append", metavar="BODY@T", help="publish a NaN pose of BODY at T")
    f.add_argument(
        "--glitch", action="append", metavar="BODY@T:M", help="publish BODY's pose at T M metres off (a mocap glitch)"
    )
    f.add_argument(
        "--swap", action="append", metavar="A,B@T", help="exchange two bodies' poses for 0.5 s from T (swapped labels)"
    )
    r.set_defaults(func=cmd_run)
    add_plugin_commands(sub)
    rc = sub.add_parser("recover", help="make an unclosed run.mcap (its recorder was killed) readable")
    rc.add_argument("run", help="a run folder, or the path of its run.mcap")
    rc.set_defaults(func=cmd_recover)
    add_fit(sub)
    lo = sub.add_parser("layout", help="print a Foxglove layout for a scenario's live view and run.mcap")
    lo.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO, help="library name or path (default: %(default)s)")
    lo.add_argument("--out", help="write it to this file instead")
    lo.add_argument("--learn", action="store_true", help="with the panels of the learnt herd (herd run --learn)")
    lo.set_defaults(func=cmd_layout)
    ls = sub.add_parser("list", help="list the scenario library")
    ls.set_defaults(func=cmd_list)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
