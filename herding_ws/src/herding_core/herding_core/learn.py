"""Learning the herd online: eq. (1)'s parameters from the frames the dogs receive (issue 35).

Given the positions, eq. (1) is linear in theta = (k_S, k_S R_S^3, k_G, k_G x_G, k_G y_G, k_D)
(``dynamics.THETA``): f_i = Phi_i(x) theta. The estimator fits it **in integral form**, without
differentiating the poses: over a window of frames t_0 .. t_w (``window`` s),

    x_Si(t_w) - x_Si(t_0) = integral of Phi_i(x(t)) dt theta   (trapezoid over the frames)

so a frame's pose noise enters a window's displacement once, not divided by dt (2 mm at 20 Hz is
+-0.06 m/s on a backward difference, against sheep at 0.2 m/s; over 0.25 s it is +-0.011 m/s).
Consecutive windows share their end frame.

**The estimator** is a Kalman filter on theta whose parameters drift as an Ornstein-Uhlenbeck
process towards the prior: between windows, theta <- theta_0 + phi (theta - theta_0) and
P <- phi^2 P + (1 - phi^2) P_0, phi = exp(-window / forget). That is recursive least squares
with forgetting in which forgetting can never wind the covariance up past the prior's: with no
information on a parameter (k_D, while no dog is near a sheep: its regressor column is ~ 0),
its estimate stays at the prior and its variance at the prior's. Each window puts back
1 - phi^2 of the prior's variance, so ``forget`` also bounds how well a gain can be known; a gain
that changes mid-run is re-learnt by the variance its parameter still has (docs/PAPER.md, "The
parameters": more forgetting did not re-learn it faster).

**The speed cap** is a known nonlinearity: a sheep at its top speed moves at v_max along f, and
its displacement says nothing of |f|, but its heading is still f's. So a sheep's window gives its
whole displacement only while the sheep was below the cap (under ``cap_fraction`` of
robot.sheep_max_speed from every frame to the next, and the estimate under the cap at every frame
of it); otherwise only
its heading, an angle measurement whose gradient is normal to theta (a heading is the same for
c theta: it never moves the gains' scale, only their ratios and the goal); a window of a slow
sheep that the estimate puts over the cap fits neither and is left out. A window partly at the
cap taken whole would pull the scale down (a sheep slowed by the cap read as a weak pull). That is
``cap_model: heading``, the default. ``cap_model: saturated`` fits every window with the capped
model itself instead: the trapezoid of sat(Phi theta) over the frames, linearized at the estimate;
at the cap its Jacobian v_max / |f| (I - u u^T) Phi has nothing along theta either, and a window
partly at the cap is fitted as it was.

**The prior** is the scenario's gains and goal, with a stated confidence: relative standard
deviations of k_S, k_G, k_D (``prior``), of R_S (``prior_R_S``), and of the goal in metres
(``prior_goal``), carried to theta by the delta method.

The model the controllers use (``model()``) is eq. (1) at the estimate, its gains held above
``floor`` times the prior's (a Gaussian estimate can cross zero; a sheep that flees dogs does
not). Every dog computes the same estimate from the same frames, in the same float operations,
so that centralized dogs agree and the graph equals the in-process run.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np

from herding_core.dynamics import THETA, Boids, SheepGains, SheepModel, boids_regressor, boids_theta

# The parameters as a user reads them: the gains and the goal (DogStatus.herd_names, the plots).
NAMES = ("k_S", "R_S", "k_G", "x_G", "y_G", "k_D")


@dataclass(frozen=True)
class EstimationSettings:
    """Scenario key ``estimation``. ``herd``: ``fixed`` (the scenario's gains, today's runs) or
    ``online`` (learnt from the frames, this module)."""

    herd: str = "fixed"
    window: float = 0.25  # s: each update fits the displacement over this long (integral form)
    # s: the parameters drift back to the prior on this time scale. Each window puts back
    # 1 - exp(-2 window / forget) of the prior's variance (a 100 % prior), so this bounds how well the
    # gains can be known: at 10 s the estimate's std at 3 s was 25-28 % whatever the frames told, at 300 s
    # 6 % (docs/PAPER.md, "The parameters")
    forget: float = 300.0
    prior: float = 1.0  # relative std of k_S, k_G, k_D in the prior
    prior_R_S: float = 0.25  # relative std of R_S
    prior_goal: float = 1.0  # m: std of each coordinate of the goal
    pose_noise: float = 0.002  # m: the mocap's position noise, as the dogs assume it
    model_error: float = 0.01  # m/s: std of what eq. (1) does not explain (lag, integration)
    cap_fraction: float = 0.9  # a sheep-window at this fraction of the sheep's top speed gives only its heading
    # the sheep's speed cap in the fit: "heading" (a window near the cap gives only its heading), or
    # "saturated" (every window fits eq. (1) with the cap itself, linearized at the estimate; measured
    # against heading in docs/PAPER.md, "Dogs that learn the herd")
    cap_model: str = "heading"
    floor: float = 0.1  # the model's gains are held above this fraction of the prior's
    # robust mode: the rows are tightened by this many std of the estimate (HerdingController.tightened);
    # 0, the default: certainty equivalence, which measured better (docs/PAPER.md, "Learning the herd")
    tighten: float = 0.0
    # the dogs' velocities (Assumption 2): a backward difference over this many frames (1: the last)
    dog_velocity_frames: int = 1
    # the herd model of the predictive guard's rollouts (robust.predict): "prior", the default, the
    # scenario's gains whatever is learnt (measured best on R2 in every world, the world's own gains
    # among them); "learnt", the estimate softened by guard_prior. The barrier rows use the estimate
    # either way (docs/PAPER.md, "Where learning did worse: the predictive guard")
    guard_model: str = "prior"
    # guard_model learnt: the rollouts keep each parameter of theta at the prior's value while the
    # prior is within this many std of the estimate, and beyond take the value that many std from
    # the estimate on the prior's side: the model nearest the prior that the frames do not reject.
    # 0: the estimate itself
    guard_prior: float = 3.0

    @property
    def online(self) -> bool:
        return self.herd == "online"


HERD_MODES = ("fixed", "online")
CAP_MODELS = ("heading", "saturated")
GUARD_MODELS = ("prior", "learnt")


def prior_covariance(gains: SheepGains, x_G: np.ndarray, st: EstimationSettings) -> np.ndarray:
    """P_0 (6, 6) of theta: the gains' and goal's standard deviations carried through theta(gains)
    by its Jacobian (the delta method)."""
    g = gains
    std = np.array(
        [st.prior * g.k_S, st.prior_R_S * g.R_S, st.prior * g.k_G, st.prior_goal, st.prior_goal, st.prior * g.k_D]
    )
    J = np.zeros((6, 6))  # d theta / d (k_S, R_S, k_G, x_G, y_G, k_D)
    J[0, 0] = 1.0
    J[1, 0], J[1, 1] = g.R_S**3, 3.0 * g.k_S * g.R_S**2
    J[2, 2] = 1.0
    J[3, 2], J[3, 3] = x_G[0], g.k_G
    J[4, 2], J[4, 4] = x_G[1], g.k_G
    J[5, 5] = 1.0
    return J @ np.diag(std**2) @ J.T


def readable(theta: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The estimate as (k_S, R_S, k_G, x_G, y_G, k_D) (``NAMES``) and each one's std (delta method).
    NaN where theta gives none (R_S with k_S R_S^3 / k_S <= 0, the goal with k_G <= 0)."""
    a = theta
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = a[1] / a[0]
        R_S = np.cbrt(ratio) if ratio > 0 and a[0] > 0 else math.nan
        goal = a[3:5] / a[2] if a[2] > 0 else np.full(2, math.nan)
        value = np.array([a[0], R_S, a[2], goal[0], goal[1], a[5]])
        J = np.zeros((6, 6))  # d value / d theta
        J[0, 0] = 1.0
        J[1, 0] = -R_S / (3.0 * a[0])
        J[1, 1] = R_S / (3.0 * a[1])
        J[2, 2] = 1.0
        J[3, 2], J[3, 3] = -a[3] / a[2] ** 2, 1.0 / a[2]
        J[4, 2], J[4, 4] = -a[4] / a[2] ** 2, 1.0 / a[2]
        J[5, 5] = 1.0
        std = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", J, P, J), 0.0))
    return value, np.where(np.isfinite(value), std, math.nan)


