"""plan.json: complete, deterministic, loadable, and strict about corruption;
its record (PlanRecord) reads back exactly what was written."""

from __future__ import annotations

import json
import math
import pickle
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from planner.errors import InvalidScenarioError
from planner.mission import (
    PX4_ACCEPTANCE_M,
    MavCmd,
    deg_to_e7,
    first_visit_seq,
    waypoint_map,
)
from planner.planfile import (
    PlanRecord,
    dump_plan,
    dump_record,
    load_plan,
    read_plan_record,
)
from planner.solve import plan
from planner.timing import Timing, plan_timing, synchronise
from planner.types import Firmware, MeasurementWaypoint, Plan, PlanParams, Scenario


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
        (lambda d: d["search"].update(start="random"), "$.search.start: 'random'"),
        (
            lambda d: d["parameters"].update(iterations="many"),
            "$.parameters.iterations",
        ),
        (
            lambda d: d["parameters"].pop("iterations"),
            "$.parameters.iterations: missing",
        ),
    ],
)
def test_corrupt_fields_are_named(small: Scenario, mutate, fragment: str) -> None:  # type: ignore[no-untyped-def]
    doc = json.loads(dump_plan(plan(small, PlanParams(n_uavs=6), seed=0)))
    mutate(doc)
    with pytest.raises(InvalidScenarioError, match=None) as info:
        load_plan(json.dumps(doc), source="out/plan.json")
    assert str(info.value).startswith("out/plan.json")
    assert fragment in str(info.value)


def test_a_search_written_before_the_sweep_start_reads_as_tdca(
    small: Scenario,
) -> None:
    p = plan(small, PlanParams(n_uavs=6), seed=0)
    assert p.search is not None
    assert p.search.start == "tdca"
    doc = json.loads(dump_plan(p))
    assert doc["search"].pop("start") == "tdca"
    assert load_plan(json.dumps(doc)).search == p.search


def test_a_hand_edited_name_breaking_the_name_rule_is_refused(small: Scenario) -> None:
    doc = json.loads(dump_plan(plan(small, PlanParams(n_uavs=6), seed=0)))
    doc["scenario"]["targets"][0]["name"] = "S\u202e1"
    with pytest.raises(InvalidScenarioError) as info:
        load_plan(json.dumps(doc), source="out/plan.json")
    assert str(info.value).startswith("out/plan.json: target name 'S\\u202e1' holds")


def test_not_json_names_line_and_column() -> None:
    with pytest.raises(InvalidScenarioError) as info:
        load_plan('{\n  "format": \n', source="p.json")
    assert str(info.value).startswith("p.json:3:")


# -- the record: PlanRecord, read_plan_record, dump_record --------------------


@pytest.fixture(scope="module")
def small_plan(small: Scenario) -> Plan:
    return plan(small, PlanParams(n_uavs=6, method="tdca"), seed=0)


def _timings(p: Plan) -> dict[str, Timing | None]:
    return {
        "plain": None,
        "sync0": synchronise(p, max_spread_s=0.0),
        "sync7.5": synchronise(p, max_spread_s=7.5),
    }


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
@pytest.mark.parametrize("which", ["plain", "sync0", "sync7.5"])
def test_record_round_trips_exactly(
    small_plan: Plan, firmware: Firmware, which: str
) -> None:
    """What the file records comes back as written: the --sync holds, ETAs and
    extra hover energy are read, not recomputed; missions and waypoints agree."""
    timing = _timings(small_plan)[which]
    rec = PlanRecord.from_plan(small_plan, firmware=firmware, timing=timing)
    text = dump_record(rec)
    assert text == dump_plan(small_plan, firmware=firmware, timing=timing)
    back = read_plan_record(text, source="out/plan.json")
    assert dump_record(back) == text
    assert back.firmware == firmware
    assert back.timing == rec.timing
    assert back.missions == rec.missions
    assert dict(back.waypoints) == dict(rec.waypoints)
    assert back.planned_energy_j == rec.planned_energy_j
    assert dump_record(pickle.loads(pickle.dumps(back))) == text  # worker processes


def test_record_waypoints_follow_the_missions(small_plan: Plan) -> None:
    timing = synchronise(small_plan, max_spread_s=0.0)
    for firmware in ("ardupilot", "px4"):
        rec = PlanRecord.from_plan(small_plan, firmware=firmware, timing=timing)
        assert set(rec.waypoints) == set(waypoint_map(small_plan, firmware))
        for (sysid, seq), w in rec.waypoints.items():
            item = rec.mission(sysid).items[seq]
            assert item.command == MavCmd.NAV_WAYPOINT
            # PX4 holds from its acceptance radius on: the hold over the
            # point is the waypoint's, param1 that plus the radius's flight
            lead = PX4_ACCEPTANCE_M / small_plan.params.speed_m_s
            assert item.param1 == w.hold_s + (lead if firmware == "px4" else 0.0)
            assert (item.x_e7, item.y_e7) == (
                deg_to_e7(w.lat_deg),
                deg_to_e7(w.lon_deg),
            )
            visit = timing.vehicle(sysid).visits[seq - first_visit_seq(firmware)]
            assert (w.target_index, w.anchor) == (visit.target, visit.anchor)
            assert (w.hold_s, w.eta_s) == (visit.hold_s, visit.arrive_s)
            assert w.target == small_plan.scenario.targets[w.target_index].name
            assert w.enu_m is not None
            assert w.enu_m[2] == w.alt_m == small_plan.params.altitude_m
        extra = timing.extra_hover_j
        assert rec.planned_energy_j == {
            r.sysid: r.energy_j + extra[r.sysid] for r in small_plan.routes
        }
    with pytest.raises(TypeError):
        rec.waypoints[(1, 2)] = rec.waypoints[(1, 2)]  # type: ignore[index]


