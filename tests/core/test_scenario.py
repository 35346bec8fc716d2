"""Scenario files: every library file loads; bad files are refused naming the file and key."""

import copy
from pathlib import Path

import pytest
import yaml

from conftest import SCENARIOS
from herding_core.scenario import ScenarioError, load_scenario, parse_scenario, with_mode

GOOD = {
    "name": "t",
    "controller": "one_to_one",
    "duration": 5.0,
    "dt": 0.05,
    "goal": [-3.0, 0.0],
    "zones": [{"center": [0.0, 0.0], "radius": 0.6}],
    "sheep": [{"name": "sheep_0", "position": [2.0, 0.3]}],
    "dogs": [{"name": "dog_0", "position": [1.5, -1.0], "heading": 0.0}],
}


def test_every_library_scenario_loads():
    files = sorted(SCENARIOS.glob("*.yaml"))
    assert len(files) >= 5
    for f in files:
        s = load_scenario(f)
        assert s.name == f.stem, f"{f.name}: name should match the file name"
        assert s.description


def test_defaults_are_the_documented_ones():
    s = parse_scenario(GOOD)
    assert (s.gains.k_S, s.gains.k_G, s.gains.k_D, s.gains.R_S) == (0.5, 1.0, 0.1, 0.4)
    assert s.r == 0.1 and s.p1 is None and s.p2 is None
    assert s.kinematics == "single_integrator" and s.max_speed is None
    assert s.dual.step == "accelerated" and s.dual.graph is None


def _with(path: str, value):
    data = copy.deepcopy(GOOD)
    keys = path.split(".")
    node = data
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    last = keys[-1]
    if value is _DELETE:
        del node[last]
    else:
        node[int(last) if last.isdigit() else last] = value
    return data


_DELETE = object()


@pytest.mark.parametrize(
    "path,value,key,words",
    [
        ("colour", "blue", "colour", "unknown key"),
        ("gains", {"k_S": 0.5, "kG": 1.0}, "gains.kG", "unknown key"),
        ("dt", _DELETE, "dt", "missing"),
        ("zones", _DELETE, "zones", "missing"),
        ("zones.0.radius", -0.6, "zones[0].radius", "must be > 0"),
        ("zones.0.radius", 0, "zones[0].radius", "must be > 0"),
        ("dt", 0.0, "dt", "must be > 0"),
        ("dt", -0.05, "dt", "must be > 0"),
        ("duration", ".nan", "duration", "must be a number"),
        ("duration", float("inf"), "duration", "must be finite"),
        ("gains", {"k_D": float("nan")}, "gains.k_D", "must be finite"),
        ("goal", [1.0], "goal", "[x, y]"),
        ("goal", [1e6, 0.0], "goal", "from the origin"),
        ("dt", "0.05", "dt", "must be a number"),
        ("dt", True, "dt", "must be a number"),
        ("sheep.0.position", [0.2, 0.1], "sheep[0].position", "starts inside zone 0"),
        ("sheep.0.position", [0.65, 0.0], "sheep[0].position", "buffer r"),
        ("sheep.0.name", "dog_0", "sheep", "duplicate body name"),
        ("sheep.0.name", "3sheep", "sheep[0].name", "not a valid ROS name"),
        ("dogs.0.position", [2.0, 0.31], "sheep", "on top of each other"),
        ("sheep", [], "sheep", "non-empty list"),
        ("robot", {"kinematics": "legs"}, "robot.kinematics", "must be one of"),
        ("robot", {"max_speed": -1}, "robot.max_speed", "must be > 0"),
        ("dual", {"graph": [["dog_0", "dog_9"]], "step": "diminishing"}, "dual.graph", "not a dog"),
        ("dual", {"graph": "path", "step": "accelerated"}, "dual.step", "complete graph"),
        ("dual", {"graph": [["dog_0", "dog_0"]]}, "dual.graph", "joins dog_0 to itself"),
        ("dual", {"graph": "mesh"}, "dual.graph", "one of complete, ring, path, star"),
        ("dual", {"comm_radius": -1.0}, "dual.comm_radius", "must be > 0"),
        ("dual", {"K_max": 2.5}, "dual.K_max", "whole number"),
        ("dual", {"reliability": "reliable_please"}, "dual.reliability", "best_effort"),
        ("snapshots", [0, 9.0], "snapshots[1]", "after the end of the run"),
        ("snapshots", 3, "snapshots", "list of times"),
    ],
)
def test_bad_values_are_refused_naming_the_key(path, value, key, words):
    with pytest.raises(ScenarioError) as e:
        parse_scenario(_with(path, value), "bad.yaml")
    msg = str(e.value)
    assert msg.startswith("bad.yaml: key '"), msg
    assert key in msg, msg
    assert words in msg, msg


def test_one_to_one_refuses_fewer_dogs_than_sheep():
    """Refused where every reader of a scenario checks its controller (registry.check_controller:
    `herd run`, each node, the engine), naming the file and the key."""
    from herding_core.registry import check_controller

    data = copy.deepcopy(GOOD)
    data["sheep"].append({"name": "sheep_1", "position": [2.0, 1.3]})
    with pytest.raises(ScenarioError, match=r"^few.yaml: key 'controller': .*1 dogs for 2 sheep"):
        check_controller(parse_scenario(data, "few.yaml"))
    data["controller"] = "centralized"
    assert len(check_controller(parse_scenario(data)).sheep) == 2


