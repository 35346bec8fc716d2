"""A world that is not the model (scenario key ``world``): the herd the simulator moves may have
other gains, another goal, another top speed, and sheep that lag their eq. (1) velocity, while the
controllers keep the scenario's model. Only the simulator reads it."""

import numpy as np
import pytest

from conftest import SCENARIOS
from herding_core.engine import simulate
from herding_core.scenario import ScenarioError, load_scenario, parse_gain_scale, parse_scenario, world_overlay
from herding_core.starts import Ranges, random_scenario
from herding_core.world import World

RANGES = Ranges(n_dogs=3, n_sheep=3, max_speed=0.8, sheep_max_speed=0.2, mode="robust")
MISMATCH = {"k_S": 2.0, "k_G": 2.0, "k_D": 0.3}  # the fourth row: 78 of 100 breached with fixed gains


def _start(start: int, **world) -> dict:
    data = random_scenario(RANGES, "one_to_one", start)
    if world:
        data["world"] = world
    return data


def test_world_keys_are_read_and_bad_ones_refused_by_name():
    s = parse_scenario(_start(0, gains={"k_D": 0.03}, goal=[-1.0, 0.5], sheep_max_speed=0.3, sheep_lag=0.2))
    assert s.world.gains.k_D == 0.03 and s.world.gains.k_S == s.gains.k_S  # the rest: the model's
    assert s.world.goal == (-1.0, 0.5) and s.world.sheep_max_speed == 0.3 and s.world.sheep_lag == 0.2
    assert not s.world.is_model and parse_scenario(_start(0)).world.is_model
    for world, key in [
        ({"colour": 1}, "world.colour"),
        ({"gains": {"k_Q": 1.0}}, "world.gains.k_Q"),
        ({"gains": {"k_D": 0.0}}, "world.gains.k_D"),
        ({"sheep_lag": -0.1}, "world.sheep_lag"),
        ({"sheep_lag": 99.0}, "world.sheep_lag"),
        ({"sheep_max_speed": 0}, "world.sheep_max_speed"),
        ({"goal": [1.0]}, "world.goal"),
    ]:
        with pytest.raises(ScenarioError, match=rf"key '{key}'"):
            parse_scenario(_start(0, **world), "bad.yaml")


def test_a_world_scale_multiplies_the_models_gains_and_names_what_it_refuses():
    s = parse_scenario(_start(0)).with_world_scale(parse_gain_scale("k_S=2, k_G=2,k_D=0.3"))
    assert (s.world.gains.k_S, s.world.gains.k_G, s.world.gains.k_D) == pytest.approx((1.0, 2.0, 0.03))
    assert s.gains == parse_scenario(_start(0)).gains  # the controllers' model is untouched
    assert world_overlay(s) == {"gains": {"k_S": 1.0, "k_G": 2.0, "k_D": 0.1 * 0.3, "R_S": s.gains.R_S}}
    with pytest.raises(ScenarioError, match="not GAIN=FACTOR"):
        parse_gain_scale("k_S:2")
    with pytest.raises(ScenarioError, match="unknown gain 'k_X'"):
        s.with_world_scale({"k_X": 2.0})
    with pytest.raises(ScenarioError, match="k_D must be scaled by a number > 0"):
        s.with_world_scale({"k_D": 0.0})


def test_the_model_as_world_is_the_run_without_one_bit_for_bit():
    s = load_scenario(SCENARIOS / "arena_robust_one_to_one_5v5_goal_in_zone.yaml").with_(duration=3.0)
    a, b = simulate(s), simulate(s.with_world_scale({"k_S": 1.0}))
    assert np.array_equal(np.array(a.x_S), np.array(b.x_S)) and np.array_equal(np.array(a.x_D), np.array(b.x_D))
    assert np.array_equal(np.array(a.yaw), np.array(b.yaw))


def test_a_herd_unlike_the_model_breaches_a_start_the_same_controller_holds_when_it_knows_the_herd():
    """The issue's measurement, on one start: the robust mode with the scenario's gains against a
    herd with k_S x 2, k_G x 2, k_D x 0.3 breaches; given the world's gains as its model, it holds."""
    fixed = parse_scenario(_start(0)).with_world_scale(MISMATCH)
    oracle = fixed.with_(gains=fixed.world.gains)  # the controllers' model is the world's herd
    assert simulate(fixed).summary()["breached"] is True
    assert simulate(oracle).summary()["breached"] is False


