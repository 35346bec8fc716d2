"""Approach 2 on communication graphs other than the complete one (in-process, no DDS).

The relay (``dual.step: relay``) is exact on any connected graph: its commands are eq. (12)'s,
lossless or not; a graph in pieces is reported and each piece shares b. Algorithm 1 never ends
a step on a round in which a lost message's stand-in was used.
"""

from dataclasses import replace

import numpy as np
import pytest

from conftest import PAPER_GAINS, make_controller, random_state, solve_rows, synthetic_scenario
from herding_control.barrier import Zones, herding_rows
from herding_control.controllers import Problem, QPStatus
from herding_control.dual import DualAgent, RelayAgent, run_in_memory
from herding_control.dynamics import Boids
from herding_control.graph import complete_graph, components, graph_adjacency, metropolis_weights
from herding_control.robust import guard_targets, guard_velocity
from herding_control.scenario import DualSettings, RobustSettings, ScenarioError, named_edges, parse_scenario

ZONE = Zones.of([[0.0, 0.0]], [0.6])
MODEL = Boids(PAPER_GAINS, np.zeros(2))
NAMES = [f"dog_{k}" for k in range(5)]


def adjacency(kind: str, n: int = 5) -> np.ndarray:
    names = NAMES[:n] if n <= 5 else [f"dog_{k}" for k in range(n)]
    adj = np.zeros((n, n), dtype=bool)
    for a, b in named_edges(kind, names) or ():
        i, j = names.index(a), names.index(b)
        adj[i, j] = adj[j, i] = True
    return adj if kind != "complete" else complete_graph(n)


def feasible_rows(rng, m: int, n: int):
    """Random states where u = 0 violates a row and eq. (12) is feasible."""
    while True:
        x_S, x_D = random_state(rng, m, n)
        rows = herding_rows(x_S, x_D, MODEL, ZONE, 0.1, 3.0, 2.0)
        if (rows.b < 0).any():
            ref, cmds = solve_rows(make_controller("centralized", n, m), rows)
            if all(c.status == QPStatus.SOLVED for c in cmds):
                return rows, ref, x_D


def relay_step(agents, key, rows, W, u_nom=None, lost=None) -> np.ndarray:
    run_in_memory(agents, key, rows.normalized(), W, len(agents), u_nom, lost)
    return np.concatenate([a.result.u for a in agents])


def test_named_graphs_and_their_refusals():
    assert named_edges("ring", NAMES[:4]) == (
        ("dog_0", "dog_1"),
        ("dog_1", "dog_2"),
        ("dog_2", "dog_3"),
        ("dog_3", "dog_0"),
    )
    assert named_edges("path", NAMES[:3]) == (("dog_0", "dog_1"), ("dog_1", "dog_2"))
    assert named_edges("star", NAMES[:3]) == (("dog_0", "dog_1"), ("dog_0", "dog_2"))
    assert named_edges("complete", NAMES) is None
    s = synthetic_scenario(5, 5)
    base = {"dual": {"graph": "ring"}}
    ring = parse_scenario({**_data(s), **base})
    assert ring.dual.step == "relay" and ring.dual.graph_kind == "ring"  # the exact default off the complete graph
    np.testing.assert_array_equal(graph_adjacency(ring), adjacency("ring"))
    with pytest.raises(ScenarioError, match=r"dual\.graph.*one of complete, ring, path, star"):
        parse_scenario({**_data(s), "dual": {"graph": "mesh"}})
    with pytest.raises(ScenarioError, match=r"dual\.step.*exact only on the complete graph"):
        parse_scenario({**_data(s), "dual": {"graph": "path", "step": "accelerated"}})
    with pytest.raises(ScenarioError, match=r"dual\.step.*exact only on the complete graph"):
        parse_scenario({**_data(s), "dual": {"comm_radius": 1.0, "step": "accelerated"}})