def test_file_errors_name_the_file(tmp_path: Path):
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        load_scenario(tmp_path / "missing.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: [unclosed\n")
    with pytest.raises(ScenarioError, match=r"broken.yaml: not valid YAML"):
        load_scenario(broken)
    nan = tmp_path / "nan.yaml"
    nan.write_text(yaml.safe_dump(GOOD).replace("dt: 0.05", "dt: .nan"))
    with pytest.raises(ScenarioError, match=r"nan.yaml: key 'dt': must be finite"):
        load_scenario(nan)
    top = tmp_path / "list.yaml"
    top.write_text(yaml.safe_dump([1, 2]))
    with pytest.raises(ScenarioError, match="must be a mapping"):
        load_scenario(top)


def test_an_overlay_is_its_base_with_its_own_keys_on_top(tmp_path):
    base = SCENARIOS / "arena_dual_2v4.yaml"
    over = tmp_path / "over.yaml"
    over.write_text(f"base: {base}\nname: over\nmode: robust\nrobot: {{max_speed: 0.5}}\n")
    s, b = load_scenario(over), load_scenario(base)
    assert s.name == "over" and s.mode == "robust" and s.max_speed == 0.5
    assert s.kinematics == b.kinematics == "unicycle" and s.sheep_max_speed == b.sheep_max_speed  # merged, not replaced
    assert s.dogs == b.dogs and s.zone_centers == b.zone_centers
    loop = tmp_path / "loop.yaml"
    loop.write_text("base: loop.yaml\nname: loop\n")
    with pytest.raises(ScenarioError, match=r"key 'base'.*cycle"):
        load_scenario(loop)
    missing = tmp_path / "missing.yaml"
    missing.write_text("base: nowhere.yaml\n")
    with pytest.raises(ScenarioError, match=r"nowhere\.yaml: cannot read"):
        load_scenario(missing)


def test_the_robust_twins_are_overlays_of_the_arena_scenarios():
    for twin in sorted(SCENARIOS.glob("arena_robust_*.yaml")):
        base = SCENARIOS / twin.name.replace("arena_robust_", "arena_")
        s, b = load_scenario(twin), load_scenario(base)
        assert "base:" in twin.read_text()
        assert s.with_(name=b.name, description=b.description, mode=b.mode, max_speed=b.max_speed, source=b.source) == b


def test_another_mode_needs_a_top_speed():
    s = load_scenario(SCENARIOS / "paper_2v2.yaml")
    with pytest.raises(ScenarioError, match=r"robot\.max_speed.*--max-speed"):
        with_mode(s, "robust")
    r = with_mode(s, "robust", 0.8)
    assert r.mode == "robust" and r.max_speed == 0.8 and r.robust_settings().max_speed == 0.8
    with pytest.raises(ScenarioError, match="mode must be one of"):
        with_mode(s, "fast")


def test_a_frames_control_period_is_on_one_grid_despite_round_off():
    """Scenario.period, the grid every dog groups Algorithm 1's rounds by and nominal_player plays
    a file's rows on: k for k dt <= t < (k + 1) dt, where t / dt falls a hair short of k
    (0.15 / 0.05 = 2.9999999999999996) or over it."""
    s = load_scenario(SCENARIOS / "paper_2v2.yaml")
    assert s.dt == 0.05
    assert [s.period(k * 0.05) for k in range(400)] == list(range(400))
    assert s.period(0.15) == 3 and s.period(0.1) == 2 and s.period(0.0) == 0
    assert s.period(0.149) == 2 and s.period(0.0999) == 1


def test_an_unknown_controller_is_refused_by_the_registry_naming_file_and_key():
    """scenario.py keeps ``controller`` as a string (no import of the registry: no import circle);
    the registry refuses a name no class answers to, naming the file and the key."""
    from herding_core.registry import scenario_controller

    s = parse_scenario(_with("controller", "magic"), "bad.yaml")
    assert s.controller == "magic"
    with pytest.raises(ScenarioError, match=r"^bad\.yaml: key 'controller': must be one of centralized, one_to_one"):
        scenario_controller(s)
    assert scenario_controller(s.with_(controller="one_to_one")).__name__ == "OneToOne"


def test_world_keys_set_over_a_scenario_are_checked_as_the_files_are():
    """`herd run --sheep-lag/--dropout/--latency/--pose-noise` set world keys over a scenario's:
    a value the file would refuse is refused, naming the flag and the key."""
    from herding_core.scenario import ScenarioError, load_scenario

    s = load_scenario(SCENARIOS / "paper_2v2.yaml")
    ok = s.with_world("--dropout", dropout=0.1, sheep_lag=0.2, latency=(0.05, 0.01), pose_noise=(0.002, 0.0))
    assert (ok.world.dropout, ok.world.sheep_lag, ok.world.latency) == (0.1, 0.2, (0.05, 0.01))
    for flag, change, why in (
        ("--sheep-lag", {"sheep_lag": s.duration + 1}, "world.sheep_lag': .* longer than the run"),
        ("--sheep-lag", {"sheep_lag": -0.1}, "world.sheep_lag': must be >= 0"),
        ("--dropout", {"dropout": 1.0}, "world.dropout': a probability below 1"),
        ("--latency", {"latency": (s.duration, 0.5)}, "world.latency': mean \\+ 4 jitter"),
        ("--latency", {"latency": (0.1, -1.0)}, "world.latency': mean and jitter must be >= 0"),
        ("--pose-noise", {"pose_noise": (-0.1, 0.0)}, "world.pose_noise': the stds must be >= 0"),
    ):
        with pytest.raises(ScenarioError, match=f"^{flag}: key '{why}"):
            s.with_world(flag, **change)
    with pytest.raises(ScenarioError, match="world key 'gains' cannot be set here"):
        s.with_world("--x", gains=None)
