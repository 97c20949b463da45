"""The scale run's per-size measurement, at a size a test can afford."""

from __future__ import annotations

import time

import pytest

from bench.scale import DEFAULT_SIZES, PHASES, main, plan_once, scale_one
from planner.stop import TimeLimit


def test_one_size_times_every_phase_and_plans() -> None:
    r = scale_one(400, 4)
    assert (r.n_targets, r.n_groups) == (400, 4)
    assert set(r.phase_s) == set(PHASES)
    assert all(s >= 0.0 for s in r.phase_s.values())
    assert r.plan_s > 0.0
    assert r.peak_rss_mib > 0.0
    assert r.max_energy_kj >= r.best_lower_bound_kj > 0.0
    assert 100 <= r.largest_subtree <= 400


def test_default_sizes_reach_twenty_thousand_targets_within_mavlink_ids() -> None:
    assert {1000, 10_000, 20_000} <= {n for n, _ in DEFAULT_SIZES}
    assert all(3 * g <= 255 for _, g in DEFAULT_SIZES)


def test_plan_once_reports_time_cpu_energy_and_peak(
    capsys: pytest.CaptureFixture[str],
) -> None:
    r = plan_once(200, 2, "tdca-rand")
    assert set(r) == {"plan_s", "cpu_s", "max_energy_kj", "peak_rss_mib"}
    assert r["plan_s"] > 0.0
    assert r["max_energy_kj"] > 0.0
    assert main(["200", "2", "--method", "tdca"]) == 0
    assert "200 targets, 2 groups, tdca: plan " in capsys.readouterr().out


def test_plan_once_under_a_time_limit_gives_the_plan_that_limit(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--time-limit`` reaches the plan as ``gcs plan`` gives it: a
    TimeLimit of the wall clock, 5 % early; no limit, no criterion."""
    import planner.solve

    seen: list[object] = []
    real = planner.solve.plan

    def spy(*args: object, **kw: object) -> object:
        seen.append(kw["stop"])
        return real(*args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(planner.solve, "plan", spy)
    before = time.monotonic()
    plan_once(60, 2, "fair", time_limit_s=2.0)
    plan_once(60, 2, "fair")
    limit = seen[0]
    assert isinstance(limit, TimeLimit)
    assert before + 1.9 - 0.5 <= limit.until_s <= time.monotonic() + 1.9
    assert seen[1] is None
    with pytest.raises(SystemExit):
        main(["200", "2", "--time-limit", "0"])
    assert "--time-limit must be > 0" in capsys.readouterr().err
