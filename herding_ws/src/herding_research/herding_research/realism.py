"""The realism section of docs/RESULTS.md (`scripts/results --section realism`): the controllers in
worlds that are not their model (scenario key ``world``) knowing the herd three ways (the scenario's
gains, learnt online, the world's own), on the same seeded starts in every column (issue 35).

Every cell is a `herd sweep` folder under WORK/realism/, resumed where it stopped: the section can be
measured across sittings, a row or a world at a time, and is rendered from what has been measured.
"""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path
from typing import Any

from herding_research.executor import Executor
from herding_research.prose import prose

TITLE = "## A world that is not the model"
SEED = 1000  # held out: none of the other sections' sweeps starts here

# id, controller, dogs, sheep, dogs' and sheep's top speed, robust mode's layer, label, share of the runs
ROWS: list[tuple[str, str, int, int, float, float, str, str, float]] = [
    ("R1", "one_to_one", 3, 3, 0.8, 0.2, "robust", "3 v 3 approach 1, robust, 0.8 / 0.2 m/s", 1.0),
    ("R2", "one_to_one", 3, 3, 0.8, 0.4, "predictive", "3 v 3 approach 1, predictive, 0.8 / 0.4 m/s", 1 / 3),
    ("R3", "centralized", 2, 4, 0.8, 0.2, "turned", "2 v 4 centralized, turned, 0.8 / 0.2 m/s", 1.0),
]
MISMATCH = (("k_S", 2.0), ("k_G", 2.0), ("k_D", 0.3))
# a herd a millionth off the model (the gains fixed), and a model a millionth off the herd (the
# controller given the nudged herd's gains, against the gains fixed): how many starts a row's outcome
# flips on a change no estimate can avoid (the floor under "learning on against off: the same breaches")
NUDGE = (("k_S", 1 + 1e-6), ("k_D", 1 - 1e-6))
ARENA = {"pose_noise": 0.002, "latency": 0.05, "sheep_lag": 0.2}
# the worlds (Ranges keys), and what the controllers may know in each (the oracle only where the
# world's gains are not the scenario's)
WORLDS: dict[str, tuple[str, dict[str, Any], tuple[str, ...]]] = {
    "exact": ("the model itself", {}, ("fixed", "online")),
    "nudged": ("the model, k_S x (1 + 1e-6), k_D x (1 - 1e-6)", {"world_scale": NUDGE}, ("fixed", "oracle")),
    "herd": ("k_S x 2, k_G x 2, k_D x 0.3", {"world_scale": MISMATCH}, ("fixed", "online", "oracle")),
    "drawn": (
        "each gain x [1/3, 3], drawn per start",
        {"world_scale_range": (1 / 3, 3.0)},
        ("fixed", "online", "oracle"),
    ),
    "arena": ("2 mm noise, 50 ms latency, 0.2 s sheep lag", ARENA, ("fixed", "online")),
    "all": (
        "all of it: that herd, noise, latency, lag",
        {"world_scale": MISMATCH, **ARENA},
        ("fixed", "online", "oracle"),
    ),
}
KNOWN = {"fixed": "the scenario's gains", "online": "learnt online", "oracle": "the world's gains"}


def row_ranges(row: tuple, world: str, herd: str):
    from herding_research.modes import predict_ranges

    _id, _controller, n, m, v_D, v_S, mode, *_ = row
    return replace(predict_ranges(n, m, v_D, v_S, mode), herd=herd, **WORLDS[world][1])


def cell_path(work: Path, row: tuple, world: str, herd: str) -> Path:
    return work / "realism" / row[0] / f"{world}_{herd}"


def read_cell(folder: Path, runs: int) -> dict | None:
    """A cell's figures from its runs.csv (the first ``runs`` seeds); None before any run."""
    path = folder / "runs.csv"
    if not path.exists():
        return None
    with path.open(newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if SEED <= int(r["seed"]) < SEED + runs]
    ok = [r for r in rows if r["status"] in ("ok", "completed")]
    breached = sorted(int(r["seed"]) for r in ok if r["breached"] == "True")
    clear = [float(r["min_zone_clearance"]) for r in ok if r["min_zone_clearance"] not in ("", "nan")]
    return {
        "runs": len(ok),
        "failed": len(rows) - len(ok),
        "breached": len(breached),
        "breached_seeds": breached,
        "worst": min(clear) if clear else None,
    }


