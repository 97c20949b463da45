"""`gcs import FILE [--show]`: every real fixture loads, every corrupt file exits 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.cli import main
from gcs.commands.import_ import read_mission_file
from gcs.errors import UsageError
from planner.errors import InvalidScenarioError

DATA = Path(__file__).resolve().parents[1] / "data"
REAL = sorted(p for p in (DATA / "real").iterdir() if p.name != "README.md")

# corrupt file -> (line named in the message, what the message says)
CORRUPT = {
    "plan_altitude_null.plan": (36, "item 2: altitude (param7) is null"),
    "plan_autocontinue_int.plan": (32, "autoContinue must be true or false"),
    "plan_bad_json.plan": (9, "not valid JSON"),
    "plan_empty_rallypoints.plan": (56, "rallyPoints is missing the required keys"),
    "plan_home_two_values.plan": (48, "plannedHomePosition must be"),
    "plan_latitude_nan.plan": (36, "item 2: latitude (param5) is NaN"),
    "plan_latitude_null.plan": (36, "item 2: latitude (param5) is null"),
    "plan_latitude_out_of_range.plan": (36, "latitude 95.0 is outside"),
    "plan_missing_firmware.plan": (9, "missing the required key 'firmwareType'"),
    "plan_missing_rallypoints.plan": (1, "missing the required key 'rallyPoints'"),
    "plan_param_string.plan": (36, "param1 must be a number or null, not '2s'"),
    "plan_params_6.plan": (36, "params must have 7 entries, got 6"),
    "plan_top_level_array.plan": (1, "holds a JSON object, not an array"),
    "plan_unknown_item_type.plan": (29, "type 'missionItem' is not"),
    "plan_unknown_mission_version.plan": (54, "mission version 3 is not supported"),
    "plan_unknown_version.plan": (60, "plan version 2 is not supported"),
    "plan_wrong_filetype.plan": (2, "fileType is 'Mission', expected 'Plan'"),
    "wpl_11_fields.waypoints": (4, "row has 11 fields, expected 12"),
    "wpl_altitude_nan.waypoints": (4, "item 2: field 11 (ALTITUDE) is nan"),
    "wpl_autocontinue_7.waypoints": (5, "AUTOCONTINUE) '7' is not an integer"),
    "wpl_command_not_integer.waypoints": (4, "COMMAND) '16.5' is not an integer"),
    "wpl_empty.waypoints": (1, "empty file"),
    "wpl_latitude_nan.waypoints": (4, "item 2: field 9 (LATITUDE) is nan"),
    "wpl_latitude_out_of_range.waypoints": (4, "latitude -135.3625 is outside"),
    "wpl_no_header.txt": (1, "expected a 'QGC WPL 110' header"),
    "wpl_non_numeric.waypoints": (4, "PARAM1) 'two' is not a number"),
    "wpl_not_utf8.waypoints": (4, "not UTF-8 text"),
    "wpl_unknown_version.waypoints": (1, "unknown version 'QGC WPL 130'"),
}


def test_every_corrupt_file_is_listed() -> None:
    assert {p.name for p in (DATA / "corrupt").iterdir()} == set(CORRUPT)


@pytest.mark.parametrize("path", REAL, ids=lambda p: p.name)
def test_every_real_fixture_imports(
    path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["import", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{path}: ")
    assert main(["import", str(path), "--show"]) == 0
    lines = capsys.readouterr().out.splitlines()
    n_items = len(read_mission_file(path).to_mission().items)
    assert lines[1].split()[:3] == ["seq", "cur", "frame"]
    assert len(lines) == 3 + n_items  # summary, header, rule, one row per item


def test_complex_items_are_skipped_with_a_warning(
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = DATA / "real" / "mavsdk_qgroundcontrol_sample_with_survey.plan"
    assert main(["import", str(path)]) == 0
    err = capsys.readouterr().err
    assert "warning" in err
    assert "ComplexItem 'survey'" in err
    assert str(path) in err


def test_show_numbers_items_for_the_firmware(
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = DATA / "real" / "ardupilot_autotest_copter_nav_delay.txt"
    assert main(["import", str(path), "--show"]) == 0
    rows = capsys.readouterr().out.splitlines()[3:]
    assert rows[0].split()[:5] == ["0", "1", "0", "16", "WAYPOINT"]  # home
    assert rows[1].split()[3:5] == ["22", "TAKEOFF"]
    assert main(["import", str(path), "--show", "--firmware", "px4"]) == 0
    rows = capsys.readouterr().out.splitlines()[3:]
    assert rows[0].split()[:5] == ["0", "1", "3", "22", "TAKEOFF"]
    assert "93 DELAY" in rows[2]


@pytest.mark.parametrize("name", sorted(CORRUPT))
def test_corrupt_files_name_their_line_and_exit_2(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    line, fragment = CORRUPT[name]
    path = DATA / "corrupt" / name
    with pytest.raises((InvalidScenarioError, UsageError)) as err:
        read_mission_file(path)
    assert str(err.value).startswith(f"{path}:{line}: ")
    assert fragment in str(err.value)
    assert main(["import", str(path)]) == 2
    message = capsys.readouterr().err
    assert f"{path}:{line}: " in message
    assert fragment in message
    assert "Traceback" not in message


def test_missing_file_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["import", str(tmp_path / "nope.plan")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_sysid_comes_from_our_file_names(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = DATA / "real" / "mavsdk_qgroundcontrol_sample.plan"
    path = tmp_path / "vehicle-7.plan"
    path.write_bytes(src.read_bytes())
    assert main(["import", str(path)]) == 0
    assert "for sysid 7" in capsys.readouterr().out


def test_fixture_copies_are_byte_exact() -> None:
    """tests/data/real holds the shared fixtures verbatim (SHA-256s in its README)."""
    import hashlib
    import re

    readme = (DATA / "real" / "README.md").read_text(encoding="utf-8")
    sums = dict(
        (name, digest)
        for digest, name in re.findall(r"^([0-9a-f]{64})  (\S+)$", readme, re.M)
    )
    assert set(sums) == {p.name for p in REAL}
    for path in REAL:
        assert hashlib.sha256(path.read_bytes()).hexdigest() == sums[path.name]


def test_calc_above_terrain_null_altitude_imports_with_a_warning(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """QGC writes params[6] = null for AltitudeMode 3 until it knows the terrain."""
    path = DATA / "real" / "qgc_test_ArduPilotSITL-ArduCopter.plan"
    assert main(["import", str(path)]) == 0
    err = capsys.readouterr().err
    assert "item 6 has AltitudeMode 3 (calc above terrain)" in err


@pytest.mark.parametrize("suffix", [".plan", ".waypoints"])
def test_more_items_than_mission_count_holds_exit_2(
    suffix: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """65 536 items do not fit MISSION_COUNT (uint16): refused before parsing them."""
    n = 65_536
    path = tmp_path / f"big{suffix}"
    if suffix == ".plan":
        item = (
            '{"autoContinue":true,"command":16,"doJumpId":1,"frame":3,'
            '"params":[0,0,0,null,47.4,8.5,20],"type":"SimpleItem"}'
        )
        path.write_text(
            '{"fileType":"Plan","geoFence":{"circles":[],"polygons":[],'
            '"version":2},"groundStation":"QGroundControl","mission":'
            '{"firmwareType":3,"items":['
            + ",".join([item] * n)
            + '],"plannedHomePosition":[47.4,8.5,500],"version":2},'
            '"rallyPoints":{"points":[],"version":2},"version":1}\n'
        )
        where = f"{path}:1: mission has {n} items"
    else:
        row = "0\t3\t16\t0\t0\t0\t0\t47.4\t8.5\t20\t1\n"
        path.write_text("QGC WPL 110\n" + "".join(f"{i}\t{row}" for i in range(n)))
        where = f"{path}:{n + 1}: {n} rows, more than the 65535 items"
    assert main(["import", str(path)]) == 2
    assert where in capsys.readouterr().err
