"""planner.missionfile: .plan / QGC WPL text <-> missions, and the real fixtures."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InvalidScenarioError
from planner.mission import home_item
from planner.missionfile import (
    GLOBAL_FRAMES,
    MAX_ITEMS,
    MissionFile,
    mission_to_plan,
    mission_to_wpl,
    parse_mission_file,
    parse_plan,
    parse_wpl,
)
from planner.types import Firmware, GeoPoint, Mission, MissionItem

DATA = Path(__file__).resolve().parents[1] / "data"
REAL = DATA / "real"
HOME = GeoPoint(lat_deg=-35.363261, lon_deg=149.16523, alt_m=584.0)


def load(name: str) -> MissionFile:
    path = REAL / name
    return parse_mission_file(path.read_text(encoding="utf-8"), source=str(path))


def same_float(a: float, b: float, tol: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= tol + 1e-12 * abs(a)


def assert_same_mission(a: Mission, b: Mission, *, tol: float) -> None:
    """Same items; lat/lon within 1e-7 deg (1 unit of x_e7), floats within tol."""
    assert a.sysid == b.sysid
    assert len(a.items) == len(b.items)
    for x, y in zip(a.items, b.items, strict=True):
        assert (x.seq, x.frame, x.command, x.current, x.autocontinue) == (
            y.seq,
            y.frame,
            y.command,
            y.current,
            y.autocontinue,
        )
        assert abs(x.x_e7 - y.x_e7) <= 1
        assert abs(x.y_e7 - y.y_e7) <= 1
        for name in ("param1", "param2", "param3", "param4", "z_m"):
            assert same_float(getattr(x, name), getattr(y, name), tol), name


# ---------------------------------------------------------------- real fixtures

# file -> (format, firmware, has home, number of items imported, notes mention)
EXPECTED = {
    "qgc_test_ArduPilotSITL-ArduCopter.plan": ("plan", "ardupilot", True, 11, None),
    "qgc_custom_ce_geofence_rd_2.plan": ("plan", "px4", True, 0, None),
    "mavsdk_qgroundcontrol_sample.plan": ("plan", "px4", True, 6, None),
    "mavsdk_qgroundcontrol_sample_with_survey.plan": ("plan", "px4", True, 1, "survey"),
    "ardupilot_autotest_DO_CHANGE_SPEED_mission.txt": ("wpl110", None, True, 9, None),
    "ardupilot_autotest_copter_nav_delay.txt": ("wpl110", None, True, 4, None),
    "ardupilot_autotest_TopOfTheWorldShort.waypoints": ("wpl110", None, True, 23, None),
    "mavsdk_mission_planner_sample.txt": ("wpl110", None, False, 4, "command 22"),
}


def test_every_fixture_is_listed() -> None:
    files = {p.name for p in REAL.iterdir() if p.name != "README.md"}
    assert files == set(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_real_fixture_imports(name: str) -> None:
    fmt, firmware, has_home, n_items, note = EXPECTED[name]
    f = load(name)
    assert f.format == fmt
    assert f.firmware == firmware
    assert (f.home is not None) == has_home
    assert len(f.items) == n_items
    assert [i.seq for i in f.items] == list(range(1, n_items + 1))
    if note is None:
        assert not [n for n in f.notes if "skipped" in n]
    else:
        assert any(note in n for n in f.notes)
    for fw in ("ardupilot", "px4"):
        mission = f.to_mission(sysid=7, firmware=fw)
        assert [i.seq for i in mission.items] == list(range(len(mission.items)))
        assert len(mission.items) == n_items + (fw == "ardupilot")


def test_qgc_arducopter_fixture_values() -> None:
    f = load("qgc_test_ArduPilotSITL-ArduCopter.plan")
    assert f.home == GeoPoint(lat_deg=-35.363261, lon_deg=149.16523, alt_m=584.0)
    takeoff, wp = f.items[0], f.items[1]
    assert (takeoff.command, takeoff.frame, takeoff.z_m) == (22, 3, 30.0)
    assert math.isnan(takeoff.param4)  # null -> NaN
    assert (wp.x_e7, wp.y_e7) == (-353497863, 1491817532)
    speed = f.items[2]
    assert (speed.command, speed.frame, speed.param2) == (178, 2, 10.0)
    terrain = f.items[5]  # CalcAboveTerrain item: params[6] is null
    assert terrain.frame == 0
    assert math.isnan(terrain.z_m)
    mission = f.to_mission(sysid=1)
    assert mission.items[0] == replace(home_item(f.home), current=1)


def test_wpl_fixture_values() -> None:
    f = load("ardupilot_autotest_copter_nav_delay.txt")  # CRLF
    assert f.home == GeoPoint(lat_deg=-35.363262, lon_deg=149.165237, alt_m=584.0)
    delay = f.items[2]
    assert (delay.command, delay.param1, delay.frame) == (93, 60.0, 0)
    top = load("ardupilot_autotest_TopOfTheWorldShort.waypoints")
    assert top.items[1].frame == 10
    assert top.items[1].x_e7 == 641641075


def test_atypical_mission_planner_sample() -> None:
    f = load("mavsdk_mission_planner_sample.txt")  # row 0 TAKEOFF, no final newline
    assert f.home is None
    assert f.items[0].command == 22
    assert f.items[0].x_e7 == 473978101
    assert f.items[-1].command == 20


def test_survey_is_skipped_and_named() -> None:
    f = load("mavsdk_qgroundcontrol_sample_with_survey.plan")
    assert len(f.items) == 1
    assert f.items[0].command == 530
    (note,) = [n for n in f.notes if "ComplexItem" in n]
    assert "'survey'" in note
    assert note.startswith("line ")


# ---------------------------------------------------------------- WPL reading


WPL = (
    "QGC WPL 110\n"
    "0\t1\t0\t16\t0\t0\t0\t0\t-35.363261\t149.165230\t584.0\t1\n"
    "1\t0\t3\t22\t0\t0\t0\tnan\t-35.363261\t149.165230\t20\t1\n"
    "2\t0\t3\t16\t2\t0\t0\tnan\t-35.3625\t149.1655\t20\t1\n"
)


@pytest.mark.parametrize(
    "variant",
    [
        WPL,
        WPL.replace("\n", "\r\n"),
        WPL.replace("\t", "  "),
        WPL.replace("\t", " \t "),
        WPL.rstrip("\n"),
        "# written by hand\n" + WPL.replace("\n1\t", "\n# takeoff\n\n1\t"),
        "\ufeff" + WPL,
    ],
    ids=["lf", "crlf", "spaces", "mixed", "no-final-newline", "comments", "bom"],
)
def test_wpl_variants_read_the_same(variant: str) -> None:
    base = parse_wpl(WPL, source="base")
    f = parse_mission_file(variant, source="v")
    assert f.home == base.home
    assert_same_mission(f.to_mission(), base.to_mission(), tol=0.0)


def test_wpl_120_has_no_home_row() -> None:
    f = parse_wpl(WPL.replace("QGC WPL 110", "QGC WPL 120"), source="x")
    assert f.format == "wpl120"
    assert f.home is None
    assert len(f.items) == 3


@pytest.mark.parametrize(
    ("text", "line", "fragment"),
    [
        ("", 1, "empty file"),
        ("QGC WPL 100\n", 1, "unknown version"),
        ("QGC WPL PB 110\n", 1, "unknown version"),
        ("hello\n", 1, "not a mission file"),
        (WPL + "3\t0\t3\t16\t0\t0\t0\t0\t1\t2\t3\n", 5, "11 fields"),
        (WPL + "3\t0\t3\tx\t0\t0\t0\t0\t1\t2\t3\t1\n", 5, "COMMAND"),
        (WPL + "3\t0\t3\t16\t0\t0\t0\t0\tinf\t2\t3\t1\n", 5, "not finite"),
        (WPL + "\n\n3\t0\t3\t16\t0\t0\t0\t0\t1\t200\t3\t1\n", 7, "longitude"),
    ],
)
def test_wpl_errors_name_the_line(text: str, line: int, fragment: str) -> None:
    with pytest.raises(InvalidScenarioError) as err:
        parse_mission_file(text, source="m.waypoints")
    assert err.value.line == line
    assert fragment in str(err.value)
    assert str(err.value).startswith(f"m.waypoints:{line}: ")


# ---------------------------------------------------------------- writing


def simple_mission(firmware: Firmware) -> Mission:
    items = [home_item(HOME)] if firmware == "ardupilot" else []
    items += [
        MissionItem(
            seq=0,
            frame=3,
            command=22,
            param4=math.nan,
            z_m=20.0,
            x_e7=-353632610,
            y_e7=1491652300,
        ),
        MissionItem(
            seq=0,
            frame=3,
            command=16,
            param1=2.0,
            z_m=20.0,
            x_e7=-353625000,
            y_e7=-1491655001,
        ),
        MissionItem(seq=0, frame=2, command=20),
    ]
    fixed = [replace(it, seq=i, current=int(i == 0)) for i, it in enumerate(items)]
    return Mission(sysid=3, items=tuple(fixed))


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_plan_text_follows_the_qgc_rules(firmware: Firmware) -> None:
    text = mission_to_plan(simple_mission(firmware), firmware=firmware, home=HOME)
    doc = json.loads(text, parse_constant=pytest.fail)  # no NaN / Infinity literals
    assert (doc["fileType"], doc["version"], doc["mission"]["version"]) == (
        "Plan",
        1,
        2,
    )
    assert doc["geoFence"]["version"] == 2
    assert doc["rallyPoints"] == {"points": [], "version": 2}
    assert doc["mission"]["firmwareType"] == (3 if firmware == "ardupilot" else 12)
    assert doc["mission"]["plannedHomePosition"] == [-35.363261, 149.16523, 584.0]
    items = doc["mission"]["items"]
    assert [i["command"] for i in items] == [22, 16, 20]  # home is not an item
    assert [i["doJumpId"] for i in items] == [1, 2, 3]
    assert all(len(i["params"]) == 7 and i["autoContinue"] is True for i in items)
    assert items[0]["params"][3] is None
    assert items[1]["params"][4:6] == [-35.3625, -149.1655001]


def test_wpl_text_layout() -> None:
    text = mission_to_wpl(simple_mission("px4"), firmware="px4", home=HOME)
    assert "\r" not in text
    assert text.endswith("\n")
    lines = text.splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [line.split("\t") for line in lines[1:]]
    assert all(len(r) == 12 for r in rows)
    assert rows[0] == [
        "0",
        "1",
        "0",
        "16",
        *["0.00000000"] * 4,
        "-35.36326100",
        "149.16523000",
        "584.000000",
        "1",
    ]
    assert rows[2][8:10] == ["-35.36250000", "-149.16550010"]
    assert rows[1][7] == "nan"
    assert [r[0] for r in rows] == ["0", "1", "2", "3"]


@pytest.mark.parametrize(
    ("value_e7", "text"),
    [
        (0, "0.00000000"),
        (-5, "-0.00000050"),
        (1800000000, "180.00000000"),
        (-353632610, "-35.36326100"),
        (473977420, "47.39774200"),
    ],
)
def test_latitudes_are_written_exactly(value_e7: int, text: str) -> None:
    item = MissionItem(seq=0, frame=3, command=16, x_e7=value_e7, current=1)
    mission = Mission(sysid=1, items=(item,))
    row = mission_to_wpl(mission, firmware="px4", home=HOME).splitlines()[2]
    assert row.split("\t")[8] == text


def test_writers_refuse_infinite_values() -> None:
    item = MissionItem(seq=0, frame=3, command=16, param1=math.inf, current=1)
    mission = Mission(sysid=1, items=(item,))
    with pytest.raises(InvalidScenarioError):
        mission_to_plan(mission, firmware="px4", home=HOME)
    with pytest.raises(InvalidScenarioError):
        mission_to_wpl(mission, firmware="px4", home=HOME)


# ---------------------------------------------------------------- round trips

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
floats = st.one_of(finite, st.just(math.nan))


@st.composite
def missions(draw: st.DrawFn, firmware: Firmware) -> tuple[Mission, GeoPoint]:
    home = GeoPoint(
        lat_deg=draw(st.floats(-89.9, 89.9)),
        lon_deg=draw(st.floats(-179.9, 179.9)),
        alt_m=draw(st.floats(-400, 8000)),
    )
    items = [replace(home_item(home), current=1)] if firmware == "ardupilot" else []
    for _ in range(draw(st.integers(0, 8))):
        frame = draw(st.sampled_from([0, 2, 3, 5, 6, 10, 11]))
        if frame in GLOBAL_FRAMES:
            x = draw(st.integers(-900_000_000, 900_000_000))
            y = draw(st.integers(-1_800_000_000, 1_800_000_000))
        else:
            x = draw(st.integers(-(2**31), 2**31 - 1))
            y = draw(st.integers(-(2**31), 2**31 - 1))
        items.append(
            MissionItem(
                seq=len(items),
                frame=frame,
                command=draw(st.integers(0, 65535)),
                autocontinue=draw(st.integers(0, 1)),
                param1=draw(floats),
                param2=draw(floats),
                param3=draw(floats),
                param4=draw(floats),
                x_e7=x,
                y_e7=y,
                # lat, lon and alt of a global-frame item must be finite
                z_m=draw(finite if frame in GLOBAL_FRAMES else floats),
                current=int(not items),
            )
        )
    return Mission(sysid=draw(st.integers(1, 255)), items=tuple(items)), home


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_random_missions_round_trip(firmware: Firmware, data: st.DataObject) -> None:
    mission, home = data.draw(missions(firmware))
    plan_text = mission_to_plan(mission, firmware=firmware, home=home)
    back = parse_plan(plan_text, source="x.plan")
    assert back.firmware == firmware
    assert back.home == home
    assert_same_mission(back.to_mission(sysid=mission.sysid), mission, tol=0.0)

    wpl_text = mission_to_wpl(mission, firmware=firmware, home=home)
    back = parse_wpl(wpl_text, source="x.waypoints")
    assert back.home is not None
    assert abs(back.home.lat_deg - home.lat_deg) <= 1e-7
    got = back.to_mission(sysid=mission.sysid, firmware=firmware)
    # 8 decimals for params, 6 for altitude: MP's precision, below float32's.
    assert_same_mission(got, mission, tol=1e-6)


@pytest.mark.parametrize("fmt", ["plan", "wpl"])
def test_twenty_thousand_items_parse(fmt: str) -> None:
    """Large files parse completely (timings: scripts/measure_import.py)."""
    n = 20_000
    items = [replace(home_item(HOME), current=1)] + [
        MissionItem(
            seq=i, frame=3, command=16, x_e7=473_977_420 + i, y_e7=85_455_940 - i,
            z_m=30.0 + i % 7,
        )
        for i in range(1, n + 1)
    ]  # fmt: skip
    mission = Mission(sysid=1, items=tuple(items))
    if fmt == "plan":
        text = mission_to_plan(mission, firmware="ardupilot", home=HOME)
    else:
        text = mission_to_wpl(mission, firmware="ardupilot", home=HOME)
    back = parse_mission_file(text, source=f"big.{fmt}")
    assert len(back.items) == n
    assert_same_mission(back.to_mission(sysid=1), mission, tol=0.0)


def test_to_mission_refuses_more_than_mission_count_holds() -> None:
    """65 535 file items + ArduPilot's home at seq 0 overflow MISSION_COUNT."""
    item = MissionItem(seq=1, frame=3, command=16, z_m=20.0)
    f = MissionFile(
        source="big.plan", format="plan", home=HOME, items=(item,) * MAX_ITEMS
    )
    assert len(f.to_mission(firmware="px4").items) == MAX_ITEMS
    with pytest.raises(
        InvalidScenarioError, match="65536 items as the ardupilot mission"
    ):
        f.to_mission(firmware="ardupilot")
