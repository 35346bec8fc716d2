"""Dogs that learn the herd (scenario key ``estimation``, herding_core/learn.py): eq. (1)'s parameters
fitted online from the frames, and the controllers acting on the estimate."""

from dataclasses import replace

import numpy as np
import pytest

from conftest import capped_frames
from herding_core.barrier import Zones
from herding_core.dynamics import Boids, SheepGains, boids_regressor, boids_theta, sheep_dynamics
from herding_core.engine import simulate
from herding_core.herding import HerdingController
from herding_core.learn import CAP_MODELS, EstimationSettings, HerdEstimator, fit_herd, readable
from herding_core.scenario import ScenarioError, parse_scenario
from herding_core.starts import Ranges, random_scenario
from herding_core.world import World

PRIOR = SheepGains()  # k_S 0.5, k_G 1, k_D 0.1, R_S 0.4: the scenarios' gains
GOAL = np.array([-1.5, 0.0])
RANGES = Ranges(n_dogs=3, n_sheep=3, max_speed=0.8, sheep_max_speed=0.2, mode="robust")
MISMATCH = (("k_S", 2.0), ("k_G", 2.0), ("k_D", 0.3))


def test_regressor_is_eq1_linear_in_theta():
    rng = np.random.default_rng(4)
    for _ in range(5):
        x_S, x_D = rng.normal(size=(4, 2)) * 2, rng.normal(size=(3, 2)) * 3
        g = SheepGains(*rng.uniform(0.05, 2.0, 4))
        x_G = rng.normal(size=2)
        f = boids_regressor(x_S, x_D) @ boids_theta(g, x_G)
        np.testing.assert_allclose(f, sheep_dynamics(x_S, x_D, x_G, g), rtol=1e-12, atol=1e-12)


def _frames(true: SheepGains, noise: float, seconds: float, dogs_far: bool = False, seed: int = 0):
    """A herd of eq. (1) with gains ``true`` (uncapped), three dogs circling it (or parked 50 m off),
    frames at 20 Hz with Gaussian pose noise: what a dog's estimator is fed."""
    rng = np.random.default_rng(seed)
    x_S = rng.uniform(-0.8, 0.8, (3, 2)) + np.array([3.0, 0.0])
    x_D = np.array([[3.5, 0.8], [3.5, -0.8], [3.8, 0.0]]) + (50.0 if dogs_far else 0.0)
    world = World(x_S, x_D, np.zeros(3), Boids(true, GOAL), Zones.of([[0.0, 0.0]], [0.6]))
    dt = 0.05
    for k in range(round(seconds / dt) + 1):
        st = world.state
        yield k * dt, st.x_S + rng.normal(scale=noise, size=(3, 2)), st.x_D + rng.normal(scale=noise, size=(3, 2))
        rel = st.x_D - st.x_S.mean(axis=0)
        d = np.hypot(*rel.T)[:, None]
        u = 0.6 * np.c_[-rel[:, 1], rel[:, 0]] / d - (d - 0.7) * rel / d  # circle the herd at 0.7 m
        world.advance(dt, np.zeros((3, 2)) if dogs_far else u)


def _fit(
    true: SheepGains, noise: float = 0.001, seconds: float = 6.0, dogs_far: bool = False, seed: int = 0, **settings
):
    est = HerdEstimator(PRIOR, GOAL, None, EstimationSettings(pose_noise=max(noise, 1e-4), **settings))
    for t, x_S, x_D in _frames(true, noise, seconds, dogs_far, seed):
        est.observe(t, x_S, x_D)
    return est


def test_estimator_recovers_known_gains_from_frames():
    true = SheepGains(k_S=0.8, k_G=0.3, k_D=0.2)  # 60 %, 70 % and 100 % off the prior
    est = _fit(true, forget=100.0)
    value, std = est.readable()
    truth = np.array([true.k_S, true.R_S, true.k_G, GOAL[0], GOAL[1], true.k_D])
    err = np.abs(value - truth)
    assert np.all(err[[0, 2, 5]] / truth[[0, 2, 5]] < 0.1), value  # k_S, k_G, k_D within 10 %
    assert np.all(err < 3.0 * std + 1e-3), (value, std)  # and the variance says how far it may be
    assert est.updates == 24 and est.left_out == 0


