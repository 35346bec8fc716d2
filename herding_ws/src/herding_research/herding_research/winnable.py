"""What is winnable: starts no dog policy within the speed limits could hold, and starts one does.

A breached start is either lost (no policy could have kept that sheep out) or a controller's
failure. This module decides it from both sides:

- "lost", by a relaxation that favours the dogs (``race_bound``, below): a start it calls lost is
  lost to any controller, under the assumptions below; a start it calls winnable may still be
  lost in truth (the bound is one-sided);
- "winnable", by a witness (``search_witness``, at the end): a dog trajectory within the speed
  limits, found offline with the whole run in view, under which no sheep gets in. A witness
  checked on the simulator's own world (``herding_research.witness``) proves the start winnable, so
  a controller that breached it failed; no witness found proves nothing.

The relaxation, per sheep i, on eq. (1) with the sheep's speed cap v_S:

1. The herd walks its dog-free path x0(t): the capped eq. (1) with the dogs taken away, from
   the start (RK4, ``step`` s).
2. A dog's authority over sheep i begins when it is within rho(t) = sqrt(k_D / |F(t)|) of the
   sheep, where |F| is the sheep's dog-free drive (eq. 1 uncapped): there its push k_D / d^2
   equals the drive, and can turn the sheep's heading by up to a right angle. From then on the
   relaxation lets that dog stop the sheep at once, wherever it is (favours the dogs).
3. Before that, dog l is at least r_l(t) = |x0(t) - x_Dl(0)| - v_D t - delta(t) from the sheep:
   every dog drives straight at it at top speed from the start (the fastest any policy can
   close in; favours the dogs). t_dog is the first t with min_l r_l(t) <= rho(t).
4. Until then the dogs' pushes, each at most k_D / r_l^2 (the nearest it could be), turn the
   capped sheep velocity by at most theta = asin(min(1, sum_l k_D / r_l^2 / |F|)), which moves
   the sheep off its dog-free path at most at 2 v_S sin(theta / 2): delta(t) is that integral.
5. Sheep i is lost if, before t_dog, its dog-free path is inside a zone by more than delta(t):
   any path within delta(t) of it is inside too.

Assumptions (the bound's honest limits): the herd's own flow does not amplify a deviation (the
goal term contracts at k_G; cohesion can expand it, which this neglects), and the other sheep
walk their dog-free paths (a dog pushing a neighbour changes the cohesion; neglected). The dogs'
kinematics are single integrators at their top speed; unicycles are slower, so the bound holds
for them too. The herd model must be eq. (1) (``Boids``): the dog term k_D / d^2 is the one
this bound reasons on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from herding_core.barrier import Zones, clearance
from herding_core.dynamics import Boids
from herding_core.scenario import Scenario
from herding_core.unicycle import Khepera, saturate, si_to_unicycle, unicycle_to_wheels

__all__ = [
    "Verdict",
    "WitnessSearch",
    "dog_free_depths",
    "dog_free_path",
    "predicted_clearance",
    "race_bound",
    "search_witness",
]


@dataclass(frozen=True)
class Verdict:
    """The bound's answer for one start."""

    lost: bool  # some sheep is in a zone before any dog can reach it, whatever the dogs do
    sheep: int  # the sheep that decides it (lost: the first one in; else the tightest), -1: none threatens
    t_in: float  # when that sheep is surely in (inf: never within the run)
    t_dog: float  # the earliest a dog can have authority over it (inf: never within the run)
    deflection: float  # delta at t_in (or at the end), m: how far the dogs' far pushes can move it

    def describe(self, names: list[str] | None = None) -> str:
        who = "no sheep" if self.sheep < 0 else (names[self.sheep] if names else f"sheep {self.sheep}")
        if self.lost:
            return f"lost: {who} is in by t = {self.t_in:.2f} s; no dog can reach it before t = {self.t_dog:.2f} s"
        if self.sheep < 0:
            return "winnable: no sheep walks into a zone without dogs"
        return f"winnable by the bound: a dog can reach {who} at t = {self.t_dog:.2f} s, before it is in"


