"""gcs.planning: the battery check before the separation, and the stagger's
time budget with its safe fallback."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest

import gcs.planning as planning
import planner.separation as separation
from gcs.cli import main
from planner.separation import SafetyParams
from planner.timing import plan_timing
from tests.conftest import MISSIONS


def test_an_infeasible_plan_fails_before_any_separation_work(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def no_separation(*args: Any, **kw: Any) -> Any:
        raise AssertionError("deconflict ran for an infeasible plan")

    monkeypatch.setattr(separation, "deconflict", no_separation)
    out = tmp_path / "out"
    code = main(
        ["plan", str(MISSIONS / "area.csv"), "--uavs", "3", "--e-eta", "150000",
         "--out", str(out)]
    )  # fmt: skip
    assert code == 1
    assert "exceed the battery" in capsys.readouterr().err
    assert not out.exists()


def test_a_stagger_out_of_time_falls_back_safely_and_says_so(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    sc = planning.read_targets(MISSIONS / "area.csv")
    from planner.solve import plan
    from planner.types import PlanParams

    p = plan(sc, PlanParams(n_uavs=6, iterations=2), seed=0)
    p = dataclasses.replace(p, params=dataclasses.replace(p.params, time_limit_s=1e-9))
    monkeypatch.setattr(planning, "STAGGER_MIN_S", 0.0)
    said: list[str] = []
    record = planning.safe_record(
        p, plan_timing(p), SafetyParams(), firmware="ardupilot", warn=said.append
    )
    assert record.safety is not None
    assert record.safety.stagger_cut_sysid == 1
    assert not record.safety.conflicts
    assert len(said) == 1
    assert "sysid 1 and the 5 after it each take off after every earlier" in said[0]
