"""Approach 2, Algorithm 1, one dog's side: the rounds of the dual subgradient.

- ``dual_round``: one round's arithmetic for K dogs;
- ``DualAgent``: the message-driven part of one step for a set of local dogs. Feed it the
  frame (``start``) and the neighbours' messages (``receive``); ``advance`` returns the messages
  to send, and once it has stopped, the commands. It is ROS-free: a dog process moves its
  messages over DDS, the in-process simulator passes them in memory (``dual.run_in_memory``),
  and a single agent holding every dog runs the rounds vectorized with nobody to wait for
  (``dual.solve_dual``, for tests and benchmarks). All of them run the same code.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from herding_core.barrier import HerdingRows
from herding_core.controllers import QPStatus
from herding_core.graph import is_clique
from herding_core.qp import project_polygon, speed_polygon
from herding_core.scenario import DualSettings, RobustSettings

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


class StepAgent(ABC):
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


class DualAgent(StepAgent):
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
        self.clique = self.settings.comm_radius is None and is_clique(W, local + self.neighbours)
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
