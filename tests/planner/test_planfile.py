"""plan.json: complete, deterministic, loadable, and strict about corruption."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planner.errors import InvalidScenarioError
from planner.planfile import dump_plan, load_plan
from planner.solve import plan
from planner.types import PlanParams, Scenario


def test_load_reproduces_the_plan(with_anchors: Scenario) -> None:
    p = plan(with_anchors, PlanParams(n_uavs=6, method="tdca-rand"), seed=5)
    text = dump_plan(p)
    back = load_plan(text)
    assert dump_plan(back) == text
    assert back.scenario == p.scenario
    assert back.params == p.params
    assert np.array_equal(back.anchors_enu, p.anchors_enu)
    assert [r.visits for r in back.routes] == [r.visits for r in p.routes]


def test_schema_header_and_summary(small: Scenario) -> None:
    doc = json.loads(dump_plan(plan(small, PlanParams(n_uavs=6), seed=0)))
    assert doc["format"] == "uav-trilat-plan"
    assert doc["version"] == 1
    assert [v["sysid"] for v in doc["vehicles"]] == [1, 2, 3, 4, 5, 6]
    assert doc["summary"]["max_energy_j"] >= doc["summary"]["best_lower_bound_j"]
    assert doc["summary"]["feasible"] is True
    visit = doc["vehicles"][0]["visits"][0]
    assert set(visit) >= {"target", "anchor", "lat_deg", "lon_deg", "alt_m", "enu_m"}


@pytest.mark.parametrize(
    ("mutate", "fragment"),
    [
        (lambda d: d.update(format="other"), "$.format"),
        (lambda d: d.update(version=2), "$.version"),
        (lambda d: d["parameters"].pop("n_uavs"), "$.parameters.n_uavs: missing"),
        (lambda d: d["vehicles"][0].update(sysid="one"), "$.vehicles[0].sysid"),
        (
            lambda d: d["vehicles"][0]["visits"][0].update(anchor=7),
            "$.vehicles[0].visits[0]",
        ),
        (lambda d: d["parameters"].update(n_uavs=7), "multiple of 3"),
    ],
)
def test_corrupt_fields_are_named(small: Scenario, mutate, fragment: str) -> None:  # type: ignore[no-untyped-def]
    doc = json.loads(dump_plan(plan(small, PlanParams(n_uavs=6), seed=0)))
    mutate(doc)
    with pytest.raises(InvalidScenarioError, match=None) as info:
        load_plan(json.dumps(doc), source="out/plan.json")
    assert str(info.value).startswith("out/plan.json")
    assert fragment in str(info.value)


def test_not_json_names_line_and_column() -> None:
    with pytest.raises(InvalidScenarioError) as info:
        load_plan('{\n  "format": \n', source="p.json")
    assert str(info.value).startswith("p.json:3:")
