"""A glitching mocap (issue 36): a pose out of its body's reach is dropped as a glitch and the body taken
as stale, by the dogs and the monitor alike. Through the multi-process graph, in lockstep: a run with a
glitch is the run in which that body's pose was simply lost for that frame, and the same for two
bodies' labels swapped for 0.5 s."""

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml
from rosgraph import isolated_env

pytestmark = pytest.mark.ros  # starts DDS participants


def _herd(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "herding_sim.cli", "run", *args, "--no-plots"],
        env=isolated_env(), capture_output=True, text=True, timeout=240, start_new_session=True,
    )  # fmt: skip


@pytest.fixture(scope="module")
def start(tmp_path_factory):
    """A sweep start with both top speeds set (sheep 0.2, dogs 0.8 m/s: every body has a reach), 3 s."""
    from herding_core.starts import Ranges, random_scenario

    data = random_scenario(Ranges(max_speed=0.8, sheep_max_speed=0.2, mode="robust", duration=3.0), "one_to_one", 1001)
    path = tmp_path_factory.mktemp("glitch") / "start.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _rows(run) -> dict[tuple[str, str], tuple[float, float]]:
    out = {}
    for line in (run / "trajectory.csv").read_text().splitlines()[1:]:
        t, body, x, y, _ = line.split(",")
        out[(t, body)] = (float(x), float(y))
    return out


def test_a_glitch_is_dropped_and_the_run_is_the_run_with_that_pose_lost(start, tmp_path):
    glitch = _herd(str(start), "--glitch", "sheep_1@1:0.4", "--out", str(tmp_path / "glitch"))
    assert glitch.returncode == 0, glitch.stderr[-3000:]
    lost = _herd(str(start), "--freeze", "sheep_1@1:0.05", "--out", str(tmp_path / "lost"))
    assert lost.returncode == 0, lost.stderr[-3000:]
    a, b = (tmp_path / "glitch" / "trajectory.csv").read_text(), (tmp_path / "lost" / "trajectory.csv").read_text()
    assert a == b and "1.0000,sheep_1" not in a  # the phantom pose: neither recorded nor acted on
    summary = json.loads((tmp_path / "glitch" / "summary.json").read_text())
    assert summary["dropped_poses"]["glitches"] == {"sheep_1": 1}
    monitor = [e for e in summary["fault_events"] if "body" in e]  # the monitor's own: the body named
    assert [(e["body"], e["t"]) for e in monitor] == [("sheep_1", 1.0)] and "glitch" in monitor[0]["event"]
    dogs = {
        e["dog"] for e in summary["fault_events"] if "dog" in e and "sheep_1" in e["event"] and "glitch" in e["event"]
    }
    assert dogs == {"dog_0", "dog_1", "dog_2"}  # every dog said so in its DogStatus.events


def test_two_bodies_swapped_are_both_dropped_while_out_of_reach(start, tmp_path):
    swap = _herd(str(start), "--swap", "dog_2,sheep_2@1", "--out", str(tmp_path / "swap"))
    assert swap.returncode == 0, swap.stderr[-3000:]
    lost = _herd(str(start), "--freeze", "dog_2@1:0.5", "--freeze", "sheep_2@1:0.5", "--out", str(tmp_path / "lost"))
    assert lost.returncode == 0, lost.stderr[-3000:]
    rows = _rows(tmp_path / "lost")
    gap = [np.hypot(*np.subtract(rows[("0.9500", "dog_2")], rows[("0.9500", "sheep_2")]))]
    assert min(gap) > 0.6  # the swap jumps each body further than it can go in 0.5 s (the test's premise)
    assert (tmp_path / "swap" / "trajectory.csv").read_text() == (tmp_path / "lost" / "trajectory.csv").read_text()
    summary = json.loads((tmp_path / "swap" / "summary.json").read_text())
    assert set(summary["dropped_poses"]["glitches"]) == {"dog_2", "sheep_2"}


def test_bad_glitch_and_swap_specs_are_refused_by_name(start, tmp_path):
    for args, said in [
        (["--glitch", "sheep_9@1:0.4"], "no body 'sheep_9'"),
        (["--glitch", "sheep_1@1:-2"], "the jump must be in (0, 100] m"),
        (["--swap", "dog_0,dog_0@1"], "two different bodies"),
        (["--swap", "dog_0@1"], "expected BODY,BODY@T"),
    ]:
        r = _herd(str(start), *args, "--out", str(tmp_path / "bad"))
        assert r.returncode == 2 and said in r.stderr, (args, r.stderr[-500:])
        assert not (tmp_path / "bad" / "summary.json").exists()
