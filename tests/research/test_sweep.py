"""`herd sweep`: same seeds for every controller, rows kept as they finish, resumable,
failures recorded with their reason."""

import csv
import math

import pytest

from herding_core.scenario import ScenarioError, parse_scenario
from herding_core.starts import Ranges, random_scenario
from herding_research import sweep as sw
from herding_research.executor import InProcess


def _rows(out):
    with (out / "runs.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_random_starts_are_seeded_valid_scenarios():
    r = Ranges(n_dogs=3, n_sheep=2)
    a = random_scenario(r, "centralized", 7)
    b = random_scenario(r, "one_to_one", 7)
    assert a["sheep"] == b["sheep"] and a["dogs"] == b["dogs"]  # the same start for every controller
    assert random_scenario(r, "centralized", 8)["sheep"] != a["sheep"]
    s = parse_scenario(a)
    assert len(s.dogs) == 3 and len(s.sheep) == 2


def test_sweep_writes_rows_summary_and_figure_and_resumes(tmp_path):
    r = Ranges(n_dogs=2, n_sheep=2, duration=2.0, goal=(0.0, 0.0))
    ctrls = ["centralized", "dual_subgradient"]
    summ = sw.sweep(r, ctrls, runs=3, seed=100, out=tmp_path, executor=InProcess(), progress=False)
    rows = _rows(tmp_path)
    assert len(rows) == 6 and {(int(x["seed"]), x["controller"]) for x in rows} == {
        (s, c) for s in (100, 101, 102) for c in ctrls
    }
    assert all(x["status"] == "ok" for x in rows)
    assert [s["controller"] for s in summ] == ctrls and all(s["runs"] == 3 for s in summ)
    assert (tmp_path / "summary.csv").exists() and (tmp_path / "comparison.png").stat().st_size > 0
    # a second call with more runs only runs the new seeds
    sw.sweep(r, ctrls, runs=4, seed=100, out=tmp_path, executor=InProcess(), progress=False)
    rows2 = _rows(tmp_path)
    assert len(rows2) == 8
    assert rows2[:6] == rows


def test_a_row_says_who_got_in_first_and_when(tmp_path):
    """runs.csv's breaches, first_t_in and first_sheep_in are the run's summary.json breaches."""
    from herding_core.engine import simulate

    r = Ranges(n_dogs=1, n_sheep=2, duration=3.0, goal=(0.0, 0.0), sheep_radius=(0.7, 0.8), dog_radius=(3.0, 3.2))
    sw.sweep(r, ["centralized"], runs=2, seed=0, out=tmp_path, executor=InProcess(), progress=False)
    for row in _rows(tmp_path):
        got = simulate(parse_scenario(random_scenario(r, "centralized", int(row["seed"])))).summary()["breaches"]
        assert got, "the start walks its sheep into the zone"
        assert int(row["breaches"]) == len(got) and row["first_sheep_in"] == got[0]["sheep"]
        assert float(row["first_t_in"]) == pytest.approx(got[0]["t_in"])


def test_an_earlier_sweeps_rows_are_kept_and_a_foreign_file_is_refused(tmp_path):
    """A runs.csv of an earlier herd sweep (fewer columns) is rewritten with today's, its rows kept
    and resumed from; one with columns this sweep does not write is refused by name, and nothing
    is written."""
    import csv

    r = Ranges(n_dogs=2, n_sheep=2, duration=0.5)
    sw.sweep(r, ["centralized"], runs=2, seed=0, out=tmp_path, executor=InProcess(), progress=False)
    rows = _rows(tmp_path)
    old = [f for f in sw.FIELDS if f not in ("breaches", "first_t_in", "first_sheep_in")]
    with (tmp_path / "runs.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=old)
        w.writeheader()
        w.writerows({k: x[k] for k in old} for x in rows[:1])
    sw.sweep(r, ["centralized"], runs=2, seed=0, out=tmp_path, executor=InProcess(), progress=False)
    again = _rows(tmp_path)
    assert [x["seed"] for x in again] == ["0", "1"]
    assert {k: again[0][k] for k in old} == {k: rows[0][k] for k in old} and again[0]["breaches"] == ""
    timing = ("wall_time", "solve_time_median_us")
    assert {k: v for k, v in again[1].items() if k not in timing} == {
        k: v for k, v in rows[1].items() if k not in timing
    }  # the seed the old file lacked, run again: the same row but its timings
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "runs.csv").write_text("seed,controller,colour\n0,centralized,red\n")
    with pytest.raises(ValueError, match="colour"):
        sw.sweep(r, ["centralized"], runs=1, seed=0, out=foreign, executor=InProcess(), progress=False)
    assert sorted(x.name for x in foreign.iterdir()) == ["runs.csv"]


def test_a_breach_rate_comes_with_its_95_percent_interval():
    """summary.csv's breach_rate_low / high: the Wilson score interval, which holds the rate, stays
    inside [0, 1] at 0 and at every run breached, and narrows as the runs grow."""
    assert sw.breach_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert sw.breach_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert sw.breach_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    lo, hi = sw.breach_interval(205, 300)  # RESULTS' P2, robust
    assert lo < 205 / 300 < hi and hi - lo < sw.breach_interval(20, 30)[1] - sw.breach_interval(20, 30)[0]
    assert all(math.isnan(v) for v in sw.breach_interval(0, 0))
    summ = sw.summarize(
        [
            {
                "controller": "c",
                "status": "ok",
                "breached": str(i < 3),
                **dict.fromkeys(
                    (
                        "infeasible_steps",
                        "fallback_steps",
                        "min_zone_clearance",
                        "dog_path_length",
                        "solve_time_median_us",
                        "max_commanded_speed",
                        "slack_steps",
                    ),
                    "0",
                ),
                "seed": i,
            }
            for i in range(12)
        ],
        ["c"],
    )
    assert (summ[0]["breach_rate_low"], summ[0]["breach_rate_high"]) == sw.breach_interval(3, 12)


def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    real = random_scenario

    def flaky(ranges, controller, seed):
        if seed == 1:
            raise ValueError("no room for the bodies")
        return real(ranges, controller, seed)

    monkeypatch.setattr(sw, "random_scenario", flaky)
    sw.sweep(
        Ranges(n_dogs=2, n_sheep=2, duration=1.0),
        ["centralized"],
        runs=3,
        seed=0,
        out=tmp_path,
        executor=InProcess(),
        progress=False,
    )
    rows = {int(x["seed"]): x for x in _rows(tmp_path)}
    assert rows[1]["status"] == "failed" and "no room for the bodies" in rows[1]["reason"]
    assert rows[0]["status"] == "ok" and rows[2]["status"] == "ok"


def test_unknown_range_keys_are_refused():
    with pytest.raises(ScenarioError, match="key 'dog_count'"):
        Ranges.from_mapping({"dog_count": 3}, "ranges.yaml")


def test_every_range_is_a_flag_of_herd_sweep(tmp_path, capsys):
    """A table row of docs/RESULTS.md is one command: every Ranges key but `robust` is a flag."""
    from herding_research.commands import RANGE_FLAGS
    from herding_sim.cli import main

    assert set(RANGE_FLAGS) == set(Ranges.__dataclass_fields__) - {"robust"}
    argv = ["sweep", "--out", str(tmp_path), "--runs", "2", "--jobs", "1", "--controllers", "one_to_one"]
    argv += ["--n-dogs", "2", "--n-sheep", "2", "--duration", "0.5", "--mode", "robust", "--max-speed", "0.8"]
    argv += ["--sheep-max-speed", "0.2", "--goal", "0", "0", "--sheep-radius", "1.3", "1.9"]
    assert main(argv) == 0
    rows = _rows(tmp_path)
    assert len(rows) == 2 and all(x["status"] == "ok" for x in rows)
    s = parse_scenario(random_scenario(Ranges(n_dogs=2, n_sheep=2, mode="robust", max_speed=0.8), "one_to_one", 0))
    assert s.mode == "robust"
    assert float(rows[0]["max_commanded_speed"]) <= 0.8 + 1e-9  # robust mode at 0.8 m/s ran


def test_herd_sweep_predict_runs_the_predictive_guard_and_needs_the_robust_mode(tmp_path, capsys):
    """`--predict` is the row's `robust.predict: true` (what docs/RESULTS.md's commands say); without
    `--mode robust` it is refused by name."""
    import json

    from herding_sim.cli import main

    argv = ["sweep", "--out", str(tmp_path), "--runs", "1", "--jobs", "1", "--controllers", "one_to_one"]
    argv += ["--duration", "0.2", "--max-speed", "0.8", "--sheep-max-speed", "0.4", "--predict"]
    assert main(argv) == 2
    assert "--predict is a layer of the robust mode" in capsys.readouterr().err
    assert main([*argv, "--mode", "robust"]) == 0
    ranges = json.loads((tmp_path / "ranges.json").read_text())
    assert ranges["mode"] == "robust" and ["predict", True] in ranges["robust"]
    assert _rows(tmp_path)[0]["status"] == "ok"


def test_herd_sweep_herd_turn_is_the_rows_robust_herd_turn_and_needs_the_robust_mode(tmp_path, capsys):
    """`--herd-turn DEG` is the row's `robust.herd_turn: DEG` (RESULTS' turned rows): the sweep's run is the
    scenario run with that key, and its dogs move otherwise than unturned; without `--mode robust` it is
    refused by name."""
    import json

    from herding_core.engine import simulate
    from herding_sim.cli import main

    argv = ["sweep", "--out", str(tmp_path), "--runs", "1", "--jobs", "1", "--controllers", "centralized"]
    argv += ["--n-dogs", "2", "--n-sheep", "4", "--duration", "1", "--max-speed", "0.8", "--sheep-max-speed", "0.2"]
    argv += ["--herd-turn", "45"]
    assert main(argv) == 2
    assert "--herd-turn is a setting of the robust mode" in capsys.readouterr().err
    assert main([*argv, "--mode", "robust"]) == 0
    ranges = json.loads((tmp_path / "ranges.json").read_text())
    assert ["herd_turn", 45.0] in ranges["robust"]
    row = _rows(tmp_path)[0]
    r = Ranges(n_dogs=2, n_sheep=4, duration=1.0, max_speed=0.8, sheep_max_speed=0.2, mode="robust")
    turned = simulate(
        parse_scenario(random_scenario(Ranges(**{**vars(r), "robust": (("herd_turn", 45.0),)}), "centralized", 0))
    ).summary()
    plain = simulate(parse_scenario(random_scenario(r, "centralized", 0))).summary()
    assert float(row["dog_path_length"]) == pytest.approx(turned["dog_path_length"], abs=1e-9)
    assert abs(turned["dog_path_length"] - plain["dog_path_length"]) > 1e-3


@pytest.mark.parametrize("runs", [7, 1000])
def test_a_sweep_with_no_breach_and_one_all_breached_plots_its_intervals(tmp_path, runs):
    """At 0 of N (and N of N) the interval starts (ends) exactly at the rate: its error bar is not
    a rounding error below zero, which matplotlib refuses (a 1000-start sweep without a breach
    once ended in that error after all its runs)."""
    assert sw.breach_interval(0, runs)[0] == 0.0 and sw.breach_interval(runs, runs)[1] == 1.0
    keys = ("infeasible_steps", "fallback_steps", "min_zone_clearance", "dog_path_length")
    keys += ("solve_time_median_us", "max_commanded_speed", "slack_steps")
    rows = [
        {"controller": c, "status": "ok", "breached": str(c == "b"), "seed": i, **dict.fromkeys(keys, "0")}
        for c in ("a", "b")
        for i in range(runs)
    ]
    sw.plot_comparison(rows, ["a", "b"], tmp_path / "comparison.png")
    assert (tmp_path / "comparison.png").stat().st_size > 0


def test_a_sweep_runs_again_the_starts_that_failed_when_asked_and_keeps_their_rows(tmp_path):
    """A run that failed (here: a row written as failed, as a crash in a worker writes it) is done for
    a resumed sweep; with --retry-failed its row goes to runs_failed.csv and the start is run again."""
    import csv

    from herding_sim.cli import main

    argv = ["sweep", "--out", str(tmp_path), "--runs", "2", "--jobs", "1", "--controllers", "one_to_one",
            "--duration", "0.2"]  # fmt: skip
    assert main(argv) == 0
    rows = _rows(tmp_path)
    rows[0]["status"], rows[0]["reason"] = "failed", "AttributeError: a bug since fixed"
    with (tmp_path / "runs.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    assert main(argv) == 0 and _rows(tmp_path)[0]["status"] == "failed"  # resumed: done
    assert main([*argv, "--retry-failed"]) == 0
    assert sorted(r["status"] for r in _rows(tmp_path)) == ["ok", "ok"]
    with (tmp_path / "runs_failed.csv").open() as fh:
        assert [r["reason"] for r in csv.DictReader(fh)] == ["AttributeError: a bug since fixed"]
