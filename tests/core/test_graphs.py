"""Approach 2 on communication graphs other than the complete one (in-process, no DDS).

The relay (``dual.step: relay``) is exact on any connected graph: its commands are eq. (12)'s,
lossless or not; a graph in pieces is reported and each piece shares b. Algorithm 1 never ends
a step on a round in which a lost message's stand-in was used.
"""

from dataclasses import replace

import numpy as np
import pytest

from conftest import PAPER_GAINS, make_controller, random_state, solve_rows, synthetic_scenario
from herding_core.barrier import Zones, herding_rows
from herding_core.controllers import Problem, QPStatus
from herding_core.dual_subgradient import DualAgent, RelayAgent, run_in_memory
from herding_core.dynamics import Boids
from herding_core.graph import complete_graph, components, graph_adjacency, metropolis_weights
from herding_core.robust import guard_targets, guard_velocity
from herding_core.scenario import DualSettings, RobustSettings, ScenarioError, named_edges, parse_scenario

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
    p = Problem(rows, np.zeros((n, 2)), np.ones(n, dtype=bool), None, x_S, x_D)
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


@pytest.mark.parametrize("step", ["accelerated", "diminishing"])
def test_algorithm_1_on_a_clique_skips_round_0_and_the_complete_message_and_answers_the_same(rng, step):
    """On the complete graph every dog stops on the same round holding every other's final
    multipliers: round 0 (the warm start) and the 'complete' message would only repeat them.
    The same agents made to send both (a comm_radius, which could recut the graph) compute the
    same commands, step after warm-started step, with two messages more per dog and step."""
    n, m = 5, 5
    W = metropolis_weights(adjacency("complete"))
    settings = DualSettings(step=step, tol=1e-6, K_max=300)
    lean = [DualAgent([k], n, settings) for k in range(n)]
    full = [DualAgent([k], n, replace(settings, comm_radius=1e9)) for k in range(n)]
    sent: dict[str, list] = {"lean": [], "full": []}

    def spy(f, out):
        def sends(*args, **kw):
            msgs = f(*args, **kw)
            out.extend((msg.dog, msg.round, msg.complete) for msg in msgs)
            return msgs

        return sends

    for which, agents in (("lean", lean), ("full", full)):  # every message the agents send
        for a in agents:
            a.start, a.advance = spy(a.start, sent[which]), spy(a.advance, sent[which])

    for key in range(5):
        rows, _, _ = feasible_rows(rng, m, n)
        for out in sent.values():
            out.clear()
        u_lean = relay_step(lean, key, rows, W)
        u_full = relay_step(full, key, rows, W)
        np.testing.assert_array_equal(u_lean, u_full)
        rounds = [a.result.rounds for a in lean]
        assert rounds == [a.result.rounds for a in full] and len(set(rounds)) == 1
        assert sorted(sent["lean"]) == sorted((k, r, False) for k in range(n) for r in range(1, rounds[0] + 1))
        assert len(sent["full"]) == len(sent["lean"]) + 2 * n
        assert {(r, c) for _, r, c in sent["full"]} - {(r, False) for _, r, _ in sent["lean"]} == {
            (0, False),
            (rounds[0], True),
        }


