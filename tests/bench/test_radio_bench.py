"""scripts/bench_radio.py: the localization-accuracy benchmark, on a small plan."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import pytest

from planner.io import read_scenario
from planner.solve import plan as solve
from planner.types import PlanParams
from tests.conftest import MISSIONS

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "bench_radio.py"


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_radio", SCRIPT)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_radio"] = module
    spec.loader.exec_module(module)
    return module


def test_cases_run_and_summarise_on_a_small_plan(bench: ModuleType) -> None:
    path = MISSIONS / "small.csv"
    scenario = read_scenario(path.read_bytes(), source=str(path))
    plan = solve(scenario, PlanParams(n_uavs=6), seed=0)
    matched, iid = bench.CASES[0], bench.CASES[1]
    rows = bench.run_case(matched, plan, range(2), 30.0)
    assert len(rows) == 2 * len(scenario.targets)
    s = bench.summarise(rows)
    assert s.located == s.targets
    assert 0 < s.crlb_rms_m < 100
    assert 0 < s.rmse_m < 200
    assert 0.0 <= s.coverage <= 1.0
    # The i.i.d. estimator on the same radio claims smaller errors.
    t = bench.summarise(bench.run_case(iid, plan, range(2), 30.0))
    assert t.located == t.targets
    iid_claim = [r.estimate_m for r in bench.run_case(iid, plan, range(1), 30.0)]
    ml_claim = [r.estimate_m for r in bench.run_case(matched, plan, range(1), 30.0)]
    assert sum(iid_claim) < sum(ml_claim)


def test_holds_is_the_acceptance(bench: ModuleType) -> None:
    ok = bench.Summary(
        targets=600, located=600, rmse_m=26.0, crlb_rms_m=25.0, ratio=1.04,
        mean_error_m=22.0, mean_crlb_radius_m=26.0, coverage=0.69,
    )  # fmt: skip
    assert bench.holds(ok) == (True, True)
    off = bench.Summary(
        targets=600, located=600, rmse_m=30.0, crlb_rms_m=25.0, ratio=1.2,
        mean_error_m=22.0, mean_crlb_radius_m=26.0, coverage=0.62,
    )  # fmt: skip
    assert bench.holds(off) == (False, False)
    assert math.isnan(bench.summarise([]).rmse_m)
