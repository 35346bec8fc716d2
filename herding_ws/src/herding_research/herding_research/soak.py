"""A long day in the arena, in simulation (`scripts/bench soak --minutes 30`, issue 36).

5 dogs v 5 sheep, approach 1 robust (dogs 0.8, sheep 0.2 m/s), the whole graph at 20 Hz of wall
time, the herd's goal moved every ``goal_every`` s (world.goal_moves: away from the zone, then
into it again) so that the dogs keep working. Per process: RSS after the first minute and at the
end, and CPU; missed commands, fault events; run.mcap's size against time and whether the
standard MCAP reader opens it. Goals (issue 36): 0 missed commands, RSS growth <= 10 MB per
process after the first minute, bag size linear in time, the bag readable.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

GROWTH_GOAL_MB = 10.0  # RSS growth per process after the first minute
LINEAR_GOAL = 0.10  # the bag's growth rate in the last third within 10 % of the first third's
FIRST_MINUTE = 60.0  # s of simulated time before which a process's memory is still settling


def soak_scenario(minutes: float, goal_every: float = 120.0) -> dict:
    """The soak's scenario: the benchmarks' 5 v 5 (the goal in the zone) with the herd's goal
    moved every ``goal_every`` s, out of the zone and back."""
    from herding_research.bench_scenarios import make_robust, nvn_scenario

    data = nvn_scenario(5, "one_to_one", 60.0 * minutes)
    make_robust(data)
    data["name"] = f"soak_5v5_{minutes:g}min"
    data["world"] = {"goal_moves": {"every": goal_every, "to": [[3.0, 0.0], [0.0, 0.0]]}}
    return data


def read_bag(out: Path) -> dict:
    """run.mcap as the standard MCAP reader reads it: every message, counted per topic."""
    from mcap.reader import make_reader

    path = out / "run.mcap"
    counts: dict[str, int] = {}
    try:
        with path.open("rb") as fh:
            reader = make_reader(fh)
            for _schema, channel, _message in reader.iter_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
            summary = reader.get_summary()
    except Exception as e:
        return {"readable": False, "error": f"{type(e).__name__}: {e}", "bytes": path.stat().st_size}
    indexed = summary is not None and summary.statistics is not None
    return {
        "readable": True,
        "bytes": path.stat().st_size,
        "messages": sum(counts.values()),
        "topics": counts,
        "indexed": indexed,  # the summary section a closed MCAP carries (statistics, chunk index)
    }


def soak_figures(summary: dict, bag: dict) -> dict:
    """The soak's figures from a run's summary.json (``resources``) and its bag as read."""
    res = summary.get("resources") or {}
    t = np.array(res.get("t") or [], dtype=float)
    later = np.flatnonzero(t >= FIRST_MINUTE)
    procs: dict[str, Any] = {}
    for name, series in sorted((res.get("rss_mb") or {}).items()):
        rss = [(float(ti), v) for ti, v in zip(t, series, strict=False) if v is not None]
        cpu = [v for v in (res.get("cpu_s") or {}).get(name, []) if v is not None]
        after = [v for ti, v in rss if ti >= FIRST_MINUTE]
        procs[name] = {
            "rss_first_minute_mb": after[0] if after else None,
            "rss_end_mb": rss[-1][1] if rss else None,
            "rss_growth_mb": round(after[-1] - after[0], 1) if len(after) > 1 else None,
            "cpu_s": cpu[-1] if cpu else None,
            "cpu_per_frame_ms": (summary.get("cpu_per_frame_ms") or {}).get(name),
        }
    size = [(float(t[k]), b) for k in later for b in [(res.get("bag_bytes") or [])[k]] if b is not None]
    rates = _third_rates(size)
    sim = summary.get("simulator") or {}
    growth = [p["rss_growth_mb"] for p in procs.values() if p["rss_growth_mb"] is not None]
    out = {
        "completed": summary.get("ended") == "completed",
        "sim_time_s": sim.get("sim_time"),
        "frames": summary.get("frames"),
        "missed_commands": sim.get("missing_commands"),
        "fault_events": len(summary.get("fault_events") or []),
        "breached": summary.get("breached"),
        "processes": procs,
        "max_rss_growth_mb": max(growth) if growth else None,
        "bag": bag,
        "bag_bytes_per_s": rates,
        "bag_size_samples": len(size),
    }
    out["goals"] = {
        "no missed command": out["missed_commands"] == 0,
        f"RSS growth <= {GROWTH_GOAL_MB:g} MB per process after the first minute": bool(growth)
        and max(growth) <= GROWTH_GOAL_MB,
        f"bag size linear in time (rate within {LINEAR_GOAL:.0%}, first third to last)": rates["linear"],
        "bag opens in the standard reader": bool(bag.get("readable")),
    }
    return out


def _third_rates(size: list[tuple[float, int]]) -> dict:
    """The bag's growth (bytes/s) over the first and the last third of the samples after the first
    minute; linear when they are within LINEAR_GOAL of each other. (Its messages come at a fixed
    rate; the bytes vary with what zstd makes of them, a herd at work against one at rest, so
    the thirds must span several of the goal's moves.)"""
    if len(size) < 7:
        return {"first_third": None, "last_third": None, "linear": False}
    t, b = np.array([s[0] for s in size]), np.array([s[1] for s in size], dtype=float)
    a, z = len(t) // 3, len(t) - 1 - len(t) // 3
    r1 = (b[a] - b[0]) / (t[a] - t[0])
    r2 = (b[-1] - b[z]) / (t[-1] - t[z])
    ok = bool(r1 > 0 and r2 > 0 and abs(r2 - r1) <= LINEAR_GOAL * r1)
    return {"first_third": round(float(r1), 1), "last_third": round(float(r2), 1), "linear": ok}


def run_soak(minutes: float, goal_every: float = 120.0, out: Path | None = None) -> dict:
    """The soak through the whole graph (realtime 20 Hz); its figures (``soak_figures``). With
    ``out`` the run's folder is kept there."""
    import tempfile

    import yaml

    from herding_core.scenario import parse_scenario
    from herding_sim.launcher import run_graph

    data = soak_scenario(minutes, goal_every)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(out) if out is not None else Path(tmp) / "out"
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "soak_scenario.yaml"
        path.write_text(yaml.safe_dump(data))
        code, summary = run_graph(
            parse_scenario(data, str(path)), path, folder, clock="realtime", timeout=60.0 * minutes + 300.0, plots=False
        )
        figures = soak_figures(summary, read_bag(folder))
    figures.update(minutes=minutes, goal_every_s=goal_every, exit_status=code)
    return figures


def print_soak(f: dict) -> None:
    print(f"\n== soak: 5 v 5 one_to_one robust, realtime 20 Hz, {f['minutes']:g} min, goal moved every "
          f"{f['goal_every_s']:g} s ==")  # fmt: skip
    print(f"  completed {f['completed']}, {f['frames']} frames, missed commands {f['missed_commands']}, "
          f"fault events {f['fault_events']}, breached {f['breached']}")  # fmt: skip
    print(f"  {'process':<20} {'RSS 1 min MB':>13} {'RSS end MB':>11} {'growth MB':>10} {'CPU s':>8} {'ms/frame':>9}")
    for name, p in f["processes"].items():
        print(
            f"  {name:<20} {_num(p['rss_first_minute_mb']):>13} {_num(p['rss_end_mb']):>11} "
            f"{_num(p['rss_growth_mb']):>10} {_num(p['cpu_s']):>8} {_num(p['cpu_per_frame_ms']):>9}"
        )
    bag, rates = f["bag"], f["bag_bytes_per_s"]
    print(f"  run.mcap: {bag.get('bytes', 0) / 1e6:.1f} MB, readable {bag.get('readable')}, "
          f"{bag.get('messages')} messages; growing {_num(rates['first_third'])}, "
          f"at the end {_num(rates['last_third'])} bytes/s")  # fmt: skip
    for goal, met in f["goals"].items():
        print(f"  goal: {goal}: {'met' if met else 'NOT met'}")


def _num(v: float | None) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:g}"


