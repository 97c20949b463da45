"""`gcs plan --accuracy-m`: the geometry chosen for an accuracy, end to end."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from gcs.accuracy import given_geometry
from gcs.cli import main
from tests.conftest import MISSIONS

AREA = str(MISSIONS / "area.csv")
# tdca: the search's own plan is quick, and the choice is what is tested here.
FAST = ["--uavs", "12", "--method", "tdca"]


def _worst(text: str) -> float:
    """The worst predicted error of the accuracy line (at the cruise layers)."""
    m = re.search(r"at the cruise layers \(CRLB[^)]*\): worst ([0-9.]+) m", text)
    assert m, text
    return float(m.group(1))


def test_plan_meets_the_accuracy_and_records_the_geometry(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main(["plan", AREA, *FAST, "--accuracy-m", "30", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert _worst(text) <= 30.0
    m = re.search(
        r"chose --anchor-radius ([0-9.]+) --altitude ([0-9.]+) --hover-s ([0-9.]+) "
        r"--e-p ([0-9.]+)",
        text,
    )
    assert m, text
    radius, altitude, hover, e_p = (float(v) for v in m.groups())
    p = json.loads((out / "plan.json").read_text())["parameters"]
    assert (p["anchor_radius_m"], p["altitude_m"], p["hover_s"]) == (
        radius,
        altitude,
        hover,
    )
    assert p["e_p_j"] == pytest.approx(e_p, abs=0.005)
    assert p["e_p_j"] == pytest.approx(308.71 * hover / 2.0)
    # the plain report line (every hover at --altitude) is within it too
    flat = re.search(r"predicted 1-sigma error \(CRLB[^)]*\): median [0-9.]+ m, "
                     r"worst ([0-9.]+) m", text)  # fmt: skip
    assert flat
    assert float(flat.group(1)) <= 30.0


def test_given_flags_stay_as_given(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    args = ["plan", AREA, *FAST, "--accuracy-m", "40", "--altitude", "100",
            "--hover-s", "2", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    assert _worst(capsys.readouterr().out) <= 40.0
    p = json.loads((out / "plan.json").read_text())["parameters"]
    assert (p["altitude_m"], p["hover_s"], p["e_p_j"]) == (100.0, 2.0, 308.71)


def test_an_impossible_accuracy_names_the_targets_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main(["plan", AREA, *FAST, "--accuracy-m", "5", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "--accuracy-m 5: 60 target(s) cannot reach" in err
    assert re.search(r"E[0-9]{2} [0-9.]+ m at best \(--anchor-radius [0-9.]+ "
                     r"--altitude [0-9.]+ --hover-s [0-9.]+\)", err)  # fmt: skip
    assert "nothing written" in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--accuracy-m", "-1"], "--accuracy-m must be"),
        (["--accuracy-m", "30", "--min-altitude-m", "200"], "no altitude to choose"),
        (["--accuracy-m", "30", "--anchors", "random"], "--anchors random"),
        (["--accuracy-m", "30", "--hover-s", "0"], "--hover-s > 0"),
    ],
)
def test_bad_accuracy_flags_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], needle: str
) -> None:
    out = tmp_path / "out"
    assert main(["plan", AREA, *FAST, *extra, "--out", str(out)]) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()


def test_help_explains_the_flag(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--accuracy-m A" in text
    assert "predicted 1-sigma error" in text
    assert "--min-altitude-m M" in text


def test_config_keys_count_as_given(tmp_path: Path) -> None:
    cfg = tmp_path / "mission.toml"
    cfg.write_text("altitude = 60\nuavs = 12\n")
    none = {"anchor_radius": None, "altitude": None, "hover_s": None}
    assert given_geometry(**none, config=None) == (False, False, False)
    assert given_geometry(**none, config=cfg) == (False, True, False)
    assert given_geometry(**(none | {"hover_s": 4.0}), config=cfg) == (
        False,
        True,
        True,
    )
