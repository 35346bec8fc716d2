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
ARENA = {"pose_noise": 0.002, "latency": 0.05, "sheep_lag": 0.2}
# the worlds (Ranges keys), and what the controllers may know in each (the oracle only where the
# world's gains are not the scenario's)
WORLDS: dict[str, tuple[str, dict[str, Any], tuple[str, ...]]] = {
    "exact": ("the model itself", {}, ("fixed", "online")),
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
    from herding_research.results import predict_ranges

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


def realism_data(work: Path, jobs: int, runs: int, rows: list[str] | None = None, measure: bool = True) -> dict:
    """Every cell of the section (those of ``rows``, default all, are swept first where
    ``measure``; the others are read as far as they have been measured)."""
    from herding_research.sweep import sweep

    out: dict[str, Any] = {"seed": SEED, "runs": runs, "rows": []}
    for row in ROWS:
        n_runs = max(1, round(runs * row[8]))
        cells = {}
        for world, (_label, _keys, herds) in WORLDS.items():
            for herd in herds:
                folder = cell_path(work, row, world, herd)
                if measure and (rows is None or row[0] in rows):
                    sweep(row_ranges(row, world, herd), [row[1]], n_runs, SEED, folder, jobs, progress=False)
                cell = read_cell(folder, n_runs)
                if cell is not None:
                    cells[f"{world}/{herd}"] = cell
        out["rows"].append({"id": row[0], "label": row[7], "controller": row[1], "runs": n_runs, "cells": cells})
    return out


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
            out.append(
                (
                    f"{r['id']}, exact world, learning on against off",
                    "the same breaches, +-1 start",
                    f"{differ} starts differ of {min(a['runs'], b['runs'])}",
                )
            )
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
    lines += [prose("realism/2"), "", "| figure | goal | measured |", "| --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in goals(d)]
    return [*lines, ""]
