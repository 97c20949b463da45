"""The scale run's per-size measurement, at a size a test can afford."""

from __future__ import annotations

import pytest

from bench.scale import DEFAULT_SIZES, PHASES, main, plan_once, scale_one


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