def test_the_defaults_learn_the_gains_within_5_percent_in_3_s():
    """Issue 35's goal where the frames can tell it (sheep under their cap): 1 mm noise, 3 s, the
    estimator's defaults. Forgetting at 10 s put back a 22 % std every window and missed it (the
    std at 3 s 25-28 %: docs/PAPER.md, "The parameters")."""
    true = SheepGains(k_S=1.0, k_G=2.0, k_D=0.03)  # the realism rows' herd: k_S x 2, k_G x 2, k_D x 0.3
    for seed in range(5):
        value, std = _fit(true, seconds=3.0, seed=seed).readable()
        for k, want in ((0, true.k_S), (2, true.k_G)):
            assert abs(value[k] / want - 1.0) < 0.05 and std[k] / want < 0.1, (seed, value, std)
    value, std = _fit(true, seconds=3.0, forget=10.0).readable()
    assert std[0] / true.k_S > 0.2 and std[2] / true.k_G > 0.2  # what the old default could claim


def test_k_D_is_not_moved_without_a_dog_near():
    """No dog within 50 m: k_D's column is ~ 0, so its estimate stays at the prior's and so does
    its variance, while the other gains are learnt."""
    est = _fit(SheepGains(k_S=0.8, k_G=0.3, k_D=0.03), dogs_far=True)
    info = est.information()
    assert info[5] < 1e-3 and abs(est.theta[5] - PRIOR.k_D) < 1e-4  # not identifiable: left alone
    assert info[0] > 0.3 and info[2] > 0.3  # k_S and k_G are learnt
    assert abs(est.theta[0] - 0.8) < 0.8 * abs(PRIOR.k_S - 0.8) and abs(est.theta[2] - 0.3) < 0.8 * abs(PRIOR.k_G - 0.3)


def test_a_right_prior_stays_right():
    est = _fit(PRIOR, noise=0.002)
    value, _ = est.readable()
    np.testing.assert_allclose(value[[0, 2, 5]], [PRIOR.k_S, PRIOR.k_G, PRIOR.k_D], rtol=0.1)


def test_at_the_speed_cap_a_window_is_a_heading_and_says_nothing_of_scale():
    """At the cap only f's direction is seen: the estimate moves, but never along theta itself
    (a heading is the same for c theta), so a herd with every gain doubled looks like the prior."""
    est = HerdEstimator(PRIOR, GOAL, 0.2, EstimationSettings())
    true = SheepGains(k_S=2 * PRIOR.k_S, k_G=2 * PRIOR.k_G, k_D=2 * PRIOR.k_D)  # same headings as the prior
    for t, x_S, x_D in capped_frames(true, GOAL):
        est.observe(t, x_S, x_D)
    assert est.updates == 12 and est.left_out == 0
    np.testing.assert_allclose(est.theta, est.theta0, rtol=1e-3, atol=1e-5)  # not 2 theta_0: the headings agree


