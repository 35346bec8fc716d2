"""The core's shape: ROS-free, one controller interface, one sheep-model interface."""

import subprocess
import sys
import time
from collections.abc import Sequence

import numpy as np
import pytest

from conftest import SCENARIOS, random_state
from herding_core.controllers import Controller, DogCommand, Problem, QPStatus
from herding_core.dynamics import SHEEP_MODELS, SheepGains
from herding_core.engine import simulate
from herding_core.herding import HerdingController, velocities
from herding_core.registry import CONTROLLERS, controller_class
from herding_core.scenario import load_scenario


def test_reading_a_scenario_does_not_load_the_solver():
    """Nor does checking its controller's name, which every node does at start-up (the simulator,
    the monitor and the bridges never solve a QP)."""
    code = (
        "import sys\nfrom herding_core.scenario import load_scenario\n"
        "from herding_core.registry import check_controller\n"
        f"check_controller(load_scenario({str(SCENARIOS / 'paper_2v2.yaml')!r}))\nprint('proxsuite' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.slow
def test_a_run_ends_in_the_same_bits_whatever_the_process_did_before_it():
    """The same scenario in four processes whose heaps were first laid out differently ends in
    the same bits: the QPs are solved by proxsuite's portable build (its AVX builds' answers
    depend on their buffers' alignment; this run then differed by 7e-13 m). The graph's dog
    processes and the in-process engine rely on it to agree frame for frame."""
    code = (
        "import sys, hashlib, numpy as np\n"
        "from herding_core.scenario import load_scenario\n"
        "from herding_core.engine import simulate\n"
        "k = int(sys.argv[1])\n"
        "keep = [np.empty(int(n)) for n in np.random.default_rng(k).integers(1, 200, k)]  # a heap laid out anew\n"
        f"s = load_scenario({str(SCENARIOS / 'arena_robust_centralized_3v5.yaml')!r}).with_(duration=8.0)\n"
        "r = simulate(s)\n"
        "x = np.concatenate([np.ravel(r.x_D), np.ravel(r.x_S)])\n"
        "print(hashlib.sha256(x.tobytes()).hexdigest())\n"
    )
    runs = [
        subprocess.run([sys.executable, "-c", code, str(k)], capture_output=True, text=True, check=True)
        for k in (0, 3, 7, 17)
    ]
    digests = {r.stdout.strip() for r in runs}
    assert len(digests) == 1, [r.stdout for r in runs]


@pytest.mark.parametrize("name", sorted(SHEEP_MODELS))
@pytest.mark.parametrize("capped", [False, True])
def test_every_sheep_model_has_the_jacobians_of_its_velocity(rng, name, capped):
    """Central differences of each registered model (capped at a top speed that binds too)."""
    gains = SheepGains(k_S=0.5, k_G=1.0, k_D=0.1, R_S=0.4)
    model = SHEEP_MODELS[name](gains, np.array([-3.0, 0.2]), 0.3 if capped else None)
    fun = model.velocity if capped else model.raw
    eps = 1e-6
    for _ in range(5):
        x_S, x_D = random_state(rng, 3, 2)
        f, J_S, J_D = model.linearize(x_S, x_D, capped=capped)
        np.testing.assert_allclose(f, fun(x_S, x_D))
        for j in range(3):
            for c in range(2):
                d = np.zeros_like(x_S)
                d[j, c] = eps
                fd = (fun(x_S + d, x_D) - fun(x_S - d, x_D)) / (2 * eps)
                np.testing.assert_allclose(J_S[j, :, :, c], fd, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(J_S).max()))
        for lo in range(2):
            for c in range(2):
                d = np.zeros_like(x_D)
                d[lo, c] = eps
                fd = (fun(x_S, x_D + d) - fun(x_S, x_D - d)) / (2 * eps)
                np.testing.assert_allclose(J_D[lo, :, :, c], fd, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(J_D).max()))


class Stay(Controller):
    """A fourth controller, as a user would add one: every dog stands still (the no-dog baseline)."""

    name = "stay"

    def solve(self, p: Problem, dogs: Sequence[int]) -> list[DogCommand]:
        t0 = time.perf_counter()
        return [self.command(np.zeros(2), QPStatus.SOLVED, t0, met=None) for _ in dogs]


def test_a_fourth_controller_is_one_class_and_one_registry_line(monkeypatch):
    monkeypatch.setitem(CONTROLLERS, "stay", Stay)
    assert controller_class("stay") is Stay
    s = load_scenario(SCENARIOS / "paper_2v2.yaml").with_(controller="stay", duration=0.5)
    run = simulate(s)
    assert run.ended == "completed" and len(run.commands) == s.steps
    assert all(np.all(u == 0) for u in run.u_cmd)
    np.testing.assert_allclose(run.x_D[-1], s.x_D0)  # the dogs stayed
    assert run.summary()["qp_status_counts"]["solved"] == s.steps * len(s.dogs)


def test_what_the_registry_says_of_a_controller_is_what_its_class_says():
    """The graph's nodes ask the registry (they load no class); the classes say it for themselves."""
    from herding_core.registry import distributed, one_dog_per_sheep

    for name in CONTROLLERS:
        cls = controller_class(name)
        assert (distributed(name), one_dog_per_sheep(name)) == (cls.distributed, cls.one_dog_per_sheep), name
    assert distributed("dual_subgradient") and one_dog_per_sheep("one_to_one")


