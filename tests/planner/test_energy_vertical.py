"""The sortie's climb and descent term (EnergyModel.vertical_j_per_m)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from planner.energy import route_energy_j, sortie_j
from planner.errors import InfeasiblePlanError, InvalidScenarioError
from planner.planfile import dump_plan, load_plan
from planner.solve import check_reachable, plan
from planner.types import EnergyModel, PlanParams, Scenario

V = 225.0


def test_default_is_the_papers_model() -> None:
    assert EnergyModel().vertical_j_per_m == 0.0
    assert sortie_j(EnergyModel(), 100.0) == 0.0
    e = EnergyModel(vertical_j_per_m=V)
    assert sortie_j(e, 100.0) == V * 200.0
    assert route_energy_j(2000.0, 3, e, altitude_m=100.0) == pytest.approx(
        13.19 * 2000 + 3 * 308.71 + V * 200
    )
    # a vehicle without measurements still takes off and comes back
    assert route_energy_j(0.0, 0, e, altitude_m=50.0) == V * 100.0


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_bad_vertical_energy_is_refused(bad: float) -> None:
    with pytest.raises(InvalidScenarioError, match="vertical_j_per_m"):
        EnergyModel(vertical_j_per_m=bad)


def _params(vertical: float) -> PlanParams:
    return PlanParams(
        n_uavs=6, iterations=5, energy=EnergyModel(vertical_j_per_m=vertical)
    )


def test_same_routes_every_energy_and_bound_shifted(small: Scenario) -> None:
    base = plan(small, _params(0.0), seed=1)
    tall = plan(small, _params(V), seed=1)
    shift = V * 2 * 100.0
    assert [r.visits for r in tall.routes] == [r.visits for r in base.routes]
    for a, b in zip(base.routes, tall.routes, strict=True):
        assert b.energy_j == pytest.approx(a.energy_j + shift)
    for a, b in zip(base.lower_bounds, tall.lower_bounds, strict=True):
        assert (a.name, b.energy_j) == (b.name, pytest.approx(a.energy_j + shift))
    assert tall.best_lower_bound.energy_j <= tall.max_energy_j


def test_reachability_counts_the_climb(small: Scenario) -> None:
    check_reachable(small, _params(0.0))
    with pytest.raises(InfeasiblePlanError, match="climb and descent included"):
        check_reachable(small, _params(1400.0))  # 280 kJ of 300 just to go up


def test_plan_json_records_it_only_when_used(small: Scenario) -> None:
    base = plan(small, _params(0.0), seed=1)
    assert "vertical_j_per_m" not in json.loads(dump_plan(base))["parameters"]
    assert load_plan(dump_plan(base)).params.energy.vertical_j_per_m == 0.0
    tall = plan(small, _params(V), seed=1)
    text = dump_plan(tall)
    doc = json.loads(text)
    assert doc["parameters"]["vertical_j_per_m"] == V
    again = load_plan(text)
    assert again.params == tall.params
    assert dump_plan(again) == text
    assert dataclasses.replace(again.params.energy, vertical_j_per_m=0.0) == (
        base.params.energy
    )
