"""Every malformed input: one line FILE:LINE:COL: what; what to do, exit 2, no files."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from gcs.cli import main
from tests.conftest import DATA, MISSIONS

BAD = sorted((DATA / "bad").glob("*.csv"))
# Files that cannot carry their own "# expect:" comment.
EXPECT_OUTSIDE = {
    "empty.csv": "1:1: the file is empty",
    "utf16_encoding.csv": "1:1: byte 0xff is not valid UTF-8",
}


def _expected(path: Path) -> str:
    if path.name in EXPECT_OUTSIDE:
        return EXPECT_OUTSIDE[path.name]
    first = path.read_bytes().split(b"\n", 1)[0].decode("ascii")
    assert first.startswith("# expect: "), f"{path.name} lacks its expectation"
    return first.removeprefix("# expect: ")


def test_every_case_has_a_file() -> None:
    names = {p.stem for p in BAD}
    for case in (
        "missing_column", "extra_column", "lat_not_number", "lat_out_of_range",
        "lon_out_of_range", "no_home", "two_homes", "duplicate_names", "one_anchor",
        "two_anchors", "four_anchors", "orphan_anchor", "empty", "latin1_encoding",
        "anchors_on_target", "anchors_on_a_line", "anchors_two_at_one_point",
        "anchor_beyond_radio_range",
    ):  # fmt: skip
        assert case in names


@pytest.mark.parametrize("path", BAD, ids=[p.name for p in BAD])
def test_bad_csv_exits_2_with_one_located_line(
    path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code = main(["plan", str(path), "--uavs", "12", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    where, fragment = _expected(path).split(": ", 1)
    assert lines[0].startswith(f"gcs: error: {path}:{where}: ")
    assert fragment in lines[0]
    assert re.search(r": .+; .+", lines[0]), "message must say what and what to do"
    assert not out.exists(), "no partial output"


@pytest.mark.parametrize(
    ("flags", "fragment"),
    [
        (["--uavs", "10"], "not a positive multiple of 3"),
        (["--uavs", "0"], "not a positive multiple of 3"),
        (["--e-eta", "-5"], "e_eta"),
        (["--speed", "0"], "speed_m_s"),
        (["--home", "47.1"], "--home"),
        (["--home", "95,8"], "--home"),
        (["--seed", "-1"], "seed"),
    ],
)
def test_bad_parameters_exit_2(
    flags: list[str], fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code = main(["plan", str(MISSIONS / "small.csv"), "--out", str(out), *flags])
    err = capsys.readouterr().err
    assert code == 2
    assert fragment in err
    assert not out.exists()


def test_unknown_config_key_names_file_and_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "mission.toml"
    cfg.write_text("uavs = 6\nbatery = 5\n")
    out = tmp_path / "out"
    code = main(
        ["plan", str(MISSIONS / "small.csv"), "--config", str(cfg), "--out", str(out)]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert f"{cfg}:2: unknown setting 'batery'" in err
    assert not out.exists()


def test_a_config_nested_too_deeply_exits_2_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "mission.toml"
    cfg.write_text("uavs = " + "[" * 100_000 + "\n")
    out = tmp_path / "out"
    code = main(
        ["plan", str(MISSIONS / "small.csv"), "--config", str(cfg), "--out", str(out)]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert f"{cfg}: not valid TOML: nested too deeply" in err
    assert "Traceback" not in err
    assert not out.exists()


def test_missing_file_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["plan", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "o")])
    assert code == 2
    assert "no such file" in capsys.readouterr().err


RUN = ["run", str(MISSIONS / "small.csv"), "--out", "OUT"]
FLY = ["fly", "OUT"]


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        ([*RUN, "--truth-offset-m", "-5"], "--truth-offset-m must be a number >= 0"),
        ([*RUN, "--shadowing-db", "nan"], "--shadowing-db must be a number >= 0"),
        ([*RUN, "--settle-s", "-1"], "--settle-s must be a number >= 0"),
        ([*RUN, "--link-timeout", "0"], "--link-timeout must be a number > 0"),
        ([*FLY, "--position-hz", "-2"], "--position-hz must be a number > 0"),
        ([*FLY, "--reserve-j", "inf"], "--reserve-j must be a number >= 0"),
    ],
)
def test_bad_flight_flags_exit_2_before_anything_starts(
    argv: list[str], fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Refused before planning, connecting or starting the simulator."""
    out = tmp_path / "out"
    code = main([str(out) if a == "OUT" else a for a in argv])
    err = capsys.readouterr().err
    assert code == 2
    assert fragment in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--autopilot", "/nonexistent/arducopter"], "no executable ArduCopter SITL"),
        (
            ["--autopilot", "/nonexistent/arducopter", "--firmware", "px4"],
            "--autopilot flies ArduCopter SITL: plan with --firmware ardupilot",
        ),
    ],
)
def test_run_on_a_real_autopilot_refuses_before_writing_anything(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    extra: list[str],
    message: str,
) -> None:
    out = tmp_path / "out"
    argv = ["run", str(MISSIONS / "small.csv"), "--uavs", "6", "--out", str(out)]
    code = main([*argv, *extra])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("command", ["plan", "run"])
def test_out_under_a_file_exits_2_naming_it(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    afile = tmp_path / "afile"
    afile.write_text("not a folder\n")
    out = afile / "sub"
    argv = [command, str(MISSIONS / "small.csv"), "--uavs", "3", "--out", str(out)]
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert f"gcs: error: --out {out}: {afile} is a file, not a folder; " in err
    assert "Traceback" not in err
    assert afile.read_text() == "not a folder\n"
    assert sorted(tmp_path.iterdir()) == [afile], "no partial output"


def test_a_write_into_a_folder_under_a_file_writes_nothing(tmp_path: Path) -> None:
    """Every command writes through atomic_write_files (export, locate's
    fixes.*, calibrate's TOML): the bad folder is found before the first file."""
    from gcs.atomic import atomic_write_files
    from gcs.errors import UsageError

    afile = tmp_path / "afile"
    afile.write_bytes(b"")
    good = tmp_path / "good" / "a.csv"
    with pytest.raises(UsageError, match="afile is a file, not a folder"):
        atomic_write_files({good: b"a", afile / "sub" / "b.csv": b"b"})
    assert sorted(tmp_path.iterdir()) == [afile]
