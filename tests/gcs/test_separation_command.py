"""`gcs plan` separation flags and outputs (issue 13), in process."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs.cli import main
from planner.worldfile import load_world
from tests.conftest import MISSIONS


def test_plan_prints_and_records_the_closest_approach(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = ["plan", str(MISSIONS / "small.csv"), "--uavs", "6", "--out", str(out)]
    assert main([*argv, "--world"]) == 0
    text = capsys.readouterr().out
    assert "closest planned approach: sysid" in text
    assert "max energy with safety" in text
    doc = json.loads((out / "plan.json").read_text())
    sf = doc["safety"]
    assert sf["min_separation_m"] == 10.0
    assert sf["ceiling_m"] == 120.0
    assert sf["closest_approach"]["distance_m"] >= 10.0 - 1e-9
    assert sf["conflicts"] == []
    assert sf["max_energy_j"] >= sf["baseline_max_energy_j"] - 1e3
    report = (out / "report.md").read_text()
    assert "## Separation" in report
    assert "Closest planned approach" in report
    # what `gcs fly` will check on each vehicle, in its own units
    assert "## Vehicle parameters" in report
    assert "| WPNAV_SPEED | 1000 | 10 m/s |" in report
    assert "| RTL_SPEED | 1000 (or 0) | 10 m/s |" in report
    assert "| RTL_ALT | 10000 or less | 100 m |" in report  # the lower layer
    # the world places every vehicle at its own launch point
    world = load_world((out / "world.json").read_text())
    launch = {p.sysid: p.position for p in world.launch}
    assert sorted(launch) == [1, 2, 3, 4, 5, 6]
    assert len({(q.lat_deg, q.lon_deg) for q in launch.values()}) == 6
    assert {v["sysid"]: v["launch"]["lat_deg"] for v in sf["vehicles"]} == {
        s: q.lat_deg for s, q in launch.items()
    }


def test_unseparable_plan_exits_1_naming_the_pair(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = ["plan", str(MISSIONS / "small.csv"), "--uavs", "6", "--out", str(out)]
    strict = ["--ceiling-m", "105", "--max-takeoff-delay-s", "0"]
    assert main([*argv, *strict]) == 1
    err = capsys.readouterr().err
    assert "closer than --min-separation-m 10" in err
    assert "sysid" in err
    assert "t=" in err
    assert not (out / "plan.json").exists()
    assert main([*argv, *strict, "--allow-conflicts"]) == 0
    assert json.loads((out / "plan.json").read_text())["safety"]["conflicts"]


def test_ceiling_below_the_altitude_is_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["plan", str(MISSIONS / "small.csv"), "--uavs", "6", "--out", str(tmp_path)]
    assert main([*argv, "--ceiling-m", "50"]) == 2
    assert (
        "leaves less than 5 m above the measurement altitude" in capsys.readouterr().err
    )


def test_safety_over_the_battery_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A battery the plan fits but the separated flight (climbs charged) does not."""
    out = tmp_path / "out"
    argv = ["plan", str(MISSIONS / "small.csv"), "--uavs", "6", "--out", str(out)]
    assert main(argv) == 0
    doc = json.loads((out / "plan.json").read_text())
    plan_max = max(v["energy_j"] for v in doc["vehicles"])
    safe_max = doc["safety"]["max_energy_j"]
    assert safe_max > plan_max
    battery = (plan_max + safe_max) / 2
    capsys.readouterr()
    assert main([*argv, "--out", str(tmp_path / "b"), "--e-eta", str(battery)]) == 1
    assert "with the safety measures" in capsys.readouterr().err
