"""A dog's process that crashes and comes back (`herd run --restart`), through the real graph.

The restarted dog finds the herd again: the others count it alive at the frame it is back and say
so, approach 1 gives it its sheep back, the centralized QP its columns, approach 2 its place in
the graph; it builds its poles and assignment from the herd's start (/herding/start), and its
first command answers the current frame. In lockstep the run is the same run twice.
"""

import numpy as np
import pytest
from test_faults import _bag, _scenario, frames_of, herd_run

# serial: a restart waits a fixed 2 s for every DDS to hear of the process back; under a second
# worker's load a dog heard it one frame late (scripts/test runs these alone)
pytestmark = [pytest.mark.ros, pytest.mark.serial]  # starts DDS participants

T_KILL, T_BACK = 1.5, 3.0
RESTART = f"dog_1@{T_KILL:g}:{T_BACK:g}"
JOINED = "poles and assignment from the herd's start (t = 0.00 s)"


def _stamp(m) -> float:
    return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec


def _trajectory(out) -> list[list[str]]:
    return [r.split(",") for r in (out / "trajectory.csv").read_text().splitlines()[1:]]


def _still_while_gone_then_driven(out) -> None:
    """dog_1's robot stands still from the kill to the restart, and is driven again after it."""
    rows = _trajectory(out)
    dog_1 = {round(float(t), 6): (float(x), float(y)) for t, b, x, y, _ in rows if b == "dog_1"}
    gone = np.array([xy for t, xy in dog_1.items() if T_KILL <= t <= T_BACK])
    moved = np.array([xy for t, xy in dog_1.items() if T_BACK <= t <= T_BACK + 0.5])
    assert len(gone) >= 25 and np.ptp(gone, axis=0).max() < 1e-12
    assert np.ptp(moved, axis=0).max() > 1e-3


@pytest.mark.parametrize("controller", ["one_to_one", "centralized", "dual_subgradient"])
def test_a_restarted_dog_rejoins_the_herd_and_the_run_is_the_same_twice(controller, tmp_path):
    f = _scenario(tmp_path, controller, duration=5.0)
    runs = []
    for attempt in ("a", "b"):
        code, text, summary, out = herd_run(tmp_path / attempt, f, "--restart", RESTART)
        assert code == 0, text
        assert summary["ended"] == "completed" and summary["frames"] == frames_of(f)
        assert f"fault injected: dog_1_controller started again at t = {T_BACK:.2f} s" in summary["events"]
        # exactly: the others count it dead at the kill, and alive again at the frame it is back;
        # it says it joined from the herd's start; nothing else
        seen = sorted((e["t"], e["dog"], e["event"].split(";")[0]) for e in summary["fault_events"])
        assert seen == [
            (T_KILL, "dog_0", "dog_1 silent for more than 2 s: counted dead"),
            (T_KILL, "dog_2", "dog_1 silent for more than 2 s: counted dead"),
            (T_BACK, "dog_0", "dog_1 heard again"),
            (T_BACK, "dog_1", f"dog_1 joins at t = {T_BACK:.2f} s: {JOINED}"),
            (T_BACK, "dog_2", "dog_1 heard again"),
        ], summary["fault_events"]
        status = [m for t, m in _bag(out) if t == "/herding/status"]
        before = [m for m in status if _stamp(m) < T_KILL - 1e-9]
        after = [m for m in status if _stamp(m) >= T_BACK - 1e-9]
        assert {m.dog for m in after} == {"dog_0", "dog_1", "dog_2"}
        assert all(list(m.alive_dogs) == ["dog_0", "dog_1", "dog_2"] for m in after)
        # its first status answers the frame it is back at: no stale frame answered
        assert min(_stamp(m) for m in status if m.dog == "dog_1" and _stamp(m) > T_KILL) == pytest.approx(T_BACK)
        last_before = {m.dog: m for m in before}
        first_after = {}
        for m in after:
            first_after.setdefault(m.dog, m)
        if controller == "one_to_one":  # its sheep back, as first assigned
            assert first_after["dog_1"].assigned_sheep == last_before["dog_1"].assigned_sheep != []
            back = [e for e in summary["fault_events"] if e["event"].startswith("dog_1 heard again")]
            assert all("back to dog_1" in e["event"] for e in back)
        if controller == "dual_subgradient":  # back in Algorithm 1's graph: the neighbours of before
            assert {d: sorted(m.neighbours) for d, m in first_after.items()} == {
                d: sorted(m.neighbours) for d, m in last_before.items()
            }
        # its robot stands still while it is gone, and is driven again once it is back
        _still_while_gone_then_driven(out)
        runs.append((out / "trajectory.csv").read_text())
    assert runs[0] == runs[1]  # lockstep: the same run twice, the restart included


def test_a_restarted_bridge_stops_its_robot_while_gone_and_drives_it_again(tmp_path):
    f = _scenario(tmp_path, duration=4.0, kinematics="unicycle")
    code, text, summary, out = herd_run(tmp_path, f, "--restart", f"dog_1_bridge@{T_KILL:g}:{T_BACK:g}")
    assert code == 0, text
    assert summary["ended"] == "completed" and summary["frames"] == frames_of(f)
    assert f"fault injected: dog_1_bridge started again at t = {T_BACK:.2f} s" in summary["events"]
    assert not summary["fault_events"]  # the controllers never stopped: nothing for them to say
    _still_while_gone_then_driven(out)
    cmd = [m for t, m in _bag(out) if t == "/dog_1/cmd_vel"]
    assert cmd and min(_stamp(m) for m in cmd if _stamp(m) > T_KILL) == pytest.approx(T_BACK)
