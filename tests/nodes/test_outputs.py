"""The in-process run's outputs as herding_sim writes them: summary.json, trajectory.csv, figures."""

import numpy as np
import pytest

from conftest import SCENARIOS
from herding_core.engine import simulate
from herding_core.scenario import load_scenario
from herding_sim.outputs import write_run


def _scenario(name, **changes):
    return load_scenario(SCENARIOS / f"{name}.yaml").with_(**changes)


def test_run_writes_the_contract_outputs(tmp_path):
    run = simulate(_scenario("paper_2v2", duration=2.0))
    summary = write_run(run, tmp_path)
    for f in (
        "summary.json",
        "trajectory.csv",
        "trajectories.png",
        "h.png",
        "clearance.png",
        "dog_speed.png",
        "snapshots.png",
    ):
        assert (tmp_path / f).stat().st_size > 0, f
    for key in (
        "scenario",
        "controller",
        "breached",
        "min_h",
        "min_zone_clearance",
        "dog_path_length",
        "sim_time",
        "wall_time",
        "steps",
    ):
        assert key in summary
    lines = (tmp_path / "trajectory.csv").read_text().splitlines()
    assert lines[0] == "t,body,x,y,yaw"
    bodies = len(run.scenario.sheep) + len(run.scenario.dogs)
    assert len(lines) == 1 + bodies * len(run.t)
    assert summary["steps"] == 40 and summary["sim_time"] == pytest.approx(2.0)
    # a sheep faces where it walks: its yaw is the heading of its next step, up to the turn within a
    # frame (large at a few frames here, where the faithful dogs dash at the sheep)
    m = len(run.scenario.sheep)
    yaw = np.array([float(r.split(",")[4]) for r in lines[1:]]).reshape(len(run.t), bodies)[:-1, :m]
    step = np.diff(np.array(run.x_S), axis=0)
    off = np.abs(np.angle(np.exp(1j * (yaw - np.arctan2(step[..., 1], step[..., 0])))))
    assert np.median(off) < 0.05 and np.percentile(off, 90) < 0.2, off
    assert np.all(np.abs(yaw) <= np.pi)


@pytest.mark.slow
def test_animate_writes_a_gif_of_the_run(tmp_path):
    from PIL import Image

    run = simulate(_scenario("arena_dual_2v3_goal_in_zone", duration=1.0, snapshots=(0.0, 0.5, 1.0)))
    summary = write_run(run, tmp_path, animate=True)
    assert "run.gif" in summary["outputs"] and "snapshots.png" in summary["outputs"]
    with Image.open(tmp_path / "run.gif") as gif:
        assert gif.n_frames == len(run.t)


def test_a_monitors_run_log_reads_back_every_frame_and_command_as_recorded(tmp_path):
    """The monitor keeps the run on disk as it comes (runlog.RunLog), so that its memory does not
    grow with an hours-long session: what it reads back at the end is what it was given, unknowns
    (None) included, and only the last TRAIL frames stay in memory."""
    from herding_core.summary import CommandRecord
    from herding_sim.runlog import TRAIL, RunLog

    log = RunLog(tmp_path / ".runlog", bodies=4, h_size=2)
    rng = np.random.default_rng(0)
    frames = [(0.05 * k, 50_000_000 * k, rng.normal(size=(4, 2)), rng.normal(size=4), rng.normal(size=(2, 1)))
              for k in range(TRAIL + 25)]  # fmt: skip
    for f in frames:
        log.add_frame(*f)
    given = [
        CommandRecord(step=7, dog=1, status=2, speed_asked=0.3, saturated=True, slack=-1.0, barrier_met=None,
                      stopped_stale=True, solve_time=1e-4, iterations=12, graph_pieces=2, own_nominals=None),
        CommandRecord(step=8, dog=0, status=0, speed_asked=0.8, saturated=False, slack=0.0, barrier_met=False,
                      solve_time=2e-4, own_nominals=3),
    ]  # fmt: skip
    for c in given:
        log.add_command(c)
    back = log.frames()
    assert len(back) == len(frames) and len(log.recent) == TRAIL
    np.testing.assert_array_equal(back["x"], np.array([f[2] for f in frames]))
    np.testing.assert_array_equal(back["h"], np.array([f[4].ravel() for f in frames]))
    assert back["t"].tolist() == [f[0] for f in frames] and back["key"].tolist() == [f[1] for f in frames]
    assert log.commands() == given and log.last_key == frames[-1][1]
    log.close()
    assert not (tmp_path / ".runlog").exists()