def realism_data(
    work: Path,
    ex: Executor | None,
    runs: int,
    rows: list[str] | None = None,
    measure: bool = True,
    worlds: list[str] | None = None,
    recorded: dict | None = None,
    known: list[str] | None = None,
) -> dict:
    """Every cell of the section. Those of ``rows``, ``worlds`` and ``known`` (what the controllers
    know: fixed, online, oracle; default all) are swept first where ``measure``; every other cell
    is read from its folder as far as it has been measured there, or else kept as ``recorded``
    (the section as results.json holds it), so that measuring a row or a world on a machine
    without the other cells' folders loses none of them."""
    from herding_research.sweep import sweep

    unknown = sorted(set(worlds or ()) - set(WORLDS))
    if unknown:
        raise ValueError(f"realism: unknown worlds {', '.join(unknown)} (known: {', '.join(WORLDS)})")
    unknown = sorted(set(known or ()) - set(KNOWN))
    if unknown:
        raise ValueError(f"realism: unknown herd knowledge {', '.join(unknown)} (known: {', '.join(KNOWN)})")
    before = {r["id"]: r for r in (recorded or {}).get("rows", [])}
    out: dict[str, Any] = {"seed": SEED, "runs": runs, "rows": []}
    for row in ROWS:
        n_runs = max(1, round(runs * row[8]))
        kept = before.get(row[0], {}).get("cells", {}) if before.get(row[0], {}).get("runs") == n_runs else {}
        cells = {}
        for world, (_label, _keys, herds) in WORLDS.items():
            for herd in herds:
                folder = cell_path(work, row, world, herd)
                swept = (
                    measure
                    and ex is not None
                    and (rows is None or row[0] in rows)
                    and (worlds is None or world in worlds)
                    and (known is None or herd in known)
                )
                if swept:
                    sweep(
                        row_ranges(row, world, herd),
                        [row[1]],
                        n_runs,
                        SEED,
                        folder,
                        ex,
                        retry_failed=True,
                    )
                cell = read_cell(folder, n_runs) or kept.get(f"{world}/{herd}")
                if cell is not None and herd == "online":
                    # what the learning ran with: measured now, this tree's defaults; else as recorded
                    was = kept.get(f"{world}/{herd}", {}).get("estimation")
                    e = estimator_settings() if swept else was
                    cell = cell if e is None else {**cell, "estimation": e}
                if cell is not None:
                    cells[f"{world}/{herd}"] = cell
        out["rows"].append({"id": row[0], "label": row[7], "controller": row[1], "runs": n_runs, "cells": cells})
    return out


def estimator_settings() -> dict[str, Any]:
    """The learning's settings a cell learnt online is measured with: the scenario key estimation's
    defaults (``herd sweep --herd online`` sets only ``herd``)."""
    from dataclasses import asdict

    from herding_core.learn import EstimationSettings

    return {k: v for k, v in asdict(EstimationSettings()).items() if k != "herd"}


def settings_text(d: dict) -> str:
    """The estimator's settings of the cells learnt online, as a sentence's end; the cells that were
    measured with other settings, or before the settings were recorded, are named."""
    groups: dict[str, list[str]] = {}
    for r in d["rows"]:
        for key, c in r["cells"].items():
            if key.endswith("/online"):
                e = c.get("estimation")
                text = (
                    ", ".join(f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}" for k, v in e.items()) if e else None
                )
                groups.setdefault(text or "not recorded", []).append(f"{r['id']} {key.split('/')[0]}")
    if len(groups) <= 1:
        return next(iter(groups), "none measured")
    return "; ".join(f"{text} ({', '.join(cells)})" for text, cells in groups.items())


def _cell_text(c: dict | None, of: int) -> str:
    if c is None:
        return "not measured"
    more = "" if c["runs"] >= of else f" (of {c['runs']} so far)"
    return f"{c['breached']} ({100 * c['breached'] / max(c['runs'], 1):.1f} %){more}"


