"""The predictive guard (robust.predict) and the winnability bound: the barrier keeps the last word,
the prediction holds starts the robust mode loses, and the bound tells lost starts from the rest."""

import itertools

import numpy as np
import pytest

from herding_core.engine import simulate
from herding_core.herding import HerdingController, velocities
from herding_core.scenario import PredictSettings, ScenarioError, parse_scenario
from herding_core.starts import Ranges, random_scenario

# 3 dogs v 3 sheep, one_to_one, dogs 0.8 m/s, sheep 0.4 m/s: starts the robust mode breaches and
# the predictive mode holds for the whole 15 s (found in-process, herd sweep's seeds).
HELD_BY_PREDICTION = [7, 14]


def ranges(predict, **kw) -> Ranges:
    base = dict(n_dogs=3, n_sheep=3, max_speed=0.8, sheep_max_speed=0.4, mode="robust")
    return Ranges(**{**base, **kw}, robust=(("predict", predict),))


def test_predict_settings_are_read_and_bad_ones_refused():
    data = random_scenario(ranges(True), "one_to_one", 0)
    assert parse_scenario(data).robust.predict == PredictSettings()
    assert parse_scenario({**data, "robust": {}}).robust.predict is None
    tuned = parse_scenario({**data, "robust": {"predict": {"horizon": 2.0, "holds": [0.5]}}}).robust.predict
    assert tuned.horizon == 2.0 and tuned.holds == (0.5,)
    for bad, key in [
        ({"directions": 1}, "robust.predict.directions"),
        ({"holds": []}, "robust.predict.holds"),
        ({"step": 5.0}, "robust.predict.step"),
        ({"lookahead": 1.0}, "robust.predict.lookahead"),
        ("yes", "robust.predict"),
    ]:
        with pytest.raises(ScenarioError, match=key.replace(".", r"\.")):
            parse_scenario({**data, "robust": {"predict": bad}})


def feasible_2d(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether {u in R^2 : a u <= b} (bounded: the speed polygon is among the rows) is non-empty: a
    non-empty bounded polygon has a vertex, so some crossing of two rows' lines meets them all."""
    for r, s in itertools.combinations(range(len(b)), 2):
        M = np.array([a[r], a[s]])
        if abs(np.linalg.det(M)) < 1e-12:
            continue
        u = np.linalg.solve(M, [b[r], b[s]])
        if np.all(a @ u - b <= 1e-9 * np.maximum(1.0, np.abs(b))):
            return True
    return False


@pytest.mark.parametrize("controller", ["one_to_one", "centralized"])
def test_predictive_commands_keep_the_speed_limit_and_every_feasible_barrier_row(controller, monkeypatch):
    """Whatever the plan, the robust QP decides: no command over the top speed, and where a dog's
    hard problem (its rows within its speed polygon) is feasible, the command meets its rows."""
    from herding_core.qp import speed_polygon

    seen = []
    solve = HerdingController.command

    def command(self, problem, dogs=None):
        out = solve(self, problem, dogs)
        seen.append((self, problem, out))
        return out

    monkeypatch.setattr(HerdingController, "command", command)
    n, m = (3, 3) if controller == "one_to_one" else (2, 4)
    s = parse_scenario(random_scenario(ranges(True, n_dogs=n, n_sheep=m, duration=3.0), controller, 7))
    simulate(s)
    N, c = speed_polygon(0.8, s.robust.sides)
    checked = planned = 0
    for ctrl, p, cmds in seen:
        u = velocities(cmds, sent=True)
        assert np.all(np.hypot(u[:, 0], u[:, 1]) <= 0.8 + 1e-9)
        planned += int(p.predicted.sum())
        if controller == "one_to_one":
            for dog in range(n):
                rows = ctrl.controller.held_rows(p.rows, dog)
                if rows.size == 0:
                    continue
                A = np.vstack([p.rows.A[rows, dog], N])
                b = np.concatenate([p.rows.b_H(dog, p.u_est)[rows], c])
                if feasible_2d(A, b):
                    checked += 1
                    assert cmds[dog].slack <= 1e-6 and cmds[dog].barrier_met, dog
        elif cmds[0].slack <= 1e-6:  # the joint problem met its hard rows: every row holds as sent
            checked += 1
            assert cmds[0].barrier_met
    assert checked > 0 and planned > 0


@pytest.mark.slow
@pytest.mark.parametrize("seed", HELD_BY_PREDICTION)
def test_the_predictive_guard_holds_starts_the_robust_mode_breaches(seed):
    robust = simulate(parse_scenario(random_scenario(ranges(False), "one_to_one", seed))).summary()
    predictive = simulate(parse_scenario(random_scenario(ranges(True), "one_to_one", seed))).summary()
    assert robust["breached"] is True
    assert predictive["breached"] is False and predictive["min_zone_clearance"] > 0


def test_a_dog_plans_only_for_itself_and_agrees_with_the_plans_of_all():
    """approach 1 and 2's dogs compute their own plan (the others assumed on their guard nominals),
    the same as when every dog is planned at once: the graph equals the in-process run."""
    s = parse_scenario(random_scenario(ranges(True), "one_to_one", 7))
    ctrl = HerdingController(s)
    p_all = ctrl.problem(s.x_S0, s.x_D0, np.zeros((3, 2)))
    assert p_all.predicted.any()
    for k in range(3):
        p_k = ctrl.problem(s.x_S0, s.x_D0, np.zeros((3, 2)), [k])
        np.testing.assert_array_equal(p_k.u_nom[k], p_all.u_nom[k])


def test_the_rollouts_batch_the_same_eq_1_and_guard_law_the_controllers_use():
    """A batch of herds (the predictive guard's rollouts) gives what each herd gives alone."""
    from herding_core.robust import guard_law, guard_velocity

    s = parse_scenario(random_scenario(ranges(True), "one_to_one", 3))
    model, zones, st = s.make_sheep_model(), s.zones, s.robust_settings()
    rng = np.random.default_rng(0)
    x_S = s.x_S0 + rng.normal(0, 0.3, (4, 3, 2))
    x_D = s.x_D0 + rng.normal(0, 0.3, (4, 3, 2))
    f = model.velocity(x_S, x_D)
    targets = np.array([2, 0, 1])
    u = guard_law(x_S[:, targets], x_D, f[:, targets], zones, st)
    for b in range(4):
        np.testing.assert_allclose(f[b], model.velocity(x_S[b], x_D[b]), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            u[b], guard_velocity(x_S[b], x_D[b], f[b], zones, targets, st), rtol=1e-12, atol=1e-12
        )