def _every_other(n: int) -> list[int]:
    """Every other frame of a window of ``n``, its last always among them: the trapezoid on these
    against the trapezoid on all is the rule's own error (Richardson)."""
    return list(range(0, n, 2)) + ([n - 1] if (n - 1) % 2 else [])


def _dot(a: list[float], b: list[float]) -> float:
    out = 0.0
    for x, y in zip(a, b, strict=True):
        out += x * y
    return out


def _kalman_update(
    theta: list[float], P: list[list[float]], rows: list[tuple[list[float], float, float]]
) -> tuple[np.ndarray, np.ndarray]:
    """The Kalman measurement update of (theta, P) by independent scalar measurements (h, z, var),
    one at a time (the same as all at once, for a diagonal noise): z - h (theta - theta_before) is
    a row's innovation; P <- P - s k k^T. In Python floats, in a fixed order, so that every dog
    gets the same bits from the same frames whatever linear algebra library numpy was built with
    (dogs that disagreed on the herd in the last bit would part, as the sheep amplify it)."""
    before = list(theta)
    n = len(theta)
    for h, z, var in rows:
        Ph = [_dot(P[a], h) for a in range(n)]
        s = _dot(h, Ph) + var
        e = z - _dot(h, [theta[a] - before[a] for a in range(n)])
        k = [v / s for v in Ph]
        theta = [theta[a] + k[a] * e for a in range(n)]
        P = [[P[a][b] - s * k[a] * k[b] for b in range(n)] for a in range(n)]  # (I - k h^T) P, symmetric
    return np.array(theta), np.array(P)


