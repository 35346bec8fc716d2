"""What a run leaves in its folder: summary.json, trajectory.csv and the plots (PNG)."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import numpy as np

from herding_core.barrier import clearance
from herding_core.summary import breaches

DOG_COLOR = "tab:blue"
SHEEP_COLOR = "tab:red"
ZONE_COLOR = "tab:green"
GOAL_COLOR = "darkred"
BREACH_COLOR = "black"


def _json_safe(value):
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def write_atomic(path: Path, text: str) -> None:
    """Replace ``path`` with ``text`` whole: a reader (the launcher polls progress, hold and
    recorded while the nodes rewrite them) sees the old file or the new one, never an empty or
    half-written one (Path.write_text truncates first)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_summary(path: Path, summary: dict) -> None:
    """Write summary.json atomically (a reader never sees half a file)."""
    write_atomic(path, json.dumps(_json_safe(summary), indent=2, sort_keys=False) + "\n")


class TrajectoryCsv:
    """trajectory.csv: ``t,body,x,y,yaw``, one row per body per frame, written as frames come (the
    monitor flushes it per frame, so that a run that ends abruptly keeps every frame seen). A body
    without a pose in a frame (stale, or NaN: the mocap lost it, world.dropout) has no row there."""

    HEADER = ("t", "body", "x", "y", "yaw")

    def __init__(self, path: Path) -> None:
        self.fh = path.open("w", newline="")
        self.w = csv.writer(self.fh)
        self.w.writerow(self.HEADER)

    def frame(self, t: float, names, x, yaw, absent=()) -> None:
        """One frame: ``x`` (N, 2) and ``yaw`` (N,) of the bodies ``names``, but those ``absent``."""
        for j, name in enumerate(names):
            if name in absent:
                continue
            px, py = x[j]
            if math.isfinite(px) and math.isfinite(py):
                self.w.writerow([f"{t:.4f}", name, f"{px:.6f}", f"{py:.6f}", f"{yaw[j]:.6f}"])

    def flush(self) -> None:
        self.fh.flush()

    def close(self) -> None:
        self.fh.close()


def write_trajectory(path: Path, t, names, positions, yaws) -> None:
    """trajectory.csv (``TrajectoryCsv``) of a whole run: ``positions`` (K, N, 2), ``yaws`` (K, N) for
    the N bodies in ``names``."""
    out = TrajectoryCsv(path)
    try:
        for k, tk in enumerate(t):
            out.frame(tk, names, positions[k], yaws[k])
    finally:
        out.close()


def write_herd(path: Path, t, value, std) -> None:
    """herd.csv (estimation.herd: online): the herd as the dogs learnt it, ``t`` then each of
    learn.NAMES and its standard deviation, one row per frame acted on (after the frame).
    ``value``, ``std``: (K, 6)."""
    from herding_core.learn import NAMES

    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", *(c for n in NAMES for c in (n, f"{n}_std"))])
        for tk, v, sd in zip(t, value, std, strict=True):
            w.writerow([f"{tk:.4f}", *(f"{c:.9g}" for pair in zip(v, sd, strict=True) for c in pair)])


def herd_truth(scenario) -> dict[str, float]:
    """What the learnt parameters are in the simulated world (the world's herd, or the scenario's
    gains where the world is the model): the truth the herd panel draws."""
    g = scenario.world.gains or scenario.gains
    goal = scenario.world.goal if scenario.world.goal is not None else scenario.goal
    return {"k_S": g.k_S, "R_S": g.R_S, "k_G": g.k_G, "x_G": goal[0], "y_G": goal[1], "k_D": g.k_D}


HERD_LABELS = {
    "k_S": "$k_S$",
    "R_S": "$R_S$ (m)",
    "k_G": "$k_G$",
    "x_G": "goal x (m)",
    "y_G": "goal y (m)",
    "k_D": "$k_D$",
}


