"""The hostile-input corpus: every file in ``tests/data/hostile/``
through the command line, in process.

A targets CSV goes through ``gcs plan``, a mission file through ``gcs
import --show``; each must exit 2 with one line naming the file and where in
it, print nothing on stdout, and write nothing. (The everyday malformed CSVs
are ``tests/data/bad/``, the corrupt mission files ``tests/data/corrupt/``.)
"""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.cli import main
from tests.conftest import DATA

HOSTILE = DATA / "hostile"

# file -> (where: LINE:COL for CSVs, LINE for mission files; what the message says)
EXPECT: dict[str, tuple[str, str]] = {
    # names: control characters and bidirectional-text controls
    "name_nul.csv": ("3:9", "holds U+0000, a control character"),
    "name_rtl_override.csv": ("3:11", "holds U+202E, a bidirectional-text control"),
    "name_isolate_in_anchor.csv": ("4:8", "holds U+2066, a bidirectional-text"),
    "name_nel_inside.csv": ("3:9", "holds U+0085, a control character"),
    "name_form_feed_padding.csv": ("3:8", "holds U+000C, a control character"),
    # numbers
    "lat_null.csv": ("3:12", "latitude 'null' is not a number"),
    "lat_minus_nan.csv": ("3:12", "latitude '-NaN' is not a number"),
    "lat_1e300.csv": ("3:12", "latitude 1e300 is outside -90..90"),
    "anchor_alt_1e300.csv": ("4:27", "altitude 1e300 is outside -1000..10000 m"),
    "number_with_nul.csv": ("3:12", "latitude '47.4012\\x00' is not a number"),
    # the shape of the file
    "header_2000_columns.csv": ("1:1", "header is 'kind,name,lat,lon,alt,x,x,"),
    "vertical_tab_line_ends.csv": ("1:1", "U+000B does not end a line"),
    # .plan
    "plan_truncated.plan": ("49", "not valid JSON"),
    "plan_nul_in_string.plan": ("8", "not valid JSON: Invalid control character"),
    "plan_nested_5000.plan": ("1", "JSON nested too deeply"),
    "plan_home_nan.plan": ("48", "plannedHomePosition: lat_deg must be a finite"),
    "plan_home_alt_1e300.plan": ("48", "altitude 1e+300 does not fit the float32"),
    "plan_longitude_null.plan": ("36", "item 2: longitude (param6) is null"),
    "plan_altitude_1e300.plan": ("36", "item 2: param7 1e+300 does not fit"),
    "plan_param_infinity.plan": ("36", "item 2: param1 inf does not fit"),
    "plan_items_object.plan": ("14", "'items' must be an array"),
    "plan_params_booleans.plan": ("20", "param1 must be a number or null, not a"),
    "plan_command_1e300.plan": ("33", "'command' is 1e+300, not an integer"),
    "plan_frame_string.plan": ("35", "'frame' must be a number, not '3'"),
    # QGC WPL
    "wpl_index_huge.waypoints": ("3", "(INDEX) '4294967296' is not an integer"),
    "wpl_altitude_1e300.waypoints": ("3", "(ALTITUDE) 1e+300 does not fit"),
    "wpl_param_minus_inf.waypoints": ("3", "(PARAM1) '-inf' is not finite"),
    "wpl_home_nan.waypoints": ("2", "home row: lat_deg must be a finite number"),
    "wpl_nul_bytes.waypoints": ("3", "(LATITUDE) '47.4012\\x00' is not a number"),
    "wpl_latitude_null.waypoints": ("3", "(LATITUDE) 'null' is not a number"),
}


def test_every_hostile_file_has_an_expectation() -> None:
    assert {p.name for p in HOSTILE.iterdir()} == set(EXPECT)


@pytest.mark.parametrize("name", sorted(EXPECT))
def test_hostile_file_exits_2_naming_the_file_and_writes_nothing(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = HOSTILE / name
    out = tmp_path / "out"
    if path.suffix == ".csv":
        argv = ["plan", str(path), "--uavs", "3", "--out", str(out)]
    else:
        argv = ["import", str(path), "--show"]
    code = main(argv)
    captured = capsys.readouterr()
    assert code == 2, captured.err
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    where, fragment = EXPECT[name]
    assert lines[0].startswith(f"gcs: error: {path}:{where}: "), lines[0]
    assert fragment in lines[0]
    assert len(lines[0]) < 400 + len(str(path)), "one readable line, not the file"
    assert lines[0].isprintable(), "the message shows no raw control character"
    assert "Traceback" not in captured.err
    assert not out.exists()
    assert sorted(tmp_path.iterdir()) == []


DEEP = "[" * 100_000  # deeper than json's decoder stack: RecursionError inside


def test_json_nested_too_deeply_is_bad_input_in_every_json_reader(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from gcs.journal import JournalError, read_journal
    from planner.errors import InvalidScenarioError
    from planner.planfile import read_plan_record
    from planner.worldfile import load_world
    from sitl.errors import WorldFileError
    from sitl.world import load_world as sitl_load_world

    with pytest.raises(InvalidScenarioError, match=r"^p\.json:1:1: not valid JSON"):
        read_plan_record(DEEP, source="p.json")
    with pytest.raises(InvalidScenarioError, match=r"^w\.json:1:1: not valid JSON"):
        load_world(DEEP, source="w.json")
    world = tmp_path / "world.json"
    world.write_text(DEEP, encoding="utf-8")
    with pytest.raises(WorldFileError, match=r"\(json\): not JSON at line 1 column 1"):
        sitl_load_world(world)
    journal = tmp_path / "measurements.jsonl"
    journal.write_text(DEEP + "\n", encoding="utf-8")
    with pytest.raises(JournalError, match=r"measurements\.jsonl:1: not JSON"):
        read_journal(journal)
    # and through the command line: one line, exit 2, nothing written
    out = tmp_path / "out"
    out.mkdir()
    (out / "plan.json").write_text(DEEP, encoding="utf-8")
    assert main(["export", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"gcs: error: {out / 'plan.json'}:1:1: not valid JSON")
    assert sorted(p.name for p in out.iterdir()) == ["plan.json"]
