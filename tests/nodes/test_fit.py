"""`herd fit RUN`: eq. (1)'s parameters fitted to a recording, with intervals, an overlay of the
fitted herd, and "not identifiable" where the recording says nothing of a parameter."""

import json
import subprocess
import sys

import numpy as np
import yaml

from conftest import SCENARIOS, capped_frames


def herd(*args):
    return subprocess.run([sys.executable, "-m", "herding_sim.cli", *args], capture_output=True, text=True, timeout=300)


def test_fit_round_trip_recovers_the_worlds_herd(tmp_path):
    """Simulate a run whose herd has k_S x 1.5 and k_D x 0.5 (the dogs keep the scenario's gains),
    with 1 mm mocap noise, then fit its recording: every parameter within 3 % of the world's, the
    truth inside each interval, and the overlay runs as a scenario with the fitted herd."""
    run = tmp_path / "run"
    r = herd("run", "paper_3v3", "--engine", "in_process", "--mode", "robust", "--max-speed", "0.5",
             "--world-scale", "k_S=1.5,k_D=0.5", "--pose-noise", "0.001", "--no-plots", "--out", str(run))  # fmt: skip
    assert r.returncode == 0, r.stderr
    f = herd("fit", str(run), "--pose-noise", "0.001")
    assert f.returncode == 0, f.stderr
    report = json.loads((run / "fit.json").read_text())
    truth = {"k_S": 0.75, "R_S": 0.4, "k_G": 1.0, "x_G": -1.5, "k_D": 0.05}
    for name, value in truth.items():
        got = report[name]
        assert got["identified"], (name, got)
        assert abs(got["value"] - value) <= 0.03 * abs(value), (name, got)
        lo, hi = got["interval_95"]
        assert lo <= value <= hi, (name, got)
    overlay = yaml.safe_load((run / "fit.yaml").read_text())
    assert overlay["base"].endswith("paper_3v3.yaml") and set(overlay["gains"]) == {"k_S", "k_G", "k_D", "R_S"}
    assert "k_D" in f.stdout and "95 %" in f.stdout
    again = herd("run", str(run / "fit.yaml"), "--engine", "in_process", "--no-plots", "--out", str(tmp_path / "again"))
    assert again.returncode == 0, again.stderr


def test_fit_says_when_a_recording_tells_nothing_of_k_D(tmp_path):
    """A herd with its dogs parked 40 m off: the recording says nothing of k_D, and the fit says so
    instead of inventing a number (and leaves k_D out of the overlay)."""
    from herding_core.barrier import Zones
    from herding_core.dynamics import Boids, SheepGains
    from herding_core.world import World
    from herding_sim.outputs import write_trajectory

    scenario = tmp_path / "far.yaml"
    data = yaml.safe_load((SCENARIOS / "paper_3v3.yaml").read_text())
    for k, dog in enumerate(data["dogs"]):
        dog["position"] = [40.0 + k, 40.0]
    scenario.write_text(yaml.safe_dump(data))
    x_S0 = np.array([b["position"] for b in data["sheep"]], float)
    x_D0 = np.array([d["position"] for d in data["dogs"]], float)
    world = World(
        x_S0, x_D0, np.zeros(3), Boids(SheepGains(k_S=0.8), np.array(data["goal"])), Zones.of([[9, 9]], [0.1])
    )
    rng = np.random.default_rng(0)
    t, positions = [], []
    for k in range(120):
        t.append(k * 0.05)
        positions.append(np.vstack([world.state.x_S, world.state.x_D]) + rng.normal(scale=0.001, size=(6, 2)))
        world.advance(0.05, np.zeros((3, 2)))
    names = [b["name"] for b in data["sheep"]] + [d["name"] for d in data["dogs"]]
    write_trajectory(tmp_path / "trajectory.csv", t, names, positions, np.zeros((120, 6)))
    f = herd("fit", str(tmp_path / "trajectory.csv"), "--scenario", str(scenario), "--pose-noise", "0.001")
    assert f.returncode == 0, f.stderr
    assert "k_D : not identifiable from this recording" in f.stdout
    report = json.loads((tmp_path / "fit.json").read_text())
    assert not report["k_D"]["identified"] and report["k_S"]["identified"]
    assert abs(report["k_S"]["value"] - 0.8) < 0.03 * 0.8
    assert "k_D" not in yaml.safe_load((tmp_path / "fit.yaml").read_text())["gains"]


def test_fit_refuses_what_it_cannot_read_by_name(tmp_path):
    bad = tmp_path / "trajectory.csv"
    bad.write_text("a,b\n1,2\n")
    r = herd("fit", str(bad), "--scenario", "paper_3v3")
    assert r.returncode == 2 and "not a trajectory.csv" in r.stderr
    r = herd("fit", str(tmp_path / "nothing"), "--scenario", "paper_3v3")
    assert r.returncode == 2 and "no such file" in r.stderr
    r = herd("fit", str(tmp_path))
    assert r.returncode == 2 and "names no scenario" in r.stderr


def test_a_capped_herds_report_and_overlay_give_its_ratios_at_the_scenarios_scale(tmp_path):
    """Sheep at their cap throughout: the report says the gains' scale is not identifiable and gives
    k_S / k_G; the overlay keeps the scenario's k_G and gives k_S as that ratio times it."""
    from herding_core.dynamics import SheepGains
    from herding_core.learn import fit_herd
    from herding_sim.fit import describe, overlay

    prior, goal = SheepGains(), np.array([-1.5, 0.0])
    true = SheepGains(k_S=3.0, k_G=3.0, k_D=0.3)
    frames = [(t, x_S, x_D, None) for t, x_S, x_D in capped_frames(true, goal)]
    fit = fit_herd(frames, prior, goal, 0.2, pose_noise=0.001)
    names = {"k_S": prior.k_S, "R_S": prior.R_S, "k_G": prior.k_G, "x_G": goal[0], "y_G": goal[1], "k_D": prior.k_D}
    text = "\n".join(describe(fit, names))
    assert "the gains' scale: not identifiable from this recording" in text
    assert f"k_S / k_G = {fit.ratios[0][0]:.4g}" in text and "k_S : not identifiable alone" in text
    o = overlay(fit, tmp_path / "s.yaml", prior.k_G)
    assert "k_G" not in o.get("gains", {})  # the scenario's scale stays
    assert abs(o["gains"]["k_S"] - fit.ratios[0][0] * prior.k_G) < 1e-12