def plot_herd(outdir: Path, scenario, t, value, std, truth: dict[str, float] | None = None) -> Path:
    """herd.png: each learnt parameter against time, with its +-2 std band, the prior (the
    scenario's gains, dotted) and, where the simulator knows it (``truth``), the truth (dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from herding_core.learn import NAMES

    t, value, std = np.asarray(t, float), np.asarray(value, float), np.asarray(std, float)
    g = scenario.gains
    prior = {"k_S": g.k_S, "R_S": g.R_S, "k_G": g.k_G, "x_G": scenario.goal[0], "y_G": scenario.goal[1], "k_D": g.k_D}
    fig, axes = plt.subplots(3, 2, figsize=(9, 7), dpi=120, sharex=True)
    for j, (ax, name) in enumerate(zip(axes.ravel(), NAMES, strict=True)):
        ax.plot(t, value[:, j], color=DOG_COLOR, lw=1.4, label="learnt")
        ax.fill_between(t, value[:, j] - 2 * std[:, j], value[:, j] + 2 * std[:, j], color=DOG_COLOR, alpha=0.2, lw=0)
        ax.axhline(prior[name], color="gray", ls=":", lw=1.2, label="prior (the scenario's)")
        if truth is not None:
            ax.axhline(truth[name], color=SHEEP_COLOR, ls="--", lw=1.2, label="the world's herd")
        ax.set_ylabel(HERD_LABELS[name])
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.suptitle(f"{scenario.name}: the herd's eq. (1) as the dogs learnt it (band: +-2 std)", fontsize=10)
    fig.tight_layout()
    p = outdir / "herd.png"
    fig.savefig(p, bbox_inches="tight")
    plt.close(fig)
    return p


# Commanded speeds are drawn up to this (m/s); the summary keeps the real peak.
SPEED_PLOT_CAP = 1e100


def plot_run(outdir: Path, scenario, t, x_S, x_D, h, speeds, title_extra: str = "") -> list[Path]:
    """The figures of a run: trajectories with zones and goal, h(t), each sheep's clearance, each
    dog's speed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    t = np.asarray(t)
    x_S, x_D, h = np.asarray(x_S), np.asarray(x_D), np.asarray(h)
    out = []

    fig, ax = plt.subplots(figsize=(8, 6), dpi=120)
    for z, (c, R) in enumerate(zip(scenario.zone_centers, scenario.zone_radii, strict=True)):
        ax.add_patch(Circle(c, R, color=ZONE_COLOR, alpha=0.35, lw=0, label="protected zone" if z == 0 else None))
        ax.add_patch(
            Circle(c, R + scenario.r, fill=False, ls="--", color=ZONE_COLOR, lw=1, label="buffer r" if z == 0 else None)
        )
    ax.plot(*scenario.goal, marker="*", ms=16, color=GOAL_COLOR, ls="none", label="sheep goal")
    _draw_paths(ax, scenario, x_S, x_D, lw=1.4, ms=7, names=True)
    ax.plot([], [], color=SHEEP_COLOR, label="sheep"), ax.plot([], [], color=DOG_COLOR, label="dogs")
    ax.plot([], [], marker="o", mfc="white", mec="gray", ls="none", label="start")
    ax.plot([], [], marker="o", color="gray", ls="none", label="end")
    entries = breaches(scenario, t, x_S)
    _mark_breaches(ax, [b["x_in"] for b in entries], ms=10, legend=True)  # where each was first seen inside
    for b in entries:
        ax.annotate(
            f"{b['t_in']:.1f} s", b["x_in"], textcoords="offset points", xytext=(6, -11), fontsize=8, color=BREACH_COLOR
        )
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, framealpha=0.8)
    ax.set_title(
        f"{scenario.name}: {scenario.controller}, {len(scenario.dogs)} dogs v {len(scenario.sheep)} sheep{title_extra}",
        fontsize=10,
    )
    p = outdir / "trajectories.png"
    fig.savefig(p, bbox_inches="tight")
    plt.close(fig)
    out.append(p)

    fig, ax = plt.subplots(figsize=(8, 4), dpi=120)
    Z = h.shape[2] if h.ndim == 3 else 1
    for i, b in enumerate(scenario.sheep):
        for z in range(Z):
            ax.plot(t[: h.shape[0]], h[:, i, z], lw=1.3, label=f"{b.name} / zone {z}")
    out.append(
        _finish_over_time(
            fig,
            ax,
            outdir / "h.png",
            "h (m$^2$), eq. (3)",
            "barrier h(t) per sheep and zone (h < 0: inside the buffer)",
        )
    )

    fig, ax = plt.subplots(figsize=(8, 4), dpi=120)
    with np.errstate(invalid="ignore"):
        clear = np.array([clearance(x, scenario.zones).min(axis=1) for x in x_S])  # (K, m), Problem 1's measure
    for i, b in enumerate(scenario.sheep):
        ax.plot(t[: clear.shape[0]], clear[:, i], lw=1.3, label=b.name)
    sheep = [b.name for b in scenario.sheep]
    at = [(b["t_in"], clear[int(np.searchsorted(t, b["t_in"])), sheep.index(b["sheep"])]) for b in entries]
    _mark_breaches(ax, at, ms=9, legend=True)
    title = "each sheep's distance to the nearest zone's edge (< 0: inside, a breach)"
    out.append(_finish_over_time(fig, ax, outdir / "clearance.png", "clearance (m)", title))

    speeds = np.asarray(speeds, float)
    if speeds.size:
        fig, ax = plt.subplots(figsize=(8, 3.5), dpi=120)
        if np.nanmax(speeds) > SPEED_PLOT_CAP:  # a runaway run: matplotlib's symlog overflows near 1e300
            ax.set_title(f"commanded speeds above {SPEED_PLOT_CAP:.0e} m/s drawn at it", fontsize=9)
            speeds = np.minimum(speeds, SPEED_PLOT_CAP)
        for k, d in enumerate(scenario.dogs):
            ax.plot(t[1 : speeds.shape[0] + 1], speeds[:, k], lw=1.2, label=d.name)
        if scenario.max_speed:
            ax.axhline(scenario.max_speed, color="k", ls="--", lw=1, label="max_speed")
        if (
            speeds.max() > 0
            and speeds.max() / max(np.median(speeds[speeds > 0]) if (speeds > 0).any() else 1, 1e-9) > 100
        ):
            ax.set_yscale("symlog", linthresh=0.1)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("commanded speed (m/s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3)
        p = outdir / "dog_speed.png"
        fig.savefig(p, bbox_inches="tight")
        plt.close(fig)
        out.append(p)
    return out


def _mark_breaches(ax, points, ms: float, legend: bool = False) -> None:
    """An X at each point (where a breaching sheep was first seen inside a zone, in the plot's
    coordinates); ``legend``: and its entry in the legend, when there is any."""
    for p in points:
        ax.plot(*p, marker="X", ms=ms, color=BREACH_COLOR, mec="white", mew=0.7, ls="none", zorder=5)
    if legend and len(points):
        _breach_legend(ax)


def _breach_legend(ax) -> None:
    ax.plot([], [], marker="X", color=BREACH_COLOR, ls="none", label="first seen in a zone")


def _draw_paths(ax, scenario, x_S, x_D, lw: float, ms: float, names: bool = False) -> None:
    """Every body's path (K, N, 2 per kind) from its start (open circle) to its end (filled);
    ``names``: each labelled at its end."""
    for xs, color, bodies in ((x_S, SHEEP_COLOR, scenario.sheep), (x_D, DOG_COLOR, scenario.dogs)):
        for j, body in enumerate(bodies):
            ax.plot(xs[:, j, 0], xs[:, j, 1], color=color, lw=lw, alpha=0.85)
            ax.plot(*xs[0, j], marker="o", mfc="white", mec=color, ms=ms, ls="none")
            ax.plot(*xs[-1, j], marker="o", color=color, ms=ms, ls="none")
            if names:
                ax.annotate(body.name, xs[-1, j], textcoords="offset points", xytext=(5, 4), fontsize=8, color=color)


def _finish_over_time(fig, ax, path: Path, ylabel: str, title: str) -> Path:
    """The rest of a plot over time whose sign matters (h, clearance): the zero line, labels,
    legend; saved to ``path`` and closed."""
    import matplotlib.pyplot as plt

    ax.axhline(0.0, color="k", lw=1)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def _draw_world(ax, scenario) -> None:
    from matplotlib.patches import Circle

    for c, R in zip(scenario.zone_centers, scenario.zone_radii, strict=True):
        ax.add_patch(Circle(c, R, color=ZONE_COLOR, alpha=0.35, lw=0))
        ax.add_patch(Circle(c, R + scenario.r, fill=False, ls="--", color=ZONE_COLOR, lw=0.8))
    ax.plot(*scenario.goal, marker="*", ms=12, color=GOAL_COLOR, ls="none")
    ax.set_aspect("equal")
    ax.grid(alpha=0.25)


def _limits(x_S, x_D, scenario):
    pts = np.vstack(
        [
            np.asarray(x_S).reshape(-1, 2),
            np.asarray(x_D).reshape(-1, 2),
            np.asarray(scenario.zone_centers) + 0 * np.c_[scenario.zone_radii, scenario.zone_radii],
            [scenario.goal],
        ]
    )
    pts = pts[np.all(np.isfinite(pts), axis=1) & np.all(np.abs(pts) < 50, axis=1)]
    lo, hi = pts.min(axis=0) - 0.8, pts.max(axis=0) + 0.8
    return lo, hi


def plot_paths(path: Path, scenario, panels: list[tuple[str, object]], title: str = "") -> Path:
    """Runs of one scenario side by side: each panel (its title, an in-process Run) the zones, goal,
    every body's path from start (open) to end (filled) and an X where each sheep first got in."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lo, hi = _limits(np.concatenate([r.x_S for _, r in panels]), np.concatenate([r.x_D for _, r in panels]), scenario)
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.4), dpi=120, squeeze=False)
    for ax, (name, run) in zip(axes[0], panels, strict=True):
        _draw_world(ax, scenario)
        x_S = np.asarray(run.x_S)
        _draw_paths(ax, scenario, x_S, np.asarray(run.x_D), lw=1.2, ms=6)
        _mark_breaches(ax, [b["x_in"] for b in breaches(scenario, run.t, x_S)], ms=9)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("x (m)")
    axes[0][0].set_ylabel("y (m)")
    axes[0][0].plot([], [], color=SHEEP_COLOR, label="sheep")
    axes[0][0].plot([], [], color=DOG_COLOR, label="dogs")
    _breach_legend(axes[0][0])
    axes[0][0].legend(loc="lower left", fontsize=7, framealpha=0.8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_snapshots(outdir: Path, scenario, t, x_S, x_D, theta=None) -> Path:
    """Panels of the run at the scenario's snapshot times, as the paper's figures show them:
    trails so far, bodies now (dogs with their heading for unicycles), and an X where each sheep
    that had got into a zone by then was first seen inside."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(t)
    x_S, x_D = np.asarray(x_S), np.asarray(x_D)
    times = list(scenario.snapshots) or list(np.linspace(0.0, t[-1], 4))
    lo, hi = _limits(x_S, x_D, scenario)
    entries = breaches(scenario, t, x_S)
    fig, axes = plt.subplots(1, len(times), figsize=(3.6 * len(times), 3.4), dpi=110, squeeze=False)
    for ax, ts in zip(axes[0], times, strict=True):
        k = int(np.argmin(np.abs(t - ts)))
        _draw_world(ax, scenario)
        for xs, color in ((x_S, SHEEP_COLOR), (x_D, DOG_COLOR)):
            for j in range(xs.shape[1]):
                ax.plot(xs[: k + 1, j, 0], xs[: k + 1, j, 1], color=color, lw=1.0, alpha=0.6)
                ax.plot(*xs[k, j], marker="o", color=color, ms=6, ls="none")
        _mark_breaches(ax, [b["x_in"] for b in entries if b["t_in"] <= t[k]], ms=8)  # those in by then
        if theta is not None and scenario.kinematics == "unicycle":
            th = np.asarray(theta)[k]
            ax.quiver(x_D[k, :, 0], x_D[k, :, 1], np.cos(th), np.sin(th), color=DOG_COLOR, scale=12, width=0.01)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_title(f"t = {t[k]:.0f} s", fontsize=9)
        ax.tick_params(labelsize=7)
    fig.suptitle(f"{scenario.name}: {scenario.description or scenario.controller}", fontsize=9)
    fig.tight_layout()
    p = outdir / "snapshots.png"
    fig.savefig(p)
    plt.close(fig)
    return p


def animate_run(outdir: Path, scenario, t, x_S, x_D, max_frames: int = 150, fps: int = 15) -> Path:
    """run.gif: the run as an animation (every k-th frame, at most ``max_frames``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    t = np.asarray(t)
    x_S, x_D = np.asarray(x_S), np.asarray(x_D)
    every = max(1, int(np.ceil(len(t) / max_frames)))
    ks = list(range(0, len(t), every))
    lo, hi = _limits(x_S, x_D, scenario)
    fig, ax = plt.subplots(figsize=(6, 4.5), dpi=90)
    _draw_world(ax, scenario)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    sheep = [ax.plot([], [], color=SHEEP_COLOR, lw=1)[0] for _ in range(x_S.shape[1])]
    dogs = [ax.plot([], [], color=DOG_COLOR, lw=1)[0] for _ in range(x_D.shape[1])]
    dots_s = ax.plot([], [], "o", color=SHEEP_COLOR, ms=6)[0]
    dots_d = ax.plot([], [], "o", color=DOG_COLOR, ms=6)[0]
    title = ax.set_title("")

    def update(i):
        k = ks[i]
        for j, line in enumerate(sheep):
            line.set_data(x_S[: k + 1, j, 0], x_S[: k + 1, j, 1])
        for j, line in enumerate(dogs):
            line.set_data(x_D[: k + 1, j, 0], x_D[: k + 1, j, 1])
        dots_s.set_data(x_S[k, :, 0], x_S[k, :, 1])
        dots_d.set_data(x_D[k, :, 0], x_D[k, :, 1])
        title.set_text(f"{scenario.name}: t = {t[k]:.2f} s")
        return [*sheep, *dogs, dots_s, dots_d, title]

    anim = FuncAnimation(fig, update, frames=len(ks), blit=False)
    p = outdir / "run.gif"
    anim.save(p, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return p


def write_run_trajectory(run, path: Path) -> None:
    """An in-process run's trajectory.csv: the rows the monitor writes for a graph run."""
    s = run.scenario
    names = [b.name for b in s.sheep] + [b.name for b in s.dogs]
    # the poses as the mocap published them (world.pose_noise), as a graph run's monitor records them
    positions = run.x_seen or [np.vstack([xs, xd]) for xs, xd in zip(run.x_S, run.x_D, strict=True)]
    write_trajectory(path, run.t, names, positions, run.yaw)


def write_run(run, outdir: str | Path, animate: bool = False, plots: bool = True) -> dict:
    """Write every output of an in-process run into ``outdir`` (the figures only with ``plots``);
    returns the summary."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    s = run.scenario
    write_run_trajectory(run, outdir / "trajectory.csv")
    summary = run.summary()
    figures = []
    learnt = ["herd.csv"] if run.herd else []
    if run.herd:
        write_herd(outdir / "herd.csv", *zip(*run.herd, strict=True))
    if plots:
        title = "  (BREACHED)" if summary["breached"] else ""
        figures = plot_run(outdir, s, run.t, run.x_S, run.x_D, run.h, run.speed_asked, title)
        figures.append(plot_snapshots(outdir, s, run.t, run.x_S, run.x_D, run.theta))
        if animate:
            figures.append(animate_run(outdir, s, run.t, run.x_S, run.x_D))
        if run.herd:
            figures.append(plot_herd(outdir, s, *zip(*run.herd, strict=True), herd_truth(s)))
    summary["outputs"] = ["summary.json", "trajectory.csv", *learnt] + [p.name for p in figures]
    write_summary(outdir / "summary.json", summary)
    return summary