def goals(d: dict) -> list[tuple[str, str, str]]:
    """(figure, goal, measured) of issue 35's goals that this section measures."""
    out = []
    r1 = next((r for r in d["rows"] if r["id"] == "R1"), None)
    if r1 and "herd/online" in r1["cells"]:
        c = r1["cells"]["herd/online"]
        rate = 100 * c["breached"] / max(c["runs"], 1)
        out.append(
            ("R1, k_S x 2, k_G x 2, k_D x 0.3, learnt online", "<= 2 % breached", f"{rate:.1f} % of {c['runs']}")
        )
    worst = None
    for r in d["rows"]:
        for world in WORLDS:
            a, b = (
                r["cells"].get(f"{world}/online"),
                r["cells"].get(f"{world}/oracle" if world not in ("exact", "arena") else f"{world}/fixed"),
            )
            if a and b and a["runs"] and b["runs"]:
                gap = 100 * (a["breached"] / a["runs"] - b["breached"] / b["runs"])
                if worst is None or gap > worst[0]:
                    worst = (gap, f"{r['id']} {world}")
    if worst is not None:
        out.append(
            (
                "learnt online against the oracle (any row, any world)",
                "within 2 points",
                f"{worst[0]:+.1f} points at worst ({worst[1]})",
            )
        )
    for r in d["rows"]:
        a, b = r["cells"].get("exact/online"), r["cells"].get("exact/fixed")
        if a and b:
            differ = len(set(a["breached_seeds"]) ^ set(b["breached_seeds"]))
            measured = f"{differ} starts differ of {min(a['runs'], b['runs'])}"
            # the flips no estimate can avoid: the herd a millionth off the controller's model (the
            # gains fixed), or the controller's model a millionth off the herd (given the nudged gains)
            c, o = r["cells"].get("nudged/fixed"), r["cells"].get("nudged/oracle")
            if c:
                nudged = len(set(c["breached_seeds"]) ^ set(b["breached_seeds"]))
                measured += f"; the herd a millionth off the model: {nudged} differ"
            if c and o:
                model = len(set(c["breached_seeds"]) ^ set(o["breached_seeds"]))
                measured += f"; the controller's gains a millionth off the herd: {model} differ"
            out.append((f"{r['id']}, exact world, learning on against off", "the same breaches, +-1 start", measured))
    return out


