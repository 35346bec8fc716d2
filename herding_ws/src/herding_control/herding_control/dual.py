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
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from herding_control.barrier import HerdingRows
from herding_control.controllers import Controller, DogCommand, Eq12, Problem, QPStatus, Setup
from herding_control.graph import components, consensus_weights, graph_adjacency, in_range
from herding_control.qp import project_polygon, speed_polygon
from herding_control.scenario import DualSettings, RobustSettings

DUAL_RULES = ("diminishing", "accelerated")
# Timeouts in a row after which a silent neighbour is taken for gone (its last message stands
# in) until heard from again; with 30 % loss, ten losses of one message in a row happen once in
# 170 000 waits. A dead dog costs this many round_timeouts once; DDS liveliness then drops it.
ABSENT_ROUNDS = 10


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
    # dual.step 'relay': the blocks the sender holds (dog -> its columns of A^C and nominal, see
    # RelayAgent), and whether that is every block of the sender's piece of the graph
    blocks: dict[int, np.ndarray] | None = None
    complete: bool = False
    stand_ins: tuple[int, ...] = ()  # relay: dogs whose block in ``blocks`` is of a later frame
    resent: bool = False  # relay: sent again after round_timeout (the sender heard nothing new)


@dataclass
class DualResult:
    """How one step of the rounds ended, for the agent's local dogs."""

    u: np.ndarray  # (K, 2)
    status: QPStatus
    rounds: int
    residual: float
    missed: int
    mu: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (K, M) last projected multipliers
    slack: float | None = None  # largest row slack, where the agent solved the rows itself (relay)


class _StepAgent(ABC):
    """What every approach-2 agent shares: one control step at a time, keyed by its frame;
    messages of a later step are kept for it (``_future``)."""

    key: int
    done: bool
    result: DualResult | None
    _future: dict[int, list[DualMessage]]

    def ahead(self) -> int | None:
        """The latest step a neighbour has been heard on, when that is later than this unfinished
        one (its rounds overran the control period): the caller may give this one up for it."""
        return max(self._future) if self._future and not self.done else None

    def abandon(self) -> None:
        """Give up the current step (no answer) to join the neighbours on a later one."""
        self.done, self.result = True, None

    @abstractmethod
    def receive(self, msg: DualMessage) -> None:
        """A message from another process's dog."""

    @abstractmethod
    def _ahead(self, msg: DualMessage) -> None:
        """A neighbour heard on a later step than this one."""

    def _replay(self, key: int) -> None:
        """At the start of step ``key``: the messages kept for it, and news of later ones."""
        for msg in self._future.pop(key, []):
            self.receive(msg)
        self._future = {k: v for k, v in self._future.items() if k > key}
        for later in self._future.values():
            for msg in later:
                self._ahead(msg)