def dog_free_path(scenario: Scenario, step: float = 0.01) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The herd with the dogs taken away: times (T,), positions (T, m, 2) and the dog-free drive
    |f| of eq. (1) uncapped (T, m), over the scenario's duration (RK4 on the capped model)."""
    model = scenario.world_sheep_model()
    none = np.zeros((0, 2))
    steps = int(np.ceil(scenario.duration / step))
    x = scenario.x_S0.copy()
    xs, drive = [x], [np.hypot(*model.raw(x, none).T)]
    for _ in range(steps):
        k1 = model.velocity(x, none)
        k2 = model.velocity(x + 0.5 * step * k1, none)
        k3 = model.velocity(x + 0.5 * step * k2, none)
        k4 = model.velocity(x + step * k3, none)
        x = x + step / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        xs.append(x)
        drive.append(np.hypot(*model.raw(x, none).T))
    return np.arange(steps + 1) * step, np.array(xs), np.array(drive)


def _depth(x: np.ndarray, zones: Zones) -> np.ndarray:
    """How deep each sheep is inside its nearest zone along a path (T, m), from positions (T, m, 2);
    negative outside."""
    return -clearance(x, zones).min(axis=-1)


def dog_free_depths(scenario: Scenario, step: float = 0.01) -> np.ndarray:
    """How far each sheep's dog-free path goes into a zone within the run (m,), metres past the
    zone's edge (0: it stays out): the work a start sets its dogs, sheep by sheep."""
    _, x0, _ = dog_free_path(scenario, step)
    return np.maximum(_depth(x0, scenario.zones).max(axis=0), 0.0)


def race_bound(scenario: Scenario, step: float = 0.01) -> Verdict:
    """Whether the start is lost to every policy within the speed limits (module docstring)."""
    s = scenario
    model = s.world_sheep_model()
    if not isinstance(model, Boids):
        raise ValueError(
            f"{s.source}: the winnability bound reasons on eq. (1)'s dog term; sheep_model is {s.sheep_model}"
        )
    if s.max_speed is None or s.sheep_max_speed is None:
        raise ValueError(f"{s.source}: the winnability bound needs robot.max_speed and robot.sheep_max_speed")
    k_D, v_D, v_S = model.gains.k_D, s.max_speed, s.sheep_max_speed
    t, x0, drive = dog_free_path(s, step)  # (T,), (T, m, 2), (T, m)
    drive = np.maximum(drive, 1e-9)
    rho = np.sqrt(k_D / drive)  # (T, m) authority radius
    depth = _depth(x0, s.zones)  # (T, m), > 0 inside
    gap = np.linalg.norm(x0[:, :, None, :] - s.x_D0[None, None], axis=-1)  # (T, m, n) to each dog's start
    T = t.size
    verdicts = []
    for i in np.flatnonzero(depth.max(axis=0) > 0):  # the sheep that walk in without dogs
        delta = np.zeros(T)
        t_dog = t_in = np.inf
        k = 0
        for k in range(T):
            r = gap[k, i] - v_D * t[k] - delta[k]
            if np.min(r, initial=np.inf) <= rho[k, i]:
                t_dog = t[k]
                break
            if depth[k, i] > delta[k]:
                t_in = t[k]
                break
            push = np.sum(k_D / np.maximum(r, rho[k, i]) ** 2)
            theta = np.arcsin(min(1.0, push / drive[k, i]))
            if k + 1 < T:
                delta[k + 1] = delta[k] + step * 2.0 * v_S * np.sin(theta / 2.0)
        verdicts.append(Verdict(bool(np.isfinite(t_in)), int(i), float(t_in), float(t_dog), float(delta[k])))
    if not verdicts:
        return Verdict(False, -1, np.inf, np.inf, 0.0)
    lost = [v for v in verdicts if v.lost]
    if lost:
        return min(lost, key=lambda v: v.t_in)
    return max(verdicts, key=lambda v: v.t_dog)


@dataclass(frozen=True)
class WitnessSearch:
    """Settings of the witness search: the cross-entropy method over piecewise-constant
    corrections to a start trajectory (the dogs' velocities of a run, usually the robust mode's)."""

    iterations: int = 120
    samples: int = 256  # trajectories rolled per iteration
    elite: int = 16  # the best of them, which the next iteration's spread is fitted to
    knot: float = 0.5  # s: each correction is held this long
    sigma: float = 0.4  # m/s: the first spread of a correction
    margin: float = 0.08  # m: the clearance the search aims for (the world is integrated finer than its rollouts)
    substeps: int = 2  # Euler steps of a rollout per control period
    seed: int = 0