TITLE = "## A long day in the arena: the 30-minute soak"


def render_soak(f: dict) -> list[str]:
    """RESULTS.md's soak section from ``scripts/bench soak``'s figures (bench/results.json)."""
    met = lambda ok: "yes" if ok else "**no**"  # noqa: E731
    bag, rates = f["bag"], f["bag_bytes_per_s"]
    lines = [
        TITLE,
        "",
        f"`scripts/bench soak --minutes {f['minutes']:g}` ({f.get('date', 'date not recorded')}): 5 dogs v 5 sheep, "
        "approach 1 robust (dogs 0.8, sheep 0.2 m/s), the whole graph (12 processes) at 20 Hz of wall time, the "
        f"herd's goal moved every {f['goal_every_s']:g} s (`world.goal_moves`: out of the zone, and into it "
        f"again) so that the dogs keep working. {f['frames']} frames, {f['fault_events']} fault events, "
        f"breached: {f['breached']}.",
        "",
        "| goal (issue 36) | measured | met |",
        "|---|---|---|",
        f"| no missed command | {f['missed_commands']} missed | {met(f['missed_commands'] == 0)} |",
        f"| RSS growth <= {GROWTH_GOAL_MB:g} MB per process after the first minute | at most "
        f"{_num(f['max_rss_growth_mb'])} MB | {met(f['goals'][next(k for k in f['goals'] if k.startswith('RSS'))])} |",
        f"| bag size linear in time | {_num(rates['first_third'])} bytes/s in the first third, "
        f"{_num(rates['last_third'])} in the last | {met(rates['linear'])} |",
        f"| the bag opens in the standard reader | {bag.get('bytes', 0) / 1e6:.1f} MB, "
        f"{bag.get('messages')} messages read by `mcap.reader` | {met(bag.get('readable'))} |",
        "",
        "| process | RSS after 1 min (MB) | RSS at the end (MB) | growth (MB) | CPU (s) | CPU a frame (ms) |",
        "|---|---|---|---|---|---|",
    ]
    for name, p in f["processes"].items():
        lines.append(
            f"| {name} | {_num(p['rss_first_minute_mb'])} | {_num(p['rss_end_mb'])} | {_num(p['rss_growth_mb'])} | "
            f"{_num(p['cpu_s'])} | {_num(p['cpu_per_frame_ms'])} |"
        )
    lines += [
        "",
        "Before this was measured, the monitor kept every frame and every status in Python lists and the MCAP "
        "writer kept a message index per channel for every chunk until the end: together about 3.7 MB a minute "
        "at 5 v 5 (a 2-minute soak: the monitor +3.2 MB after its first minute; the chunk indexes alone "
        "0.45 MB a minute). The monitor now keeps its run on disk as it comes (`herding_sim/runlog.py`) and "
        "run.mcap carries no message indexes (optional in MCAP: readers go by the chunk indexes). The bag's "
        "bytes follow what zstd makes of the messages, which come at a fixed rate: a herd at work compresses "
        "less well than one at rest.",
        "",
    ]
    return lines