def run_realtime(
    step: str,
    kind: str,
    seconds: float,
    delay: tuple[float, float],
    loss: float,
    seed: int,
    round_timeout: float = 0.25,
):
    """The dog node's policy (``herding.Pacer`` and the agents) as a discrete-event simulation:
    frames every 50 ms reaching each dog 2-30 ms late, every message delayed by ``delay`` s and
    lost with probability ``loss``, the round timeouts checked every 5 ms.
    Returns each dog's published commands [(time, frame, status, u)] and the frames' rows."""
    import heapq

    from herding_core.herding import Pacer

    n, dt = 5, 0.05
    rng = np.random.default_rng(seed)
    W = metropolis_weights(adjacency(kind, n))
    settings = DualSettings(step=step, round_timeout=round_timeout, tol=1e-5)
    agents = [RelayAgent([k], n, settings) if step == "relay" else DualAgent([k], n, settings) for k in range(n)]
    pacers = [Pacer() for _ in range(n)]
    frames = {p: feasible_rows(np.random.default_rng(1000 + p), 5, n)[0].normalized() for p in range(int(seconds / dt))}
    events: list = []
    order = iter(range(10**9))
    published: list[list] = [[] for _ in range(n)]
    started = [-1] * n
    last_send = [0.0] * n

    def push(t, what, data):
        heapq.heappush(events, (t, next(order), what, data))

    def send(k, msgs, t):
        if msgs:
            last_send[k] = t
        for m in msgs:
            for j in range(n):
                if j != k and rng.random() >= loss:
                    push(t + rng.uniform(*delay), "msg", (j, m))

    def on_frame(k, p, t):
        if not pacers[k].due(p, p, agents[k]):
            return
        started[k] = p
        send(k, agents[k].start(p, frames[p], W, n), t)
        send(k, agents[k].advance(), t)
        finish(k, t)

    def finish(k, t):
        a = agents[k]
        if (
            a.done
            and a.result is not None
            and started[k] == a.key
            and (not published[k] or published[k][-1][1] != a.key)
        ):
            published[k].append((t, a.key, a.result.status, a.result.u[0].copy()))
            nxt = pacers[k].after_step()
            if nxt is not None:
                on_frame(k, nxt, t)

    for p in frames:
        for k in range(n):
            push(p * dt + rng.uniform(0.002, 0.03), "frame", (k, p))
    clock = 0.0
    while events:
        t, _, what, data = heapq.heappop(events)
        while clock < t:  # the nodes' round-timeout timers
            for k in range(n):
                if started[k] >= 0 and not agents[k].done and clock - last_send[k] > settings.round_timeout:
                    send(k, agents[k].advance(timed_out=True), clock)
                    last_send[k] = clock
                    finish(k, clock)
            clock += 0.005
        if what == "frame":
            on_frame(*data, t)
        else:
            j, m = data
            agents[j].receive(m)
            send(j, agents[j].advance(), t)
            finish(j, t)
            join = pacers[j].join(agents[j])
            if join is not None:
                on_frame(j, join, t)
    return published, frames


@pytest.mark.parametrize(
    "delay,loss,share",
    [((0.001, 0.015), 0.0, 0.95), ((0.005, 0.04), 0.1, 0.8)],
    ids=["fast-links", "slow-lossy-links"],
)
def test_relay_at_20_hz_with_late_messages_answers_every_period_and_exactly(delay, loss, share):
    """Realtime, messages late (on the slow links a step overruns the 50 ms period) and lost,
    round_timeout 0.25 s (the default): the dogs keep to one frame (a dog that overran joins its
    neighbours on theirs), each answers ``share`` of the periods with no gap over 0.3 s, and
    every answer called solved is eq. (12)'s. (Without joining, the slow lossy links leave the
    dogs on different frames waiting out timeouts: half the periods answered, 2.4 s gaps.)"""
    published, frames = run_realtime("relay", "ring", 5.0, delay, loss, seed=3)
    central = make_controller("centralized", 5, 5)
    refs: dict[int, np.ndarray] = {}
    for k, cmds in enumerate(published):
        assert len(cmds) >= share * len(frames), f"dog_{k} answered {len(cmds)} of {len(frames)} periods"
        times = [0.0] + [c[0] for c in cmds] + [5.0]
        assert max(np.diff(times)) < 0.3
        for _, p, status, u in cmds:
            assert status in (QPStatus.SOLVED, QPStatus.MAX_ITER)
            if status == QPStatus.SOLVED:
                if p not in refs:
                    refs[p] = solve_rows(central, frames[p])[0]
                np.testing.assert_allclose(u, refs[p][k], atol=1e-6)