class HerdEstimator:
    """Eq. (1)'s parameters of one herd, from its frames (module docstring).

    ``observe(t, x_S, x_D)`` at every frame the controller acts on; ``theta``/``P`` the estimate and
    its covariance; ``model()`` the herd model at the estimate; ``information()`` how much the
    frames have told of each parameter.
    """

    def __init__(self, gains: SheepGains, x_G: np.ndarray, sheep_max_speed: float | None, st: EstimationSettings):
        self.settings = st
        self.prior_gains = gains
        self.prior_goal = np.asarray(x_G, float)
        self.theta0 = boids_theta(gains, self.prior_goal)
        self.P0 = prior_covariance(gains, self.prior_goal, st)
        self.theta = self.theta0.copy()
        self.P = self.P0.copy()
        self.v_max = sheep_max_speed
        self.r = 2.0 * st.pose_noise**2 + (st.model_error * st.window) ** 2  # variance of a displacement, m^2
        self._window: list[tuple[float, np.ndarray, np.ndarray]] = []  # (t, x_S, Phi) since the window began
        self.updates = 0  # windows fitted
        self.left_out = 0  # sheep-windows left out (at the speed cap, or a sheep not seen)
        self._model: SheepModel | None = None
        self._guard_model: SheepModel | None = None
        self.kept: list | None = None  # every measurement and the estimate it was taken at (a fit's check)
        # with ``kept``: the Fisher information of the rows that measured a displacement whole (not a
        # heading alone): what the recording tells of the gains' common scale (``fit_herd``)
        self.speed_information = np.zeros((6, 6))

    def observe(self, t: float, x_S: np.ndarray, x_D: np.ndarray, seen: np.ndarray | None = None) -> bool:
        """Take the frame at t (s). ``seen`` (m,) bool: the sheep whose pose this frame carries (a
        predicted one is not evidence). True when the estimate changed (a window ended)."""
        if self._window and t <= self._window[-1][0]:
            return False  # not a newer frame
        if self._window and t - self._window[-1][0] > 2.0 * self.settings.window:
            self._window = []  # a gap: the trapezoid would not hold over it
        Phi = boids_regressor(np.asarray(x_S, float), np.asarray(x_D, float))
        if seen is not None and not np.all(seen):
            Phi = np.where(np.asarray(seen)[:, None, None], Phi, np.nan)  # no window of that sheep uses it
        self._window.append((t, np.array(x_S, float), Phi))
        span = t - self._window[0][0]
        if span < self.settings.window - 1e-9:
            return False
        self._update(self._window)
        self._window = [self._window[-1]]
        return True

    def _update(self, frames: list[tuple[float, np.ndarray, np.ndarray]]) -> None:
        st = self.settings
        t = np.array([f[0] for f in frames])
        Phi = np.stack([f[2] for f in frames])  # (w, m, 2, 6)
        dt = np.diff(t)
        H = np.einsum("w,wmab->mab", dt, 0.5 * (Phi[1:] + Phi[:-1]))  # trapezoid: (m, 2, 6)
        # the trapezoid's own error, from the same rule on every other frame (Richardson): where the
        # herd is stiff (sheep packed close, a dog close) a window's integral is known less well
        coarse = _every_other(len(frames))
        dc = np.diff(t[coarse])
        Hc = np.einsum("w,wmab->mab", dc, 0.5 * (Phi[coarse][1:] + Phi[coarse][:-1]))
        quad = np.nan_to_num(np.einsum("mab,b->ma", H - Hc, self.theta) / 3.0)  # (m, 2) m
        y = frames[-1][1] - frames[0][1]  # (m, 2)
        span = t[-1] - t[0]
        seen = np.all(np.isfinite(H), axis=(1, 2))
        H = np.where(seen[:, None, None], H, 0.0)
        capped = np.zeros_like(seen)
        if self.v_max is not None:
            observed = np.hypot(y[:, 0], y[:, 1]) / span
            f = np.einsum("wmab,b->wma", np.nan_to_num(Phi), self.theta)
            predicted = np.hypot(f[..., 0], f[..., 1]).max(axis=0)
            # near the cap only the heading holds: a capped sheep's displacement still points along
            # f, but its length is not |f|; a slow sheep the estimate puts over the cap: left out
            X = np.stack([f[1] for f in frames])  # (w, m, 2): the sheep over the window
            steps = np.hypot(*np.moveaxis(np.diff(X, axis=0), -1, 0)) / dt[:, None]  # (w - 1, m) frame to frame
            capped = np.maximum(observed, steps.max(axis=0)) >= st.cap_fraction * self.v_max
            seen &= capped | (predicted <= self.v_max)
        saturated = self.v_max is not None and st.cap_model == "saturated"
        if saturated:  # every sheep seen throughout the window is fitted, capped or not
            seen = np.all(np.isfinite(np.stack([f[2] for f in frames])), axis=(0, 2, 3))
        self.left_out += int((~seen).sum())
        # the parameters' drift towards the prior over the window (Ornstein-Uhlenbeck)
        phi = math.exp(-span / st.forget)
        self.theta = self.theta0 + phi * (self.theta - self.theta0)
        self.P = phi**2 * self.P + (1.0 - phi**2) * self.P0
        # scalar measurements (h, z, var): z - h (theta - theta_prior_to_update) is each one's innovation
        theta, rows = self.theta.tolist(), []
        sat_rows = self._saturated_rows(frames, y, seen) if saturated else {}
        for i in np.flatnonzero(seen):
            if saturated:
                rows += sat_rows[int(i)]
                continue
            Hi, yi = H[i].tolist(), y[i].tolist()
            g = [_dot(Hi[0], theta), _dot(Hi[1], theta)]
            if capped[i]:
                # at the cap only the heading is evidence: psi(theta) = the heading of H theta
                # against the displacement's, linearized at the estimate (its gradient is normal
                # to theta: a heading says nothing of the gains' scale); the noise is the pose
                # noise normal to the displacement, over its length
                size2 = g[0] * g[0] + g[1] * g[1]
                if size2 <= 0.0:
                    continue
                h = [(-g[1] * a + g[0] * b) / size2 for a, b in zip(Hi[0], Hi[1], strict=True)]
                z = math.atan2(g[0] * yi[1] - g[1] * yi[0], g[0] * yi[0] + g[1] * yi[1])  # psi_obs - psi(theta)
                extra = float(quad[i] @ quad[i])
                rows.append((h, z, (self.r + extra) / (yi[0] * yi[0] + yi[1] * yi[1])))
            else:
                var = self.r + float(quad[i] @ quad[i])
                rows += [(Hi[0], yi[0] - g[0], var), (Hi[1], yi[1] - g[1], var)]
                if self.kept is not None:
                    self.speed_information += (H[i].T @ H[i]) / var
        if rows:
            if self.kept is not None:
                self.kept.extend((h, z, var, self.theta) for h, z, var in rows)
            self.theta, self.P = _kalman_update(theta, self.P.tolist(), rows)
        self.updates += 1
        self._model = self._guard_model = None

    def _saturated_rows(self, frames: list, y: np.ndarray, seen: np.ndarray) -> dict[int, list]:
        """Per sheep, two rows fitting its displacement with the capped eq. (1): the trapezoid of
        sat(Phi theta) over the window, linearized at the estimate (at the cap the Jacobian is
        v_max / |f| (I - u u^T) Phi: nothing along theta, so a capped window never moves the scale)."""
        t = np.array([f[0] for f in frames])
        dt = np.diff(t)
        Phi = np.nan_to_num(np.stack([f[2] for f in frames]))  # (w, m, 2, 6)
        f = np.einsum("wmab,b->wma", Phi, self.theta)  # (w, m, 2)
        speed = np.hypot(f[..., 0], f[..., 1])
        over = speed > self.v_max
        scale = np.where(over, self.v_max / np.maximum(speed, 1e-12), 1.0)
        u = f / np.maximum(speed, 1e-12)[..., None]
        g = f * scale[..., None]
        proj = np.eye(2) - np.where(over[..., None, None], u[..., :, None] * u[..., None, :], 0.0)
        J = scale[..., None, None] * np.einsum("wmac,wmcb->wmab", proj, Phi)
        G = np.einsum("w,wma->ma", dt, 0.5 * (g[1:] + g[:-1]))
        Jt = np.einsum("w,wmab->mab", dt, 0.5 * (J[1:] + J[:-1]))
        coarse = _every_other(len(frames))
        Gc = np.einsum("w,wma->ma", np.diff(t[coarse]), 0.5 * (g[coarse][1:] + g[coarse][:-1]))
        quad = (G - Gc) / 3.0
        out = {}
        for i in np.flatnonzero(seen):
            var = self.r + float(quad[i] @ quad[i])
            Ji, zi = Jt[i].tolist(), (y[i] - G[i]).tolist()
            out[int(i)] = [(Ji[0], zi[0], var), (Ji[1], zi[1], var)]
        return out

    # -- what the controllers read ------------------------------------------------------
    def information(self) -> np.ndarray:
        """Per parameter of ``THETA``, 1 - var / prior var: 0 when the frames have told nothing of
        it, towards 1 as they pin it down."""
        return 1.0 - np.diag(self.P) / np.diag(self.P0)

    def gains_at(self, theta: np.ndarray) -> tuple[SheepGains, np.ndarray]:
        """Eq. (1)'s gains and goal at ``theta``, each gain held above ``floor`` times the prior's
        and R_S within [1/2, 2] times the prior's."""
        g0, fl = self.prior_gains, self.settings.floor
        k_S = max(theta[0], fl * g0.k_S)
        k_G = max(theta[2], fl * g0.k_G)
        ratio = theta[1] / k_S
        R_S = float(np.clip(np.cbrt(ratio), 0.5 * g0.R_S, 2.0 * g0.R_S)) if ratio > 0 else 0.5 * g0.R_S
        k_D = max(theta[5], fl * g0.k_D)
        return SheepGains(k_S=float(k_S), k_G=float(k_G), k_D=float(k_D), R_S=R_S), theta[3:5] / k_G

    def model_at(self, theta: np.ndarray) -> SheepModel:
        gains, x_G = self.gains_at(theta)
        return Boids(gains, x_G, self.v_max)

    def model(self) -> SheepModel:
        """The herd model at the current estimate: the barrier rows' and the guard nominal's."""
        if self._model is None:
            self._model = self.model_at(self.theta)
        return self._model

    def guarded(self) -> np.ndarray:
        """The theta of the predictive guard's rollouts: with ``guard_model`` prior, the prior's; with
        learnt and ``guard_prior`` c, parameter by parameter, the value nearest the prior within c std
        of the estimate (the estimate's distance from the prior soft-thresholded at c std); with c = 0
        the estimate."""
        if self.settings.guard_model == "prior":
            return self.theta0.copy()
        c = self.settings.guard_prior
        if c <= 0.0:
            return self.theta
        d = self.theta - self.theta0
        band = c * np.sqrt(np.maximum(np.diag(self.P), 0.0))
        return self.theta0 + np.sign(d) * np.maximum(np.abs(d) - band, 0.0)

    def guard_model(self) -> SheepModel:
        """The herd model of the predictive guard's rollouts (``guarded``)."""
        if self._guard_model is None:
            self._guard_model = self.model_at(self.guarded())
        return self._guard_model

    def sigma_points(self, kappa: float) -> list[np.ndarray]:
        """theta +- kappa sqrt(lambda_q) v_q along each principal axis of P (12 points)."""
        lam, V = np.linalg.eigh(self.P)
        steps = kappa * np.sqrt(np.maximum(lam, 0.0)) * V  # column q: the q-th axis, scaled
        return [self.theta + sgn * steps[:, q] for q in range(6) for sgn in (1.0, -1.0)]

    def key(self) -> bytes:
        """What the estimate is, as bytes: rows and nominals computed at it may be shared."""
        return self.theta.tobytes() + self.P.tobytes()

    def readable(self) -> tuple[np.ndarray, np.ndarray]:
        """(k_S, R_S, k_G, x_G, y_G, k_D) at the estimate and their std (``readable``)."""
        return readable(self.theta, self.P)


