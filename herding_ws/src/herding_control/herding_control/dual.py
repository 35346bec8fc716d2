"""Approach 2, Algorithm 1: dual decomposition of eq. (12) over the dogs' communication graph.

- ``dual_round``: one round's arithmetic for K dogs;
- ``DualAgent``: the message-driven part of one step for a set of local dogs. Feed it the
  frame (``start``) and the neighbours' messages (``receive``); ``advance`` returns the messages
  to send, and once it has stopped, the commands. It is ROS-free: a dog process moves its
  messages over DDS, the in-process simulator passes them in memory (``run_in_memory``), and a
  single agent holding every dog runs the rounds vectorized with nobody to wait for
  (``solve_dual``, for tests and benchmarks). All of them run the same code.
- ``DualSubgradient``: the controller of the registry, in either mode.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from herding_control.barrier import HerdingRows
from herding_control.controllers import Controller, DogCommand, Problem, QPStatus, Setup
from herding_control.qp import project_polygon, speed_polygon
from herding_control.scenario import DualSettings, RobustSettings, Scenario

DUAL_RULES = ("diminishing", "accelerated")
# Rounds a neighbour may miss in a row before its last residual stops holding up the stopping
# test (with 30 % loss, five losses in a row happen in 0.2 % of rounds).
ABSENT_ROUNDS = 5


# --------------------------------------------------------------------------------------
# The communication graph and its consensus weights
# --------------------------------------------------------------------------------------


def complete_graph(n: int) -> np.ndarray:
    return ~np.eye(n, dtype=bool)


def connected(adj: np.ndarray) -> bool:
    n = adj.shape[0]
    reach = np.eye(n, dtype=bool)
    for _ in range(n):
        reach = reach | ((reach.astype(int) @ adj.astype(int)) > 0)
    return bool(reach.all())


def metropolis_weights(adjacency: np.ndarray) -> np.ndarray:
    """Doubly stochastic consensus weights on a communication graph, own weight included.

    w_kr = 1 / (1 + max(deg_k, deg_r)) for neighbours, w_kk = 1 - sum of the others. (The
    paper's averaging step, (1/n_D) over the others only, is not a consensus step: its rows do
    not sum to one, and the literal version does not converge.)
    """
    adj = np.asarray(adjacency, dtype=bool)
    if adj.shape[0] != adj.shape[1] or np.any(adj != adj.T):
        raise ValueError("communication graph must be a symmetric adjacency matrix")
    adj = adj & ~np.eye(adj.shape[0], dtype=bool)
    n = adj.shape[0]
    if not connected(adj):
        raise ValueError("communication graph is not connected: Algorithm 1 needs a connected graph")
    deg = adj.sum(axis=1)
    W = np.where(adj, 1.0 / (1.0 + np.maximum(deg[:, None], deg[None, :])), 0.0)
    W[np.diag_indices(n)] = 1.0 - W.sum(axis=1)
    return W


def graph_adjacency(scenario: Scenario) -> np.ndarray:
    """The scenario's dog graph (``dual.graph``; complete when it is not set), (n, n) bool."""
    names = [d.name for d in scenario.dogs]
    n = len(names)
    if scenario.dual.graph is None:
        return complete_graph(n)
    adj = np.zeros((n, n), dtype=bool)
    for a, b in scenario.dual.graph:
        i, j = names.index(a), names.index(b)
        adj[i, j] = adj[j, i] = True
    return adj


def consensus_weights(adj: np.ndarray, alive: np.ndarray | None = None) -> np.ndarray:
    """Metropolis weights (n, n) on the graph of the live dogs; dead dogs' rows and columns are
    zero, so the consensus goes on among the others. Raises ValueError if that graph is not
    connected."""
    n = adj.shape[0]
    if alive is None or np.all(alive):
        return metropolis_weights(adj)
    idx = np.flatnonzero(alive)
    W = np.zeros((n, n))
    W[np.ix_(idx, idx)] = metropolis_weights(adj[np.ix_(idx, idx)])
    return W


