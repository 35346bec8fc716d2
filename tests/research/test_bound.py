"""The winnability bound (herd winnable): a start it calls lost is lost to every policy within
the speed limits, and it tells lost starts from the rest."""

import pytest

from herding_core.engine import simulate
from herding_core.scenario import parse_scenario
from herding_core.starts import Ranges, random_scenario
from herding_research.winnable import dog_free_depths, race_bound


def ranges(predict, **kw) -> Ranges:
    base = dict(n_dogs=3, n_sheep=3, max_speed=0.8, sheep_max_speed=0.4, mode="robust")
    return Ranges(**{**base, **kw}, robust=(("predict", predict),))


def bound_case(sheep, dogs, **kw):
    data = random_scenario(ranges(False, n_dogs=len(dogs), n_sheep=len(sheep)), "one_to_one", 0)
    data["sheep"] = [{"name": f"sheep_{i}", "position": list(p)} for i, p in enumerate(sheep)]
    data["dogs"] = [{"name": f"dog_{i}", "position": list(p)} for i, p in enumerate(dogs)]
    data.update(kw)
    return parse_scenario(data)


def test_the_bound_calls_a_sheep_at_the_edge_walking_in_with_every_dog_far_lost():
    # zone of radius 0.6 at the origin, goal (-1.5, 0) beyond it: the sheep walks straight in
    s = bound_case([(0.75, 0.0)], [(0.5, 6.0)], barrier={"r": 0.05})
    v = race_bound(s)
    assert v.lost and v.sheep == 0 and v.t_in < v.t_dog
    assert "lost" in v.describe([b.name for b in s.sheep])


def test_the_bound_calls_a_start_with_a_dog_between_the_sheep_and_the_zone_winnable():
    s = bound_case([(0.95, 0.0)], [(0.82, 0.0)], barrier={"r": 0.05})
    v = race_bound(s)
    assert not v.lost and v.t_dog == 0.0


def test_the_bound_calls_a_start_whose_sheep_never_walk_in_winnable():
    s = bound_case([(1.5, 1.5)], [(3.0, 3.0)], goal=[3.0, 0.0])
    v = race_bound(s)
    assert not v.lost and v.sheep == -1


def test_a_sheep_walking_through_the_zone_centre_goes_its_radius_deep_and_one_walking_past_not_at_all():
    # goal (-1.5, 0) beyond the zone of radius 0.6 at the origin: on the axis, the sheep crosses the centre
    through = dog_free_depths(bound_case([(1.5, 0.0)], [(0.0, 2.5)]))
    assert through == pytest.approx([0.6], abs=1e-9)
    past = dog_free_depths(bound_case([(1.5, 1.5)], [(3.0, 3.0)], goal=[3.0, 0.0]))
    assert past.tolist() == [0.0]


def test_every_start_the_bound_calls_lost_is_breached_in_robust_and_predictive_mode():
    """The bound is one-sided: a start it calls lost is lost to every controller. Dogs slower than
    the sheep (0.3 against 0.4 m/s) lose some starts for sure."""
    lost = 0
    for seed in range(8):
        verdict = race_bound(parse_scenario(random_scenario(ranges(False, max_speed=0.3), "one_to_one", seed)))
        if not verdict.lost:
            continue
        lost += 1
        for predict in (False, True):  # run until a second after the bound has the sheep in
            data = random_scenario(ranges(predict, max_speed=0.3, duration=verdict.t_in + 1.0), "one_to_one", seed)
            assert simulate(parse_scenario(data)).summary()["breached"] is True, (seed, predict)
    assert lost >= 3
