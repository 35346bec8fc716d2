"""The soak's figures (herding_research/soak.py) from a run's summary.json: per process memory
after the first minute, the bag's growth by thirds, and the goals, as RESULTS.md shows them."""

from herding_research.soak import render_soak, soak_figures


def _summary(growth_mb: float, rate_late: float) -> dict:
    t = [float(x) for x in range(10, 190, 10)]
    bag = [int(1000 * ti if ti <= 120 else 120_000 + rate_late * (ti - 120)) for ti in t]
    return {
        "ended": "completed",
        "frames": 3601,
        "breached": False,
        "fault_events": [],
        "simulator": {"missing_commands": 0, "sim_time": 180.0},
        "cpu_per_frame_ms": {"monitor": 5.0, "dog_0_controller": 3.0},
        "resources": {
            "every_s": 10.0,
            "t": t,
            "bag_bytes": bag,
            "rss_mb": {
                "monitor": [90.0 + growth_mb * max(0.0, ti - 60) / 120 for ti in t],
                "dog_0_controller": [None] + [86.0] * (len(t) - 1),  # not sampled once
            },
            "cpu_s": {"monitor": [0.1 * ti for ti in t], "dog_0_controller": [0.05 * ti for ti in t]},
        },
    }


def test_the_soak_goals_are_read_from_the_runs_samples():
    bag = {"readable": True, "bytes": 180_000, "messages": 1000, "indexed": True}
    ok = soak_figures(_summary(0.5, 1000.0), bag)
    assert ok["processes"]["monitor"]["rss_first_minute_mb"] == 90.0
    assert ok["processes"]["monitor"]["rss_growth_mb"] == 0.5 and ok["max_rss_growth_mb"] == 0.5
    assert ok["processes"]["dog_0_controller"]["rss_growth_mb"] == 0.0
    assert ok["bag_bytes_per_s"] == {"first_third": 1000.0, "last_third": 1000.0, "linear": True}
    assert all(ok["goals"].values()), ok["goals"]
    bad = soak_figures(_summary(25.0, 2000.0), {"readable": False, "error": "boom", "bytes": 10})
    assert [k for k, met in bad["goals"].items() if not met] == [
        k for k in bad["goals"] if not k.startswith("no missed")
    ]
    text = "\n".join(render_soak({**ok, "minutes": 3.0, "goal_every_s": 60.0, "exit_status": 0}))
    assert "| no missed command | 0 missed | yes |" in text and "| monitor | 90 |" in text