# --------------------------------------------------------------------------------------
# One round
# --------------------------------------------------------------------------------------


def dual_step(rule: str, gamma0: float, t: int, rows: HerdingRows) -> float:
    """gamma_t of the multiplier update, on row-normalized constraints.

    - 'diminishing', the paper's rule: gamma0 * s / t with s = 2 n / |A^C|_F^2.
    - 'accelerated': the constant gamma0 * n / L with L = lambda_max(A^C A^C^T) / 2, the
      Lipschitz constant of the dual gradient (the dual of a strongly convex QP is smooth).
    Every dog sees the whole mocap frame, so every dog computes the same number.
    """
    n = rows.A.shape[1]
    if rule == "diminishing":
        fro2 = float(np.sum(rows.A**2))
        return gamma0 * (2.0 * n / fro2 if fro2 > 0 else 1.0) / t
    if rule == "accelerated":
        C = rows.A_C
        L = 0.5 * float(np.linalg.eigvalsh(C @ C.T)[-1]) if C.size else 0.0
        return gamma0 * n / L if L > 0 else gamma0
    raise ValueError(f"unknown dual step rule {rule!r} (one of {', '.join(DUAL_RULES)})")


@dataclass
class DualState:
    """What K dogs carry from one round of Algorithm 1 to the next."""

    mu_prev: np.ndarray  # (K, M) last projected multipliers (momentum of 'accelerated')
    u_out: np.ndarray  # (K, 2) current output: running average ('diminishing') or last iterate
    t: int = 0