def test_lagging_sheep_start_at_rest_and_follow_their_eq_1_velocity():
    s = parse_scenario(_start(1))
    far = s.x_D0 + 40.0
    lagged = World(s.x_S0, far, np.zeros(3), s.make_sheep_model(), s.zones, sheep_lag=0.2)
    plain = World(s.x_S0, far, np.zeros(3), s.make_sheep_model(), s.zones)
    assert np.all(lagged.state.v_S == 0.0)
    lagged.advance(0.05, np.zeros((3, 2)))
    plain.advance(0.05, np.zeros((3, 2)))
    moved_lagged = np.linalg.norm(lagged.state.x_S - s.x_S0, axis=1)
    moved_plain = np.linalg.norm(plain.state.x_S - s.x_S0, axis=1)
    assert np.all(moved_lagged < 0.5 * moved_plain)  # a robot gets going, it does not jump to speed
    for _ in range(40):  # 2 s: ten lag constants
        lagged.advance(0.05, np.zeros((3, 2)))
    f = s.make_sheep_model().velocity(lagged.state.x_S, far)
    np.testing.assert_allclose(lagged.state.v_S, f, atol=5e-3)  # v = f - lag df/dt: close behind f
    yaw = lagged.yaws()[:3]
    np.testing.assert_allclose(yaw, np.arctan2(lagged.state.v_S[:, 1], lagged.state.v_S[:, 0]))


def test_the_mocaps_noise_is_drawn_from_the_seed_and_the_frames_stamp():
    from herding_core.world import mocap_noise

    a, b = mocap_noise(3, 50_000_000, 6, 0.002, 0.01), mocap_noise(3, 50_000_000, 6, 0.002, 0.01)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])  # any engine, the same frame: the same noise
    assert not np.array_equal(a[0], mocap_noise(3, 100_000_000, 6, 0.002, 0.01)[0])
    assert not np.array_equal(a[0], mocap_noise(4, 50_000_000, 6, 0.002, 0.01)[0])
    many = np.concatenate([mocap_noise(0, k, 6, 0.002, 0.01)[0].ravel() for k in range(2000)])
    assert abs(many.std() - 0.002) < 1e-4 and abs(many.mean()) < 1e-4


def test_with_pose_noise_the_dogs_act_on_the_noisy_poses_and_the_truth_is_recorded_apart():
    data = _start(2, pose_noise={"position": 0.005, "yaw": 0.01}, seed=7)
    noisy, exact = simulate(parse_scenario(data)), simulate(parse_scenario(_start(2)))
    seen, truth = np.array(noisy.x_seen), np.concatenate([np.array(noisy.x_S), np.array(noisy.x_D)], axis=1)
    err = (seen - truth).ravel()
    assert seen.shape == truth.shape and 0.004 < err.std() < 0.006  # what the mocap published
    assert not np.array_equal(np.array(noisy.u_cmd), np.array(exact.u_cmd))  # the dogs saw it
    assert exact.x_seen == []  # a world without noise records no second copy
    for world, key in [
        ({"pose_noise": {"position": -0.001}}, "world.pose_noise.position"),
        ({"pose_noise": {"colour": 1}}, "world.pose_noise.colour"),
        ({"seed": 1.5}, "world.seed"),
    ]:
        with pytest.raises(ScenarioError, match=rf"key '{key}'"):
            parse_scenario(_start(0, **world), "bad.yaml")


def test_a_world_scale_range_draws_each_starts_herd_from_its_seed_alone():
    from herding_core.starts import draw_world_scale

    ranged = Ranges(**{**RANGES.__dict__, "world_scale_range": (1 / 3, 3.0)})
    a, b, c = (random_scenario(ranged, "one_to_one", k) for k in (5, 5, 6))
    assert a == b and a["world"] != c["world"]  # the same seed, the same herd; another seed, another
    assert a["sheep"] == random_scenario(RANGES, "one_to_one", 5)["sheep"]  # the start itself is unchanged
    factors = [draw_world_scale(1 / 3, 3.0, k) for k in range(300)]
    for gain in ("k_S", "k_G", "k_D"):
        f = np.log([x[gain] for x in factors])
        assert np.all(np.abs(f) <= np.log(3.0) + 1e-12) and abs(f.mean()) < 0.15  # log-uniform in [1/3, 3]
    s = parse_scenario(a)
    assert s.world.gains.k_D == pytest.approx(s.gains.k_D * draw_world_scale(1 / 3, 3.0, 5)["k_D"])
    with pytest.raises(ScenarioError, match="0 < LO <= HI"):
        draw_world_scale(3.0, 1.0, 0)


