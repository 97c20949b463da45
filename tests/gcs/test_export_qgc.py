"""A validator of QGroundControl's .plan loader rules (formats.md §1, §1.10).

Written from the rules, independently of planner.missionfile's reader, and run
on every .plan we write and on the real QGC-written fixtures.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from gcs.export import render_outputs
from planner.io import read_scenario
from planner.solve import plan as solve
from planner.types import Firmware, Plan, PlanParams

ROOT = Path(__file__).resolve().parents[2]
REAL = ROOT / "tests" / "data" / "real"

POSITIONED = {16, 17, 18, 19, 21, 22, 31, 82, 201}


def _number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _no_constants(name: str) -> Any:
    raise AssertionError(f"non-JSON constant {name} (NaN must be written as null)")


def qgc_loader_problems(text: str) -> list[str]:
    """What QGC's loader (PlanMasterController / MissionController) would reject."""
    doc = json.loads(text, parse_constant=_no_constants)
    bad: list[str] = []
    if not isinstance(doc, dict):
        return ["top level is not an object"]
    if doc.get("fileType") != "Plan":
        bad.append("fileType must be 'Plan'")
    if not _number(doc.get("version")) or doc.get("version") != 1:
        bad.append("version must be 1")
    if not isinstance(doc.get("groundStation"), str):
        bad.append("groundStation must be a string")
    for key in ("mission", "geoFence", "rallyPoints"):
        if not isinstance(doc.get(key), dict):
            bad.append(f"{key} must be an object")
    if bad:
        return bad
    fence = doc["geoFence"]
    if fence.get("version", 1) != 1:
        if fence.get("version") != 2:
            bad.append("geoFence version must be 1 or 2")
        for key in ("circles", "polygons"):
            if not isinstance(fence.get(key), list):
                bad.append(f"geoFence.{key} must be an array")
        # QGCFencePolygon::loadFromJson: inclusion, version 1, >= 3 vertices.
        for k, poly in enumerate(fence.get("polygons") or []):
            vertices = poly.get("polygon") if isinstance(poly, dict) else None
            if (
                not isinstance(poly, dict)
                or not isinstance(poly.get("inclusion"), bool)
                or poly.get("version") != 1
                or not isinstance(vertices, list)
                or len(vertices) < 3
                or not all(
                    isinstance(v, list) and len(v) == 2 and all(map(_number, v))
                    for v in vertices
                )
            ):
                bad.append(f"geoFence.polygons[{k}] is not a QGC fence polygon")
    rally = doc["rallyPoints"]
    if rally.get("version") != 1:
        if rally.get("version") != 2 or not isinstance(rally.get("points"), list):
            bad.append("rallyPoints needs version 2 and points")
        else:
            for p in rally["points"]:
                if not (isinstance(p, list) and len(p) == 3):
                    bad.append("rally point needs 3 values")
    m = doc["mission"]
    home = m.get("plannedHomePosition")
    if not (
        isinstance(home, list)
        and len(home) == 3
        and all(v is None or _number(v) for v in home)
    ):
        bad.append("plannedHomePosition must be 3 numbers or nulls")
    if not _number(m.get("firmwareType")):
        bad.append("firmwareType must be a number")
    if "version" in m and m["version"] != 2:
        bad.append("mission version must be 2 (MAVSDK)")
    for key in ("vehicleType", "cruiseSpeed", "hoverSpeed", "globalPlanAltitudeMode"):
        if key in m and not _number(m[key]):
            bad.append(f"{key} must be a number")
    items = m.get("items")
    if not isinstance(items, list):
        return [*bad, "items must be an array"]
    jump_ids = {i.get("doJumpId") for i in items if isinstance(i, dict)}
    for n, item in enumerate(items, start=1):
        where = f"item {n}"
        if not isinstance(item, dict):
            bad.append(f"{where} is not an object")
            continue
        if item.get("type") == "ComplexItem":
            if not isinstance(item.get("complexItemType"), str):
                bad.append(f"{where}: complexItemType must be a string")
            continue
        if item.get("type") != "SimpleItem":
            bad.append(f"{where}: type must be SimpleItem or ComplexItem")
            continue
        for key in ("command", "frame"):
            if not _number(item.get(key)):
                bad.append(f"{where}: {key} must be a number")
        if not isinstance(item.get("autoContinue"), bool):
            bad.append(f"{where}: autoContinue must be a boolean")
        params = item.get("params")
        if not (isinstance(params, list) and len(params) == 7):
            bad.append(f"{where}: params must have exactly 7 entries")
        elif not all(v is None or _number(v) for v in params):
            bad.append(f"{where}: params must be numbers or null")
        if "doJumpId" in item and not _number(item["doJumpId"]):
            bad.append(f"{where}: doJumpId must be a number")
        trio = ("Altitude", "AltitudeMode", "AMSLAltAboveTerrain")
        present = [k for k in trio if k in item]
        if present and len(present) != 3:
            bad.append(
                f"{where}: Altitude/AltitudeMode/AMSLAltAboveTerrain go together"
            )
        elif present and not (
            _number(item["Altitude"]) and _number(item["AltitudeMode"])
        ):
            bad.append(f"{where}: Altitude and AltitudeMode must be numbers")
        jump = item.get("command") == 177 and isinstance(params, list)
        if jump and params[0] not in jump_ids:
            bad.append(f"{where}: DO_JUMP target doJumpId {params[0]} not found")
    return bad


