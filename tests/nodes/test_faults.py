"""Faults injected by `herd run` through the real multi-process graph, and what the run does."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from rosgraph import isolated_env

from conftest import SCENARIOS
from herding_core.scenario import load_scenario
from herding_core.starts import Ranges, random_scenario

pytestmark = pytest.mark.ros  # starts DDS participants


def _scenario(
    tmp_path, controller="one_to_one", seed=100, n_dogs=3, n_sheep=3, duration=6.0, mode="robust",
    kinematics="single_integrator",
):  # fmt: skip
    ranges = Ranges(n_dogs=n_dogs, n_sheep=n_sheep, mode=mode, max_speed=0.8, sheep_max_speed=0.2, duration=duration,
                    kinematics=kinematics)  # fmt: skip
    data = random_scenario(ranges, controller, seed)
    f = tmp_path / f"{controller}_{seed}.yaml"
    f.write_text(yaml.safe_dump(data))
    return f


def frames_of(scenario_file) -> int:
    """Frames of a whole run of this scenario: one per control period, and the first."""
    return load_scenario(scenario_file).steps + 1


def herd_run(tmp_path, scenario, *faults, timeout=240, env=None):
    """`scripts/herd run --no-plots` as a user runs it (in ``env``, default a domain of its own);
    always ended by the test, with its process group."""
    out = tmp_path / "out"
    p = subprocess.Popen(
        [sys.executable, "-m", "herding_sim.cli", "run", str(scenario), "--out", str(out), "--no-plots", *faults],
        env=env or isolated_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        text, _ = p.communicate(timeout=timeout)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    return p.returncode, text.decode(), summary, out


def _dds_log(out) -> list[str]:
    """What DDS told each dog of the others' liveliness (their logs' "DDS:" lines)."""
    return [
        f"{f.stem}: {line.strip()}"
        for f in sorted((out / "logs").glob("dog_*_controller.log"))
        for line in f.read_text().splitlines()
        if "DDS:" in line
    ]


def _bag(out):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with (out / "run.mcap").open("rb") as fh:
        return [
            (c.topic, m) for _, c, _, m in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
        ]


@pytest.mark.parametrize("controller", ["one_to_one", "centralized", "dual_subgradient"])
def test_a_killed_dog_is_noticed_and_the_others_go_on(controller, tmp_path):
    f = _scenario(tmp_path, controller)
    code, text, summary, out = herd_run(tmp_path, f, "--kill", "dog_1@1.5")
    assert code == 0, text
    assert summary["ended"] == "completed"
    assert summary["processes"]["dog_1_controller"] == -9
    killed = [e for e in summary["events"] if "SIGKILL to dog_1_controller" in e]
    assert killed and any("the run goes on without it" in e for e in summary["events"])
    t_kill = float(re.search(r"at t = ([0-9.]+) s", killed[0]).group(1))
    assert t_kill == pytest.approx(1.5)  # lockstep: the frame of t = 1.5 s was held for the kill
    # Both other dogs counted dog_1 dead (DDS liveliness), at that frame or within a few after,
    # and said what they did about it.
    seen = [e for e in summary["fault_events"] if "dog_1 silent" in e["event"]]
    assert {e["dog"] for e in seen} == {"dog_0", "dog_2"}, summary["fault_events"]
    assert all(t_kill - 1e-9 <= e["t"] <= t_kill + 0.25 for e in seen), (t_kill, seen)
    # its robot stands still from the kill on
    rows = [r.split(",") for r in (out / "trajectory.csv").read_text().splitlines()[1:]]
    after = [(float(x), float(y)) for t, b, x, y, _ in rows if b == "dog_1" and float(t) >= t_kill - 1e-9]
    assert len(after) >= 10 and np.ptp(np.array(after), axis=0).max() < 1e-9
    if controller == "one_to_one":
        assert all("goes to" in e["event"] for e in seen)  # its sheep has a new dog
    status = [m for t, m in _bag(out) if t == "/herding/status" and m.dog != "dog_1" and m.header.stamp.sec >= 3]
    wrong = [(m.dog, m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, list(m.alive_dogs)) for m in status]
    wrong = [w for w in wrong if w[2] != ["dog_0", "dog_2"]]
    assert status and not wrong, (wrong, _dds_log(out))  # the DDS liveliness events each dog logged, if not
    assert summary["frames"] == frames_of(f)  # every frame of the run, the dead dog's robot standing still


def test_lost_multiplier_messages_leave_the_rounds_going(tmp_path):
    f = _scenario(tmp_path, "dual_subgradient", duration=1.5)
    data = yaml.safe_load(f.read_text())
    data["dual"] = {**data.get("dual", {}), "round_timeout": 0.05}  # a lost message costs a timeout
    f.write_text(yaml.safe_dump(data))
    code, text, summary, out = herd_run(tmp_path, f, "--drop", "/herding/dual:0.3")
    assert code == 0, text
    assert summary["ended"] == "completed" and summary["frames"] == frames_of(f)
    status = [m for t, m in _bag(out) if t == "/herding/status"]
    assert sum(m.missed_rounds for m in status) > 0  # the last values stood in
    assert all(np.isfinite(m.commanded_speed) and m.commanded_speed <= 0.8 + 1e-9 for m in status)


def test_a_frozen_body_is_predicted_then_the_dogs_stop(tmp_path):
    f = _scenario(tmp_path, "one_to_one", duration=4.0)
    code, text, summary, out = herd_run(tmp_path, f, "--freeze", "sheep_0@1:2")
    assert code == 0, text
    assert summary["ended"] == "completed"
    frozen_frames = 2.0 / load_scenario(f).dt  # sheep_0 unseen for 2 s
    assert summary["frames_with_missing_poses"] >= 0.75 * frozen_frames
    status = [m for t, m in _bag(out) if t == "/herding/status"]
    predicted = [m for m in status if "sheep_0" in m.stale_bodies and not m.stopped_stale]
    stopped = [m for m in status if m.stopped_stale]
    assert predicted and stopped  # first predicted by eq. (1), then, past stale_timeout (1 s), stopped
    assert all(m.commanded_speed == 0.0 for m in stopped)
    assert all(1.0 <= m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec < 3.0 for m in predicted + stopped)
    after = [m for m in status if m.header.stamp.sec >= 3 and m.header.stamp.nanosec > 2e8]
    assert after and not any(m.stale_bodies for m in after)  # fresh again when the marker is back


def test_a_nan_pose_is_dropped_and_no_node_publishes_a_non_finite_command(tmp_path):
    """Two NaN poses, in a mocap delayed by 30 ms: both dropped, every command finite, no breach."""
    f = _scenario(tmp_path, "centralized", duration=3.0)
    code, text, summary, out = herd_run(tmp_path, f, "--nan", "dog_0@1", "--nan", "sheep_1@2", "--delay", "MOCAP:0.03")
    assert code == 0, text
    assert summary["ended"] == "completed" and not summary["breached"]
    assert "delay the mocap by 0.03 s" in summary["faults"]
    assert summary["dropped_poses"]["nonfinite"] == 2
    for topic, m in _bag(out):
        if topic.endswith("velocity_setpoint"):
            assert np.isfinite([m.twist.linear.x, m.twist.linear.y]).all()


@pytest.mark.parametrize(
    "args,message",
    [
        (["--kill", "dog_9@1"], "--kill 'dog_9@1': no process 'dog_9'"),
        (["--kill", "dog_0"], "--kill 'dog_0': expected NAME@T"),
        (["--kill", "dog_0@99"], "outside the run"),
        (["--kill", "sheep_sim@1"], "ends the run"),
        (["--drop", "/herding/status:0.2"], "only /herding/dual can be dropped"),
        (["--drop", "/herding/dual:1.5"], "must be in [0, 1]"),
        (["--delay", "MOCAP:-1"], "must be in [0, 5] s"),
        (["--freeze", "sheep_0@1"], "expected BODY@T:DURATION"),
        (["--freeze", "wolf@1:1"], "no body 'wolf'"),
        (["--nan", "sheep_0@x"], "'x' is not a time"),
        (["--restart", "dog_9@1:2"], "--restart 'dog_9@1:2': no process 'dog_9'"),
        (["--restart", "dog_0@2:1"], "the start (t = 1 s) must come after the kill (t = 2 s)"),
        (["--restart", "dog_0@1"], "expected NAME@T_KILL:T_START"),
        (["--restart", "dog_0@1:2", "--kill", "dog_0@3"], "dog_0_controller killed more than once"),
        (["--restart", "monitor@1:2"], "ends the run"),
    ],
)
def test_bad_fault_options_are_refused_before_anything_starts(args, message, tmp_path):
    f = SCENARIOS / "paper_2v2.yaml"
    r = subprocess.run(
        [sys.executable, "-m", "herding_sim.cli", "run", str(f), "--out", str(tmp_path / "o"), *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()


def _pids_with_env(key: str, value: str) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            env = open(f"/proc/{d}/environ", "rb").read().split(b"\0")
        except OSError:
            continue
        if f"{key}={value}".encode() in env:
            out.append(int(d))
    return out


KILL_AFTER = 2.0  # simulated seconds the launcher runs before it is killed


def test_a_killed_launcher_leaves_every_output_complete(tmp_path):
    """SIGKILL to `herd run` itself: its nodes notice, end cleanly, and the monitor closes the
    bag and the trajectory; summary.json says how the run ended."""
    f = _scenario(tmp_path, "one_to_one", duration=60.0)
    out = tmp_path / "out"
    p = subprocess.Popen(
        [sys.executable, "-m", "herding_sim.cli", "run", str(f), "--out", str(out)],
        env=isolated_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    children: list[int] = []
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            time.sleep(0.2)
            try:
                if float((out / "progress").read_text().split()[0]) > KILL_AFTER:
                    break
            except (OSError, ValueError, IndexError):
                pass
        children = _pids_with_env("HERDING_PARENT_PID", str(p.pid))
        assert len(children) == 1 + 2 * 3 + 1
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and _pids_with_env("HERDING_PARENT_PID", str(p.pid)):
            time.sleep(0.2)
        assert _pids_with_env("HERDING_PARENT_PID", str(p.pid)) == []  # no orphan left running
    finally:
        for pid in _pids_with_env("HERDING_PARENT_PID", str(p.pid)):
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ended"] == "launcher_died"
    frames = summary["frames"]
    assert frames > 0.5 * KILL_AFTER / load_scenario(f).dt  # most of the frames published before the kill
    lines = (out / "trajectory.csv").read_text().splitlines()
    assert len(lines) == 1 + 6 * frames  # complete to the last frame
    bag = _bag(out)
    # The bag is readable and holds every frame of the trajectory: the simulator's whole frames
    # are reliable. The per-body poses are best effort (as from a Vicon driver), so a loaded
    # machine may drop one; they are recorded all the same.
    whole = [m for t, m in bag if t == "/herding/mocap_frames"]
    assert len(whole) >= frames and all(len(m.poses) == 6 for m in whole)
    assert sum(t.endswith("/pose") for t, _ in bag) > 0.9 * 6 * frames


def test_status_says_when_the_speed_limited_command_no_longer_meets_the_barrier(tmp_path):
    """Faithful approach 1 with a top speed of 0.8 m/s: it asks for far more, the command is cut,
    and the status says the cut command misses the row (BARRIER_VIOLATED)."""
    from herding_msgs.msg import DogStatus

    f = _scenario(tmp_path, "one_to_one", duration=3.0, mode="faithful")
    code, text, summary, out = herd_run(tmp_path, f)
    assert code == 0, text
    assert summary["speed_saturated_commands"] > 0
    assert summary["saturated_commands_violating_barrier"] > 0
    status = [m for t, m in _bag(out) if t == "/herding/status"]
    cut = [m for m in status if m.saturated]
    assert cut and all(m.commanded_speed > 0.8 for m in cut)
    assert any(m.barrier_met == DogStatus.BARRIER_VIOLATED for m in cut)
    assert all(m.barrier_met == DogStatus.BARRIER_MET for m in status if m.commanded_speed == 0.0)


def test_an_infeasible_qp_is_reported_and_the_run_goes_on_with_finite_commands(tmp_path):
    """Two dogs v four sheep, centralized, faithful: the QP turns infeasible (the paper's own
    caveat); every dog says so on its status, sends the slack fallback, and the run completes."""
    from herding_msgs.msg import DogStatus

    f = tmp_path / "under.yaml"
    f.write_text((SCENARIOS / "underactuated_2v4.yaml").read_text().replace("duration: 15.0", "duration: 3.0"))
    code, text, summary, out = herd_run(tmp_path, f)
    assert code == 0, text
    assert summary["ended"] == "completed" and summary["frames"] == frames_of(f)
    counts = summary["qp_status_counts"]
    assert counts["infeasible"] + counts["failed"] > 0
    status = [m for t, m in _bag(out) if t == "/herding/status"]
    bad = [m for m in status if m.qp_status in (DogStatus.STATUS_INFEASIBLE, DogStatus.STATUS_FAILED)]
    assert bad and all(m.qp_status_text in ("infeasible", "failed") for m in bad)
    for topic, m in _bag(out):
        if topic.endswith("velocity_setpoint"):
            assert np.isfinite([m.twist.linear.x, m.twist.linear.y]).all()


STUCK_NODE = r"""
import sys, time
from herding_ros.node_runtime import HerdingNode, run_node