assert len(THETA) == len(NAMES) == 6


@dataclass(frozen=True)
class HerdFit:
    """Eq. (1)'s parameters fitted to a recording (``fit_herd``), as ``NAMES``: each value, its
    standard deviation, and how much the recording told of it (``information``: 1 - var / prior
    var, in [0, 1]). A parameter below ``IDENTIFIED`` is not identifiable from the recording: its
    value is the prior's, not a finding."""

    value: np.ndarray
    std: np.ndarray
    information: np.ndarray
    windows: int
    left_out: int
    frames: int
    spread: float = 1.0  # the residuals' rms over the noise assumed (std and intervals are widened by it when > 1)
    # how much the recording told of the gains' common scale (theta's own direction): sheep at their
    # top speed move the same for every multiple c theta, so a capped herd's recording tells their
    # ratios and the goal, not k_S, k_G and k_D themselves
    scale_information: float = 1.0
    # k_S / k_G and k_D / k_G, and their std: what a recording of a capped herd does tell
    ratios: tuple[tuple[float, float], tuple[float, float]] = ((math.nan, math.nan), (math.nan, math.nan))

    IDENTIFIED = 0.5
    SCALED = ("k_S", "k_G", "k_D")  # the parameters that scale with theta (R_S and the goal are ratios)

    @property
    def scale_identified(self) -> bool:
        return self.scale_information >= self.IDENTIFIED

    @property
    def identified(self) -> np.ndarray:
        scaled = np.array([n in self.SCALED for n in NAMES])
        return (self.information >= self.IDENTIFIED) & (self.scale_identified | ~scaled)

    def interval(self, z: float = 1.959964) -> tuple[np.ndarray, np.ndarray]:
        """The 95 % interval of each parameter (z std either side)."""
        return self.value - z * self.std, self.value + z * self.std