def _data(s) -> dict:
    return {
        "name": s.name,
        "controller": "dual_subgradient",
        "duration": 1.0,
        "dt": 0.05,
        "goal": [0.0, 0.0],
        "zones": [{"center": [0.0, 0.0], "radius": 0.6}],
        "sheep": [{"name": b.name, "position": list(b.position)} for b in s.sheep],
        "dogs": [{"name": b.name, "position": list(b.position)} for b in s.dogs],
    }


def test_metropolis_weights_on_a_graph_in_pieces_average_within_each_piece():
    split = np.zeros((4, 4), dtype=bool)
    split[0, 1] = split[1, 0] = split[2, 3] = split[3, 2] = True
    W = metropolis_weights(split)
    np.testing.assert_allclose(W.sum(axis=1), 1)
    np.testing.assert_allclose(W.sum(axis=0), 1)
    assert W[0, 2] == W[0, 3] == W[1, 2] == W[1, 3] == 0
    assert components(split) == [[0, 1], [2, 3]]
    assert components(split, np.array([True, False, True, True])) == [[0], [2, 3]]


@pytest.mark.parametrize("kind", ["ring", "path", "star", "complete"])
def test_relay_equals_eq12_on_any_graph_in_diameter_rounds(rng, kind):
    """Faithful: every dog's command is eq. (12)'s within 1e-3 (relative), on random feasible
    states, one agent per dog, warm and cold alike; the rounds never exceed diameter + 2."""
    n, m = 5, 5
    W = metropolis_weights(adjacency(kind))
    diameter = {"ring": 2, "path": 4, "star": 2, "complete": 1}[kind]
    agents = [RelayAgent([k], n, DualSettings(step="relay")) for k in range(n)]
    for key in range(6):
        rows, ref, _ = feasible_rows(rng, m, n)
        u = relay_step(agents, key, rows, W)
        err = np.linalg.norm(u - ref) / max(np.linalg.norm(ref), 1e-9)
        assert err < 1e-3, f"{kind}: relative error {err:.2e}"
        assert all(a.result.status == QPStatus.SOLVED for a in agents)
        assert max(a.result.rounds for a in agents) <= diameter + 2


def test_relay_robust_equals_the_robust_centralized_qp(rng):
    """Robust mode (speed polygon, L1 slack, guard nominal) on a ring: the centralized robust
    QP's commands, and the slack it reports is the centralized one's."""
    n, m = 5, 5
    rb = RobustSettings(max_speed=0.5)
    central = make_controller("centralized", n, m, robust=rb)
    W = metropolis_weights(adjacency("ring"))
    agents = [RelayAgent([k], n, DualSettings(step="relay"), rb) for k in range(n)]
    for key in range(5):
        x_S, x_D = random_state(rng, m, n)
        rows = herding_rows(x_S, x_D, MODEL, ZONE, 0.1, 3.0, 2.0)
        u_nom = guard_velocity(x_S, x_D, rows.f, ZONE, guard_targets(x_S, x_D, ZONE, None), rb)
        ref, cmds = solve_rows(central, rows, u_nom=u_nom)
        u = relay_step(agents, key, rows, W, u_nom)
        np.testing.assert_allclose(u, ref, atol=1e-5)
        assert np.all(np.hypot(u[:, 0], u[:, 1]) <= rb.max_speed + 1e-9)
        assert max(a.result.slack for a in agents) == pytest.approx(cmds[0].slack, abs=1e-6)


def test_relay_under_30_percent_loss_still_equals_eq12(rng):
    """Lost messages cost rounds (retransmissions after a timeout), never a wrong command."""
    n, m = 5, 5
    W = metropolis_weights(adjacency("ring"))
    agents = [RelayAgent([k], n, DualSettings(step="relay")) for k in range(n)]
    drops = np.random.default_rng(7)
    missed = 0
    for key in range(10):
        rows, ref, _ = feasible_rows(rng, m, n)
        u = relay_step(agents, key, rows, W, lost=lambda msg, j: drops.random() < 0.3)
        np.testing.assert_allclose(u, ref, rtol=1e-3, atol=1e-6)
        assert all(a.result.status == QPStatus.SOLVED for a in agents)
        missed += sum(a.result.missed for a in agents)
    assert missed > 0  # the loss did happen