def render_realism(d: dict) -> list[str]:
    lines = [TITLE, "", prose("realism/1", d=d), ""]
    for r in d["rows"]:
        lines += [f"**{r['id']}: {r['label']}**, {r['runs']} starts (seeds {d['seed']} on)", ""]
        lines += ["| the world | " + " | ".join(f"{KNOWN[h]}" for h in KNOWN) + " |", "| --- | --- | --- | --- |"]
        for world, (label, _keys, herds) in WORLDS.items():
            cells = [_cell_text(r["cells"].get(f"{world}/{h}"), r["runs"]) if h in herds else "-" for h in KNOWN]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
    lines += [prose("realism/settings", settings=settings_text(d)), ""]
    lines += [prose("realism/2"), "", "| figure | goal | measured |", "| --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in goals(d)]
    return [*lines, ""]


# -- the learnt parameters against the truth (`python -m herding_research.realism errors`) -----------
def _errors_job(job: tuple[int, float | None, float | None, tuple]) -> dict:
    """One start of R1's ranges (3 v 3 approach 1 robust, dogs 0.8 m/s), the world's herd k_S x 2,
    k_G x 2, k_D x 0.3, 1 mm mocap noise, the dogs learning; ``change``: k_D x 0.5 at that time;
    ``estimation``: (key, value) pairs over the scenario key ``estimation``'s defaults."""
    import numpy as np

    from herding_core.engine import simulate
    from herding_core.learn import NAMES
    from herding_core.scenario import parse_scenario
    from herding_core.starts import Ranges, random_scenario

    seed, sheep_max_speed, change, estimation = job
    ranges = Ranges(
        max_speed=0.8, sheep_max_speed=sheep_max_speed, mode="robust", world_scale=MISMATCH, pose_noise=0.001
    )
    data = random_scenario(replace(ranges, herd="online"), "one_to_one", seed)
    data["estimation"] = {"herd": "online", "pose_noise": 0.001, **dict(estimation)}
    if change is not None:
        data["world"]["change"] = {"t": change, "scale": {"k_D": 0.5}}
    s = parse_scenario(data)
    run = simulate(s)
    truth = s.world_sheep_model().gains
    t = np.array([h[0] for h in run.herd])
    v = np.array([h[1] for h in run.herd])
    sd = np.array([h[2] for h in run.herd])  # the estimator's own std: what the frames so far tell
    j = {n: NAMES.index(n) for n in NAMES}

    def rel(k: int, name: str, want: float) -> float:
        return float(abs(v[k, j[name]] / want - 1.0))

    def rel_ratio(k: int, name: str, want: float) -> float:  # a gain over k_G: what headings identify
        return float(abs((v[k, j[name]] / v[k, j["k_G"]]) / want - 1.0))

    k3 = int(np.searchsorted(t, 3.0 - 1e-9))
    # the first time a dog has been within 0.5 m of a sheep for 1 s on end
    near = np.array(
        [
            np.min(np.hypot(*(xs[:, None] - xd[None]).transpose(2, 0, 1))) < 0.5
            for xs, xd in zip(run.x_S, run.x_D, strict=False)
        ]
    )
    run_len, kD = 0, None
    for k, n in enumerate(near[: len(t)]):
        run_len = run_len + 1 if n else 0
        if run_len * s.dt >= 1.0 - 1e-9:
            kD = k
            break
    out = {
        "seed": seed,
        "k_S_3s": rel(k3, "k_S", truth.k_S),
        "k_G_3s": rel(k3, "k_G", truth.k_G),
        # the estimate's std at 3 s over the truth: under 2.5 %, a 5 % error is a 2-std one
        "k_S_std_3s": float(sd[k3, j["k_S"]] / truth.k_S),
        "k_G_std_3s": float(sd[k3, j["k_G"]] / truth.k_G),
        "k_S/k_G_3s": rel_ratio(k3, "k_S", truth.k_S / truth.k_G),
        "goal_3s_m": float(np.hypot(v[k3, j["x_G"]] - s.goal[0], v[k3, j["y_G"]] - s.goal[1])),
        "k_D_near": None if kD is None else rel(kD, "k_D", truth.k_D),
        "k_D/k_G_near": None if kD is None else rel_ratio(kD, "k_D", truth.k_D / truth.k_G),
    }
    if change is not None:
        after = s.world_sheep_model(changed=True).gains
        k8 = int(np.searchsorted(t, change + 3.0 - 1e-9))
        out["k_D/k_G_3s_after_change"] = rel_ratio(k8, "k_D", after.k_D / after.k_G)
        out["k_D_3s_after_change"] = rel(k8, "k_D", after.k_D)
    return out


def parameter_errors(
    ex: Executor,
    runs: int = 100,
    sheep_max_speed: float | None = 0.2,
    change: float | None = None,
    estimation: dict[str, Any] | None = None,
) -> dict:
    """The learnt parameters against the world's at 3 s (k_S, k_G, and k_S / k_G: at the cap only the
    ratios are seen), k_D once a dog has been within 0.5 m of a sheep for 1 s, and with ``change`` the
    time k_D / k_G takes to come within 5 % of its value after k_D x 0.5 at that time."""
    import numpy as np

    def failed(job: tuple, error: BaseException) -> dict:
        raise RuntimeError(f"parameter errors: seed {job[0]}: {type(error).__name__}: {error}") from error

    pairs = tuple(sorted((estimation or {}).items()))

    rows = sorted(
        ex.map(_errors_job, [(SEED + i, sheep_max_speed, change, pairs) for i in range(runs)], failed),
        key=lambda r: r["seed"],
    )
    out: dict[str, Any] = {
        "runs": runs,
        "sheep_max_speed": sheep_max_speed,
        "change": change,
        "estimation": dict(pairs),
    }
    for key in rows[0]:
        if key == "seed":
            continue
        vals = [r[key] for r in rows if r[key] is not None]
        out[key] = {
            "measured": len(vals),
            "within_5pct": (
                float(np.mean([x <= 0.05 for x in vals])) if vals and key != "goal_3s_m" and "std" not in key else None
            ),
            # of the std's: the share of runs whose estimate could claim 5 % at 2 std
            "under_2.5pct": float(np.mean([x <= 0.025 for x in vals])) if vals and "std" in key else None,
            "median": float(np.median(vals)) if vals else None,
            "p95": float(np.quantile(vals, 0.95)) if vals else None,
        }
    return out


if __name__ == "__main__":
    import argparse
    import json

    p = argparse.ArgumentParser(description="the learnt herd against the world's (issue 35's parameter goals)")
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--jobs", type=int, default=2, help="runs at once (a local Dask cluster); 1: in this process")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler to run on instead")
    p.add_argument("--uncapped", action="store_true", help="sheep without a top speed (every gain observable)")
    p.add_argument("--change", type=float, help="k_D x 0.5 at this time (s)")
    p.add_argument(
        "--estimation",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a key of the scenario's estimation section, over its default (forget=100); repeatable",
    )
    a = p.parse_args()
    settings: dict[str, Any] = {}
    for item in a.estimation:
        key, sep, value = item.partition("=")
        if not sep:
            p.error(f"--estimation {item!r}: give KEY=VALUE")
        try:
            settings[key] = float(value)
        except ValueError:
            settings[key] = value
    from herding_research.executor import open_executor

    with open_executor(a.jobs, a.scheduler) as ex:
        print(json.dumps(parameter_errors(ex, a.runs, None if a.uncapped else 0.2, a.change, settings), indent=1))
