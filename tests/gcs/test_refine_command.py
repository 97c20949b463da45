"""``gcs refine``'s refusals, checked before anything is planned, flown or written.

The first sortie here is planned by ``gcs plan --world`` and its flight
synthesised (tests/gcs/test_refine.py's forward model), then located by
``gcs locate``: everything ``gcs refine`` reads, without a simulator.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.journal import sample_to_line
from gcs.plan_files import read_plan_file
from planner.worldfile import load_world
from tests.conftest import MISSIONS
from tests.gcs.test_refine import synthesise


@pytest.fixture(scope="module")
def first_sortie(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("refine") / "out"
    args = ["plan", str(MISSIONS / "small.csv"), "--uavs", "6", "--out", str(out)]
    assert (
        main([*args, "--world", "--shadowing-db", "3", "--truth-offset-m", "30"]) == 0
    )
    record = read_plan_file(out)
    world = load_world((out / "world.json").read_text())
    samples = synthesise(record, world, sigma_db=3.0, seed=5)
    (out / "measurements.jsonl").write_text("".join(map(sample_to_line, samples)))
    assert main(["locate", str(out)]) == 0
    return out


@pytest.fixture
def first(first_sortie: Path, tmp_path: Path) -> Path:
    out = tmp_path / "first"
    shutil.copytree(first_sortie, out)
    return out


def refine(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(["refine", *args])
    got = capsys.readouterr()
    return code, got.out, got.err


def test_help_explains_the_threshold(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["refine", "--help"])
    assert exit_info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--accuracy-m A" in text
    assert "first quartile" in text
    assert "both sorties" in text


def test_nothing_above_the_threshold_flies_nothing(
    capsys: pytest.CaptureFixture[str], first: Path, tmp_path: Path
) -> None:
    out2 = tmp_path / "second"
    code, out, _err = refine(
        capsys, str(first), "--out", str(out2), "--accuracy-m", "1e6"
    )
    assert code == 0
    assert "no second sortie needed, nothing written" in out
    assert not out2.exists()


@pytest.mark.parametrize("value", ["-1", "nan", "inf"])
def test_bad_accuracy_is_refused(
    capsys: pytest.CaptureFixture[str], first: Path, tmp_path: Path, value: str
) -> None:
    code, _out, err = refine(
        capsys, str(first), "--out", str(tmp_path / "o2"), f"--accuracy-m={value}"
    )
    assert code == 2
    assert "--accuracy-m must be a number >= 0" in err


def test_no_fixes_is_refused_naming_gcs_locate(
    capsys: pytest.CaptureFixture[str], first: Path, tmp_path: Path
) -> None:
    (first / "fixes.csv").unlink()
    code, _out, err = refine(capsys, str(first), "--out", str(tmp_path / "o2"))
    assert code == 2
    assert "fixes.csv: no such file" in err
    assert f"gcs locate {first}" in err
    assert not (tmp_path / "o2").exists()


def test_no_journal_is_refused(
    capsys: pytest.CaptureFixture[str], first: Path, tmp_path: Path
) -> None:
    (first / "measurements.jsonl").unlink()
    code, _out, err = refine(capsys, str(first), "--out", str(tmp_path / "o2"))
    assert code == 2
    assert "measurements.jsonl" in err


def test_no_world_is_refused(
    capsys: pytest.CaptureFixture[str], first: Path, tmp_path: Path
) -> None:
    (first / "world.json").unlink()
    code, _out, err = refine(capsys, str(first), "--out", str(tmp_path / "o2"))
    assert code == 2
    assert "no world.json" in err
    assert "--world" in err


def test_no_plan_is_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    code, _out, err = refine(
        capsys, str(tmp_path / "empty"), "--out", str(tmp_path / "o2")
    )
    assert code == 2
    assert "plan.json: no such file" in err


def test_an_existing_out2_is_refused_without_overwrite(
    capsys: pytest.CaptureFixture[str], first: Path, tmp_path: Path
) -> None:
    out2 = tmp_path / "second"
    out2.mkdir()
    (out2 / "keep.txt").write_text("mine")
    code, _out, err = refine(capsys, str(first), "--out", str(out2))
    assert code == 2
    assert "exists and holds 1 file(s)" in err
    assert "--overwrite" in err
    assert (out2 / "keep.txt").read_text() == "mine"


def test_out2_may_not_be_the_first_folder(
    capsys: pytest.CaptureFixture[str], first: Path
) -> None:
    before = sorted(p.name for p in first.iterdir())
    code, _out, err = refine(capsys, str(first), "--out", str(first), "--overwrite")
    assert code == 2
    assert "is the first sortie's folder" in err
    assert sorted(p.name for p in first.iterdir()) == before


def test_out2_under_a_file_is_refused(
    capsys: pytest.CaptureFixture[str], first: Path, tmp_path: Path
) -> None:
    (tmp_path / "file").write_text("x")
    code, _out, err = refine(capsys, str(first), "--out", str(tmp_path / "file" / "o"))
    assert code == 2
    assert "is a file, not a folder" in err


def test_a_second_sortie_is_not_refined_again(
    capsys: pytest.CaptureFixture[str], first: Path, tmp_path: Path
) -> None:
    (first / "refine.json").write_text("{}")
    code, _out, err = refine(capsys, str(first), "--out", str(tmp_path / "o2"))
    assert code == 2
    assert "is a second sortie" in err


def test_fixes_of_another_plan_are_refused(
    capsys: pytest.CaptureFixture[str], first: Path, tmp_path: Path
) -> None:
    rows = (first / "fixes.csv").read_text().splitlines()
    (first / "fixes.csv").write_text("\n".join(rows[:-1]) + "\n")  # one target short
    code, _out, err = refine(capsys, str(first), "--out", str(tmp_path / "o2"))
    assert code == 2
    assert "no fix of target" in err


def test_bad_uavs_is_refused_before_writing(
    capsys: pytest.CaptureFixture[str], first: Path, tmp_path: Path
) -> None:
    out2 = tmp_path / "o2"
    code, _out, err = refine(capsys, str(first), "--out", str(out2), "--uavs", "4")
    assert code == 2
    assert "not a positive multiple of 3" in err
    assert not out2.exists()
