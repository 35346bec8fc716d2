"""The whole ROS 2 graph, headless: a process per dog, multipliers over topics, sheep_sim as
Vicon, bridges; compared with the in-process simulator, which shares the core."""

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from rosgraph import isolated_env

from conftest import SCENARIOS
from herding_core.engine import simulate
from herding_core.scenario import load_scenario
from herding_sim.launcher import run_graph
from herding_sim.outputs import write_run_trajectory

pytestmark = pytest.mark.ros  # starts DDS participants


@pytest.fixture
def isolated(monkeypatch):
    for k, v in isolated_env().items():
        monkeypatch.setenv(k, v)


def read_trajectory(path: Path, names: list[str], yaw: bool = False):
    """trajectory.csv as times (K,) and positions (K, N, 2), NaN where a body has no row; with
    ``yaw``, the yaws (K, N) too."""
    rows = list(csv.DictReader(path.open()))
    t = sorted({float(r["t"]) for r in rows})
    index = {n: j for j, n in enumerate(names)}
    x = np.full((len(t), len(names), 2), np.nan)
    a = np.full((len(t), len(names)), np.nan)
    tk = {v: i for i, v in enumerate(t)}
    for r in rows:
        k, j = tk[float(r["t"])], index[r["body"]]
        x[k, j] = float(r["x"]), float(r["y"])
        a[k, j] = float(r["yaw"])
    return (np.array(t), x, a) if yaw else (np.array(t), x)


def run_events(summary: dict) -> list[str]:
    """The summary's events but one: a node whose DDS teardown hung after the run (Fast DDS 2.14's
    deadlock, upstream; its watchdog ends it and the launcher reports it), which says nothing
    about the run."""
    return [e for e in summary["events"] if "then its DDS teardown hung" not in e]


def assert_fault_free(summary: dict) -> None:
    """A run without injected faults has no fault event, no missing command and nothing the
    simulator had to give up on."""
    assert summary["fault_events"] == [], summary["fault_events"]
    assert summary["simulator"]["missing_commands"] == 0, summary["simulator"]
    assert summary["simulator"]["faults_seen"] == [], summary["simulator"]["faults_seen"]
    sim, lat = summary["simulator"], summary["simulator"]["answer_latency_ms"]
    if sim["clock"] == "lockstep":  # every dog's answer to frames 1 .. K-1 (the run ends on sending K)
        assert lat["n"] == (sim["frames"] - 2) * summary["n_dogs"], lat
    assert 0 < lat["p50"] <= lat["p99"] <= lat["max"], lat


def graph_and_in_process(
    tmp_path, data: dict, nominal: np.ndarray | None = None, **kw
) -> tuple[dict, np.ndarray, object, np.ndarray]:
    """Run the scenario ``data`` through the graph and in-process: the summary, the graph's
    positions per frame, the in-process run and its positions. ``nominal``: a planner's nominals,
    played by nominal_player through the graph and given to ``simulate`` in-process."""
    import yaml

    from herding_core.scenario import parse_scenario

    f = tmp_path / "scenario.yaml"
    f.write_text(yaml.safe_dump(data))
    s = parse_scenario(data, str(f))
    if nominal is not None:
        np.save(tmp_path / "nominal.npy", nominal)
        kw["nominal"] = tmp_path / "nominal.npy"
    code, summary = run_graph(s, f, tmp_path / "out", timeout=300, **{"plots": False, **kw})
    assert code == 0, summary.get("events")
    _, x = read_trajectory(tmp_path / "out" / "trajectory.csv", [b.name for b in s.sheep + s.dogs])
    ref = simulate(s, nominal=nominal)
    if kw.get("clock", "lockstep") == "lockstep":
        assert_csv_equals_in_process(tmp_path / "out" / "trajectory.csv", ref, tmp_path / "in_process.csv")
        assert_bag_equals_in_process(tmp_path / "out", ref)
    return summary, x, ref, np.array([np.vstack([a, b]) for a, b in zip(ref.x_S, ref.x_D, strict=True)])


def assert_csv_equals_in_process(graph_csv: Path, ref, in_process_csv: Path) -> None:
    """The graph's trajectory.csv and the in-process run's say the same, row for row, yaw
    included (one definition of a body's yaw, world.body_yaws, in both engines)."""
    names = [b.name for b in ref.scenario.sheep + ref.scenario.dogs]
    write_run_trajectory(ref, in_process_csv)
    t, x, yaw = read_trajectory(graph_csv, names, yaw=True)
    t_in, x_in, yaw_in = read_trajectory(in_process_csv, names, yaw=True)
    np.testing.assert_array_equal(t, t_in)
    np.testing.assert_allclose(x, x_in, atol=1e-6)  # 6 decimals
    turn = np.abs(np.angle(np.exp(1j * (yaw - yaw_in))))  # the same heading, whichever way it is wrapped
    assert np.nanmax(turn, initial=0.0) < 2e-6, np.unravel_index(np.nanargmax(turn), turn.shape)


