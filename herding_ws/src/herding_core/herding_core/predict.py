"""Robust mode's predictive guard (scenario key ``robust.predict``): a look-ahead above the barrier.

The guard nominal (robust.py) reacts to where the sheep are now; a dog that arrives behind its
sheep pushes it into the zone while it swings round to the guard point. The predictive guard
chooses each dog's nominal by looking ahead: sampling receding-horizon control over motion
primitives, one best response per dog.

- A plan of dog k is either a leg at top speed on one of ``directions`` headings, held for one
  of ``holds`` seconds, then the guard nominal towards its guard sheep; or the guard nominal
  towards any sheep, guarding it where it is or where it will be when the dog gets there (the
  target switched). The guard nominal all along, with every dog on its guard sheep, is plan 0.
- Each plan is rolled forward ``horizon`` seconds (Euler, ``step`` s) on the frame the dog
  holds: the sheep on the capped eq. (1) (the model the robust rows use), the other dogs on
  their guard nominals (the policy they follow when they plan nothing), dead dogs still.
- A plan costs sum_i max(0, clearance - min_t c_i(t))^2, c_i the sheep's distance to a zone's
  edge: how deep, and how near, the herd is predicted to come.
- The dog's nominal is the first velocity of its cheapest plan when that plan costs ``margin``
  less than plan 0; else the guard nominal stands. The nominal then goes into the robust QP as
  before, so the barrier rows (with their exact slack) and the speed polygon have the last word.

Each dog's choice depends on the frame alone (the others are assumed on their guard nominals, not
on their plans), so a dog computes only its own plan, and the graph equals the in-process run.
All plans of all asked dogs are rolled as one batch (``SheepModel.raw`` takes batch dimensions).

Why this method: it is what the barrier lacks (time), at a cost that fits a control period
(a dog's whole step: docs/RESULTS.md and docs/PERFORMANCE.md). Two richer variants
were measured on the 26 robust
breaches of the first 100 3 v 3 starts (0.8 / 0.4 m/s) and are not used: plans that switch to
another sheep after the leg (16 of 26 still breached, against 11), and a second round of best
response on the others' chosen plans (15 of 26).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from herding_core.barrier import Zones, clearance
from herding_core.dynamics import SheepModel
from herding_core.robust import guard_law
from herding_core.scenario import PredictSettings, RobustSettings

__all__ = ["Plans", "Predictor"]


@dataclass
class Plans:
    """The predictive guard's answer for the dogs asked."""

    u: np.ndarray  # (n, 2) nominals: the asked dogs' chosen first velocities, the guard nominal elsewhere
    chosen: np.ndarray  # (n,) bool: the dog's nominal is a plan, not the guard nominal