def test_latency_a_frame_carries_the_poses_of_its_capture_time():
    """world.latency: the frame stamped t holds the bodies where they were at t - L. A dog at a
    constant 0.3 m/s shows it exactly (capture times inside a period, and a period back)."""
    from herding_core.barrier import Zones
    from herding_core.dynamics import Boids, SheepGains
    from herding_core.world import Latency

    u = np.array([[0.3, 0.0]])
    for mean, jitter in [(0.02, 0.0), (0.05, 0.0), (0.08, 0.01)]:
        latency = Latency(mean, jitter, seed=3)
        w = World([[3.0, 3.0]], [[0.0, 0.0]], [0.0], Boids(SheepGains(), np.zeros(2)), Zones.of([[9, 9]], [0.5]),
                  latency=latency, frame_period=0.05)  # fmt: skip
        for k in range(40):
            t = k * 0.05
            age = latency.age(round(t * 1e9))
            expected = max(t - age, 0.0) * 0.3
            np.testing.assert_allclose(w.seen(t).x_D, [[expected, 0.0]], atol=1e-9)
            w.advance(0.05, u)
        np.testing.assert_allclose(w.state.x_D, [[40 * 0.05 * 0.3, 0.0]], atol=1e-9)  # the world itself: now


def test_latency_keys_are_checked_and_the_run_differs():
    for latency, key in [({"mean": -0.1}, "world.latency.mean"), ({"jitter": -1}, "world.latency.jitter"),
                         ({"mean": 20.0}, "world.latency"), ({"colour": 1}, "world.latency.colour")]:  # fmt: skip
        with pytest.raises(ScenarioError, match=rf"key '{key}'"):
            parse_scenario(_start(0, latency=latency), "bad.yaml")
    s = parse_scenario(_start(0, latency={"mean": 0.05, "jitter": 0.01}, seed=4))
    assert s.world.latency == (0.05, 0.01) and world_overlay(s)["latency"] == {"mean": 0.05, "jitter": 0.01}
    late, now = simulate(s), simulate(parse_scenario(_start(0)))
    assert late.x_seen and not np.allclose(late.x_seen[20][:3], late.x_S[20])  # the dogs saw older poses
    np.testing.assert_allclose(late.x_seen[0][:3], now.x_S[0])  # frame 0: the start
    assert late.t == now.t and late.x_S[-1].tolist() != now.x_S[-1].tolist()


def test_a_herd_whose_gains_change_mid_run():
    """world.change: at t the world's herd's gains are multiplied by the factors. The run is the
    same as without it up to t, and another after."""
    s = parse_scenario(_start(0, gains={"k_D": 0.05}, change={"t": 1.0, "scale": {"k_D": 0.5}}))
    assert s.world.change == (1.0, (("k_D", 0.5),)) and s.world_sheep_model(changed=True).gains.k_D == 0.025
    assert world_overlay(s)["change"] == {"t": 1.0, "scale": {"k_D": 0.5}}
    changed, steady = simulate(s), simulate(parse_scenario(_start(0, gains={"k_D": 0.05})))
    k = changed.t.index(1.0)
    assert all(np.array_equal(a, b) for a, b in zip(changed.x_S[: k + 1], steady.x_S[: k + 1], strict=True))
    assert not np.allclose(changed.x_S[k + 10], steady.x_S[k + 10])
    for change, key in [({"t": 99.0, "scale": {"k_D": 0.5}}, "world.change.t"), ({"t": 1.0}, "world.change.scale"),
                        ({"t": 1.0, "scale": {"k_Q": 2}}, "world.change.scale.k_Q"),
                        ({"t": 1.0, "scale": {"k_D": 0}}, "world.change.scale.k_D")]:  # fmt: skip
        with pytest.raises(ScenarioError, match=rf"key '{key}'"):
            parse_scenario(_start(0, change=change), "bad.yaml")