class DualAgent(_StepAgent):
    """Algorithm 1 for the local dogs ``dogs`` of one process, one control step at a time.

    Round 0 sends the multipliers the dogs ended the previous step with (warm start). The agent
    computes round t+1 once it holds round t from every remote neighbour. Where the dog's piece
    of the graph is a clique that no comm_radius recuts (the complete graph, the default), round
    0 is not sent: every dog of the piece ran the same stopping test on the same residuals, so
    they all stopped on the same round, each holding every other's final multipliers, which are
    what round 0 would send; and nobody needs to be told the rounds ended. When the caller says
    the round timed out, it sends its last two rounds again rather than going on with a stale
    stand-in (a lost message costs time, not agreement); a neighbour silent for ABSENT_ROUNDS
    timeouts in a row is taken for gone (its last multipliers stand in; liveness will tell) until
    it is heard from again. It stops when its own residual and its remote neighbours' residuals
    of the same round are all under the tolerance, or after K_max rounds, and then says so to
    its neighbours (a message flagged ``complete``: its final multipliers stand in for it).
    Messages of a later step are kept for it; those of an earlier one are dropped.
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
        self.reply = False  # stopped, and a neighbour still on the step is to be told
        self.clique = False  # this step's piece of the graph is a clique: no round 0, no 'complete'

    # -- one step -------------------------------------------------------------------------
    def start(
        self, key: int, rows_n: HerdingRows, W: np.ndarray, n_D: int, u_nom: np.ndarray | None = None
    ) -> list[DualMessage]:
        """Begin the step of frame ``key`` on the normalized rows; returns round 0's messages
        (none in a clique).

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
        self.finished: dict[int, int] = {}  # neighbours that ended this step -> their last round
        self.reply = False
        self._primal = self._make_primal(u_nom)
        self.clique = self.settings.comm_radius is None and _is_clique(W, local + self.neighbours)
        if self.clique:  # round 0 would repeat what every dog holds: its neighbours' last messages
            self.received[0] = {r: (self.msgs[r], np.inf) for r in self.neighbours}
            out = []
        else:
            out = self._messages(self.msgs[local], np.inf)
        self._last_sent = list(out)  # the last two rounds' messages, sent again after a timeout
        self._replay(key)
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

    def _messages(self, mu: np.ndarray, residual: float, complete: bool = False) -> list[DualMessage]:
        if not self.neighbours:
            return []  # every dog is here, or none is in reach: nobody to tell
        return [
            DualMessage(k, self.key, self.round, mu[j], residual, complete=complete) for j, k in enumerate(self.dogs)
        ]

    def receive(self, msg: DualMessage) -> None:
        """A message from another process's dog (own dogs' and non-neighbours' are ignored)."""
        if msg.key > self.key:
            self._future.setdefault(msg.key, []).append(msg)  # a neighbour already on a later frame
            self._ahead(msg)
            return
        if msg.key < self.key or msg.dog not in self.residual_of or np.shape(msg.mu) != self.msgs.shape[1:]:
            return  # late (a finished step's round), or not for this dog
        self.absent.pop(msg.dog, None)
        if self.done:
            # a neighbour still on this step is waiting for this dog's rounds: tell it they ended
            self.reply = self.reply or (not msg.complete and msg.round >= self.round)
            return
        if msg.complete:
            self.finished[msg.dog] = msg.round
        if msg.round < self.round:
            return
        self.received.setdefault(msg.round, {})[msg.dog] = (np.asarray(msg.mu, float), msg.residual)

    def _ahead(self, msg: DualMessage) -> None:
        """A neighbour on a later step sends no more rounds of this one: not waited for."""
        if not self.done and msg.dog in self.residual_of:
            self.finished.setdefault(msg.dog, -1)

    def waiting_for(self) -> list[int]:
        """Remote neighbours whose message of the current round has not arrived (and that have
        neither finished the step nor gone silent for ABSENT_ROUNDS timeouts)."""
        got = self.received.get(self.round, {})
        return [
            r
            for r in self.neighbours
            if r not in got and r not in self.finished and self.absent.get(r, 0) < ABSENT_ROUNDS
        ]

    def advance(self, timed_out: bool = False) -> list[DualMessage]:
        """Compute as many rounds as the held messages allow; returns the messages to send.
        When the step ends, ``done`` is set and ``result`` holds the answer.

        A round is computed only from every neighbour's message of the round before: after a
        timeout the agent sends its last two rounds again (a neighbour that lost one is waiting
        for it; duplicates are ignored) instead of going on with a stale stand-in, so a lost
        message costs time, not agreement. A neighbour that has finished the step stands in with
        its final multipliers; one silent for ABSENT_ROUNDS timeouts in a row with its last.
        """
        if self.done:
            if self.reply:
                self.reply = False
                return self._messages(self.msgs[self.dogs], self.residual_own, complete=True)
            return []
        sent: list[DualMessage] = []
        st = self.settings
        while not self.done:
            if self.waiting_for():
                if not timed_out:
                    return sent
                timed_out = False
                for r in self.waiting_for():
                    self.absent[r] = self.absent.get(r, 0) + 1
                    self.misses += 1
                if self.waiting_for():
                    return sent + self._last_sent
                # the silent neighbours are gone (dead or cut off: liveness will tell); go on
            got = self.received.get(self.round, {})
            for r, (mu, res) in got.items():
                self.msgs[r] = mu
                self.residual_of[r] = res
            # Neighbours that finished or are gone no longer hold the stopping test up.
            residuals = [self.residual_own] + [
                self.residual_of[r] for r in self.neighbours if r in got and r not in self.finished
            ]
            if self.round >= 1 and max(residuals) <= st.tol:
                self._finish(QPStatus.SOLVED)
                return sent + self._told_complete()
            if self.round >= st.K_max:
                self._finish(QPStatus.MAX_ITER)
                return sent + self._told_complete()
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
            new = self._messages(out, self.residual_own)
            self._last_sent = self._last_sent[-len(new) :] + new if new else []
            sent += new
            if self.on_round is not None and self.on_round(self.state.u_out):
                self._finish(QPStatus.SOLVED)
        return sent

    def _told_complete(self) -> list[DualMessage]:
        """The messages that tell the neighbours this dog has stopped: none in a clique, where
        every neighbour stopped on the same round (one that lost a message and is still waiting
        sends its round again, and is answered then)."""
        return [] if self.clique else self._messages(self.msgs[self.dogs], self.residual_own, complete=True)

    def _finish(self, status: QPStatus) -> None:
        self.done = True
        self.warm = self.msgs.copy()
        residual = float(self.residual_own) if np.isfinite(self.residual_own) else -1.0
        self.result = DualResult(
            self.state.u_out.copy(), status, self.round, residual, self.misses, self.state.mu_prev.copy()
        )


