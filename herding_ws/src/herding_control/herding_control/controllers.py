"""The three dog controllers of the paper, on the barrier rows of ``barrier.herding_rows``.

- ``CentralizedQP``: the min-norm QP over all dogs, eq. (12), solved with proxsuite.
- ``one_to_one``: approach 1, eq. (14): each dog holds its assigned sheep's rows and solves a
  two-variable min-norm QP in closed form.
- ``DualSubgradient``: approach 2, Algorithm 1, written as one dog's step
  (``dual_round``) so that a dog process and the in-process simulator run the same code.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
import proxsuite

from herding_control.barrier import HerdingRows

# Penalty on the slack of the fallback QP (min |u|^2 + W |s|^2, A u - s <= b, s >= 0).
SLACK_WEIGHT = 1.0e4
# A returned command is taken as satisfying a row when A u - b <= FEAS_TOL * max(1, |b|).
FEAS_TOL = 1.0e-7


class QPStatus(IntEnum):
    """Same numbers as herding_msgs/DogStatus STATUS_*."""

    SOLVED = 0
    MAX_ITER = 1
    INFEASIBLE = 2
    FAILED = 3


@dataclass
class ControlResult:
    """A controller's answer for one control step."""

    u: np.ndarray  # (n, 2) world-frame velocities, m/s (always finite)
    status: QPStatus
    solve_time: float  # seconds of wall time
    iterations: int = 0
    violation: float = 0.0  # max over rows of (A u - b), positive when a row is not met
    fallback: bool = False  # True when u is the fallback, not the solution of the stated problem
    extra: dict = field(default_factory=dict)


def violation(rows: HerdingRows, u: np.ndarray) -> float:
    """Largest A^C u - b^C over the rows (<= 0 when every barrier row holds)."""
    if rows.b.size == 0:
        return 0.0
    return float(np.max(np.einsum("rlk,lk->r", rows.A, u) - rows.b))


# --------------------------------------------------------------------------------------
# Centralized, eq. (12)
# --------------------------------------------------------------------------------------