def test_a_controller_that_needs_a_dog_per_sheep_refuses_fewer_dogs_by_name():
    from herding_core.registry import check_controller
    from herding_core.scenario import ScenarioError

    s = load_scenario(SCENARIOS / "underactuated_2v4.yaml")  # 2 dogs, 4 sheep
    with pytest.raises(ScenarioError, match=r"key 'controller': one_to_one gives every sheep its own dog"):
        check_controller(s.with_(controller="one_to_one"))
    check_controller(s.with_(controller="centralized"))


def test_unknown_controller_names_the_known_ones():
    with pytest.raises(KeyError, match="known: centralized, one_to_one, dual_subgradient"):
        controller_class("nope")


@pytest.mark.parametrize("mode", ["faithful", "robust"])
@pytest.mark.parametrize("controller", ["centralized", "one_to_one", "dual_subgradient"])
def test_a_dog_alone_computes_what_the_simulator_computes_for_it(controller, mode):
    """The same core object: one dog's command (as its process asks) equals its row of the
    all-dog answer (as the simulator asks), for every controller and mode."""
    s = load_scenario(SCENARIOS / "paper_3v3.yaml").with_(controller=controller, mode=mode, max_speed=0.8)
    s = s.with_(sheep_max_speed=0.2)
    x_S = s.x_S0 + np.array([[-0.75, -0.25], [-0.85, 0.0], [-0.75, 0.25]])
    every = HerdingController(s)
    cmds, _ = every.step(x_S, s.x_D0, np.zeros((3, 2)))
    for k in range(3):
        alone = HerdingController(s)
        (own,) = alone.command(alone.problem(x_S, s.x_D0, np.zeros((3, 2))), [k])
        np.testing.assert_allclose(own.u, cmds[k].u, atol=1e-12)
        assert own.status == cmds[k].status and own.barrier_met == cmds[k].barrier_met
    assert np.all(np.hypot(*velocities(cmds, sent=True).T) <= 0.8 + 1e-9)


def test_the_dogs_of_one_process_share_a_frames_rows_and_guard_nominal():
    """Two controllers of one scenario (two dogs of a composed process) asked for the same frame
    get the same rows and guard nominal, computed once and read-only; a new frame, or a dog that
    counts another dead, gets its own. The answers are those a lone controller computes."""
    s = load_scenario(SCENARIOS / "arena_robust_one_to_one_5v5_goal_in_zone.yaml")
    a, b = HerdingController(s), HerdingController(s)
    u = np.zeros((len(s.dogs), 2))
    pa, pb = a.problem(s.x_S0, s.x_D0, u, [0]), b.problem(s.x_S0.copy(), s.x_D0.copy(), u, [1])
    assert pa.rows is pb.rows and pa.rows_n is pb.rows_n and pa.u_nom is pb.u_nom
    with pytest.raises(ValueError, match="read-only"):
        pa.rows.A[0, 0, 0] = 1.0
    alive = np.ones(len(s.dogs), dtype=bool)
    alive[2] = False
    b.set_alive(alive, s.x_S0, s.x_D0)
    pb2 = b.problem(s.x_S0, s.x_D0, u, [1])
    assert pb2.rows is pa.rows and pb2.u_nom is not pa.u_nom  # same rows; dog_2's sheep guarded by others
    moved = s.x_S0 + 0.01
    assert a.problem(moved, s.x_D0, u).rows is not pa.rows
    lone = HerdingController(s)
    lone_rows = lone.rows(s.x_S0, s.x_D0)
    np.testing.assert_array_equal(lone_rows.A, pa.rows.A)
    np.testing.assert_array_equal(lone.nominal(s.x_S0, s.x_D0, lone_rows).u, pa.u_nom)


def test_a_dog_that_comes_back_takes_back_its_first_sheep_and_a_late_dog_builds_the_same_controller():
    """Approach 1: a dead dog's sheep go to the others; when it is alive again it holds the sheep
    first assigned to it, and a controller built late from the herd's start (what a restarted dog
    does, /herding/start) has the poles and assignment of one that never stopped."""
    s = load_scenario(SCENARIOS / "paper_3v3.yaml").with_(controller="one_to_one", mode="robust", max_speed=0.8)
    s = s.with_(sheep_max_speed=0.2)
    ctrl = HerdingController(s)
    first = ctrl.dog_of.copy()
    k = int(first[0])
    x_S, x_D = s.x_S0 + 0.3, s.x_D0 - 0.2  # the herd has moved on since the first frame
    alive = np.ones(len(s.dogs), dtype=bool)
    alive[k] = False
    gone = ctrl.set_alive(alive, x_S, x_D)
    assert ctrl.assigned(k) == [] and any("goes to" in e for e in gone)
    back = ctrl.set_alive(np.ones(len(s.dogs), dtype=bool), x_S, x_D)
    np.testing.assert_array_equal(ctrl.dog_of, first)
    returned = [e for e in back if "back to" in e]
    assert len(returned) == int((first == k).sum()) and all(e.endswith(f"back to {s.dogs[k].name}") for e in returned)
    late = HerdingController(s, s.x_S0, s.x_D0)  # built at t > 0 from the start's positions
    np.testing.assert_array_equal(late.dog_of, first)
    assert (late.poles.p1, late.poles.p2) == (ctrl.poles.p1, ctrl.poles.p2)
