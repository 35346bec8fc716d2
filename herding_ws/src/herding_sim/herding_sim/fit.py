"""`herd fit RUN`: eq. (1)'s parameters fitted to a recording of the herd (learn.fit_herd).

A recording is a run folder (its trajectory.csv, which the monitor writes in simulation and in
an arena alike), a trajectory.csv, or a run.mcap (its pose topics, ``<prefix>/<body>/pose``, or
the whole frames of ``/herding/mocap_frames``). The scenario names the bodies, and its gains,
goal and sheep top speed centre the fit's (wide) prior.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from herding_core.learn import NAMES, HerdFit

Frame = tuple[float, dict[str, tuple[float, float]]]  # t, body -> (x, y)


class FitError(ValueError):
    """A recording that cannot be fitted, named."""


def recording_scenario(run: Path) -> Path | None:
    """The scenario a run folder was made from: its scenario.yaml (the overlay a graph run reads),
    else summary.json's ``source``; None when the folder says neither."""
    folder = run if run.is_dir() else run.parent
    if (folder / "scenario.yaml").is_file():
        return folder / "scenario.yaml"
    summary = folder / "summary.json"
    if summary.is_file():
        try:
            source = json.loads(summary.read_text()).get("source")
        except (OSError, ValueError):
            return None
        if source and Path(source).is_file():
            return Path(source)
    return None


def read_trajectory(path: Path) -> list[Frame]:
    """The frames of a trajectory.csv (``t,body,x,y,yaw``), in time order."""
    frames: dict[float, dict[str, tuple[float, float]]] = {}
    try:
        with path.open(newline="") as fh:
            rows = csv.DictReader(fh)
            if rows.fieldnames is None or not {"t", "body", "x", "y"} <= set(rows.fieldnames):
                raise FitError(f"{path}: not a trajectory.csv (its header is t,body,x,y,yaw)")
            for n, row in enumerate(rows, start=2):
                try:
                    t, x, y = float(row["t"]), float(row["x"]), float(row["y"])
                except (TypeError, ValueError):
                    raise FitError(f"{path}: line {n}: not numbers: {row}") from None
                if math.isfinite(x) and math.isfinite(y):
                    frames.setdefault(t, {})[row["body"]] = (x, y)
    except OSError as e:
        raise FitError(f"{path}: {e}") from None
    return sorted(frames.items())


