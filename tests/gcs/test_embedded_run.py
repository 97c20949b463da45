"""gcs.embedded_run: the position rate asked of the embedded simulator."""

from __future__ import annotations

import pytest

from gcs.embedded_run import POSITION_WALL_HZ, simulator_position_hz
from planner.scenario_gen import paper_scenario
from planner.solve import plan
from planner.types import Plan, PlanParams


def _plan(hover_s: float) -> Plan:
    return plan(
        paper_scenario(6, seed=1), PlanParams(n_uavs=3, hover_s=hover_s, method="tdca")
    )


def test_the_position_rate_follows_the_speedup_but_covers_every_hover() -> None:
    short = _plan(2.0)
    assert simulator_position_hz(short, 1.0) == 5.0  # a real-time clock: 5 Hz
    assert simulator_position_hz(short, 10.0) == pytest.approx(POSITION_WALL_HZ / 10)
    # at 100 x the wall cap would give 0.25 Hz: a 2 s hover still gets one
    assert simulator_position_hz(short, 100.0) == pytest.approx(0.5)
    long = _plan(10.0)
    assert simulator_position_hz(long, 100.0) == pytest.approx(0.25)