def our_export_problems(text: str, firmware: Firmware) -> list[str]:
    """Appendix A's stricter rules for files we write."""
    doc = json.loads(text, parse_constant=_no_constants)
    bad = qgc_loader_problems(text)
    m = doc["mission"]
    if m.get("version") != 2:
        bad.append("mission.version must be 2")
    if doc["geoFence"].get("version") != 2 or doc["rallyPoints"].get("version") != 2:
        bad.append("geoFence and rallyPoints must be version 2")
    if m["firmwareType"] != {"ardupilot": 3, "px4": 12}[firmware]:
        bad.append("wrong firmwareType")
    if m.get("globalPlanAltitudeMode") != 1:
        bad.append("globalPlanAltitudeMode must be 1 (relative)")
    home = m["plannedHomePosition"]
    if not all(_number(v) and math.isfinite(v) for v in home):
        bad.append("home must be a real position")
    items = m["items"]
    if [i.get("doJumpId") for i in items] != list(range(1, len(items) + 1)):
        bad.append("doJumpId must be the 1-based index")
    for n, item in enumerate(items, start=1):
        if item["type"] != "SimpleItem":
            bad.append(f"item {n}: only SimpleItems")
            continue
        if item["frame"] not in (0, 2, 3, 10):
            bad.append(f"item {n}: frame {item['frame']}")
        if item["command"] in POSITIONED and item["frame"] == 2:
            bad.append(f"item {n}: positioned command in frame 2")
        if item["command"] not in POSITIONED and item["frame"] != 2:
            bad.append(f"item {n}: DO/NAV-without-position command not in frame 2")
    if items and items[0]["command"] == 16 and items[0]["frame"] == 0:
        bad.append("home must not be an item")
    return bad


@pytest.mark.parametrize(
    "name",
    [
        "qgc_test_ArduPilotSITL-ArduCopter.plan",
        "qgc_custom_ce_geofence_rd_2.plan",
        "mavsdk_qgroundcontrol_sample.plan",
        "mavsdk_qgroundcontrol_sample_with_survey.plan",
    ],
)
def test_validator_accepts_the_qgc_fixtures(name: str) -> None:
    assert qgc_loader_problems((REAL / name).read_text(encoding="utf-8")) == []


@pytest.mark.parametrize(
    ("edit", "problem"),
    [
        (lambda d: d.pop("rallyPoints"), "rallyPoints must be an object"),
        (lambda d: d.update(rallyPoints={}), "rallyPoints needs version 2"),
        (lambda d: d.update(version=2), "version must be 1"),
        (lambda d: d["mission"]["items"][0].update(autoContinue=1), "boolean"),
        (lambda d: d["mission"]["items"][0]["params"].pop(), "exactly 7"),
        (lambda d: d["mission"]["items"][0].update(Altitude=20), "go together"),
    ],
)
def test_validator_catches_what_qgc_rejects(edit: Any, problem: str) -> None:
    doc = json.loads((REAL / "mavsdk_qgroundcontrol_sample.plan").read_text())
    for item in doc["mission"]["items"]:
        for k in ("Altitude", "AltitudeMode", "AMSLAltAboveTerrain"):
            item.pop(k, None)
    edit(doc)
    assert any(problem in p for p in qgc_loader_problems(json.dumps(doc)))


@pytest.fixture(scope="module")
def small_plan() -> Plan:
    path = ROOT / "missions" / "small.csv"
    scenario = read_scenario(path.read_bytes(), source=str(path))
    return solve(scenario, PlanParams(n_uavs=6), seed=0)


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_every_plan_we_write_passes(small_plan: Plan, firmware: Firmware) -> None:
    files = render_outputs(small_plan, firmware=firmware, kinds=("plan",))
    assert sorted(files) == [f"vehicle-{i}.plan" for i in range(1, 7)]
    for name, data in files.items():
        assert our_export_problems(data.decode(), firmware) == [], name


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_area_csv_with_12_uavs_passes_qgc_and_pymavlink(
    firmware: Firmware, tmp_path: Path
) -> None:
    """The acceptance run: every .plan passes the rules, pymavlink loads every .waypoints."""
    from pymavlink import mavwp

    path = ROOT / "missions" / "area.csv"
    scenario = read_scenario(path.read_bytes(), source=str(path))
    plan = solve(scenario, PlanParams(n_uavs=12), seed=0)
    files = render_outputs(plan, firmware=firmware, kinds=("plan", "waypoints"))
    assert len(files) == 24
    for name, data in files.items():
        if name.endswith(".plan"):
            assert our_export_problems(data.decode(), firmware) == [], name
            continue
        (tmp_path / name).write_bytes(data)
        loader = mavwp.MAVWPLoader()
        rows = len(data.decode().splitlines()) - 1
        assert loader.load(str(tmp_path / name)) == rows, name


def test_a_separated_plan_carries_each_vehicles_geofence(small_plan: Plan) -> None:
    """The .plan holds the inclusion polygon `gcs upload` sends the vehicle
    (QGroundControl uploads it with the mission); the real QGC fixture with
    fences passes the same rules."""
    from gcs.export import render_record
    from gcs.flight import FlightPlan
    from gcs.planning import safe_record
    from gcs.session import fences_of
    from planner.separation import SafetyParams
    from planner.timing import plan_timing

    record = safe_record(
        small_plan, plan_timing(small_plan), SafetyParams(), firmware="ardupilot"
    )
    fences = fences_of(FlightPlan(path=Path("plan.json"), record=record))
    files = render_record(record)
    for sysid, fence in fences.items():
        text = files[f"vehicle-{sysid}.plan"].decode()
        assert our_export_problems(text, "ardupilot") == []
        (poly,) = json.loads(text)["geoFence"]["polygons"]
        assert poly["inclusion"] is True
        got = [(round(lat * 1e7), round(lon * 1e7)) for lat, lon in poly["polygon"]]
        assert got == list(fence.vertices_e7)
    fixture = REAL / "qgc_custom_ce_geofence_rd_2.plan"
    assert qgc_loader_problems(fixture.read_text()) == []
