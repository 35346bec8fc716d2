"""The user's command: `herd list`, `herd run NAME`, and its refusals."""

import json
import subprocess
import sys

import pytest

from conftest import SCENARIOS


def herd(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "herding_sim.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def test_list_shows_every_library_scenario_with_its_description():
    out = herd("list").stdout
    for f in SCENARIOS.glob("*.yaml"):
        assert f.stem in out
    assert "Fig. 1(a)" in out and "Arena: approach 2" in out


@pytest.mark.slow
def test_run_takes_a_library_name(tmp_path):
    r = herd("run", "paper_2v2", "--engine", "in_process", "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["scenario"] == "paper_2v2" and summary["controller"] == "one_to_one"
    assert "snapshots.png" in summary["outputs"]


def test_run_without_plots_writes_the_data_and_no_figure(tmp_path):
    short = tmp_path / "short.yaml"
    short.write_text((SCENARIOS / "paper_2v2.yaml").read_text().replace("duration: 15.0", "duration: 1.0"))
    r = herd("run", str(short), "--engine", "in_process", "--no-plots", "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["outputs"] == ["summary.json", "trajectory.csv"] and summary["steps"] == 20
    assert not list((tmp_path / "o").glob("*.png"))
    r = herd("run", str(short), "--no-plots", "--animate", "--out", str(tmp_path / "p"))
    assert r.returncode == 2 and "--animate draws a figure" in r.stderr and not (tmp_path / "p").exists()


def test_run_refuses_an_unknown_scenario_and_a_bad_file(tmp_path):
    r = herd("run", "no_such_scenario", "--engine", "in_process")
    assert r.returncode == 2 and "no scenario file or library scenario named 'no_such_scenario'" in r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text((SCENARIOS / "paper_2v2.yaml").read_text().replace("radius: 0.6", "radius: -0.6"))
    r = herd("run", str(bad), "--engine", "in_process", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "key 'zones[0].radius': must be > 0" in r.stderr
    assert not (tmp_path / "o").exists()  # refused before anything ran


def test_run_overrides_the_mode_and_refuses_robust_without_a_top_speed(tmp_path):
    short = tmp_path / "short.yaml"
    short.write_text((SCENARIOS / "paper_2v2.yaml").read_text().replace("duration: 15.0", "duration: 1.0"))
    r = herd("run", str(short), "--mode", "robust", "--engine", "in_process", "--out", str(tmp_path / "a"))
    assert r.returncode == 2 and "robot.max_speed" in r.stderr and "--max-speed" in r.stderr
    r = herd(
        "run",
        str(short),
        "--mode",
        "robust",
        "--max-speed",
        "0.8",
        "--engine",
        "in_process",
        "--out",
        str(tmp_path / "b"),
    )
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["mode"] == "robust" and summary["max_speed"] == 0.8
    assert summary["max_commanded_speed"] <= 0.8 + 1e-9


def test_run_takes_a_planners_nominal_in_robust_mode_and_refuses_a_bad_file(tmp_path):
    import numpy as np

    short = tmp_path / "short.yaml"
    short.write_text((SCENARIOS / "paper_2v2.yaml").read_text().replace("duration: 15.0", "duration: 1.0"))
    np.save(tmp_path / "ok.npy", np.full((20, 2, 2), 0.1))
    np.save(tmp_path / "short.npy", np.zeros((19, 2, 2)))
    r = herd("run", str(short), "--nominal", str(tmp_path / "ok.npy"), "--engine", "in_process")
    assert r.returncode == 2 and "a nominal is the robust QP's" in r.stderr and "--mode robust" in r.stderr
    robust = ("--mode", "robust", "--max-speed", "0.8", "--engine", "in_process", "--no-plots")
    r = herd("run", str(short), *robust, "--nominal", str(tmp_path / "short.npy"), "--out", str(tmp_path / "b"))
    assert r.returncode == 2 and "short.npy: " in r.stderr and "got (19, 2, 2)" in r.stderr
    assert not (tmp_path / "b").exists()  # refused before anything ran
    r = herd("run", str(short), *robust, "--nominal", str(tmp_path / "none.npy"))
    assert r.returncode == 2 and "none.npy: no such file" in r.stderr
    r = herd("run", str(short), *robust, "--nominal", str(tmp_path / "ok.npy"), "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["steps"] == 20


def test_list_aligns_its_columns():
    lines = [ln for ln in herd("list").stdout.splitlines() if ln.strip()]
    starts = {len(ln) - len(ln.split(None, 1)[1]) for ln in lines if len(ln.split(None, 1)) == 2}
    assert len(starts) == 1, starts  # every description starts in the same column


def test_run_refuses_network_options_that_cannot_apply():
    r = herd("run", "paper_2v2", "--netem", "delay 5ms")
    assert r.returncode == 2 and "--netem shapes the links of --netns" in r.stderr
    r = herd("run", "paper_2v2", "--netns", "--compose", "2")
    assert r.returncode == 2 and "--netns puts each dog on a host of its own" in r.stderr
    r = herd("run", "paper_2v2", "--netns", "--engine", "in_process")
    assert r.returncode == 2 and "need the ROS graph" in r.stderr


def test_the_run_summary_counts_the_frames_the_monitor_never_took_in(tmp_path):
    """The monitor's 794 frames against the simulator's 801: summary.json says 7 are missing
    (what the trajectory, the breach check over frames and the plots lack), and null where
    either count is unknown."""
    from types import SimpleNamespace

    from herding_core.scenario import load_scenario
    from herding_sim.launcher import _merge

    s = load_scenario(SCENARIOS / "paper_2v2.yaml")
    g = SimpleNamespace(
        events=[], procs=[], peak_rss_mb={}, cpu_per_frame_ms=lambda: None, env={"ROS_DOMAIN_ID": "7"}, network=None,
        resources_summary=lambda: {},
    )  # fmt: skip
    (tmp_path / "summary.json").write_text(json.dumps({"frames": 794, "breached": False}))
    (tmp_path / "sim_summary.json").write_text(json.dumps({"frames": 801, "mocap_frames": 801}))
    assert _merge(tmp_path, s, "completed", g, 1.0)["frames_not_recorded"] == 7
    assert json.loads((tmp_path / "summary.json").read_text())["frames_not_recorded"] == 7
    (tmp_path / "sim_summary.json").write_text(json.dumps({"frames": 801}))  # a simulator that could not say
    assert _merge(tmp_path, s, "completed", g, 1.0)["frames_not_recorded"] is None


def test_herd_run_warns_of_what_its_summary_must_not_hide():
    """`herd run` prints a warning for missed frames and for steps a planner's nominal was missing
    (summary.json's own_nominal_*), and none for a run without either."""
    from herding_sim.cli import run_warnings

    clean = {"frames_not_recorded": 0, "own_nominal_commands": 0, "own_nominal_steps": 0, "steps": 60}
    assert run_warnings(clean) == [] and run_warnings({"own_nominal_commands": None}) == []
    w = run_warnings({**clean, "own_nominal_steps": 3, "own_nominal_commands": 5})
    assert len(w) == 1 and "at 3 of 60 steps" in w[0] and "5 commands" in w[0] and "own_nominals" in w[0]
    w = run_warnings({**clean, "frames_not_recorded": 7, "simulator": {"mocap_frames": 801}})
    assert len(w) == 1 and "missed 7 of 801 mocap frames" in w[0]


def test_a_file_the_launcher_polls_is_never_read_half_written(tmp_path):
    """progress, hold, recorded and the summaries are replaced whole (outputs.write_atomic): a
    reader polling while the writer rewrites sees a whole file every time. With Path.write_text
    (truncate, then write) a stall test's reader once read an empty progress file and failed."""
    import threading

    from herding_sim.outputs import write_atomic

    path = tmp_path / "progress"
    write_atomic(path, "0.0000 60.0000\n")
    done = threading.Event()

    def writer() -> None:
        for k in range(3000):
            write_atomic(path, f"{k * 0.05:.4f} 60.0000\n")
        done.set()

    t = threading.Thread(target=writer)
    t.start()
    reads = 0
    while not done.is_set():
        assert len(path.read_text().split()) == 2
        reads += 1
    t.join()
    assert reads > 0 and path.read_text() == f"{2999 * 0.05:.4f} 60.0000\n"
    assert not (tmp_path / "progress.tmp").exists()


def test_a_world_from_the_command_line_is_checked_like_a_scenario_key(tmp_path):
    """`--world-scale` and `--sheep-lag` are refused by name before anything starts; a good one is
    said on the terminal and the run's herd is the world's."""
    for args, words in [
        (["--world-scale", "k_X=2"], "unknown gain 'k_X'"),
        (["--world-scale", "k_S"], "'k_S' is not GAIN=FACTOR"),
        (["--world-scale", "k_D=-1"], "k_D must be scaled by a number > 0"),
        (["--sheep-lag", "-0.5"], "--sheep-lag: key 'world.sheep_lag': must be >= 0"),
        (["--sheep-lag", "20"], "--sheep-lag: key 'world.sheep_lag': 20 s is longer than the run (15 s)"),
        (["--dropout", "1"], "--dropout: key 'world.dropout': a probability below 1"),
    ]:
        r = herd("run", "paper_2v2", "--engine", "in_process", "--out", str(tmp_path / "x"), *args)
        assert r.returncode == 2 and words in r.stderr, (args, r.stderr)
        assert not (tmp_path / "x").exists()
    r = herd(
        "run",
        "paper_2v2",
        "--engine",
        "in_process",
        "--no-plots",
        "--out",
        str(tmp_path / "w"),
        "--world-scale",
        "k_D=0.5",
    )
    assert r.returncode == 0 and "the world is not the model: k_D 0.05 (model 0.1)" in r.stderr, r.stderr


def test_an_unknown_controller_is_refused_by_name_before_anything_starts(tmp_path):
    bad = tmp_path / "magic.yaml"
    bad.write_text(f"base: {SCENARIOS / 'paper_2v2.yaml'}\ncontroller: magic\n")
    for engine in ("in_process", "ros"):
        r = herd("run", str(bad), "--engine", engine, "--out", str(tmp_path / engine))
        assert r.returncode == 2, r.stderr
        assert f"{bad}: key 'controller': must be one of centralized" in r.stderr and "Traceback" not in r.stderr
        assert not (tmp_path / engine).exists()