def assert_bag_equals_in_process(out: Path, ref) -> None:
    """Every pose the bag holds is the in-process run's, to the bit (float64, as published): a
    difference in how the graph computes shows at the frame it arises, before the sheep's
    dynamics amplify it into something trajectory.csv's 6 decimals can see. The whole frames
    (reliable) where the dogs read them; else the per-body poses (best effort: those recorded)."""
    names = [b.name for b in ref.scenario.sheep + ref.scenario.dogs]
    x_ref = np.array([np.vstack([a, b]) for a, b in zip(ref.x_S, ref.x_D, strict=True)])
    k_of = {round(t * 1e9): k for k, t in enumerate(ref.t)}  # a frame's stamp (whole ns) -> its index
    bag = _bag(out)
    whole = [m for topic, m in bag if topic == "/herding/mocap_frames"]
    got: list[tuple[int, int, float, float]] = []  # (frame, body, x, y)
    if whole:
        assert len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in whole}) == len(ref.t)
        for m in whole:
            k = k_of[m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec]
            got += [(k, names.index(p.name), p.pose.position.x, p.pose.position.y) for p in m.poses]
    else:
        for topic, m in bag:
            if topic.startswith("/vrpn_mocap/"):
                k = k_of[m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec]
                got.append((k, names.index(topic.split("/")[2]), m.pose.position.x, m.pose.position.y))
        assert len(got) > 0.9 * x_ref.shape[0] * x_ref.shape[1]
    k, j, x, y = (np.array(c) for c in zip(*got, strict=True))
    np.testing.assert_array_equal(np.stack([x, y], axis=1), x_ref[k.astype(int), j.astype(int)])


@pytest.mark.parametrize(
    ("controller", "poses"),
    [("centralized", "frame"), ("dual_subgradient", "frame"), ("one_to_one", "per_body")],
)
def test_five_dogs_through_the_graph_equal_the_in_process_run_at_every_frame(controller, poses, tmp_path, isolated):
    """The paper's scale, robust mode: a process per dog and per bridge, lockstep, the same
    trajectory as the in-process engine at every frame (to the bit), and no fault where none was
    injected; the dogs reading whole frames (`herd run`'s default, and one_to_one's in the long
    run below) or a pose topic per body (vrpn_mocap's)."""
    from herding_core.starts import Ranges, random_scenario

    r = Ranges(n_dogs=5, n_sheep=5, mode="robust", max_speed=0.8, sheep_max_speed=0.2, duration=3.0)
    summary, x, ref, x_ref = graph_and_in_process(tmp_path, random_scenario(r, controller, 7), poses=poses)
    assert summary["ended"] == "completed" and summary["frames"] == len(ref.t)
    np.testing.assert_allclose(x, x_ref, atol=1e-6)
    assert_fault_free(summary)


def test_a_long_lockstep_run_equals_the_in_process_run_at_every_frame(tmp_path, isolated):
    """20 s of 5 v 5 (400 frames), every pose equal to the bit: the graph and the in-process
    engine compute the same numbers, not nearly the same. (With frame times of k dt in-process
    against the stamps' whole nanoseconds in the graph, a 70 s run of this start parted by
    0.15 m at 65 s in trajectory.csv; the bits part within the first frames.)"""
    arc = np.linspace(-np.pi / 3, np.pi / 3, 5)

    def at(r: float, a: float) -> list[float]:
        return [round(float(r * np.cos(a)), 4), round(float(r * np.sin(a)), 4)]

    data = {
        "name": "long_5v5",
        "controller": "one_to_one",
        "mode": "robust",
        "robot": {"max_speed": 0.8, "sheep_max_speed": 0.2},
        "duration": 20.0,
        "dt": 0.05,
        "goal": [0.0, 0.0],
        "zones": [{"center": [0.0, 0.0], "radius": 0.6}],
        "sheep": [{"name": f"sheep_{i}", "position": at(1.5, a)} for i, a in enumerate(arc)],
        "dogs": [{"name": f"dog_{i}", "position": at(1.15, a), "heading": 0.0} for i, a in enumerate(arc)],
    }
    summary, x, ref, x_ref = graph_and_in_process(tmp_path, data)
    assert summary["ended"] == "completed" and summary["frames"] == len(ref.t) == 401
    np.testing.assert_allclose(x, x_ref, atol=1e-6)  # trajectory.csv holds 6 decimals
    assert_fault_free(summary)


@pytest.mark.parametrize(
    "dual",
    [{"graph": "path", "reliability": "best_effort"}, {"graph": "star"}, {"comm_radius": 1.0}],
    ids=["path-best_effort", "star", "comm_radius"],
)
def test_approach_2_on_a_sparse_graph_through_the_graph_equals_the_in_process_run(dual, tmp_path, isolated):
    """5 dogs that talk only to their path or star neighbours (the ring: tests/nodes/test_netns.py, over
    UDP), or only within 1 m (recomputed every
    frame from the poses), relaying blocks over /herding/dual: the in-process run at every
    frame (whose commands are eq. (12)'s, tests/core/test_graphs.py), the graph in use reported, and
    a split of the graph reported as an event, never a fault. On the path (the most rounds a
    step), the rounds go best effort (``dual.reliability``): the same run, and every dog's rounds
    recorded by the monitor's best-effort reader."""
    from herding_core.starts import Ranges, random_scenario

    r = Ranges(n_dogs=5, n_sheep=5, mode="robust", max_speed=0.8, sheep_max_speed=0.2, duration=3.0)
    data = {**random_scenario(r, "dual_subgradient", 7), "dual": dual}
    summary, x, ref, x_ref = graph_and_in_process(tmp_path, data)
    assert summary["ended"] == "completed" and summary["frames"] == len(ref.t)
    np.testing.assert_allclose(x, x_ref, atol=1e-6)
    assert summary["dual_graph"] == dual.get("graph", "complete, comm_radius 1 m")
    splits = [e for e in summary["fault_events"] if e["event"].startswith("communication graph")]
    assert summary["fault_events"] == splits
    assert summary["simulator"]["missing_commands"] == 0 and summary["simulator"]["faults_seen"] == []
    if "reliability" in dual:
        senders = {m.dog for topic, m in _bag(tmp_path / "out") if topic == "/herding/dual"}
        assert senders == {f"dog_{k}" for k in range(5)}, senders
    if "graph" in dual:
        assert summary["graph_pieces_max"] == 1 and not splits
    else:  # this start's dogs drift apart: the graph splits in 36 of its 60 steps (in-process)
        assert summary["graph_pieces_max"] > 1 and splits