class CentralizedQP:
    """u^all = argmin |u|^2  s.t.  A^C_i u <= b^C_i for every sheep and zone, eq. (12).

    A proxsuite dense QP of 2n variables and M inequality rows, built once and then updated
    each step, warm-started from the previous solution. When the QP is infeasible or the solve
    fails, the command is the fallback: the solution of the same problem with a slack on every
    row, penalized by SLACK_WEIGHT (the smallest-norm command among those that violate the rows
    least), or zero if that fails too; the status still says what happened.
    """

    def __init__(self, n_dogs: int, n_rows: int, eps_abs: float = 1e-11, max_iter: int = 1000):
        self.n, self.M = n_dogs, n_rows
        nv = 2 * n_dogs
        self._H = 2.0 * np.eye(nv)
        self._g = np.zeros(nv)
        self._qp = self._make(nv, n_rows, eps_abs, max_iter)
        self._soft = self._make(nv + n_rows, 2 * n_rows, eps_abs, max_iter)
        self._ready = False
        self._soft_ready = False
        self._eps = eps_abs
        self._max_iter = max_iter

    @staticmethod
    def _make(nv: int, n_in: int, eps_abs: float, max_iter: int):
        qp = proxsuite.proxqp.dense.QP(nv, 0, n_in)
        qp.settings.eps_abs = eps_abs
        qp.settings.eps_rel = 0.0  # b is scaled to |b|_inf <= 1 before each solve
        qp.settings.max_iter = max_iter
        qp.settings.max_iter_in = 200
        qp.settings.verbose = False
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        return qp

    def solve(self, rows: HerdingRows) -> ControlResult:
        if rows.A.shape[:2] != (self.M, self.n):
            raise ValueError(f"CentralizedQP built for {self.M} rows x {self.n} dogs, got {rows.A.shape[:2]}")
        t0 = time.perf_counter()
        original = rows
        rows = rows.normalized()  # same solution; the 1/d^3 spread of row scales would stall the solver
        C, b = rows.A_C, rows.b
        if not (np.all(np.isfinite(C)) and np.all(np.isfinite(b))):
            return ControlResult(
                np.zeros((self.n, 2)),
                QPStatus.FAILED,
                time.perf_counter() - t0,
                fallback=True,
                violation=np.inf,
                extra={"reason": "non-finite constraint data"},
            )
        # The problem is homogeneous in b: solve for b / s and scale back, so the solver's
        # tolerances mean the same whether the answer is 0.1 m/s or 1e6 m/s.
        s = max(1.0, float(np.max(np.abs(b), initial=0.0)))
        if self._ready:
            self._qp.update(H=None, g=None, A=None, b=None, C=C, l=None, u=b / s)
        else:
            self._qp.init(self._H, self._g, None, None, C, None, b / s)
            self._ready = True
        self._qp.solve()
        info = self._qp.results.info
        x = np.asarray(self._qp.results.x) * s
        status = {
            proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED: QPStatus.SOLVED,
            proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: QPStatus.MAX_ITER,
            proxsuite.proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE: QPStatus.INFEASIBLE,
        }.get(info.status, QPStatus.FAILED)
        iterations = int(info.iter)
        u = x.reshape(self.n, 2)
        finite = bool(np.all(np.isfinite(u)))
        ok = status == QPStatus.SOLVED and finite and violation(rows, u) <= FEAS_TOL * s
        if not ok:
            if status == QPStatus.SOLVED:
                status = QPStatus.FAILED
            u, soft_iters = self._fallback(C, b / s)
            u = u * s
            iterations += soft_iters
            # Do not warm-start the next exact solve from an infeasible problem's iterate.
            self._ready = False
        return ControlResult(u, status, time.perf_counter() - t0, iterations, violation(original, u), fallback=not ok)

    def _fallback(self, C: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, int]:
        M, nv = self.M, 2 * self.n
        H = np.zeros((nv + M, nv + M))
        H[:nv, :nv] = 2.0 * np.eye(nv)
        H[nv:, nv:] = 2.0 * SLACK_WEIGHT * np.eye(M)
        G = np.zeros((2 * M, nv + M))
        G[:M, :nv] = C
        G[:M, nv:] = -np.eye(M)
        G[M:, nv:] = -np.eye(M)
        ub = np.concatenate([b, np.zeros(M)])
        if self._soft_ready:
            self._soft.update(H=None, g=None, A=None, b=None, C=G, l=None, u=ub)
        else:
            self._soft.init(H, np.zeros(nv + M), None, None, G, None, ub)
            self._soft_ready = True
        self._soft.solve()
        x = np.asarray(self._soft.results.x)[:nv]
        if self._soft.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED or not np.all(
            np.isfinite(x)
        ):
            self._soft_ready = False
            return np.zeros((self.n, 2)), int(self._soft.results.info.iter)
        return x.reshape(self.n, 2), int(self._soft.results.info.iter)


# --------------------------------------------------------------------------------------
# Approach 1, eqs. (13)-(14)
# --------------------------------------------------------------------------------------