def test_a_herd_whose_goal_moves_every_period():
    """world.goal_moves: every `every` s the herd's goal moves to the next point, in turn and round
    again (a long run whose herd keeps working). The run is the one without it up to the first
    move; with a gains change too, both hold from their times."""
    moves = {"every": 1.0, "to": [[2.0, 2.0], [-2.0, 1.0]]}
    s = parse_scenario(_start(0, goal_moves=moves, change={"t": 1.5, "scale": {"k_D": 0.5}}))
    assert s.world.goal_moves == (1.0, ((2.0, 2.0), (-2.0, 1.0))) and world_overlay(s)["goal_moves"] == moves
    changes = s.world_models()
    assert [t for t, _ in changes] == [1.0, 1.5] + [float(j) for j in range(2, int(np.ceil(s.duration)))]
    assert [tuple(m.x_G) for t, m in changes[:4]] == [(2.0, 2.0), (2.0, 2.0), (-2.0, 1.0), (2.0, 2.0)]
    assert changes[0][1].gains.k_D == s.gains.k_D and changes[1][1].gains.k_D == 0.5 * s.gains.k_D
    moved, steady = simulate(s), simulate(parse_scenario(_start(0)))
    k = moved.t.index(1.0)
    assert all(np.array_equal(a, b) for a, b in zip(moved.x_S[: k + 1], steady.x_S[: k + 1], strict=True))
    assert not np.allclose(moved.x_S[k + 10], steady.x_S[k + 10])
    for bad, key in [({"every": 0, "to": [[0, 0]]}, "world.goal_moves.every"),
                     ({"every": 999, "to": [[0, 0]]}, "world.goal_moves.every"),
                     ({"every": 1.0}, "world.goal_moves.to"), ({"every": 1.0, "to": []}, "world.goal_moves.to"),
                     ({"every": 1.0, "to": [[0, "x"]]}, "world.goal_moves.to"),
                     ({"every": 1.0, "to": [[0, 0]], "colour": 1}, "world.goal_moves.colour")]:  # fmt: skip
        with pytest.raises(ScenarioError, match=rf"key '{key}'"):
            parse_scenario(_start(0, goal_moves=bad), "bad.yaml")


def test_dropout_the_mocap_loses_bodies_and_the_dogs_act_on_their_last_poses():
    """world.dropout: each body is missing from a frame with that probability (seeded; frame 0 is
    whole). The dogs act on a lost body's last pose (a sheep's predicted over its age), as a dog
    node does; the trajectory has no row for it."""
    from herding_core.world import mocap_dropout

    s = parse_scenario(_start(0, dropout=0.2, seed=7))
    run = simulate(s)
    lost = np.array([np.isnan(x[:, 0]) for x in run.x_seen])
    assert not lost[0].any() and 0.15 < lost[1:].mean() < 0.25 and not lost.all(axis=1).any()
    key = round(run.t[5] * 1e9)
    np.testing.assert_array_equal(~lost[5], mocap_dropout(7, key, lost.shape[1], 0.2))  # the same draw as sheep_sim
    assert run.x_S[-1].tolist() != simulate(parse_scenario(_start(0, seed=7))).x_S[-1].tolist()
    with pytest.raises(ScenarioError, match=r"key 'world.dropout'"):
        parse_scenario(_start(0, dropout=1.0), "bad.yaml")


def test_the_dogs_velocities_over_several_frames_average_the_mocaps_noise():
    """estimation.dog_velocity_frames: a backward difference over k frames divides the noise by k
    (Assumption 2's velocities from 2 mm of noise at 20 Hz: about 0.057 m/s rms over one frame)."""
    from herding_core.estimation import VelocityEstimator

    rng = np.random.default_rng(0)
    truth = np.array([[0.3, -0.1]])
    err = {}
    for k in (1, 3):
        est, e = VelocityEstimator(1, k), []
        for j in range(400):
            u = est.update(j * 0.05, truth * j * 0.05 + rng.normal(scale=0.002, size=(1, 2)))
            if j > k:
                e.append(u - truth)
        err[k] = float(np.sqrt(np.mean(np.square(e))))
    assert 0.05 < err[1] < 0.065 and err[3] < 0.4 * err[1]
    s = parse_scenario({**_start(0), "estimation": {"dog_velocity_frames": 3}})
    assert s.estimation.dog_velocity_frames == 3 and not s.estimation.online
    for bad in (0, 2.5):
        with pytest.raises(ScenarioError, match=r"key 'estimation.dog_velocity_frames'"):
            parse_scenario({**_start(0), "estimation": {"dog_velocity_frames": bad}}, "bad.yaml")