# what a fit assumes of the prior: wide, so that the recording speaks (the scenario's gains only
# centre it), and no forgetting (the herd is taken as one herd over the recording)
FIT_SETTINGS = EstimationSettings(herd="online", forget=1e9, prior=3.0, prior_R_S=0.5, prior_goal=5.0)


Frames = Iterable[tuple[float, np.ndarray, np.ndarray, np.ndarray | None]]  # (t, x_S, x_D, seen)


def fit_herd(
    frames: Frames, gains: SheepGains, x_G: np.ndarray, sheep_max_speed: float | None, pose_noise: float = 0.002
) -> HerdFit:
    """Fit eq. (1) to a recording: ``frames`` yields (t, x_S, x_D, seen) in time order (``seen``
    (m,) bool: the sheep the frame has; None: all). The estimator of the dogs (``HerdEstimator``),
    with a wide prior centred on ``gains`` and ``x_G`` and no forgetting."""
    st = replace(FIT_SETTINGS, pose_noise=pose_noise)
    est = HerdEstimator(gains, x_G, sheep_max_speed, st)
    est.kept = []
    count = 0
    for t, x_S, x_D, seen in frames:
        est.observe(t, x_S, x_D, seen)
        count += 1
    if est.updates == 0:
        raise ValueError(f"{count} frames span less than one window ({st.window:g} s): nothing to fit")
    value, std = est.readable()
    # the measurements' residuals at the fit against the noise they were given: where the herd is
    # not eq. (1) at the frames (lag, a stiff close encounter, another model), they are larger,
    # and the intervals are widened by their rms (the reduced chi-square's root)
    chi2 = sum((z - float(np.dot(h, est.theta - before))) ** 2 / var for h, z, var, before in est.kept)
    dof = max(len(est.kept) - 6, 1)
    spread = max(1.0, math.sqrt(chi2 / dof))
    std = std * spread
    _, std0 = readable(est.theta0, est.P0)
    with np.errstate(invalid="ignore", divide="ignore"):
        info = np.clip(1.0 - (std / std0) ** 2, 0.0, 1.0)
    # the gains' common scale (the direction of c theta): told only by the windows whose
    # displacement was measured whole; a heading's gradient is normal to theta (the estimator's)
    d = est.theta / np.linalg.norm(est.theta)
    prior_d = float(d @ est.P0 @ d)
    told = float(d @ est.speed_information @ d) / spread**2
    scale_info = float(np.clip(1.0 - 1.0 / (1.0 + prior_d * told), 0.0, 1.0))
    th = est.theta  # THETA: k_S is theta[0], k_G theta[2], k_D theta[5]
    ratios = []
    for a in (0, 5):
        g = np.zeros(6)
        g[a], g[2] = 1.0 / th[2], -th[a] / th[2] ** 2  # the gradient of theta[a] / theta[2]
        ratios.append((float(th[a] / th[2]), float(spread * math.sqrt(max(g @ est.P @ g, 0.0)))))
    return HerdFit(
        value, std, np.nan_to_num(info), est.updates, est.left_out, count, spread, scale_info, (ratios[0], ratios[1])
    )