def test_ten_dogs_composed_five_per_process_equal_the_in_process_run(tmp_path, isolated):
    """--compose: several dogs and their bridges in one process, one executor; the same run."""
    from herding_core.starts import Ranges, random_scenario

    r = Ranges(n_dogs=10, n_sheep=10, mode="robust", max_speed=0.8, sheep_max_speed=0.2, duration=1.5)
    r = dataclasses.replace(r, sheep_radius=(1.2, 3.0), dog_radius=(0.9, 3.5), sheep_angle=(-90.0, 90.0))
    summary, x, ref, x_ref = graph_and_in_process(tmp_path, random_scenario(r, "one_to_one", 11), compose=5)
    assert {p for p in summary["processes"] if p.startswith("dogs_")} == {"dogs_0_4", "dogs_5_9"}
    assert not any(p.endswith(("_controller", "_bridge")) for p in summary["processes"])
    assert summary["frames"] == len(ref.t)
    np.testing.assert_allclose(x, x_ref, atol=1e-6)
    assert_fault_free(summary)


def test_poses_at_100_hz_control_at_20_hz_realtime(tmp_path, isolated):
    """A Vicon's rate: the simulator publishes poses at 100 Hz, the dogs run Algorithm 1 at the
    scenario's 20 Hz: 20 setpoints a second each, every step's rounds finish, and the run keeps
    to the wall clock without a breach."""
    from herding_core.starts import Ranges, random_scenario

    r = Ranges(n_dogs=3, n_sheep=3, mode="robust", max_speed=0.8, sheep_max_speed=0.2, duration=4.0)
    data = random_scenario(r, "dual_subgradient", 3)
    summary, _, _, _ = graph_and_in_process(
        tmp_path, data, clock="realtime", extra_params={"sheep_sim": {"mocap_rate": 100.0}}
    )
    assert summary["ended"] == "completed" and summary["simulator"]["clock"] == "realtime"
    assert 3.6 < summary["wall_time"] < 6.4  # 4 s of simulated time took about 4 s of wall time
    assert summary["breached"] is False
    assert summary["frames"] >= 0.9 * 100 * 4.0  # every pose frame recorded
    msgs = _bag(tmp_path / "out")
    for d in ("dog_0", "dog_1", "dog_2"):
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for t, m in msgs if t == f"/{d}/velocity_setpoint"]
        assert 0.9 * 20 * 4.0 <= len(stamps) <= 20 * 4.0 + 1, (d, len(stamps))  # one per control period
        periods = np.floor(np.array(stamps) / 0.05 + 1e-6)
        assert len(set(periods)) == len(periods), (d, stamps)  # never two in one control period
    status = [m for t, m in msgs if t == "/herding/status"]
    assert status and all(m.qp_status == 0 for m in status)  # every step's rounds finished (solved)
    assert_fault_free(summary)  # the clock starts once every dog answered frame 0: none missed


def test_a_recorder_killed_mid_run_leaves_a_bag_the_mcap_reader_opens(tmp_path, isolated):
    """SIGKILL to the monitor: the run ends (it is essential), and `herd run` recovers run.mcap
    into a file the standard reader opens, holding the messages recorded before the kill."""
    import os
    import signal
    import threading
    import time

    from mcap.reader import make_reader

    path = SCENARIOS / "goal_in_zone_2v2.yaml"
    f = tmp_path / "long.yaml"
    f.write_text(path.read_text().replace("duration: 15.0", "duration: 60.0"))
    s = load_scenario(f)
    out = tmp_path / "out"

    def kill_monitor() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if float((out / "progress").read_text().split()[0]) > 3.0:
                    break
            except (OSError, ValueError, IndexError):
                pass
            time.sleep(0.1)
        for pid in _pids_with(["monitor", str(f)]):
            os.kill(pid, signal.SIGKILL)

    killer = threading.Thread(target=kill_monitor)
    killer.start()
    code, summary = run_graph(s, f, out, timeout=120, plots=False)
    killer.join()
    assert code != 0 and summary["ended"] == "crashed"
    assert summary["processes"]["monitor"] == -9
    assert summary["bag_recovered"]["messages"] > 0 and (out / "run.mcap.unclosed").exists()
    with (out / "run.mcap").open("rb") as fh:
        reader = make_reader(fh)
        info = reader.get_summary()
        n = sum(info.statistics.channel_message_counts.values())
        poses = sum(1 for _ in reader.iter_messages(topics=["/vrpn_mocap/sheep_0/pose"]))
    assert n == summary["bag_recovered"]["messages"]
    assert poses > 20  # frames of the first seconds (the last chunk, up to 64 KiB, is lost with the process)
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert len(rows) > 1 + 20 * (len(s.sheep) + len(s.dogs))  # flushed per frame: nothing lost there