def search_witness(scenario: Scenario, U0: np.ndarray, st: WitnessSearch = WitnessSearch()) -> tuple[np.ndarray, float]:
    """The dogs' velocities (steps, n, 2), each within robot.max_speed and held one control
    period, that keep the herd farthest out of the zones that the search found, starting from
    ``U0`` (steps, n, 2); and the smallest clearance its rollout predicts (m, negative inside).

    The search sees the whole run: the sheep on the capped eq. (1) (Euler, ``st.substeps`` a
    period), the dogs as single integrators at their top speed, or unicycles driven as their
    bridges drive them (the near-identity map at the period's heading, the Khepera wheel limit).
    Each iteration rolls ``st.samples`` trajectories, U0 plus corrections held ``st.knot`` s,
    costs each by sum_i max(0, margin - min_t c_i(t))^2 (a breach of any sheep, however brief,
    costs), and fits the corrections' mean and spread to the ``st.elite`` cheapest. What it
    returns is a candidate: only the simulator's world, integrated as a run is, decides whether
    it holds (``herding_research.witness``).
    """
    s = scenario
    if s.max_speed is None:
        raise ValueError(f"{s.source}: a witness must keep the dogs within a top speed: robot.max_speed is null")
    U0 = np.asarray(U0, float)
    K, n = s.steps, len(s.dogs)
    if U0.shape != (K, n, 2):
        raise ValueError(f"{s.source}: the start trajectory is {U0.shape}; the run needs ({K}, {n}, 2)")
    model = s.world_sheep_model()
    v_D = s.max_speed
    rng = np.random.default_rng(st.seed)
    per_knot = max(1, round(st.knot / s.dt))
    knots = -(-K // per_knot)
    at = np.arange(K) // per_knot  # the knot of each control step
    U0 = saturate(U0, v_D)[0]
    best, best_J, best_c = U0, np.inf, -np.inf
    mean = np.zeros((knots, n, 2))
    spread = np.full((knots, n, 2), st.sigma)
    for _ in range(st.iterations):
        E = mean + spread * rng.standard_normal((st.samples, knots, n, 2))
        E[0] = mean
        U = saturate(U0[None] + E[:, at], v_D)[0]
        U[1] = best
        c = predicted_clearance(s, U, st.substeps, model)  # (B, m)
        J = np.sum(np.maximum(st.margin - c, 0.0) ** 2, axis=1) - 1e-3 * c.min(axis=1)
        order = np.argsort(J, kind="stable")
        if J[order[0]] < best_J:
            best_J, best, best_c = J[order[0]], U[order[0]].copy(), float(c[order[0]].min())
        elite = E[order[: st.elite]]
        mean = 0.7 * elite.mean(axis=0) + 0.3 * mean
        spread = np.maximum(0.7 * elite.std(axis=0) + 0.3 * spread, 0.03)
    return best, best_c


def predicted_clearance(s: Scenario, U: np.ndarray, substeps: int = 2, model=None) -> np.ndarray:
    """What the witness search predicts of trajectories: each one's smallest clearance per sheep
    (B, m), the sheep on the capped model, the dogs moving with ``U`` (B, steps, n, 2) as their
    kinematics say (unicycles through the bridge's map), Euler with ``substeps`` a period."""
    model = s.world_sheep_model() if model is None else model
    B = U.shape[0]
    x_S = np.repeat(s.x_S0[None], B, axis=0)
    x_D = np.repeat(s.x_D0[None], B, axis=0)
    unicycle = s.kinematics == "unicycle"
    theta = np.repeat(np.array([d.heading for d in s.dogs], float)[None], B, axis=0)
    robot = Khepera()
    h = s.dt / substeps
    low = np.full(x_S.shape[:2], np.inf)
    for k in range(U.shape[1]):
        if unicycle:  # as a bridge turns the setpoint: the near-identity map at the period's heading, the wheel limit
            v, w = si_to_unicycle(U[:, k], theta, s.lookahead)
            _, _, v, w, _ = unicycle_to_wheels(v, w, robot)
        for _ in range(substeps):
            x_S = x_S + h * model.velocity(x_S, x_D)
            if unicycle:
                x_D = x_D + h * v[..., None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
                theta = theta + h * w
            else:
                x_D = x_D + h * U[:, k]
            np.minimum(low, clearance(x_S, s.zones).min(axis=-1), out=low)
    return low