def read_bag(path: Path, bodies: list[str]) -> list[Frame]:
    """The frames of a run.mcap: every geometry_msgs/PoseStamped on a topic ``.../<body>/pose``
    of the scenario's bodies (the mocap's), grouped by header stamp; or, where the bag has none,
    the whole frames of herding_msgs/NamedPoseArray."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    per_body: dict[int, dict[str, tuple[float, float]]] = {}
    whole: dict[int, dict[str, tuple[float, float]]] = {}
    wanted = set(bodies)
    try:
        with path.open("rb") as fh:
            for schema, ch, _m, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
                parts = ch.topic.strip("/").split("/")
                if schema.name == "geometry_msgs/msg/PoseStamped" and parts[-1] == "pose" and len(parts) >= 2:
                    if parts[-2] in wanted:
                        p = msg.pose.position
                        per_body.setdefault(_stamp(msg), {})[parts[-2]] = (p.x, p.y)
                elif schema.name == "herding_msgs/msg/NamedPoseArray":
                    for named in msg.poses:
                        if named.name in wanted:
                            p = named.pose.position
                            whole.setdefault(_stamp(msg), {})[named.name] = (p.x, p.y)
    except (OSError, McapError, ValueError) as e:
        raise FitError(f"{path}: not a readable MCAP bag ({e})") from None
    chosen = per_body or whole
    return [(key * 1e-9, poses) for key, poses in sorted(chosen.items())]


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def frames_of(
    recording: list[Frame], sheep: list[str], dogs: list[str]
) -> Iterator[tuple[float, np.ndarray, np.ndarray, np.ndarray]]:
    """(t, x_S, x_D, seen) per frame, from the first frame with every body: a body missing from a
    frame keeps its last position (a sheep's is then not evidence: ``seen`` False)."""
    last: dict[str, tuple[float, float]] = {}
    for t, poses in recording:
        last.update(poses)
        if not all(b in last for b in sheep + dogs):
            continue  # before every body has been seen once
        x_S = np.array([last[b] for b in sheep], float)
        x_D = np.array([last[b] for b in dogs], float)
        yield t, x_S, x_D, np.array([b in poses for b in sheep])


def describe(fit: HerdFit, prior: dict[str, float]) -> list[str]:
    """The fit as lines of a report: each parameter, its 95 % interval, or why there is none."""
    lo, hi = fit.interval()
    out = [f"{fit.frames} frames, {fit.windows} windows fitted, {fit.left_out} sheep-windows left out"]
    if fit.spread > 1.5:
        out.append(
            f"  the residuals are {fit.spread:.1f} x the noise assumed: the herd is not eq. (1) at these frames as "
            "well as assumed (lag, close encounters, another model); the intervals are widened by that much"
        )
    info = dict(zip(NAMES, fit.information, strict=True))
    if not fit.scale_identified:
        (r_S, s_S), (r_D, s_D) = fit.ratios
        out.append(
            f"  the gains' scale: not identifiable from this recording ({100 * fit.scale_information:.0f} % of the "
            "prior's variance along theta explained): sheep at their top speed move alike for every multiple of "
            "k_S, k_G and k_D, so only their ratios are told"
        )
        if info["k_S"] >= fit.IDENTIFIED:
            out.append(f"  k_S / k_G = {r_S:.4g}  (95 % {r_S - 1.96 * s_S:.4g} .. {r_S + 1.96 * s_S:.4g})")
        if info["k_D"] >= fit.IDENTIFIED:
            out.append(f"  k_D / k_G = {r_D:.4g}  (95 % {r_D - 1.96 * s_D:.4g} .. {r_D + 1.96 * s_D:.4g})")
    for j, name in enumerate(NAMES):
        if not fit.identified[j] and name in fit.SCALED and info[name] >= fit.IDENTIFIED:
            out.append(f"  {name:4s}: not identifiable alone (the scale): in the overlay at the scenario's k_G")
        elif fit.identified[j]:
            out.append(
                f"  {name:4s} = {fit.value[j]:.4g}  (95 % {lo[j]:.4g} .. {hi[j]:.4g}; "
                f"the scenario's {prior[name]:.4g}; {100 * fit.information[j]:.0f} % of the prior's variance explained)"
            )
        else:
            out.append(
                f"  {name:4s}: not identifiable from this recording ({100 * fit.information[j]:.0f} % of the prior's "
                f"variance explained): kept at the scenario's {prior[name]:.4g}"
            )
    return out


def overlay(fit: HerdFit, base: Path, prior_k_G: float | None = None) -> dict:
    """A scenario overlay with the fitted gains and goal (only the identifiable ones) on ``base``.
    Where the recording told the gains' ratios but not their scale (a capped herd), k_S and k_D are
    given as those ratios times ``prior_k_G``, the scenario's k_G, which stays as it was."""
    v, ok = dict(zip(NAMES, fit.value, strict=True)), dict(zip(NAMES, fit.identified, strict=True))
    gains = {k: float(v[k]) for k in ("k_S", "k_G", "k_D", "R_S") if ok[k]}
    if not fit.scale_identified and prior_k_G is not None:  # the ratios told, at the scenario's scale
        info = dict(zip(NAMES, fit.information, strict=True))
        for k, (ratio, _std) in zip(("k_S", "k_D"), fit.ratios, strict=True):
            if info[k] >= fit.IDENTIFIED:
                gains[k] = float(ratio * prior_k_G)
    out: dict = {"base": str(base.resolve())}
    if gains:
        out["gains"] = gains
    if ok["x_G"] and ok["y_G"]:
        out["goal"] = [float(v["x_G"]), float(v["y_G"])]
    return out