class Predictor:
    """The predictive guard of one scenario (module docstring)."""

    def __init__(self, model: SheepModel, zones: Zones, robust: RobustSettings, settings: PredictSettings):
        if robust.max_speed is None:
            raise ValueError("the predictive guard needs the dogs' top speed (robot.max_speed)")
        self.model = model
        self.zones = zones
        self.robust = robust
        self.st = settings
        self.steps = max(1, round(settings.horizon / settings.step))
        ang = 2.0 * np.pi * np.arange(settings.directions) / settings.directions
        heading = robust.max_speed * np.stack([np.cos(ang), np.sin(ang)], axis=1)  # (D, 2)
        hold = np.array([max(1, round(h / settings.step)) for h in settings.holds])  # rollout steps
        self.leg_velocity = np.repeat(heading, hold.size, axis=0)  # (P, 2), P = D * len(holds)
        self.leg_steps = np.tile(hold, settings.directions)  # (P,)
        t = np.radians(np.array(settings.turns, float))
        self.turns = np.concatenate([t, -t])  # both ways round the sheep

    @property
    def plans_per_dog(self) -> int:
        return int(self.leg_steps.size)

    def choose(
        self, x_S: np.ndarray, x_D: np.ndarray, targets: np.ndarray, u_guard: np.ndarray, dogs: Sequence[int]
    ) -> Plans:
        """Nominals for ``dogs`` at this frame. ``targets`` (n,) each dog's guard sheep (-1: none, a
        dead dog too: it stands still), ``u_guard`` (n, 2) the guard nominals at this frame."""
        n, m = x_D.shape[0], x_S.shape[0]
        dogs = [k for k in dogs if targets[k] >= 0]  # a dog guarding nothing has no plan to make
        turns = self.turns
        P = self.plans_per_dog + 2 * m + turns.size
        B = 1 + P * len(dogs)
        V = np.zeros((B, n, 2))  # leg velocity per rollout and dog
        S = np.zeros((B, n), dtype=int)  # leg length in rollout steps (0: the guard nominal from the start)
        T = np.repeat(targets[None], B, axis=0)  # the sheep each dog guards after its leg
        L = np.zeros((B, n))  # lead: guard where the sheep will be when the dog gets there (1) or is (0)
        R = np.zeros((B, n))  # turn of the guard direction (radians)
        legs = self.plans_per_dog
        for j, k in enumerate(dogs):
            first = 1 + j * P
            V[first : first + legs, k] = self.leg_velocity
            S[first : first + legs, k] = self.leg_steps
            switch = slice(first + legs, first + legs + 2 * m)
            T[switch, k] = np.repeat(np.arange(m), 2)
            L[switch, k] = np.tile([0.0, 1.0], m)
            R[first + legs + 2 * m : first + P, k] = turns
        min_c, u_first = self._rollout(x_S, x_D, T, L, R, V, S)
        J = np.sum(np.maximum(self.st.clearance - min_c, 0.0) ** 2, axis=1)  # (B,)
        u = np.array(u_guard, float, copy=True)
        chosen = np.zeros(n, dtype=bool)
        for j, k in enumerate(dogs):
            b = 1 + j * P + int(np.argmin(J[1 + j * P : 1 + (j + 1) * P]))
            if J[b] < J[0] - self.st.margin:
                u[k], chosen[k] = u_first[b, k], True
        return Plans(u, chosen)

    def _rollout(
        self,
        x_S: np.ndarray,
        x_D: np.ndarray,
        T: np.ndarray,
        L: np.ndarray,
        R: np.ndarray,
        V: np.ndarray,
        S: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Roll every plan forward: the smallest clearance of each sheep (B, m) and each rollout's
        first dog velocities (B, n, 2). Per rollout and dog: ``T`` the guard sheep (-1: none),
        ``L`` the lead, ``V`` the leg's velocity, ``S`` its length in steps."""
        B, n = S.shape
        h = self.st.step
        v_D = self.robust.max_speed
        assert v_D is not None
        Xs = np.repeat(x_S[None], B, axis=0)
        Xd = np.repeat(x_D[None], B, axis=0)
        guards = T >= 0
        tgt = np.where(guards, T, 0)
        batch = np.arange(B)[:, None]
        leads = L > 0
        zones = self.zones
        min_c = np.full((B, x_S.shape[0]), np.inf)
        u_first = np.zeros((B, n, 2))
        for s in range(self.steps):
            f = self.model.velocity(Xs, Xd)  # (B, m, 2), capped eq. (1)
            xs, fs = Xs[batch, tgt], f[batch, tgt]  # (B, n, 2): each dog's guard sheep
            if leads.any():  # where the sheep will be when the dog gets there (at most 2 s on)
                gap = np.hypot(*(Xd - xs).transpose(2, 0, 1))
                xs = xs + (L * np.minimum(gap / v_D, 2.0))[..., None] * fs
            u = guard_law(xs, Xd, fs, zones, self.robust, R)
            u[~guards] = 0.0
            leg = S > s
            u[leg] = V[leg]
            if s == 0:
                u_first = u
            Xs = Xs + h * f
            Xd = Xd + h * u
            np.minimum(min_c, clearance(Xs, zones).min(axis=-1), out=min_c)  # (B, m)
        return min_c, u_first