def test_record_refuses_a_timing_of_another_plan(
    small_plan: Plan, small: Scenario
) -> None:
    other = plan(small, PlanParams(n_uavs=3, method="tdca"), seed=0)
    with pytest.raises(InvalidScenarioError, match="timing is for sysids"):
        PlanRecord(plan=small_plan, timing=plan_timing(other))
    with pytest.raises(InvalidScenarioError, match="firmware"):
        PlanRecord.from_plan(small_plan, firmware="inav")  # type: ignore[arg-type]


def test_plan_carries_its_frame(small_plan: Plan) -> None:
    frame = small_plan.frame
    assert frame is small_plan.frame  # built once
    assert frame.origin == small_plan.scenario.home
    moved = replace(
        small_plan,
        scenario=replace(
            small_plan.scenario,
            home=replace(small_plan.scenario.home, lat_deg=47.0),
        ),
    )
    assert moved.frame.origin.lat_deg == 47.0


def _mutate_waypoint_map(d: dict[str, Any]) -> None:
    d["missions"]["waypoint_map"][0]["seq"] += 1


@pytest.mark.parametrize(
    ("mutate", "fragment"),
    [
        (lambda d: d.pop("timing"), "$.timing: missing"),
        (lambda d: d.pop("missions"), "$.missions: missing"),
        (lambda d: d["missions"].update(firmware="inav"), "$.missions.firmware"),
        (lambda d: d["missions"]["waypoint_map"].pop(), "$.missions.waypoint_map:"),
        (_mutate_waypoint_map, "$.missions.waypoint_map[0]"),
        (
            lambda d: d["missions"]["waypoint_map"][0].update(target="S9"),
            "$.missions.waypoint_map[0]",
        ),
        (
            lambda d: d["vehicles"][0]["visits"][0].update(hold_s=-1.0),
            "$.vehicles[0].visits[0].hold_s",
        ),
        (
            lambda d: d["vehicles"][0]["visits"][0].pop("eta_s"),
            "$.vehicles[0].visits[0].eta_s: missing",
        ),
        (
            lambda d: d["vehicles"][0]["visits"][0].update(
                lat_deg=d["vehicles"][0]["visits"][0]["lat_deg"] + 1e-4
            ),
            "$.vehicles[0].visits[0].lat_deg: does not match its enu_m",
        ),
        (
            lambda d: d["vehicles"][0]["visits"][0].update(target="nope"),
            "$.vehicles[0].visits[0].target",
        ),
        (lambda d: d["vehicles"][0].pop("extra_hover_j"), "extra_hover_j: missing"),
        (lambda d: d["vehicles"][1].update(sysid=1), "$.vehicles[1].sysid"),
        (lambda d: d["timing"]["spread_s"].popitem(), "$.timing.spread_s"),
        (lambda d: d["timing"].update(speed_m_s=0), "$.timing.speed_m_s"),
        (lambda d: d["timing"].update(max_spread_s=3.0), "$.timing.max_spread_s"),
        (lambda d: d["parameters"].update(n_uavs=6.0), "$.parameters.n_uavs"),
    ],
)
def test_corrupt_record_fields_are_named(
    small_plan: Plan, mutate: Any, fragment: str
) -> None:
    doc = json.loads(dump_plan(small_plan))
    mutate(doc)
    with pytest.raises(InvalidScenarioError) as info:
        read_plan_record(json.dumps(doc), source="out/plan.json")
    assert str(info.value).startswith("out/plan.json: ")
    assert fragment in str(info.value)
    assert "regenerate" in str(info.value)


def test_measurement_waypoint_validates_itself() -> None:
    good: dict[str, Any] = {
        "sysid": 1,
        "seq": 2,
        "target": "T1",
        "target_index": 0,
        "anchor": 2,
        "lat_deg": 47.4,
        "lon_deg": 8.5,
        "alt_m": 100.0,
        "hold_s": 2.0,
    }
    assert MeasurementWaypoint(**good).eta_s is None
    bad: dict[str, Any]
    for bad in (
        {"anchor": 3},
        {"sysid": 0},
        {"seq": -1},
        {"hold_s": -0.5},
        {"lat_deg": 91.0},
        {"eta_s": math.nan},
        {"enu_m": (1.0, 2.0)},
    ):
        with pytest.raises(InvalidScenarioError):
            MeasurementWaypoint(**{**good, **bad})