def min_norm_primal(A_k: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """argmin_u |u|^2 + mu^T A_k u = -A_k^T mu / 2, for K dogs: ``A_k`` (K, M, 2), ``mu`` (K, M)."""
    return -0.5 * (mu[:, None, :] @ A_k)[:, 0, :]


def dual_round(
    rule: str,
    state: DualState,
    A_k: np.ndarray,
    b: np.ndarray,
    W_rows: np.ndarray,
    msgs: np.ndarray,
    gamma: float,
    n_D: int | None = None,
    mu_hi: float = np.inf,
    primal: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, float]:
    """One round of Algorithm 1 for K dogs.

    ``A_k`` (K, M, 2) the dogs' blocks of the row-normalized A^C, ``b`` (M,), ``W_rows`` (K, n)
    their rows of the consensus weights, ``msgs`` (n, M) the multipliers every dog sent in the
    previous round (a dog's own included; a missing neighbour's last value stands in).
    Returns the K dogs' messages for this round (K, M) and the largest change of a dog's
    output in this round (m/s, relative to that dog's speed once it exceeds 1 m/s; inf in round
    1), the stopping residual. ``state`` is updated in place.

    'diminishing' is Algorithm 1 as printed, with doubly stochastic weights:
        v = sum_r w_kr mu_r;  u = -A_k^T v / 2;  mu_k = [v + gamma_t (A_k u - b / n)]_+
    and the output is the running average of u. 'accelerated' projects after the consensus
    step and adds Nesterov momentum: the messages are the unprojected y_r,
        mu = [sum_r w_kr y_r]_+;  mu^ = mu + (t-1)/(t+2) (mu - mu_prev);  u^ = -A_k^T mu^ / 2
        y_k = mu^ + gamma (A_k u^ - b / n)
    and the output is -A_k^T mu / 2. On the complete graph (W = 11^T / n) this is exact
    accelerated projected gradient ascent on the dual of eq. (12).
    ``n_D``: the dogs sharing b (those alive; default all n). The robust problem's dual is the
    same round with the multipliers capped at ``mu_hi`` (the L1 slack's weight) and its own
    ``primal(mu)`` step (the projection on the speed polygon; default -A_k^T mu / 2).
    """
    n_D = W_rows.shape[1] if n_D is None else n_D
    if primal is None:
        primal = partial(min_norm_primal, A_k)

    def clip(x: np.ndarray) -> np.ndarray:
        return np.maximum(x, 0.0) if mu_hi == np.inf else np.minimum(np.maximum(x, 0.0), mu_hi)

    state.t += 1
    t = state.t
    v = W_rows @ msgs  # (K, M)
    b_share = b / n_D
    if rule == "diminishing":
        mu_v = clip(v)  # v >= 0 already: a weighted mean of projected messages
        state.mu_prev = mu_v
        u = primal(mu_v)
        out = clip(mu_v + gamma * ((A_k @ u[:, :, None])[..., 0] - b_share))
        new_u = state.u_out + (u - state.u_out) / t
        change = u - state.u_out
    elif rule == "accelerated":
        mu = clip(v)
        mu_hat = mu + ((t - 1) / (t + 2)) * (mu - state.mu_prev) if t > 1 else mu
        state.mu_prev = mu
        u_hat = primal(mu_hat)
        out = mu_hat + gamma * ((A_k @ u_hat[:, :, None])[..., 0] - b_share)
        new_u = primal(mu)
        change = new_u - state.u_out
    else:
        raise ValueError(f"unknown dual step rule {rule!r} (one of {', '.join(DUAL_RULES)})")
    state.u_out = new_u
    if t == 1:
        return out, np.inf
    # m/s, relative to the dog's own speed once that exceeds 1 m/s
    scale = np.maximum(1.0, np.hypot(new_u[:, 0], new_u[:, 1]))
    return out, float(np.max(np.hypot(change[:, 0], change[:, 1]) / scale))


# --------------------------------------------------------------------------------------
# The message-driven agent
# --------------------------------------------------------------------------------------


@dataclass
class DualMessage:
    """One dog's multipliers for one round of one control step (herding_msgs/DualMultipliers)."""

    dog: int
    key: int  # the control step (the frame's stamp key)
    round: int
    mu: np.ndarray  # (M,)
    residual: float  # the sender's stopping residual after this round (inf before its first)


@dataclass
class DualResult:
    """How one step of the rounds ended, for the agent's local dogs."""

    u: np.ndarray  # (K, 2)
    status: QPStatus
    rounds: int
    residual: float
    missed: int
    mu: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (K, M) last projected multipliers


class DualAgent:
    """Algorithm 1 for the local dogs ``dogs`` of one process, one control step at a time.

    Round 0 sends the multipliers the dogs ended the previous step with (warm start). The agent
    computes round t+1 once it holds round t from every remote neighbour, or when the caller says
    the round timed out (then a missing neighbour's last multipliers and residual stand in, the
    miss is counted, and that neighbour is not waited for again until it is heard from). It
    stops when its own residual and its remote neighbours' latest are all under the tolerance
    (a neighbour missing ABSENT_ROUNDS rounds in a row no longer holds it up), or after K_max
    rounds. Messages of a later step are kept for it; those of an earlier one are dropped.
    """

    def __init__(
        self,
        dogs: Sequence[int],
        n: int,
        settings: DualSettings,
        robust: RobustSettings | None = None,
        warm_start: bool = True,
    ):
        self.dogs = list(dogs)
        self.n = n
        self.settings = settings
        self.robust = robust
        self.warm_start = warm_start
        self.mu_hi = robust.slack_weight if robust else np.inf
        self.margin = robust.margin if robust else 0.0
        self.polygon = speed_polygon(robust.max_speed, robust.sides) if robust and robust.max_speed else None
        self.warm: np.ndarray | None = None  # (n, M) last known message of every dog
        self.absent: dict[int, int] = {}  # remote neighbours not waited for -> rounds missed in a row
        self.key = -1
        self.done = True
        self.result: DualResult | None = None
        # Called with the local dogs' output (K, 2) after every round; True ends the step
        # (SOLVED). For studies of the rounds (scripts/bench): the agent's own test is unchanged.
        self.on_round: Callable[[np.ndarray], bool] | None = None
        self._future: dict[int, list[DualMessage]] = {}

    # -- one step -------------------------------------------------------------------------
    def start(
        self, key: int, rows_n: HerdingRows, W: np.ndarray, n_D: int, u_nom: np.ndarray | None = None
    ) -> list[DualMessage]:
        """Begin the step of frame ``key`` on the normalized rows; returns round 0's messages.

        ``W`` (n, n) consensus weights, ``n_D`` the number of dogs sharing b, ``u_nom`` (n, 2)
        the robust nominal (None: min-norm).
        """
        M = rows_n.b.size
        if self.warm is None or not self.warm_start or self.warm.shape != (self.n, M):
            self.warm = np.zeros((self.n, M))
        local = self.dogs
        self.key, self.done, self.result = key, False, None
        self.rows = rows_n
        self.A_k = np.swapaxes(rows_n.A[:, local], 0, 1)  # (K, M, 2)
        self.b = rows_n.b - self.margin
        self.W_rows = W[local]
        self.n_D = n_D
        self.neighbours = [r for r in range(self.n) if r not in local and np.any(W[local, r] > 0)]
        self.msgs = self.warm.copy()
        self.state = DualState(mu_prev=np.clip(self.msgs[local], 0.0, self.mu_hi), u_out=np.zeros((len(local), 2)))
        self.gamma = dual_step(self.settings.step, self.settings.gamma0, 1, rows_n)
        self.round = 0
        self.received: dict[int, dict[int, tuple[np.ndarray, float]]] = {}
        self.residual_own = np.inf
        self.residual_of = dict.fromkeys(self.neighbours, np.inf)
        self.misses = 0
        self._primal = self._make_primal(u_nom)
        out = self._messages(self.msgs[local], np.inf)
        for msg in self._future.pop(key, []):
            self.receive(msg)
        self._future = {k: v for k, v in self._future.items() if k > key}
        return out

    def _make_primal(self, u_nom: np.ndarray | None) -> Callable[[np.ndarray], np.ndarray] | None:
        if self.polygon is None:
            return None
        u0 = 0.0 if u_nom is None else u_nom[self.dogs]
        N, c = self.polygon
        A_k = self.A_k

        def primal(mu: np.ndarray) -> np.ndarray:  # argmin over the polygon of |u - u_nom|^2 + mu^T A_k u
            return project_polygon(u0 + min_norm_primal(A_k, mu), N, c)

        return primal

    def _messages(self, mu: np.ndarray, residual: float) -> list[DualMessage]:
        if not self.neighbours and len(self.dogs) == self.n:
            return []  # every dog is here: nobody to tell
        return [DualMessage(k, self.key, self.round, mu[j], residual) for j, k in enumerate(self.dogs)]

    def receive(self, msg: DualMessage) -> None:
        """A message from another process's dog (own dogs' and non-neighbours' are ignored)."""
        if msg.key == self.key:  # on this step, even one already finished: waited for again next round
            self.absent.pop(msg.dog, None)
        if msg.key > self.key:
            self._future.setdefault(msg.key, []).append(msg)  # a neighbour already on the next frame
            return
        if msg.key < self.key or self.done:
            return  # late: a finished step's round
        if msg.dog not in self.residual_of or np.shape(msg.mu) != self.msgs.shape[1:]:
            return
        if msg.round < self.round:
            return
        self.received.setdefault(msg.round, {})[msg.dog] = (np.asarray(msg.mu, float), msg.residual)

    def waiting_for(self) -> list[int]:
        """Remote neighbours whose message of the current round has not arrived."""
        got = self.received.get(self.round, {})
        return [r for r in self.neighbours if r not in got]

    def advance(self, timed_out: bool = False) -> list[DualMessage]:
        """Compute as many rounds as the held messages allow; returns the messages to send.
        When the step ends, ``done`` is set and ``result`` holds the answer."""
        sent: list[DualMessage] = []
        absent, st = self.absent, self.settings
        while not self.done:
            got = self.received.get(self.round, {})
            missing = [r for r in self.neighbours if r not in got]
            if any(r not in absent for r in missing) and not timed_out:
                return sent
            for r in missing:  # rounds in a row this neighbour has been missing
                absent[r] = absent.get(r, 0) + 1
            self.misses += len(missing)
            timed_out = False
            for r, (mu, res) in got.items():
                self.msgs[r] = mu
                self.residual_of[r] = res
            # A neighbour not heard from counts with its last residual (inf before its first), so
            # that a lost message does not end the step early; one missing ABSENT_ROUNDS rounds
            # in a row no longer holds the others up (it is gone, or cut off: liveness will tell).
            residuals = [self.residual_own] + [
                self.residual_of[r] for r in self.neighbours if absent.get(r, 0) < ABSENT_ROUNDS
            ]
            if self.round >= 1 and max(residuals) <= st.tol:
                self._finish(QPStatus.SOLVED)
                return sent
            if self.round >= st.K_max:
                self._finish(QPStatus.MAX_ITER)
                return sent
            if st.step == "diminishing":
                self.gamma = dual_step("diminishing", st.gamma0, self.round + 1, self.rows)
            out, self.residual_own = dual_round(
                st.step,
                self.state,
                self.A_k,
                self.b,
                self.W_rows,
                self.msgs,
                self.gamma,
                self.n_D,
                mu_hi=self.mu_hi,
                primal=self._primal,
            )
            self.received.pop(self.round, None)
            self.round += 1
            self.msgs[self.dogs] = out
            sent += self._messages(out, self.residual_own)
            if self.on_round is not None and self.on_round(self.state.u_out):
                self._finish(QPStatus.SOLVED)
        return sent

    def _finish(self, status: QPStatus) -> None:
        self.done = True
        self.warm = self.msgs.copy()
        residual = float(self.residual_own) if np.isfinite(self.residual_own) else -1.0
        self.result = DualResult(
            self.state.u_out.copy(), status, self.round, residual, self.misses, self.state.mu_prev.copy()
        )


def run_in_memory(
    agents: Sequence[DualAgent],
    key: int,
    rows_n: HerdingRows,
    W: np.ndarray,
    n_D: int,
    u_nom: np.ndarray | None = None,
) -> None:
    """One step of Algorithm 1 with the agents' messages passed in memory, round by round, as
    DDS would pass them when none is lost. An agent left waiting for one that has stopped is
    told its round timed out (what its round_timeout does over topics)."""
    outbox = [m for a in agents for m in a.start(key, rows_n, W, n_D, u_nom)]
    while not all(a.done for a in agents):
        for msg in outbox:
            for a in agents:
                if msg.dog not in a.dogs:
                    a.receive(msg)
        outbox = [m for a in agents if not a.done for m in a.advance()]
        if not outbox:
            outbox = [m for a in agents if not a.done for m in a.advance(timed_out=True)]


def solve_dual(
    rows_n: HerdingRows,
    W: np.ndarray,
    settings: DualSettings,
    robust: RobustSettings | None = None,
    u_nom: np.ndarray | None = None,
    agent: DualAgent | None = None,
) -> DualResult:
    """Algorithm 1 for every dog in one agent (vectorized; nobody to wait for). Pass the same
    ``agent`` again to warm-start from its last step."""
    n = rows_n.A.shape[1]
    agent = agent or DualAgent(range(n), n, settings, robust)
    agent.start(agent.key + 1, rows_n, W, n, u_nom)
    agent.advance()
    assert agent.result is not None
    return agent.result


class DualSubgradient(Controller):
    """Approach 2 (Algorithm 1), in either mode: the controller of the registry.

    In a dog process the node drives ``agent(k)`` over /herding/dual; ``solve`` (the in-process
    simulator) runs one agent per dog with their messages passed in memory. The robust mode's
    dual differs in two places: the L1 slack caps every multiplier at ``slack_weight``, and a
    dog's primal step is the projection of its nominal less -A_k^T mu / 2 on its speed polygon.
    """

    name = "dual_subgradient"
    distributed = True

    def __init__(self, setup: Setup):
        super().__init__(setup)
        self.adjacency = graph_adjacency(setup.scenario)
        self.W = consensus_weights(self.adjacency)
        self._agents: dict[int, DualAgent] = {}
        self._steps = 0  # in-process steps (the key of their messages)

    def agent(self, k: int) -> DualAgent:
        """Dog k's agent (one per dog, kept across steps for the warm start)."""
        if k not in self._agents:
            self._agents[k] = DualAgent([k], self.n, self.setup.scenario.dual, self.setup.robust)
        return self._agents[k]

    def neighbours(self, k: int) -> list[int]:
        """The dogs k exchanges multipliers with (live dogs only)."""
        return [r for r in range(self.n) if r != k and self.W[k, r] > 0]

    def set_alive(self, alive: np.ndarray, x_S: np.ndarray, x_D: np.ndarray) -> list[str]:
        super().set_alive(alive, x_S, x_D)
        self.W = consensus_weights(self.adjacency, self.alive)  # b shared among the live dogs
        for a in self._agents.values():
            a.warm = None
        return []

    def start(self, k: int, key: int, p: Problem) -> list[DualMessage]:
        """Dog k's round 0 of the step of frame ``key``."""
        return self.agent(k).start(key, p.rows_n, self.W, int(self.alive.sum()), p.u_nom)

    def result_command(self, k: int, t0: float) -> DogCommand:
        """Dog k's command once its agent is done. A row's slack needs every dog's velocity:
        a dog alone cannot know it (-1 in robust mode)."""
        r = self.agent(k).result
        assert r is not None
        return self.command(
            r.u[0],
            r.status,
            t0,
            iterations=r.rounds,
            residual=r.residual,
            missed_rounds=r.missed,
            slack=-1.0 if self.setup.robust else 0.0,
        )

    def solve(self, p: Problem, dogs: Sequence[int]) -> list[DogCommand]:
        t0 = time.perf_counter()
        live = [int(k) for k in np.flatnonzero(self.alive)]
        if not p.finite:
            return [self.command(np.zeros(2), QPStatus.FAILED, t0, fallback=True) for _ in dogs]
        agents = [self.agent(k) for k in live]
        self._steps += 1
        run_in_memory(agents, self._steps, p.rows_n, self.W, len(live), p.u_nom)
        out = {k: self.result_command(k, t0) for k in live}
        if self.setup.robust:  # every dog is here: the rows' slack is known
            slack = self._slack(p, live)
            for c in out.values():
                c.slack = slack
        zero = self.command(np.zeros(2), QPStatus.SOLVED, t0)
        return [out.get(k, zero) for k in dogs]

    def _slack(self, p: Problem, live: list[int]) -> float:
        """A row is softened only where its multiplier reached the slack weight; elsewhere a small
        excess is the tolerance of the rounds, as in the faithful Algorithm 1."""
        rb = self.setup.robust
        assert rb is not None
        results = [self._agents[k].result for k in live]
        u = np.concatenate([r.u for r in results if r is not None])
        mu = np.concatenate([r.mu for r in results if r is not None])
        capped = np.mean(mu, axis=0) >= rb.slack_weight * (1.0 - 1e-3)
        excess = np.einsum("rlk,lk->r", p.rows_n.A[:, live], u) - (p.rows_n.b - rb.margin)
        return float(np.max(np.where(capped, np.maximum(excess, 0.0), 0.0), initial=0.0))