class RelayAgent(_StepAgent):
    """``dual.step: relay``: eq. (12) split across the dogs, solved exactly on any graph.

    The problem min sum_k |u_k - u0_k|^2 s.t. sum_k A_k u_k <= b couples the dogs only through
    their blocks: dog k's columns A_k (M, 2) of the normalized A^C and its nominal u0_k. A block
    is 2M + 2 numbers, about two multiplier vectors. So instead of iterating on multipliers the
    dogs relay blocks: every message carries all the blocks its sender holds for this step, and a
    dog that holds every block of its piece of the graph solves eq. (12) over that piece itself.
    This is flooding, the simplest member of the "constraints consensus" family (Notarstefano &
    Bullo, IEEE TAC 56(10), 2011): exact after at most diameter + 2 message rounds, on any
    connected graph, cold or warm, where a first-order method that exchanges multipliers needs
    rounds that grow with the graph's mixing time and the dual's conditioning (scripts/bench
    prints both). Every dog of a piece solves the same QP on the same blocks, so the copies
    agree exactly, and each dog knows when they do: it stops once it holds every block and has
    passed them all on (a neighbour that still lacks one, because that message was lost, asks
    again by its own next message, and a stopped dog answers it). A lost message costs a
    retransmission after round_timeout, never a wrong answer. A neighbour already on a later
    frame (a step that overran the control period, realtime) sends no more of this step: its
    later blocks stand in, are passed on as such, and the answer says so (status MAX_ITER). A
    step that runs out of rounds (K_max messages) solves with the blocks it holds, the missing
    ones from the last step where known, and says so (status MAX_ITER). A graph in pieces: each
    piece shares b in proportion to its live dogs.
    """

    def __init__(self, dogs: Sequence[int], n: int, settings: DualSettings, robust: RobustSettings | None = None):
        self.dogs = list(dogs)
        self.n = n
        self.settings = settings
        self.robust = robust
        self.eq12 = Eq12(robust)
        self.warm: dict[int, np.ndarray] | None = None  # last step's blocks (stand-ins for a step cut short)
        self.absent: dict[int, int] = {}  # neighbours not heard after a retransmission -> how many in a row
        self.key = -1
        self.done = True
        self.result: DualResult | None = None
        self.on_round: Callable[[np.ndarray], bool] | None = None  # unused: the relay has no iterate
        self._future: dict[int, list[DualMessage]] = {}
        self.reply = False  # stopped, and a neighbour still short of blocks is to be told
        self.replied: set[int] = set()
        self.complete_of: dict[int, bool] = {}

    def start(
        self, key: int, rows_n: HerdingRows, W: np.ndarray, n_D: int, u_nom: np.ndarray | None = None
    ) -> list[DualMessage]:
        """Begin the step of frame ``key``: round 0 sends the local dogs' own blocks.
        ``W`` is read for the graph only (its support; dead dogs have zero rows)."""
        self.key, self.done, self.result = key, False, None
        self.M = rows_n.b.size
        self.b = rows_n.b
        self.n_D = n_D
        local = self.dogs
        adj = (W > 0) & ~np.eye(self.n, dtype=bool)
        pieces = components(adj, np.diag(W) > 0)
        self.piece = sorted({k for p in pieces if set(p) & set(local) for k in p})
        self.neighbours = [r for r in range(self.n) if r not in local and np.any(adj[local, r])]
        u0 = np.zeros((self.n, 2)) if u_nom is None else np.asarray(u_nom, float)
        self.known = {k: np.concatenate([rows_n.A[:, k].ravel(), u0[k]]) for k in local}
        self.complete_of = dict.fromkeys(self.neighbours, False)
        self.round = 0
        self.said_complete = False
        self.fresh = False
        self.reply = False
        self.misses = 0
        self.stand_in: dict[int, np.ndarray] = {}  # blocks of a later step, from neighbours gone ahead
        self.replied = set()  # neighbours answered after this dog stopped
        out = self._send()
        self._replay(key)
        if not self.neighbours:
            self._finish()
        return out

    def _ahead(self, msg: DualMessage) -> None:
        """A neighbour already on a later frame sends no more of this step: its newer blocks
        stand in for those this dog still lacks (the answer then says so)."""
        if self.done or msg.dog not in self.complete_of or msg.blocks is None:
            return
        for k, blk in msg.blocks.items():
            if k not in self.known and np.shape(blk) == (2 * self.M + 2,):
                self.stand_in[k] = np.asarray(blk, float)
        self.complete_of[msg.dog] = True
        self.fresh = True

    @property
    def complete(self) -> bool:
        """Every block of the piece is held (or stands in: a neighbour went on to a later step)."""
        return all(k in self.known or k in self.stand_in for k in self.piece)

    def _send(self, resent: bool = False) -> list[DualMessage]:
        self.said_complete = self.complete
        if not self.neighbours:
            return []
        waiting = float(len(self._waiting()))
        blocks = {**self.stand_in, **self.known}
        later = tuple(k for k in self.stand_in if k not in self.known)
        msgs = [
            DualMessage(k, self.key, self.round, np.zeros(0), waiting, blocks, self.said_complete, later, resent)
            for k in self.dogs
        ]
        self.round += 1
        return msgs

    def receive(self, msg: DualMessage) -> None:
        """A message from another process's dog (own dogs' and non-neighbours' are ignored)."""
        if msg.key > self.key:
            self._future.setdefault(msg.key, []).append(msg)
            self._ahead(msg)
            return
        if msg.dog not in self.complete_of or msg.blocks is None:
            return
        if msg.key < self.key:
            # a neighbour still on an earlier frame, short of blocks: what this dog holds now
            # stands in for them there (see _ahead); it may never get them otherwise
            if not msg.complete and (msg.resent or msg.dog not in self.replied):
                self.replied.add(msg.dog)
                self.reply = self.reply or self.done
                self.fresh = self.fresh or not self.done
            return
        self.absent.pop(msg.dog, None)
        if self.done:
            # a neighbour still short of blocks: this dog's last message, which held them all,
            # crossed it (answered once) or was lost (the neighbour resends after its timeout)
            if not msg.complete and (msg.resent or msg.dog not in self.replied):
                self.replied.add(msg.dog)
                self.reply = True
            return
        for k, blk in msg.blocks.items():
            if k in self.known or not 0 <= k < self.n or np.shape(blk) != (2 * self.M + 2,):
                continue
            if k not in msg.stand_ins:
                self.known[k] = np.asarray(blk, float)
                self.stand_in.pop(k, None)
                self.fresh = True
            elif k not in self.stand_in:
                self.stand_in[k] = np.asarray(blk, float)
                self.fresh = True
        self.complete_of[msg.dog] = bool(msg.complete)

    def waiting_for(self) -> list[int]:
        """Neighbours that have not said they hold every block."""
        return [r for r, c in self.complete_of.items() if not c]

    def _waiting(self) -> list[int]:
        """Neighbours this dog waits for: not yet complete, and not gone (ABSENT_ROUNDS
        retransmissions unanswered: dead or cut off, liveness will tell)."""
        return [r for r in self.waiting_for() if self.absent.get(r, 0) < ABSENT_ROUNDS]

    def advance(self, timed_out: bool = False) -> list[DualMessage]:
        """Relay what is new (or, after ``timed_out``, everything again); stop when the piece agrees."""
        if self.done:
            if self.reply:
                self.reply = False
                return self._send()
            return []
        sent: list[DualMessage] = []
        if self.fresh or self.complete != self.said_complete:
            self.fresh = False
            sent = self._send()
        elif timed_out:
            for r in self.waiting_for():
                self.absent[r] = self.absent.get(r, 0) + 1
                self.misses += 1
            sent = self._send(resent=True)
            if not self._waiting():  # every neighbour it needs is gone: answer with what it holds
                self._finish()
                return sent
        if self.said_complete:  # it holds every block and has passed them all on: done
            self._finish()
        elif self.round > self.settings.K_max:
            self._finish()
        return sent

    def _finish(self) -> None:
        """Solve eq. (12) over the piece with the blocks held (the last step's where one is missing)."""
        self.done = True
        blocks, stale = dict(self.known), []
        for k in self.piece:
            if k not in blocks and k in self.stand_in:
                blocks[k] = self.stand_in[k]
                stale.append(k)
            elif k not in blocks and self.warm is not None and k in self.warm:
                blocks[k] = self.warm[k]
                stale.append(k)
        cols = [k for k in self.piece if k in blocks]
        B = np.stack([blocks[k] for k in cols])  # (K, 2M + 2)
        A = np.swapaxes(B[:, : 2 * self.M].reshape(len(cols), self.M, 2), 0, 1)  # (M, K, 2)
        u_nom = B[:, 2 * self.M :] if self.robust else None
        # each piece its share of b (all of b when the graph is connected)
        ans = self.eq12.solve(A, self.b * (len(self.piece) / self.n_D), u_nom)
        status = ans.status
        if status == QPStatus.SOLVED and (len(cols) < len(self.piece) or stale):
            status = QPStatus.MAX_ITER
        u = np.zeros((len(self.dogs), 2))
        for j, k in enumerate(self.dogs):
            if k in cols:
                u[j] = ans.u[cols.index(k)]
        self.warm = {k: v for k, v in self.known.items()}
        missing = len(self.piece) - len(self.known)
        self.result = DualResult(u, status, self.round, float(missing), self.misses, slack=ans.slack)


Agent = DualAgent | RelayAgent


def _is_clique(W: np.ndarray, piece: Sequence[int]) -> bool:
    """Whether every two of the dogs ``piece`` are neighbours on ``W``, and none has another."""
    members = set(piece)
    return all(set(np.flatnonzero(W[d] > 0).tolist()) | {d} == members for d in members)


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
