"""The near-identity map and the Khepera IV wheel speeds."""

import numpy as np

from herding_core.unicycle import Khepera, saturate, si_to_unicycle, unicycle_to_wheels, wheel_units


def test_lookahead_point_moves_with_the_commanded_velocity():
    """d/dt (x + d [cos th, sin th]) = u exactly when (v, omega) come from the map."""
    rng = np.random.default_rng(0)
    d = 0.05
    for _ in range(50):
        th = rng.uniform(-np.pi, np.pi)
        u = rng.normal(size=2)
        v, w = si_to_unicycle(u, np.array(th), d)
        p_dot = v * np.array([np.cos(th), np.sin(th)]) + d * w * np.array([-np.sin(th), np.cos(th)])
        np.testing.assert_allclose(p_dot, u, atol=1e-12)


def test_a_left_turn_runs_the_right_wheel_faster():
    """REP-103: omega > 0 is counter-clockwise (a left turn) seen from above."""
    left, right, v, w, sat = unicycle_to_wheels(np.array(0.1), np.array(1.0))
    assert right > left and not sat
    assert v == 0.1 and np.isclose(w, 1.0)
    # heading north, asked to go west: turn left
    _, w = si_to_unicycle(np.array([-0.2, 0.0]), np.array(np.pi / 2), 0.05)
    assert w > 0


def test_wheel_saturation_keeps_the_curvature():
    robot = Khepera(max_wheel_speed=0.4)
    v, w = np.array(1.0), np.array(6.0)
    left, right, v_s, w_s, sat = unicycle_to_wheels(v, w, robot)
    assert sat and max(abs(left), abs(right)) == 0.4
    assert np.isclose(w_s / v_s, w / v)


def test_speed_units_are_khepera_units():
    assert wheel_units(np.array(0.6781e-3 * 100)) == 100
    assert wheel_units(np.array(-0.4)) == round(-0.4 / 0.6781e-3)


def test_saturate_keeps_direction_and_leaves_slow_commands_alone():
    u = np.array([[3.0, 4.0], [0.1, 0.0]])
    s, over = saturate(u, 0.5)
    np.testing.assert_allclose(s[0], [0.3, 0.4])
    np.testing.assert_allclose(s[1], [0.1, 0.0])
    assert over.tolist() == [True, False]
