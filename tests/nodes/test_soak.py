"""A 2-minute soak through the whole graph at 20 Hz realtime (issue 36; the 30-minute figures are
`scripts/bench soak`, docs/RESULTS.md): no missed command, no process's memory growing, and a bag
the standard MCAP reader opens whole.

Not in the default suite (it runs for minutes, and the suite must stay well inside CI's 15):
`scripts/stress`, or `scripts/test -m stress`."""

import pytest
from test_graph import isolated  # noqa: F401 - the fixture: a DDS domain of its own

from herding_research.soak import GROWTH_GOAL_MB, run_soak

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.stress]


@pytest.mark.usefixtures("isolated")
def test_a_two_minute_soak_misses_no_command_and_no_process_grows(tmp_path):
    f = run_soak(2.0, goal_every=30.0, out=tmp_path / "soak")
    assert f["completed"] and f["exit_status"] == 0, f
    assert f["missed_commands"] == 0 and f["fault_events"] == 0 and not f["breached"], f
    procs = f["processes"]
    assert len(procs) == 12  # 5 dogs, 5 bridges, the simulator, the monitor
    growth = {name: p["rss_growth_mb"] for name, p in procs.items()}
    assert all(g is not None and g <= GROWTH_GOAL_MB for g in growth.values()), growth
    # the monitor records the whole run on disk, not in memory: well inside the goal
    assert growth["monitor"] <= 2.0, growth
    bag = f["bag"]
    assert bag["readable"] and bag["indexed"] and bag["messages"] > 0, bag
    assert bag["topics"]["/herding/mocap_frames"] == f["frames"]
    assert f["bag_size_samples"] >= 5  # run.mcap's size sampled every 10 s after the first minute
    assert not (tmp_path / "soak" / ".runlog").exists()  # the monitor's scratch is gone