def test_relay_cut_off_neighbour_ends_the_step_and_says_so(rng):
    """A neighbour whose every message is lost: the step still ends (K_max), with the blocks it
    held and the missing one from the last step, and the status says it is not the answer."""
    n, m = 3, 3
    W = metropolis_weights(adjacency("path", 3))
    agents = [RelayAgent([k], n, DualSettings(step="relay", K_max=8)) for k in range(n)]
    rows, _, _ = feasible_rows(rng, m, n)
    relay_step(agents, 0, rows, W)
    rows2, _, _ = feasible_rows(rng, m, n)
    u = relay_step(agents, 1, rows2, W, lost=lambda msg, j: msg.dog == 2)
    assert np.all(np.isfinite(u))
    assert agents[0].result.status == QPStatus.MAX_ITER
    assert agents[0].result.residual == 1.0  # one block of its piece never arrived this step
    assert agents[2].result.status in (QPStatus.SOLVED, QPStatus.MAX_ITER)


def test_a_graph_in_pieces_is_reported_and_each_piece_shares_b(rng):
    """comm_radius cuts 2 dogs off from 3: both pieces solve eq. (12) over their own dogs with
    b in proportion, and every command says the graph is in 2 pieces."""
    n, m = 5, 4
    ctrl = make_controller("dual_subgradient", n, m, dual=DualSettings(step="relay", comm_radius=0.8))
    x_S, _ = random_state(rng, m, n)
    x_D = np.array([[1.2, 0.0], [1.2, 0.5], [1.2, 1.0], [-1.2, 0.0], [-1.2, 0.5]])
    rows = herding_rows(x_S, x_D, MODEL, ZONE, 0.1, 3.0, 2.0)
    p = Problem(rows, rows.normalized(), np.zeros((n, 2)), np.ones(n, dtype=bool), None, x_S, x_D)
    cmds = ctrl.solve(p, list(range(n)))
    assert [c.graph_pieces for c in cmds] == [2] * n
    assert cmds[0].neighbours == (1,) and cmds[1].neighbours == (0, 2) and cmds[3].neighbours == (4,)
    u = np.array([c.u for c in cmds])
    rn = rows.normalized()
    for piece in ([0, 1, 2], [3, 4]):
        sub = make_controller("centralized", len(piece), m)
        share = rn.b * len(piece) / n
        ref, _ = solve_rows(sub, replace(rn, A=rn.A[:, piece], b=share))
        np.testing.assert_allclose(u[piece], ref, atol=1e-6)


@pytest.mark.parametrize("step,kind", [("accelerated", "complete"), ("diminishing", "ring")])
def test_algorithm_1_under_30_percent_loss_runs_the_lossless_rounds(rng, step, kind):
    """A lost multiplier message is sent again after the timeout, never stood in for by a stale
    value: under 30 % loss every dog computes exactly the rounds it computes without loss."""
    n, m = 5, 5
    W = metropolis_weights(adjacency(kind))
    settings = DualSettings(step=step, tol=1e-6, K_max=300 if step == "diminishing" else 2000)
    lossy = [DualAgent([k], n, settings) for k in range(n)]
    clean = [DualAgent([k], n, settings) for k in range(n)]
    drops = np.random.default_rng(3)
    missed = 0
    for key in range(5):
        rows, _, _ = feasible_rows(rng, m, n)
        u = relay_step(lossy, key, rows, W, lost=lambda msg, j: drops.random() < 0.3)
        u_clean = relay_step(clean, key, rows, W)
        np.testing.assert_array_equal(u, u_clean)
        assert [a.result.rounds for a in lossy] == [a.result.rounds for a in clean]
        missed += sum(a.result.missed for a in lossy)
    assert missed > 0