def test_a_recorder_that_falls_seconds_behind_still_records_every_frame(tmp_path, isolated):
    """SIGSTOP the monitor for 1 s of a lockstep run (the simulator does not wait for it): the
    frames it missed meanwhile (a best-effort reader loses what its transport's queue cannot
    hold) still reach it on the whole-frame topic, so trajectory.csv and the summary hold every
    frame the simulator published, and the summary says none was missed; every dog's status of
    every frame reaches it too (a reader keeping the last 1000 of all dogs' lost about 50 of
    1600 in 2 runs of 5)."""
    import os
    import signal
    import threading
    import time

    path = SCENARIOS / "goal_in_zone_2v2.yaml"
    f = tmp_path / "stalled.yaml"
    f.write_text(path.read_text().replace("duration: 15.0", "duration: 60.0"))
    s = load_scenario(f)
    out = tmp_path / "out"
    stalled: list[float] = []
    pids_stopped: list[int] = []

    def stall_monitor() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if float((out / "progress").read_text().split()[0]) >= 0.5:  # early: the run is ~4 s
                    break
            except (OSError, ValueError, IndexError):
                pass
            time.sleep(0.02)
        pids = _pids_with(["monitor", str(f)])
        pids_stopped.extend(pids)
        # Once in 4 runs under a full suite's load the simulator stood still for the whole stall
        # (a process stopped inside a lock its writers share, Fast DDS's shared-memory port
        # lock being our guess): such a stall tells nothing, so it is tried again.
        for _ in range(3):
            for pid in pids:
                os.kill(pid, signal.SIGSTOP)
            t0 = _sim_time(out)
            time.sleep(1.0)
            stalled.append(_sim_time(out) - t0)  # simulated seconds run past the stopped monitor
            for pid in pids:
                os.kill(pid, signal.SIGCONT)
            if stalled[-1] > 0.5:
                break
            time.sleep(0.2)

    staller = threading.Thread(target=stall_monitor)
    staller.start()
    try:
        code, summary = run_graph(s, f, out, timeout=120, plots=False)
    finally:
        staller.join()
    assert code == 0, summary.get("events")
    assert pids_stopped and stalled and stalled[-1] > 0.5, (pids_stopped, stalled)  # the run went on meanwhile
    assert summary["simulator"]["mocap_frames"] == s.steps + 1
    assert summary["frames"] == s.steps + 1 and summary["frames_not_recorded"] == 0
    # every dog's status of every frame (the reader keeps all; each dog's writer the last 1000)
    assert summary["qp_status_counts"]["solved"] == len(s.dogs) * (s.steps + 1), summary["events"]
    assert run_events(summary) == [], summary["events"]
    t, x = read_trajectory(out / "trajectory.csv", [b.name for b in s.sheep + s.dogs])
    np.testing.assert_allclose(t, np.arange(s.steps + 1) * s.dt, atol=1e-9)
    assert not np.isnan(x).any()
    frames = [m for topic, m in _bag(out) if topic == "/herding/mocap_frames"]
    assert len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in frames}) == s.steps + 1


def _sim_time(out: Path) -> float:
    return float((out / "progress").read_text().split()[0])


def _bag(out: Path) -> list:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with (out / "run.mcap").open("rb") as fh:
        return [
            (c.topic, m) for _, c, _, m in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
        ]


