"""A world that is not the model, through the multi-process graph: `herd run --world-scale ...
--sheep-lag ... --pose-noise ...` gives the same trajectory.csv through the ROS graph (lockstep) as in-process, to
the byte: the simulator node moves the world's herd and adds the same seeded mocap noise to the
same frame, the dogs keep the scenario's model."""

import json
import subprocess
import sys

import pytest
from rosgraph import isolated_env
from test_graph import run_events

from conftest import SCENARIOS

pytestmark = pytest.mark.ros  # starts DDS participants


def _herd(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "herding_sim.cli", "run", *args, "--no-plots"],
        env=isolated_env(), capture_output=True, text=True, timeout=240, start_new_session=True,
    )  # fmt: skip


def test_the_graph_moves_the_worlds_herd_as_the_in_process_engine_does(tmp_path):
    scenario = tmp_path / "short.yaml"
    scenario.write_text(
        f"base: {SCENARIOS / 'paper_3v3.yaml'}\nduration: 3.0\nmode: robust\nrobot: {{max_speed: 0.5}}\n"
    )
    world = ["--world-scale", "k_S=2,k_G=1.5,k_D=0.5", "--sheep-lag", "0.3", "--pose-noise", "0.002"]
    world += ["--latency", "0.07", "--latency-jitter", "0.01", "--dropout", "0.05"]
    graph = _herd(str(scenario), *world, "--out", str(tmp_path / "graph"))
    assert graph.returncode == 0, graph.stderr[-3000:]
    alone = _herd(str(scenario), *world, "--engine", "in_process", "--out", str(tmp_path / "alone"))
    assert alone.returncode == 0, alone.stderr[-3000:]
    assert "the world is not the model: k_S 1 (model 0.5), k_G 1.5 (model 1), k_D 0.05 (model 0.1)" in graph.stderr
    overlay = (tmp_path / "graph" / "scenario.yaml").read_text()  # what every node read
    assert "sheep_lag: 0.3" in overlay and "k_D: 0.05" in overlay and "position: 0.002" in overlay
    assert "mean: 0.07" in overlay and "jitter: 0.01" in overlay
    a = (tmp_path / "graph" / "trajectory.csv").read_text()
    b = (tmp_path / "alone" / "trajectory.csv").read_text()
    assert a.count("\n") == b.count("\n") > 60 and a == b
    summary = json.loads((tmp_path / "graph" / "summary.json").read_text())
    assert run_events(summary) == [] and summary["fault_events"] == []
    plain = _herd(str(scenario), "--engine", "in_process", "--out", str(tmp_path / "model"))
    assert plain.returncode == 0 and (tmp_path / "model" / "trajectory.csv").read_text() != b  # the world mattered


def test_dogs_that_learn_the_herd_hold_a_start_lost_with_fixed_gains_and_the_graph_equals_in_process(tmp_path):
    """Seed 1001 of the sweep's 3 v 3 ranges (approach 1, robust, 0.8 / 0.2 m/s), the world's herd
    k_S x 2, k_G x 2, k_D x 0.3, 2 mm mocap noise: with --learn every dog fits the herd from the
    frames it receives. The run holds the zone, and the graph's trajectory and learnt herd equal
    the in-process run's to the byte (every dog computed the same estimate from the same frames)."""
    import yaml

    from herding_core.starts import Ranges, random_scenario

    ranges = Ranges(max_speed=0.8, sheep_max_speed=0.2, mode="robust")
    scenario = tmp_path / "seed1001.yaml"
    scenario.write_text(yaml.safe_dump(random_scenario(ranges, "one_to_one", 1001)))
    world = ["--world-scale", "k_S=2,k_G=2,k_D=0.3", "--pose-noise", "0.002", "--learn"]
    graph = _herd(str(scenario), *world, "--out", str(tmp_path / "graph"))
    assert graph.returncode == 0, graph.stderr[-3000:]
    alone = _herd(str(scenario), *world, "--engine", "in_process", "--out", str(tmp_path / "alone"))
    assert alone.returncode == 0, alone.stderr[-3000:]
    assert "estimation:\n  herd: online" in (tmp_path / "graph" / "scenario.yaml").read_text()
    for name in ("trajectory.csv", "herd.csv"):
        a, b = (tmp_path / "graph" / name).read_text(), (tmp_path / "alone" / name).read_text()
        assert a.count("\n") > 290 and a == b, name
    summary = json.loads((tmp_path / "graph" / "summary.json").read_text())
    assert not summary["breached"] and run_events(summary) == [] and "herd.csv" in summary["outputs"]
    fixed = _herd(str(scenario), *world[:-1], "--engine", "in_process", "--out", str(tmp_path / "fixed"))
    assert fixed.returncode == 0 and json.loads((tmp_path / "fixed" / "summary.json").read_text())["breached"]

    # herd fit reads the bag's mocap poses as it reads trajectory.csv (6 decimals there)
    def fit(recording, out):
        cmd = [sys.executable, "-m", "herding_sim.cli", "fit", str(recording), "--out", str(out)]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=120)

    bag = fit(tmp_path / "graph" / "run.mcap", tmp_path / "bag_fit.yaml")
    csv = fit(tmp_path / "graph", tmp_path / "csv_fit.yaml")
    assert bag.returncode == 0 and csv.returncode == 0, bag.stderr + csv.stderr
    a, b = (json.loads((tmp_path / f"{w}_fit.json").read_text()) for w in ("bag", "csv"))
    assert a["frames"] == b["frames"] == 301
    for name in ("k_S", "k_G", "k_D"):
        assert abs(a[name]["value"] - b[name]["value"]) < 1e-3 * abs(b[name]["value"]), name
