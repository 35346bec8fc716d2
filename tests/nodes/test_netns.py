"""Dogs on hosts of their own: each dog (controller and bridge) in a Linux network namespace,
joined to the simulator's hub namespace by a veth pair and a bridge, DDS over UDP between them.

Root only (CI runs as root). Every namespace is made by the test's run and removed at its end,
also when it fails; traffic goes only to addresses inside them.
"""

import os

import numpy as np
import pytest
import yaml
from test_graph import (  # noqa: F401  (isolated: a fixture)
    assert_bag_equals_in_process,
    assert_fault_free,
    isolated,
    read_trajectory,
)

from herding_core.scenario import parse_scenario
from herding_core.starts import Ranges, random_scenario
from herding_sim.faults import parse_faults
from herding_sim.launcher import run_graph
from herding_sim.netns import LabNetwork, NetnsError, namespaces

pytestmark = [
    pytest.mark.ros,
    pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root (CI runs as root)"),
]


def ring_run(tmp_path, drop: float = 0.0):
    """5 dogs on a ring (the relay), robust, 3 s, lockstep, each dog on its own host."""
    from herding_core.engine import simulate

    r = Ranges(n_dogs=5, n_sheep=5, mode="robust", max_speed=0.8, sheep_max_speed=0.2, duration=3.0)
    data = {**random_scenario(r, "dual_subgradient", 7), "dual": {"graph": "ring"}}
    f = tmp_path / "scenario.yaml"
    f.write_text(yaml.safe_dump(data))
    s = parse_scenario(data, str(f))
    faults = parse_faults(s, [], [f"/herding/dual:{drop}"] if drop else [], [], [], [])
    before = set(namespaces())
    code, summary = run_graph(s, f, tmp_path / "out", timeout=300, netns=True, faults=faults, plots=False)
    assert set(namespaces()) == before  # every namespace of the run is gone
    assert code == 0, summary.get("events")
    _, x = read_trajectory(tmp_path / "out" / "trajectory.csv", [b.name for b in s.sheep + s.dogs])
    ref = simulate(s)
    x_ref = np.array([np.vstack([a, b]) for a, b in zip(ref.x_S, ref.x_D, strict=True)])
    assert_bag_equals_in_process(tmp_path / "out", ref)  # to the bit, over UDP
    return summary, x, x_ref


def test_dogs_on_hosts_of_their_own_lose_thirty_percent_of_relay_messages_and_change_no_command(
    tmp_path,
    isolated,  # noqa: F811
):
    """Over UDP between the hosts, with 30 % of the relay messages lost: a lost message is sent
    again after round_timeout, so the run is the lossless one, the in-process run, fault-free."""
    summary, x, x_ref = ring_run(tmp_path, drop=0.3)
    np.testing.assert_allclose(x, x_ref, atol=1e-6)
    assert_fault_free(summary)
    counts = summary["qp_status_counts"]
    assert counts["solved"] == sum(counts.values()) > 0  # every step ended with every block (exact)
    net = summary["network"]
    assert set(net["dogs"]) == {f"dog_{k}" for k in range(5)}
    for dog, link in net["links"].items():  # the rounds and setpoints crossed each dog's own link
        assert link["tx_bytes"] > 100_000 and link["rx_bytes"] > 100_000, (dog, link)


def test_a_link_that_cannot_be_shaped_is_refused_clearly_and_leaves_nothing(tmp_path):
    before = set(namespaces())
    with pytest.raises(NetnsError, match="netem"):
        LabNetwork(["dog_0", "dog_1"], netem="bogus 5ms")
    assert set(namespaces()) == before
    try:  # a kernel with sch_netem takes a real spec; this one may refuse it, clearly
        with LabNetwork(["dog_0"], netem="delay 5ms 2ms loss 2%") as lab:
            assert lab.describe()["netem"] == "delay 5ms 2ms loss 2%"
    except NetnsError as e:
        assert "netem" in str(e)
    assert set(namespaces()) == before