def min_norm_halfplanes(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """argmin |u|^2 s.t. a_r . u <= b_r, in closed form, for K independent 2-variable problems.

    ``a`` (K, R, 2), ``b`` (K, R). With one row (one zone) this is the formula of eq. (14):
    u = 0 if b >= 0, else a b / |a|^2. With R rows the minimizer is 0, the projection onto one
    row's line, or the crossing of two rows' lines, whichever is feasible and shortest.
    Returns ``u`` (K, 2) and ``feasible`` (K,). Where no point is feasible, ``u`` is the
    candidate with the smallest worst violation (finite).
    """
    K, R, _ = a.shape
    norm2 = np.einsum("krc,krc->kr", a, a)
    safe = np.where(norm2 > 0, norm2, 1.0)
    proj = a * (np.minimum(b, 0.0) / safe)[..., None]  # (K, R, 2): 0 where b >= 0
    cands = [np.zeros((K, 1, 2)), proj]
    if R > 1:
        r, s = np.triu_indices(R, 1)
        a1, a2, b1, b2 = a[:, r], a[:, s], b[:, r], b[:, s]
        det = a1[..., 0] * a2[..., 1] - a1[..., 1] * a2[..., 0]
        ok = np.abs(det) > 1e-14 * np.sqrt(norm2[:, r] * norm2[:, s]) + 1e-300
        dsafe = np.where(ok, det, 1.0)
        vx = (b1 * a2[..., 1] - b2 * a1[..., 1]) / dsafe
        vy = (a1[..., 0] * b2 - a2[..., 0] * b1) / dsafe
        vert = np.stack([vx, vy], axis=-1)
        vert[~ok] = np.nan
        cands.append(vert)
    c = np.concatenate(cands, axis=1)  # (K, C, 2)
    slack = np.einsum("krd,kcd->kcr", a, np.nan_to_num(c, nan=0.0)) - b[:, None, :]
    scale = np.maximum(1.0, np.abs(b))[:, None, :]
    worst = np.max(slack / scale, axis=2)
    worst = np.where(np.isnan(c[..., 0]), np.inf, worst)
    feasible_c = worst <= FEAS_TOL
    norms = np.where(feasible_c, np.einsum("kcd,kcd->kc", np.nan_to_num(c), np.nan_to_num(c)), np.inf)
    feasible = feasible_c.any(axis=1)
    pick = np.where(feasible, np.argmin(norms, axis=1), np.argmin(worst, axis=1))
    u = np.nan_to_num(c[np.arange(K), pick])
    return u, feasible


def one_to_one(rows: HerdingRows, dog_of: np.ndarray, u_est: np.ndarray) -> ControlResult:
    """Approach 1 for every dog at once: dog k holds the rows of the sheep assigned to it.

    ``dog_of`` (m,) is the assignment (``assignment.assign_sheep_to_dogs``); ``u_est`` (n, 2)
    are the dogs' velocities as each dog estimates them (Assumption 2), used in b^H (eq. 13).
    A dog holding no sheep commands zero.
    """
    t0 = time.perf_counter()
    n = rows.A.shape[1]
    holder = dog_of[rows.sheep]  # (M,) dog that holds each row
    counts = np.bincount(holder, minlength=n)
    R = max(int(counts.max(initial=0)), 1)
    # Pack each dog's rows into a (n, R, 2) problem; unused slots are 0 . u <= 1 (always met).
    a = np.zeros((n, R, 2))
    b = np.ones((n, R))
    order = np.argsort(holder, kind="stable")
    slot = np.arange(holder.size) - np.searchsorted(holder[order], holder[order])
    h_sorted = holder[order]
    a[h_sorted, slot] = rows.A[order, h_sorted]
    others = np.einsum("rlk,lk->r", rows.A, u_est) - np.einsum(
        "rk,rk->r", rows.A[np.arange(holder.size), holder], u_est[holder]
    )
    b[h_sorted, slot] = (rows.b - others)[order]  # b^H of eq. (13)
    u, feasible = min_norm_halfplanes(a, b)
    status = QPStatus.SOLVED if feasible.all() else QPStatus.INFEASIBLE
    return ControlResult(
        u,
        status,
        time.perf_counter() - t0,
        0,
        violation(rows, u),
        fallback=not feasible.all(),
        extra={"feasible": feasible},
    )


def one_to_one_dog(rows: HerdingRows, k: int, dog_of: np.ndarray, u_est: np.ndarray) -> tuple[np.ndarray, bool]:
    """Approach 1 for dog k alone (what a dog process solves): its velocity and feasibility."""
    mine = np.flatnonzero(dog_of[rows.sheep] == k)
    if mine.size == 0:
        return np.zeros(2), True
    a = rows.A[mine, k][None]
    b = rows.b_H(k, u_est)[mine][None]
    u, feasible = min_norm_halfplanes(a, b)
    return u[0], bool(feasible[0])


# --------------------------------------------------------------------------------------
# Approach 2, Algorithm 1
# --------------------------------------------------------------------------------------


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
    reach = np.eye(n, dtype=bool)
    for _ in range(n):
        reach = reach | ((reach.astype(int) @ adj.astype(int)) > 0)
    if not reach.all():
        raise ValueError("communication graph is not connected: Algorithm 1 needs a connected graph")
    deg = adj.sum(axis=1)
    W = np.where(adj, 1.0 / (1.0 + np.maximum(deg[:, None], deg[None, :])), 0.0)
    W[np.diag_indices(n)] = 1.0 - W.sum(axis=1)
    return W


def complete_graph(n: int) -> np.ndarray:
    return ~np.eye(n, dtype=bool)


DUAL_RULES = ("diminishing", "accelerated")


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
    """What K dogs carry from one round of Algorithm 1 to the next (K = 1 in a dog process)."""

    mu_prev: np.ndarray  # (K, M) last projected multipliers (momentum of 'accelerated')
    u_out: np.ndarray  # (K, 2) current output: running average ('diminishing') or last iterate
    t: int = 0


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
    primal=None,
) -> tuple[np.ndarray, float]:
    """One round of Algorithm 1 for K dogs: the same code in a dog process and in the simulator.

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
    ``n_D``: the dogs sharing b (those alive; default all n). The robust mode's dual
    (``robust.robust_dual_round``) is the same round with the multipliers capped at ``mu_hi``
    and its own ``primal(mu)`` step (default the unconstrained -A_k^T mu / 2).
    """
    n_D = W_rows.shape[1] if n_D is None else n_D
    if primal is None:

        def primal(mu: np.ndarray) -> np.ndarray:
            return -0.5 * np.einsum("kmc,km->kc", A_k, mu)

    state.t += 1
    t = state.t
    v = W_rows @ msgs  # (K, M)
    if rule == "diminishing":
        mu_v = np.clip(v, 0.0, mu_hi)  # v >= 0 already: a weighted mean of projected messages
        state.mu_prev = mu_v
        u = primal(mu_v)
        out = np.clip(mu_v + gamma * (np.einsum("kmc,kc->km", A_k, u) - b / n_D), 0.0, mu_hi)
        new_u = state.u_out + (u - state.u_out) / t
        change = u - state.u_out
    elif rule == "accelerated":
        mu = np.clip(v, 0.0, mu_hi)
        mu_hat = mu + ((t - 1) / (t + 2)) * (mu - state.mu_prev) if t > 1 else mu
        state.mu_prev = mu
        u_hat = primal(mu_hat)
        out = mu_hat + gamma * (np.einsum("kmc,kc->km", A_k, u_hat) - b / n_D)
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