class Stuck(HerdingNode):
    def __init__(self):
        super().__init__("stuck")
        self.create_timer(0.05, lambda: print("spinning", flush=True))

    def close(self):  # a shutdown that never ends
        while sys.argv[1] == "close":
            time.sleep(0.1)

    def destroy_node(self):  # a DDS teardown that never ends, holding the GIL (Fast DDS 2.14's deadlock)
        while sys.argv[1] == "teardown":
            pass

run_node(Stuck)
"""


def _stop_a_stuck_node(tmp_path, where: str) -> tuple[list[str], int, str, float]:
    """A node stuck in ``where`` (its close, or its DDS teardown), stopped by the launcher's
    stop_processes: the events, its exit status, its log, and how long the stop took (s)."""
    from herding_sim.launcher import Proc, stop_processes

    log = tmp_path / "stuck.log"
    with log.open("w") as out:
        p = subprocess.Popen(
            [sys.executable, "-c", STUCK_NODE, where],
            env=isolated_env(),
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        deadline = time.monotonic() + 30
        while "spinning" not in log.read_text():
            assert p.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        t0 = time.monotonic()
        events = stop_processes([Proc("stuck", p)], grace=1.0 if where == "close" else 10.0, logs=tmp_path)
        took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    return events, p.returncode, log.read_text(), took


def test_a_node_stuck_in_its_shutdown_is_killed_and_its_log_says_where(tmp_path):
    """The launcher's stop: SIGINT, the grace, then the stuck process's threads' stacks into
    its log (SIGUSR1, faulthandler in run_node) and SIGKILL; the event names the log."""
    events, code, text, took = _stop_a_stuck_node(tmp_path, "close")
    assert took < 5
    assert events == ["stuck did not stop in 1 s: killed (where it was stuck: logs/stuck.log)"]
    assert code == -signal.SIGKILL
    assert "Current thread" in text and "in close" in text, text[-2000:]


def test_a_node_whose_dds_teardown_hangs_leaves_on_its_own_with_its_stacks(tmp_path):
    """Fast DDS 2.14 can deadlock as a participant is destroyed while others leave; the GIL is
    held then. run_node's watchdog writes every thread's stack into its log TEARDOWN_TIMEOUT after
    close(), and a C timer then ends the process with the status it would have had (0: it closed
    cleanly); the launcher's event says so."""
    from herding_ros.process_env import TEARDOWN_TIMEOUT

    events, code, text, took = _stop_a_stuck_node(tmp_path, "teardown")
    assert TEARDOWN_TIMEOUT <= took < TEARDOWN_TIMEOUT + 2
    assert events == [
        "stuck stopped, then its DDS teardown hung: its watchdog ended it after 0:00:01 "
        "(status 0; every thread's stack in logs/stuck.log)"
    ]
    assert code == 0
    assert "Timeout" in text and "in destroy_node" in text, text[-2000:]


def test_exit_later_ends_a_process_whose_main_thread_holds_the_gil_with_the_status_given():
    """The C timer behind that watchdog: it fires while the main thread is in a regular expression
    that never lets go of the GIL (no Python thread or signal handler could run), with the status
    given, and it does nothing once cancelled."""
    code = (
        "import re, sys, time\n"
        "from herding_ros.process_env import exit_later\n"
        "cancel = exit_later(0.3, 7)\n"
        "if sys.argv[1] == 'cancel':\n"
        "    cancel(); time.sleep(0.6); print('lived'); sys.exit(0)\n"
        "re.match(r'(a+)+b', 'a' * 40)  # hours, in C, holding the GIL\n"
    )
    t0 = time.monotonic()
    held = subprocess.run([sys.executable, "-c", code, "hold"], timeout=30)
    assert held.returncode == 7 and time.monotonic() - t0 < 5
    cancelled = subprocess.run([sys.executable, "-c", code, "cancel"], capture_output=True, text=True, timeout=30)
    assert cancelled.returncode == 0 and cancelled.stdout == "lived\n"
