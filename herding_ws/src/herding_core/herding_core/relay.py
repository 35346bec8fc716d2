"""Approach 2 solved exactly on any graph: the dogs relay their blocks of eq. (12) (``dual.step: relay``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from herding_core.barrier import HerdingRows
from herding_core.controllers import Eq12, QPStatus
from herding_core.dual_agent import ABSENT_ROUNDS, DualMessage, DualResult, StepAgent
from herding_core.graph import components
from herding_core.scenario import DualSettings, RobustSettings


class RelayAgent(StepAgent):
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