def test_the_saturated_fit_is_the_linear_one_below_the_cap():
    """``cap_model: saturated`` fits every window with the capped eq. (1): where no sheep comes near
    the cap it is the linear fit itself (a cap of 10 m/s here)."""
    true = SheepGains(k_S=0.8, k_G=0.3, k_D=0.2)
    ests = {m: HerdEstimator(PRIOR, GOAL, 10.0, EstimationSettings(pose_noise=1e-3, cap_model=m)) for m in CAP_MODELS}
    for t, x_S, x_D in _frames(true, 0.001, 3.0):
        for est in ests.values():
            est.observe(t, x_S, x_D)
    a, b = ests["heading"], ests["saturated"]
    assert a.updates == b.updates == 12 and a.left_out == b.left_out == 0
    # the same to 1e-5 (P to 1e-4): the trapezoid's own error (each window's variance) is taken at the estimate
    # after the window's drift to the prior by the saturated fit, before it by the heading fit
    np.testing.assert_allclose(b.theta, a.theta, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(b.P, a.P, rtol=1e-4, atol=1e-8)
    assert np.abs(b.theta - a.theta0).max() > 0.05  # and it did learn


def test_the_saturated_fit_at_the_cap_says_nothing_of_scale_either():
    """Capped sheep, every gain doubled: the capped model's Jacobian has nothing along theta, so the
    saturated fit keeps the prior's scale as the heading fit does, and explains the windows as well."""
    true = SheepGains(k_S=2 * PRIOR.k_S, k_G=2 * PRIOR.k_G, k_D=2 * PRIOR.k_D)
    est = HerdEstimator(PRIOR, GOAL, 0.2, EstimationSettings(cap_model="saturated"))
    for t, x_S, x_D in capped_frames(true, GOAL):
        est.observe(t, x_S, x_D)
    assert est.updates == 12 and est.left_out == 0
    np.testing.assert_allclose(est.theta, est.theta0, rtol=1e-3, atol=1e-5)


def test_a_fit_of_capped_sheep_tells_the_ratios_and_says_the_scale_is_not_told():
    """Sheep at their cap the whole recording, k_S / k_G twice the scenario's and every gain three
    times its scale: the fit names the scale not identifiable (k_S, k_G, k_D not alone) and gives
    k_S / k_G with an interval that holds the truth; a recording of uncapped sheep tells the scale."""
    true = SheepGains(k_S=6 * PRIOR.k_S, k_G=3 * PRIOR.k_G, k_D=3 * PRIOR.k_D)
    frames = [(t, x_S, x_D, None) for t, x_S, x_D in capped_frames(true, GOAL)]
    fit = fit_herd(frames, PRIOR, GOAL, 0.2, pose_noise=0.001)
    assert not fit.scale_identified and fit.scale_information < 0.5
    identified = dict(zip(("k_S", "R_S", "k_G", "x_G", "y_G", "k_D"), fit.identified, strict=True))
    assert not identified["k_S"] and not identified["k_G"] and not identified["k_D"]
    (r_S, s_S), _ = fit.ratios
    assert abs(r_S - true.k_S / true.k_G) < 1.96 * s_S  # 3 s of headings tell it loosely: inside its interval
    uncapped = fit_herd(((t, x_S, x_D, None) for t, x_S, x_D in _frames(true, 0.001, 3.0)), PRIOR, GOAL, None, 0.001)
    assert uncapped.scale_identified and uncapped.identified[[0, 2]].all()


def test_readable_is_the_gains_and_goal():
    theta = boids_theta(SheepGains(0.7, 1.3, 0.2, 0.35), np.array([1.0, -2.0]))
    value, std = readable(theta, np.zeros((6, 6)))
    np.testing.assert_allclose(value, [0.7, 0.35, 1.3, 1.0, -2.0, 0.2])
    assert np.all(std == 0)


def _start(seed: int, learn: bool, **world) -> dict:
    data = random_scenario(RANGES, "one_to_one", seed)
    data["world"] = {"gains": {k: getattr(PRIOR, k) * f for k, f in MISMATCH}, **world}
    if learn:
        data["estimation"] = {"herd": "online"}
    return data


@pytest.mark.slow
def test_a_start_lost_with_fixed_gains_is_held_when_the_dogs_learn():
    """Seed 1001 (held out), the issue's fourth row's herd: the fixed-gains controller lets a sheep
    in; the same controller learning the herd from the frames holds it."""
    fixed = simulate(parse_scenario(_start(1001, learn=False)))
    learnt = simulate(parse_scenario(_start(1001, learn=True)))
    assert fixed.min_clearance < -0.2
    assert learnt.min_clearance > 0.05


def test_learning_is_off_by_default_and_the_model_follows_the_estimate():
    s = parse_scenario(_start(1001, learn=False))
    assert not s.estimation.online and HerdingController(s).learner is None
    s = parse_scenario(_start(1001, learn=True))
    ctrl = HerdingController(s)
    before = ctrl.model
    changed = [ctrl.observe(k * 0.05, s.x_S0 + 0.01 * k, s.x_D0) for k in range(6)]
    assert changed == [False] * 5 + [True] and ctrl.model is not before  # a window of 0.25 s ended


def test_the_predictive_guard_keeps_the_prior_until_the_frames_reject_it():
    """guard_model learnt, guard_prior c: the guard's rollouts take, parameter by parameter, the value
    nearest the prior within c std of the estimate: the prior itself while it lies within, the
    estimate moved c std towards it beyond; the rows keep the estimate itself. With c = 0 both are
    the estimate. By default (guard_model prior) the rollouts keep the prior whatever is learnt."""
    est = _fit(SheepGains(k_S=0.8, k_G=0.3, k_D=0.2), forget=100.0, guard_model="learnt", guard_prior=2.0)
    d, sd = est.theta - est.theta0, np.sqrt(np.diag(est.P))
    g = est.guarded()
    for q in range(6):
        if abs(d[q]) <= 2.0 * sd[q]:
            assert g[q] == est.theta0[q]
        else:
            assert g[q] == pytest.approx(est.theta[q] - np.sign(d[q]) * 2.0 * sd[q])
    assert (np.abs(d) <= 2.0 * sd).any() and (np.abs(d) > 2.0 * sd).any()  # one of each here
    assert est.model().gains == est.model_at(est.theta).gains
    assert est.guard_model().gains == est.model_at(g).gains
    off = _fit(SheepGains(k_S=0.8, k_G=0.3, k_D=0.2), forget=100.0, guard_model="learnt", guard_prior=0.0)
    np.testing.assert_array_equal(off.guarded(), off.theta)
    # the default, measured best on R2 (docs/PAPER.md): the rollouts keep the prior, the rows learn
    est = _fit(SheepGains(k_S=0.8, k_G=0.3, k_D=0.2), forget=100.0)
    assert EstimationSettings().guard_model == "prior" and np.all(np.abs(est.theta - est.theta0) > 0)
    np.testing.assert_array_equal(est.guarded(), est.theta0)
    assert est.guard_model().gains == est.model_at(est.theta0).gains


def test_the_predictive_guard_of_a_learning_controller_rolls_out_the_guard_model():
    data = random_scenario(replace(RANGES, robust=(("predict", True),)), "one_to_one", 1001)
    data["estimation"] = {"herd": "online"}
    s = parse_scenario(data)
    ctrl = HerdingController(s)
    for k in range(6):
        ctrl.observe(k * 0.05, s.x_S0 + 0.01 * k, s.x_D0)
    assert ctrl.model is ctrl.learner.model() and ctrl.predictor.model is ctrl.learner.guard_model()


def test_estimation_keys_are_checked_by_name():
    for est, key in [
        ({"herd": "psychic"}, "estimation.herd"),
        ({"colour": 1}, "estimation.colour"),
        ({"window": 0}, "estimation.window"),
        ({"window": 99.0}, "estimation.window"),
        ({"prior": -1}, "estimation.prior"),
        ({"tighten": -1}, "estimation.tighten"),
        ({"floor": 2.0}, "estimation.floor"),
        ({"guard_prior": -1}, "estimation.guard_prior"),
        ({"cap_model": "clairvoyant"}, "estimation.cap_model"),
        ({"guard_model": "oracle"}, "estimation.guard_model"),
    ]:
        data = random_scenario(RANGES, "one_to_one", 0)
        data["estimation"] = est
        with pytest.raises(ScenarioError, match=rf"key '{key}'"):
            parse_scenario(data, "bad.yaml")
