"""Approach 2, Algorithm 1: dual decomposition of eq. (12) over the dogs' communication graph.

``DualSubgradient`` is the controller of the registry, in either mode. It holds one agent per
local dog: Algorithm 1's ``dual_agent.DualAgent`` (``dual.step``: diminishing or accelerated), or
the exact ``relay.RelayAgent`` (``dual.step: relay``), picked by ``make_agent``.
``run_in_memory`` moves the agents' messages in memory (the in-process simulator), ``solve_dual``
runs one agent holding every dog (tests and benchmarks).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from herding_core.barrier import HerdingRows
from herding_core.controllers import Controller, DogCommand, Problem, QPStatus, Setup
from herding_core.dual_agent import DualAgent, DualMessage, DualResult
from herding_core.graph import components, consensus_weights, graph_adjacency, in_range
from herding_core.relay import RelayAgent
from herding_core.scenario import DualSettings, RobustSettings

Agent = DualAgent | RelayAgent


def make_agent(dogs: Sequence[int], n: int, settings: DualSettings, robust: RobustSettings | None = None) -> Agent:
    """The agent of ``settings.step`` for the local dogs ``dogs`` of n."""
    if settings.step == "relay":
        return RelayAgent(dogs, n, settings, robust)
    return DualAgent(dogs, n, settings, robust)


def run_in_memory(
    agents: Sequence[Agent],
    key: int,
    rows_n: HerdingRows,
    W: np.ndarray,
    n_D: int,
    u_nom: np.ndarray | None = None,
    lost: Callable[[DualMessage, int], bool] | None = None,
) -> None:
    """One step of approach 2 with the agents' messages passed in memory, round by round, as
    DDS would pass them. An agent left waiting for one that has stopped, or for a lost message,
    is told its round timed out (what its round_timeout does over topics). ``lost(msg, j)``:
    True drops ``msg`` on its way to agent j (loss studies; None: nothing is lost)."""
    outbox = [m for a in agents for m in a.start(key, rows_n, W, n_D, u_nom)]
    while not all(a.done for a in agents):
        for msg in outbox:
            for j, a in enumerate(agents):
                if msg.dog not in a.dogs and (lost is None or not lost(msg, j)):
                    a.receive(msg)
        outbox = [m for a in agents for m in a.advance()]  # a stopped relay may answer
        if not outbox:
            outbox = [m for a in agents if not a.done for m in a.advance(timed_out=True)]


def solve_dual(
    rows_n: HerdingRows,
    W: np.ndarray,
    settings: DualSettings,
    robust: RobustSettings | None = None,
    u_nom: np.ndarray | None = None,
    agent: Agent | None = None,
) -> DualResult:
    """Algorithm 1 for every dog in one agent (vectorized; nobody to wait for). Pass the same
    ``agent`` again to warm-start from its last step."""
    n = rows_n.A.shape[1]
    agent = agent or make_agent(range(n), n, settings, robust)
    agent.start(agent.key + 1, rows_n, W, n, u_nom)
    agent.advance()
    assert agent.result is not None
    return agent.result


class DualSubgradient(Controller):
    """Approach 2, in either mode: the controller of the registry.

    In a dog process the node drives ``agent(k)`` over /herding/dual; ``solve`` (the in-process
    simulator) runs one agent per dog with their messages passed in memory. ``dual.step``
    chooses the agent: Algorithm 1 (``DualAgent``, 'diminishing' or 'accelerated') or the exact
    relay of blocks (``RelayAgent``). The robust mode's Algorithm 1 differs in two places: the
    L1 slack caps every multiplier at ``slack_weight``, and a dog's primal step is the
    projection of its nominal less -A_k^T mu / 2 on its speed polygon. The communication graph
    is ``dual.graph`` among the live dogs, cut to ``dual.comm_radius`` on every frame.
    """

    name = "dual_subgradient"
    distributed = True

    def __init__(self, setup: Setup):
        super().__init__(setup)
        self.adjacency = graph_adjacency(setup.scenario)
        self.radius = setup.scenario.dual.comm_radius
        self.W = consensus_weights(in_range(self.adjacency, setup.x_D0, self.radius))
        self.pieces = components(self.W > 0)
        self._agents: dict[int, Agent] = {}
        self._steps = 0  # in-process steps (the key of their messages)

    def agent(self, k: int) -> Agent:
        """Dog k's agent (one per dog, kept across steps for the warm start)."""
        if k not in self._agents:
            self._agents[k] = make_agent([k], self.n, self.setup.scenario.dual, self.setup.robust)
        return self._agents[k]

    def neighbours(self, k: int) -> list[int]:
        """The dogs k exchanges multipliers with on the current frame (live dogs only)."""
        return [r for r in range(self.n) if r != k and self.W[k, r] > 0]

    def set_alive(self, alive: np.ndarray, x_S: np.ndarray, x_D: np.ndarray) -> list[str]:
        super().set_alive(alive, x_S, x_D)
        self.graph_at(x_D)  # b shared among the live dogs
        for a in self._agents.values():
            a.warm = None
        return []

    def graph_at(self, x_D: np.ndarray) -> np.ndarray:
        """The consensus weights of this frame (every dog sees the same poses, so every dog
        derives the same graph); keeps its pieces in ``pieces``."""
        adj = in_range(self.adjacency, x_D, self.radius)
        self.W = consensus_weights(adj, self.alive)
        self.pieces = components(adj, self.alive)
        return self.W

    def start(self, k: int, key: int, p: Problem) -> list[DualMessage]:
        """Dog k's round 0 of the step of frame ``key``."""
        W = self.graph_at(p.x_D)
        return self.agent(k).start(key, p.rows_n, W, int(self.alive.sum()), p.u_nom)

    def result_command(self, k: int, t0: float) -> DogCommand:
        """Dog k's command once its agent is done. A row's slack needs every dog's velocity:
        Algorithm 1's dog alone cannot know it (-1 in robust mode); the relay's can."""
        r = self.agent(k).result
        assert r is not None
        slack = (-1.0 if r.slack is None else r.slack) if self.setup.robust else 0.0
        return self.command(
            r.u[0],
            r.status,
            t0,
            iterations=r.rounds,
            residual=r.residual,
            missed_rounds=r.missed,
            slack=slack,
            graph_pieces=len(self.pieces),
            neighbours=tuple(self.neighbours(k)),
        )

    def solve(self, p: Problem, dogs: Sequence[int]) -> list[DogCommand]:
        t0 = time.perf_counter()
        live = [int(k) for k in np.flatnonzero(self.alive)]
        if not p.finite:
            return [self.command(np.zeros(2), QPStatus.FAILED, t0, fallback=True) for _ in dogs]
        agents = [self.agent(k) for k in live]
        self._steps += 1
        run_in_memory(agents, self._steps, p.rows_n, self.graph_at(p.x_D), len(live), p.u_nom)
        out = {k: self.result_command(k, t0) for k in live}
        if self.setup.robust:  # every dog is here: the rows' slack is known
            slack = self._slack(p, live)
            for c in out.values():
                c.slack = slack
        zero = self.command(np.zeros(2), QPStatus.SOLVED, t0)
        return [out.get(k, zero) for k in dogs]

    def _slack(self, p: Problem, live: list[int]) -> float:
        """A row is softened only where its multiplier reached the slack weight; elsewhere a small
        excess is the tolerance of the rounds, as in the faithful Algorithm 1. The relay's
        dogs solved the rows themselves: their slack is exact."""
        rb = self.setup.robust
        assert rb is not None
        results = [self._agents[k].result for k in live]
        if all(r is not None and r.slack is not None for r in results):
            return max(float(r.slack) for r in results if r is not None and r.slack is not None)
        u = np.concatenate([r.u for r in results if r is not None])
        mu = np.concatenate([r.mu for r in results if r is not None])
        capped = np.mean(mu, axis=0) >= rb.slack_weight * (1.0 - 1e-3)
        excess = np.einsum("rlk,lk->r", p.rows_n.A[:, live], u) - (p.rows_n.b - rb.margin)
        return float(np.max(np.where(capped, np.maximum(excess, 0.0), 0.0), initial=0.0))