@pytest.mark.parametrize("controller", ["one_to_one", "dual_subgradient"])
def test_each_controller_through_the_graph_matches_the_in_process_run(controller, tmp_path, isolated):
    """2 v 2, faithful (the paper's controllers; centralized: the unicycle test below, and at 5
    dogs above): the in-process run, the outputs of the contract, and the bag holding its topics."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = SCENARIOS / "goal_in_zone_2v2.yaml"
    s = load_scenario(path).with_(controller=controller, duration=6.0)
    scenario_file = tmp_path / "scenario.yaml"
    text = path.read_text().replace("controller: centralized", f"controller: {controller}")
    scenario_file.write_text(text.replace("duration: 15.0", "duration: 6.0"))
    code, summary = run_graph(s, scenario_file, tmp_path / "out", timeout=240)
    out = tmp_path / "out"
    assert code == 0, (summary.get("events"), (out / "logs").iterdir())
    assert summary["ended"] == "completed" and summary["engine"] == "ros"
    assert summary["breached"] is False and summary["min_zone_clearance"] > 0
    # one OS process per dog, and per bridge
    procs = summary["processes"]
    assert {f"{d.name}_controller" for d in s.dogs} <= set(procs) and {f"{d.name}_bridge" for d in s.dogs} <= set(procs)
    from herding_sim.launcher import process_kind  # what the CPU figures sum by

    assert {process_kind(p) for p in procs} == {"dog", "bridge", "simulator", "monitor"}, procs
    assert summary["frames"] == s.steps + 1
    # how long the graph took to start: the launch to frame 0, the simulator's part of it discovery
    assert 0 < summary["simulator"]["discovery_s"] < summary["start_up_s"] < summary["launcher_wall_time"]
    for f in ("run.mcap", "trajectory.csv", "trajectories.png", "h.png", "clearance.png", "summary.json"):
        assert (out / f).stat().st_size > 0

    names = [b.name for b in s.sheep + s.dogs]
    t, x = read_trajectory(out / "trajectory.csv", names)
    ref = simulate(s)
    x_ref = np.array([np.vstack([a, b]) for a, b in zip(ref.x_S, ref.x_D, strict=True)])
    np.testing.assert_allclose(t, ref.t, atol=1e-9)
    np.testing.assert_allclose(x, x_ref, atol=1e-6)
    assert_bag_equals_in_process(out, ref)
    assert summary["min_zone_clearance"] == pytest.approx(ref.min_clearance, abs=1e-6)
    assert_fault_free(summary)

    # the bag holds the contract's topics, with their types
    with (out / "run.mcap").open("rb") as fh:
        reader = make_reader(fh)
        info = reader.get_summary()
        topics = {c.topic: info.schemas[c.schema_id].name for c in info.channels.values()}
        counts = {info.channels[cid].topic: n for cid, n in info.statistics.channel_message_counts.items()}
        # frame 0 is sent again while a dog has not answered it (RESEND_FIRST): one stamp per frame
        channel = next(c.id for c in info.channels.values() if c.topic == "/vrpn_mocap/dog_1/pose")
        bridge = {f"/{d}/{k}": [] for d in ("dog_0", "dog_1") for k in ("cmd_vel", "wheel_speeds")}
        stamps = set()
        for _s, c, m in reader.iter_messages():
            if c.id == channel:
                stamps.add(m.publish_time)
            elif c.topic in bridge:
                bridge[c.topic].append(m.publish_time)
    assert topics["/vrpn_mocap/sheep_0/pose"] == "geometry_msgs/msg/PoseStamped"
    assert topics["/herding/mocap_frames"] == "herding_msgs/msg/NamedPoseArray"
    assert topics["/dog_0/velocity_setpoint"] == "geometry_msgs/msg/TwistStamped"
    assert topics["/dog_1/cmd_vel"] == "geometry_msgs/msg/TwistStamped"
    assert topics["/dog_0/wheel_speeds"] == "herding_msgs/msg/WheelSpeeds"
    assert topics["/herding/status"] == "herding_msgs/msg/DogStatus"
    assert topics.get("/herding/dual") == (
        "herding_msgs/msg/DualMultipliers" if controller == "dual_subgradient" else None
    )
    assert topics["/herding/markers"] == "visualization_msgs/msg/MarkerArray"
    # every stamp a frame's, frame 0's sent again under its own (best effort: a loaded machine
    # may drop a pose, so not every frame's need be there)
    frame_stamps = {round(t * 1e9) for t in ref.t}
    assert stamps <= frame_stamps and len(stamps) > 0.9 * len(frame_stamps), (sorted(stamps), counts)
    assert counts["/herding/status"] == 2 * (s.steps + 1) or counts["/herding/status"] == 2 * s.steps
    for d in ("dog_0", "dog_1"):
        # every setpoint from frame 0 on: the monitor reads poses once the dogs' writers matched it
        assert counts[f"/{d}/velocity_setpoint"] >= s.steps, counts
        # every bridge answer is a pair, cmd_vel and wheel speeds under the setpoint's (a frame's)
        # stamp (a single integrator's bridge is not waited for frame by frame, so it may skip
        # setpoints). Its stop commands (no setpoint for its timeout, and at shutdown) are stamped
        # with its clock: one cut by the SIGINT that ends the run can lack its second half.
        answers = {k: [x for x in v if x in frame_stamps] for k, v in bridge.items() if k.startswith(f"/{d}/")}
        assert answers[f"/{d}/cmd_vel"] == answers[f"/{d}/wheel_speeds"] and answers[f"/{d}/cmd_vel"], counts
        stops = {k: len(v) - len(answers[k]) for k, v in bridge.items() if k.startswith(f"/{d}/")}
        assert stops[f"/{d}/wheel_speeds"] <= stops[f"/{d}/cmd_vel"] <= stops[f"/{d}/wheel_speeds"] + 1, stops
    # the bag decodes with the recorded schemas
    with (out / "run.mcap").open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, _channel, _message, decoded in reader.iter_decoded_messages(topics=["/herding/status"]):
            assert decoded.controller == controller and len(decoded.h) == 2
            break
    assert json.loads((out / "summary.json").read_text())["bag_messages"] == sum(counts.values())


def _pids_with(words: list[str]) -> list[int]:
    """Processes whose command line holds every word (this test's own: its scenario path is unique)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if all(w in cmd for w in words):
                pids.append(int(proc.name))
    return pids


def test_a_crashed_simulator_stops_the_run_and_every_output_is_still_written(tmp_path):
    """`herd run` as a user runs it; the simulator (an essential node) is killed mid-run. (A dead
    dog is a fault the run survives: tests/nodes/test_faults.py.)"""
    import os
    import signal
    import subprocess
    import sys
    import time

    path = SCENARIOS / "goal_in_zone_2v2.yaml"
    scenario_file = tmp_path / "crash.yaml"
    scenario_file.write_text(path.read_text().replace("duration: 15.0", "duration: 60.0"))
    out = tmp_path / "out"
    env = isolated_env()
    herd = subprocess.Popen(
        [sys.executable, "-m", "herding_sim.cli", "run", str(scenario_file), "--out", str(out)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        victim = None
        while time.monotonic() < deadline and victim is None:
            time.sleep(0.2)
            if (out / "progress").exists() and float((out / "progress").read_text().split()[0]) > 1.0:
                pids = _pids_with(["sheep_sim", f"scenario:={scenario_file}"])
                victim = pids[0] if pids else None
        assert victim, "the simulator process never showed up"
        os.kill(victim, signal.SIGKILL)
        output, _ = herd.communicate(timeout=90)
    finally:
        if herd.poll() is None:
            os.killpg(herd.pid, signal.SIGKILL)
            herd.wait()
    text = output.decode()
    assert herd.returncode != 0, text
    assert "sheep_sim exited with status -9" in text, text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ended"] == "crashed"
    assert summary["processes"]["sheep_sim"] == -9
    assert all(code is not None for code in summary["processes"].values())  # nothing left running
    frames = summary["frames"]
    rows = list(csv.DictReader((out / "trajectory.csv").open()))
    per_frame = [sum(1 for r in rows if r["t"] == t) for t in dict.fromkeys(r["t"] for r in rows)]
    # complete to the last frame (whose poses the killed simulator may not all have sent)
    assert frames > 20 and len(per_frame) == frames and set(per_frame[:-1]) == {4}
    assert (out / "run.mcap").stat().st_size > 0 and (out / "trajectories.png").exists()
    assert summary["peak_rss_mb"]["dog_0_controller"] > 10


def test_ctrl_c_stops_the_graph_and_keeps_the_outputs(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    scenario_file = tmp_path / "long.yaml"
    scenario_file.write_text(
        (SCENARIOS / "goal_in_zone_2v2.yaml").read_text().replace("duration: 15.0", "duration: 60.0")
    )
    out = tmp_path / "out"
    herd = subprocess.Popen(
        [sys.executable, "-m", "herding_sim.cli", "run", str(scenario_file), "--out", str(out)],
        env=isolated_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            time.sleep(0.2)
            if (out / "progress").exists() and float((out / "progress").read_text().split()[0]) > 1.0:
                break
        herd.send_signal(signal.SIGINT)
        output, _ = herd.communicate(timeout=90)
    finally:
        if herd.poll() is None:
            os.killpg(herd.pid, signal.SIGKILL)
            herd.wait()
    assert herd.returncode != 0, output.decode()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ended"] == "interrupted"
    assert all(code is not None for code in summary["processes"].values())
    assert _pids_with([f"scenario:={scenario_file}"]) == []
    assert summary["frames"] > 20 and (out / "run.mcap").stat().st_size > 0


def test_unicycle_robots_through_bridges_match_the_in_process_run(tmp_path, isolated):
    """Dogs as Khepera unicycles with a speed limit: setpoint -> bridge -> cmd_vel -> simulator."""
    path = SCENARIOS / "goal_in_zone_2v2.yaml"
    text = path.read_text().replace("duration: 15.0", "duration: 4.0")
    text = text.replace(
        "robot: {kinematics: single_integrator, max_speed: null}", "robot: {kinematics: unicycle, max_speed: 0.8}"
    )
    f = tmp_path / "unicycle.yaml"
    f.write_text(text)
    s = load_scenario(f)
    assert s.kinematics == "unicycle"
    code, summary = run_graph(s, f, tmp_path / "out", timeout=240, plots=False)
    assert code == 0, summary.get("events")
    names = [b.name for b in s.sheep + s.dogs]
    _t, x = read_trajectory(tmp_path / "out" / "trajectory.csv", names)
    ref = simulate(s)
    x_ref = np.array([np.vstack([a, b]) for a, b in zip(ref.x_S, ref.x_D, strict=True)])
    np.testing.assert_allclose(x, x_ref, atol=1e-6)
    assert_csv_equals_in_process(tmp_path / "out" / "trajectory.csv", ref, tmp_path / "in_process.csv")
    assert_bag_equals_in_process(tmp_path / "out", ref)
    assert_fault_free(summary)


# Seeded random starts (herd sweep's ranges, 6 s) where the faithful mode breaches and the robust
# mode does not: the faithful breach in-process (the graph equals it, tested above), the robust
# mode's hold through the graph (centralized's robust mode through the graph: the five-dog test).
ROBUST_CASES = [("one_to_one", 101), ("dual_subgradient", 100)]


@pytest.mark.parametrize("controller,seed", ROBUST_CASES, ids=[f"{c}-{s}" for c, s in ROBUST_CASES])
def test_robust_mode_holds_through_the_graph_where_the_faithful_mode_breaches(controller, seed, tmp_path, isolated):
    import yaml

    from herding_core.scenario import parse_scenario
    from herding_core.starts import Ranges, random_scenario

    def start(mode: str) -> dict:
        return random_scenario(Ranges(mode=mode, max_speed=0.8, sheep_max_speed=0.2, duration=6.0), controller, seed)

    assert simulate(parse_scenario(start("faithful"))).summary()["breached"] is True
    data = start("robust")
    f = tmp_path / "robust.yaml"
    f.write_text(yaml.safe_dump(data))
    s = parse_scenario(data, str(f))
    code, summary = run_graph(s, f, tmp_path / "robust", timeout=240, plots=False)
    assert code == 0, summary.get("events")
    assert summary["ended"] == "completed" and summary["mode"] == "robust"
    ref = simulate(s)
    names = [b.name for b in s.sheep + s.dogs]
    _, x = read_trajectory(tmp_path / "robust" / "trajectory.csv", names)
    x_ref = np.array([np.vstack([a, b]) for a, b in zip(ref.x_S, ref.x_D, strict=True)])
    np.testing.assert_allclose(x, x_ref, atol=1e-6)
    assert_bag_equals_in_process(tmp_path / "robust", ref)
    assert summary["max_commanded_speed"] <= 0.8 + 1e-9
    assert_fault_free(summary)
    assert summary["breached"] is False and summary["min_zone_clearance"] > 0


def test_a_breach_through_the_graph_is_reported_as_in_process(tmp_path, isolated):
    """The faithful mode's breach of ROBUST_CASES' first start: the monitor's summary.json says
    which sheep got in, at which frame and how deep, as the in-process run's does."""
    from herding_core.starts import Ranges, random_scenario

    controller, seed = ROBUST_CASES[0]
    data = random_scenario(Ranges(mode="faithful", max_speed=0.8, sheep_max_speed=0.2, duration=6.0), controller, seed)
    summary, x, ref, x_ref = graph_and_in_process(tmp_path, data)
    np.testing.assert_allclose(x, x_ref, atol=1e-6)
    want = ref.summary()["breaches"]
    assert want and summary["breached"] is True
    assert [(b["sheep"], b["zone"], b["t_in"], b["frames_inside"]) for b in summary["breaches"]] == [
        (b["sheep"], b["zone"], b["t_in"], b["frames_inside"]) for b in want
    ]
    for got, b in zip(summary["breaches"], want, strict=True):
        assert got["min_clearance"] == pytest.approx(b["min_clearance"], abs=1e-6)
        np.testing.assert_allclose(got["x_in"], b["x_in"], atol=1e-6)
    assert_fault_free(summary)
    log = (tmp_path / "out" / "logs" / "monitor.log").read_text()
    for b in want:  # the monitor said so as it happened
        assert f"breach: {b['sheep']} is inside zone {b['zone']} at t = {b['t_in']:.2f} s" in log, log[-2000:]
    # the bag's last scene is the last frame's, and shows where each sheep that got in was first seen inside
    last = [m for topic, m in _bag(tmp_path / "out") if topic == "/herding/markers"][-1]
    assert {(mk.header.stamp.sec, mk.header.stamp.nanosec) for mk in last.markers} == {
        divmod(round(ref.t[-1] * 1e9), 10**9)
    }
    shown = {mk.text: (mk.pose.position.x, mk.pose.position.y) for mk in last.markers if mk.ns == "breaches"}
    assert set(shown) == {f"{b['sheep']} in at {b['t_in']:.2f} s" for b in want}
    for b in want:
        np.testing.assert_allclose(shown[f"{b['sheep']} in at {b['t_in']:.2f} s"], b["x_in"], atol=1e-6)


# Seeded starts (herd sweep's ranges) that the robust mode breaches and the predictive guard holds
# for the whole 15 s in-process (tests/core/test_predict.py); here each runs long enough for the robust
# mode's breach (t = 2.2 s and 6.95 s).
PREDICT_CASES = [("one_to_one", 3, 3, 0.4, 7, 3.0), ("centralized", 2, 4, 0.2, 17, 7.5)]


@pytest.mark.parametrize(
    "controller,n,m,sheep_speed,seed,duration", PREDICT_CASES, ids=[f"{c[0]}-{c[4]}" for c in PREDICT_CASES]
)
def test_the_predictive_guard_through_the_graph_equals_the_in_process_run(
    controller, n, m, sheep_speed, seed, duration, tmp_path, isolated
):
    """Each dog plans from the frame alone (centralized dogs: every dog's plan), so a process per dog
    computes the in-process run at every frame: the start the robust mode loses is held."""
    from herding_core.scenario import parse_scenario
    from herding_core.starts import Ranges, random_scenario

    def ranges(predict: bool) -> Ranges:
        return Ranges(
            n_dogs=n,
            n_sheep=m,
            max_speed=0.8,
            sheep_max_speed=sheep_speed,
            mode="robust",
            duration=duration,
            robust=(("predict", predict),),
        )

    assert simulate(parse_scenario(random_scenario(ranges(False), controller, seed))).summary()["breached"] is True
    summary, x, ref, x_ref = graph_and_in_process(tmp_path, random_scenario(ranges(True), controller, seed))
    assert summary["ended"] == "completed" and summary["frames"] == len(ref.t)
    np.testing.assert_allclose(x, x_ref, atol=1e-6)
    assert summary["breached"] is False and summary["max_commanded_speed"] <= 0.8 + 1e-9
    assert_fault_free(summary)


def test_herd_turn_through_the_graph_equals_the_in_process_run(tmp_path, isolated):
    """robust.herd_turn takes the herd's side from the frame alone, so every centralized dog's
    process computes the in-process run: a 2 v 4 start the unturned guard loses by t = 5.1 s
    (tests/core/test_robust.py: HELD_BY_HERD_TURN) is held through the graph too."""
    from herding_core.scenario import parse_scenario
    from herding_core.starts import Ranges, random_scenario

    r = Ranges(n_dogs=2, n_sheep=4, max_speed=0.8, sheep_max_speed=0.2, mode="robust", duration=6.0)
    data = random_scenario(r, "centralized", 8)
    assert simulate(parse_scenario(data)).summary()["breached"] is True
    summary, x, ref, x_ref = graph_and_in_process(tmp_path, {**data, "robust": {"herd_turn": 45.0}})
    assert summary["ended"] == "completed" and summary["frames"] == len(ref.t)
    np.testing.assert_allclose(x, x_ref, atol=1e-6)
    assert summary["breached"] is False and summary["max_commanded_speed"] <= 0.8 + 1e-9
    assert_fault_free(summary)


@pytest.mark.parametrize(("controller", "poses"), [("centralized", "frame"), ("one_to_one", "per_body")])
def test_a_planners_nominals_through_the_graph_equal_the_in_process_run(controller, poses, tmp_path, isolated):
    """herd run --nominal: nominal_player sends each frame's row of the file on /<dog>/nominal_velocity
    and every dog's robust QP takes it (centralized: every dog's, for the joint QP), each frame
    waiting for them: the graph computes engine.simulate(nominal=...) at every frame, the barrier
    and the speed limit with the last word; the bag keeps the nominals as they were sent."""
    from herding_core.scenario import parse_scenario
    from herding_core.starts import Ranges, random_scenario

    r = Ranges(n_dogs=2, n_sheep=2, max_speed=0.8, sheep_max_speed=0.2, mode="robust", duration=3.0)
    data = random_scenario(r, controller, 3)
    s = parse_scenario(data)
    ang = np.linspace(0.0, 6.0, s.steps)[:, None] + np.array([0.0, 2.0])  # each dog on a circle of its own
    U = 1.2 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)  # 1.2 m/s asked: over the 0.8 limit
    summary, x, ref, x_ref = graph_and_in_process(tmp_path, data, U, poses=poses)
    assert summary["ended"] == "completed" and summary["frames"] == len(ref.t)
    np.testing.assert_allclose(x, x_ref, atol=1e-6)
    assert_fault_free(summary)
    guard = simulate(s)
    assert not np.allclose(np.array(ref.x_D), np.array(guard.x_D), atol=1e-3)  # the plan was taken
    assert summary["max_commanded_speed"] <= 0.8 + 1e-9
    sent, taken = {}, {}
    for topic, m in _bag(tmp_path / "out"):
        if topic == "/herding/status":
            taken[(m.dog, m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)] = list(m.external_nominals)
        if topic.endswith("/nominal_velocity"):
            k = round((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9) / s.dt)
            sent[(topic.split("/")[1], k)] = (m.twist.linear.x, m.twist.linear.y)
    assert len(sent) == s.steps * len(s.dogs)
    for (dog, k), v in sent.items():
        np.testing.assert_array_equal(v, U[k, [d.name for d in s.dogs].index(dog)])
    names = [d.name for d in s.dogs]  # each status says whose nominals its QP took from outside
    assert len(taken) >= (s.steps - 1) * len(names)
    assert all(v == (names if controller == "centralized" else [dog]) for (dog, _), v in taken.items()), taken
    # the planner was in charge at every step, and the summaries say so
    assert (summary["own_nominal_steps"], summary["own_nominal_commands"]) == (0, 0)
    assert (ref.summary()["own_nominal_commands"], guard.summary()["own_nominal_commands"]) == (0, None)


def test_a_dog_whose_planner_is_silent_keeps_its_own_nominal(tmp_path, isolated):
    """nominal.external with no planner: no nominal is fresh at any frame, so each dog's QP takes its
    own (the guard's), frame by frame: the run is the guard's run, and each dog says so in its log."""
    import yaml

    from herding_core.scenario import parse_scenario
    from herding_core.starts import Ranges, random_scenario

    r = Ranges(n_dogs=2, n_sheep=2, max_speed=0.8, sheep_max_speed=0.2, mode="robust", duration=2.0)
    data = random_scenario(r, "centralized", 3)
    f = tmp_path / "scenario.yaml"
    f.write_text(yaml.safe_dump(data))
    s = parse_scenario(data, str(f))
    extra = {f"{d.name}_controller": {"nominal.external": "true"} for d in s.dogs}
    code, summary = run_graph(s, f, tmp_path / "out", timeout=300, plots=False, extra_params=extra)
    assert code == 0, summary.get("events")
    assert_csv_equals_in_process(tmp_path / "out" / "trajectory.csv", simulate(s), tmp_path / "in_process.csv")
    for d in s.dogs:
        log = (tmp_path / "out" / "logs" / f"{d.name}_controller.log").read_text()
        assert "no nominal within nominal.timeout (0.25 s)" in log and "the own nominal stands" in log
    statuses = [m for topic, m in _bag(tmp_path / "out") if topic == "/herding/status"]
    assert len(statuses) >= (s.steps - 1) * len(s.dogs) and all(list(m.external_nominals) == [] for m in statuses)
    names = [d.name for d in s.dogs]  # centralized: every live dog's nominal was due, and none came
    assert all(list(m.own_nominals) == names for m in statuses)
    # every command the monitor recorded stood on its own nominals, and summary.json counts them
    assert (
        summary["own_nominal_commands"] == len(statuses) and summary["own_nominal_steps"] == summary["commanded_steps"]
    )