@dataclass
class DualSubgradient:
    """Algorithm 1 for all dogs in one process (the simulator, tests and benchmarks).

    The rows are normalized first (same feasible set and solution, a well-conditioned dual).
    The last control step's multipliers start the next one (warm start) unless ``warm_start``
    is False. Stops when no dog's output moved by more than ``tol`` (m/s) in a round, or after
    ``K_max`` rounds.
    """

    W: np.ndarray  # (n, n) doubly stochastic weights
    K_max: int = 500
    tol: float = 1e-4
    step: str = "accelerated"
    gamma0: float = 1.0
    warm_start: bool = True
    msgs: np.ndarray | None = None  # (n, M), the last control step's final messages

    def solve(self, rows: HerdingRows) -> ControlResult:
        t0 = time.perf_counter()
        original = rows
        rows = rows.normalized()
        M, n = rows.A.shape[:2]
        if self.msgs is None or not self.warm_start or self.msgs.shape != (n, M):
            self.msgs = np.zeros((n, M))
        if not (np.all(np.isfinite(rows.A)) and np.all(np.isfinite(rows.b))):
            return ControlResult(
                np.zeros((n, 2)), QPStatus.FAILED, time.perf_counter() - t0, fallback=True, violation=np.inf
            )
        A_k = np.swapaxes(rows.A, 0, 1)  # (n, M, 2)
        state = DualState(mu_prev=np.maximum(self.msgs, 0.0), u_out=np.zeros((n, 2)))
        msgs, residual = self.msgs, np.inf
        gamma = dual_step(self.step, self.gamma0, 1, rows)
        for t in range(1, self.K_max + 1):
            if self.step == "diminishing":
                gamma = dual_step(self.step, self.gamma0, t, rows)
            msgs, residual = dual_round(self.step, state, A_k, rows.b, self.W, msgs, gamma)
            if residual <= self.tol:
                break
        self.msgs = msgs
        status = QPStatus.SOLVED if residual <= self.tol else QPStatus.MAX_ITER
        return ControlResult(
            state.u_out.copy(),
            status,
            time.perf_counter() - t0,
            state.t,
            violation(original, state.u_out),
            extra={"residual": residual},
        )
