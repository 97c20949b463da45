"""``gcs refine`` end to end: a first ``gcs run``, then the second sortie over
loopback UDP against a ``python -m sitl`` child on the first's world.

The acceptance runs (``missions/area.csv``, 12 UAVs, 30 m truth offsets, 3 dB
of i.i.d. shadowing or the realistic radio preset) are marked ``slow``: two
full flights of 60 targets each, two to four minutes on a loaded machine.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.journal import read_journal
from gcs.plan_files import read_plan_file
from tests.conftest import MISSIONS

pytestmark = [pytest.mark.integration]


def run_first(out: Path, csv: str, *extra: str, radio: str = "iid") -> None:
    args = ["run", str(MISSIONS / csv), "--out", str(out), "--speedup", "50"]
    noise = ["--shadowing-db", "3"] if radio == "iid" else ["--radio", radio]
    assert main([*args, *noise, "--truth-offset-m", "30", *extra]) == 0


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_refine_small_end_to_end(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    first, second = tmp_path / "out", tmp_path / "out2"
    run_first(first, "small.csv", "--uavs", "6")
    capsys.readouterr()
    assert main(["refine", str(first), "--out", str(second)]) == 0
    printed = capsys.readouterr().out
    doc = json.loads((second / "refine.json").read_text())
    refined = doc["refined"]
    # the default threshold: the first quartile of the first fixes' 1-sigma errors
    errors = sorted(t["before_error_m"] for t in doc["targets"])
    quartile = errors[1] + 0.75 * (errors[2] - errors[1])  # 8 targets, linear
    assert doc["accuracy_m"] == pytest.approx(quartile, abs=2e-3)
    assert refined == [
        t["name"] for t in doc["targets"] if t["before_error_m"] > doc["accuracy_m"]
    ]
    assert 0 < len(refined) <= 6
    # the second plan flies only those, with their beacon numbers
    record1, record2 = read_plan_file(first), read_plan_file(second)
    assert [t.name for t in record2.plan.scenario.targets] == refined
    beacons = {t.name: t.beacon for t in record1.plan.scenario.targets}
    assert all(t.beacon == beacons[t.name] for t in record2.plan.scenario.targets)
    # every refined target merged its first samples with the second sortie's
    second_samples = read_journal(second / "measurements.jsonl").samples
    for t in doc["targets"]:
        heard = sum(
            s.hover and s.target == t["name"] and s.beacon == beacons[t["name"]]
            for s in second_samples
        )
        assert t["after_samples"] == t["before_samples"] + heard
        assert (heard > 0) == t["refined"]
        if t["refined"]:
            assert t["after_error_m"] < t["before_error_m"]
    # energy per vehicle of the second sortie, planned and as flown
    assert [v["sysid"] for v in doc["vehicles"]] == list(record2.sysids)
    for v in doc["vehicles"]:
        assert v["flown_j"] is not None
        assert v["flown_j"] > 0.5 * v["planned_j"]
    for name in ("plan.json", "world.json", "fixes.csv", "fixes.geojson", "refine.md"):
        assert (second / name).is_file()
    fixes = (second / "fixes.csv").read_text().splitlines()
    assert len(fixes) == 1 + len(record1.plan.scenario.targets)
    assert "worst fifth" in printed
    assert "planned kJ" in printed
    # the same world: every key but the launch points and the sortie number
    w1 = json.loads((first / "world.json").read_text())
    w2 = json.loads((second / "world.json").read_text())
    assert [p["sysid"] for p in w2.pop("launch")] == list(record2.sysids)
    assert w2.pop("sortie") == 1
    w1.pop("launch", None)
    assert w2 == w1
    # a threshold above every fix flies nothing and leaves OUT2 alone
    before = {p.name: p.stat().st_mtime_ns for p in second.iterdir()}
    args = ["refine", str(first), "--out", str(second), "--overwrite"]
    assert main([*args, "--accuracy-m", "1e6"]) == 0
    assert "nothing written" in capsys.readouterr().out
    assert {p.name: p.stat().st_mtime_ns for p in second.iterdir()} == before


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize("radio", ["iid", "realistic"])
def test_refine_cuts_the_worst_fifth_on_area(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], radio: str
) -> None:
    """Acceptance: the default threshold cuts the mean true error of the worst
    fifth of the targets by at least 40 %, and says what it cost per vehicle:
    under 3 dB of i.i.d. shadowing and under the realistic radio preset."""
    first, second = tmp_path / "out", tmp_path / "out2"
    run_first(first, "area.csv", "--uavs", "12", radio=radio)
    assert main(["refine", str(first), "--out", str(second)]) == 0
    doc = json.loads((second / "refine.json").read_text())
    truth = doc["truth"]
    capsys.readouterr()
    print(
        f"worst fifth {truth['worst_fifth_before_m']} -> "
        f"{truth['worst_fifth_after_m']} m, cut {truth['worst_fifth_cut']}"
    )
    assert len(truth["worst_fifth"]) == 12
    assert truth["worst_fifth_cut"] >= 0.40
    assert all(
        v["flown_j"] is not None and math.isfinite(v["flown_j"])
        for v in doc["vehicles"]
    )
