"""`gcs plan` end to end, in process."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.cli import main
from tests.conftest import DATA, MISSIONS


def test_plan_prints_table_and_writes_plan_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert (
        main(["plan", str(MISSIONS / "area.csv"), "--uavs", "12", "--out", str(out)])
        == 0
    )
    text = capsys.readouterr().out
    assert "sysid" in text
    assert "lower bound" in text
    assert "gap" in text
    rows = [
        line.split()
        for line in text.splitlines()
        if line.split()[:1] and line.split()[0].isdigit()
    ]
    assert [int(r[0]) for r in rows] == list(range(1, 13))
    doc = json.loads((out / "plan.json").read_text())
    assert doc["parameters"]["n_uavs"] == 12
    assert sum(len(v["visits"]) for v in doc["vehicles"]) == 3 * 60
    # the table's kJ column equals plan.json's energy
    assert [float(r[4]) for r in rows] == [
        round(v["energy_j"] / 1000, 1) for v in doc["vehicles"]
    ]


def test_same_input_and_seed_give_byte_identical_plan_json(tmp_path: Path) -> None:
    # fair's round budget makes it reproducible; the generous time limit keeps
    # a slow machine from cutting the search short.
    args = ["plan", str(MISSIONS / "with-anchors.csv"), "--uavs", "6", "--seed", "3",
            "--time-limit", "120"]  # fmt: skip
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b")]) == 0
    assert (tmp_path / "a" / "plan.json").read_bytes() == (
        tmp_path / "b" / "plan.json"
    ).read_bytes()


def test_infeasible_exits_1_writes_nothing_and_suggests_groups(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code = main(
        [
            "plan",
            str(MISSIONS / "area.csv"),
            "--uavs",
            "3",
            "--e-eta",
            "150000",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 1
    assert "exceed the battery" in err
    assert "sysid 1 needs" in err
    assert "--uavs" in err
    assert "fits" in err
    assert not out.exists()
    code = main(
        ["plan", str(MISSIONS / "area.csv"), "--uavs", "3", "--e-eta", "150000",
         "--out", str(out), "--allow-infeasible"]
    )  # fmt: skip
    assert code == 0
    assert json.loads((out / "plan.json").read_text())["summary"]["feasible"] is False


def test_a_target_beyond_the_battery_is_infeasible_exit_1_naming_what_fits(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 16 point 15: exit 1 (infeasible), not 2; --allow-infeasible plans it."""
    csv = DATA / "infeasible" / "out_of_battery_reach.csv"
    out = tmp_path / "out"
    code = main(["plan", str(csv), "--uavs", "3", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 1
    assert captured.out == ""
    assert captured.err.startswith(
        f"gcs: infeasible: {csv}:5: target FAR is 16.8 km from home: a round trip "
        "needs 444.3 kJ but the battery holds 300.0 kJ, enough for 11.4 km; "
        "1 of 2 targets is within reach: remove FAR, pass --e-eta 444267 (J) or "
        "more, or pass --allow-infeasible to plan anyway\n"
    )
    assert not out.exists()
    code = main(
        ["plan", str(csv), "--uavs", "3", "--out", str(out), "--allow-infeasible"]
    )
    err = capsys.readouterr().err
    assert code == 0
    assert (
        f"gcs: warning: {csv}:5: target FAR is 16.8 km from home, beyond the "
        "battery's reach (11.4 km); planned anyway (--allow-infeasible)"
    ) in err
    assert json.loads((out / "plan.json").read_text())["summary"]["feasible"] is False


def test_max_anchor_range_moves_the_radio_range_limit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv = DATA / "bad" / "anchor_beyond_radio_range.csv"
    out = tmp_path / "out"
    argv = ["plan", str(csv), "--uavs", "3", "--out", str(out)]
    assert main(argv) == 2
    assert "beyond --max-anchor-range 1000 m" in capsys.readouterr().err
    assert main([*argv, "--max-anchor-range", "6000"]) == 0
    assert (out / "plan.json").is_file()
    assert main([*argv, "--max-anchor-range", "5000"]) == 2
    assert "beyond --max-anchor-range 5000 m" in capsys.readouterr().err
    small = ["plan", str(MISSIONS / "small.csv"), "--uavs", "6", "--out", str(out)]
    assert main([*small, "--anchor-radius", "1200"]) == 2
    assert "--anchor-radius 1200 m at --altitude 100 m" in capsys.readouterr().err


def test_config_file_and_flag_precedence(tmp_path: Path) -> None:
    cfg = tmp_path / "mission.toml"
    cfg.write_text('uavs = 6\nmethod = "tdca-rand"\naltitude = 80\nhover_s = 3\n')
    out = tmp_path / "out"
    assert (
        main(
            [
                "plan",
                str(MISSIONS / "small.csv"),
                "--config",
                str(cfg),
                "--altitude",
                "60",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    params = json.loads((out / "plan.json").read_text())["parameters"]
    assert params["n_uavs"] == 6
    assert params["method"] == "tdca-rand"
    assert params["altitude_m"] == 60.0
    assert params["hover_s"] == 3.0


def test_a_written_scenario_plans_where_the_papers_draw_would_not(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Seed 0 of 60 targets draws two anchors 0.6 m apart; gcs scenario draws
    that target again, so gcs plan takes the file."""
    csv = tmp_path / "s.csv"
    assert main(["scenario", "--targets", "60", "--seed", "0", "-o", str(csv)]) == 0
    out = tmp_path / "o"
    assert (
        main(["plan", str(csv), "--uavs", "12", "--method", "tdca", "--out", str(out)])
        == 0
    )
    capsys.readouterr()
    assert (out / "plan.json").is_file()


def test_scenario_command_is_seeded(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["scenario", "--targets", "12", "--seed", "9"]) == 0
    first = capsys.readouterr().out
    assert (
        main(
            [
                "scenario",
                "--targets",
                "12",
                "--seed",
                "9",
                "-o",
                str(tmp_path / "s.csv"),
            ]
        )
        == 0
    )
    assert (tmp_path / "s.csv").read_text() == first
    assert first.count("\ntarget,") == 12
    assert first.count("\nanchor,") == 36
    assert (
        main(
            [
                "plan",
                str(tmp_path / "s.csv"),
                "--uavs",
                "6",
                "--out",
                str(tmp_path / "o"),
            ]
        )
        == 0
    )


def test_console_script_help_runs() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "gcs", "plan", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0
    assert "--uavs" in done.stdout
    assert "--config" in done.stdout


def test_outputs_are_world_readable(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert (
        main(["plan", str(MISSIONS / "small.csv"), "--uavs", "6", "--out", str(out)])
        == 0
    )
    for path in out.iterdir():
        assert path.stat().st_mode & 0o777 == 0o644, path.name


def test_time_limit_stop_leaves_room_for_what_follows_the_search(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The search is told to stop 5 % before the limit: after its last poll
    the plan still allocates a group and builds the routes, and the whole
    plan must fit in ``--time-limit``."""
    import time as time_module

    from gcs.params import time_limit_stop
    from planner.types import PlanParams

    now = [100.0]
    monkeypatch.setattr(time_module, "monotonic", lambda: now[0])
    stop = time_limit_stop(PlanParams(time_limit_s=1.0))
    now[0] = 100.94
    assert not stop(0)
    now[0] = 100.951
    assert stop(0)


def _plan(out: Path, *flags: str) -> int:
    return main(["plan", str(MISSIONS / "small.csv"), "--out", str(out), *flags])


def test_a_smaller_replan_removes_the_earlier_vehicle_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert _plan(out, "--uavs", "6") == 0
    (out / "vehicle-7.plan.bak").write_text("mine")  # not our naming: kept
    capsys.readouterr()
    assert _plan(out, "--uavs", "3") == 0
    err = capsys.readouterr().err
    names = {p.name for p in out.iterdir()}
    assert {n for n in names if n.startswith("vehicle-")} == {
        *(f"vehicle-{i}.{ext}" for i in (1, 2, 3) for ext in ("plan", "waypoints")),
        "vehicle-7.plan.bak",
    }
    for i in (4, 5, 6):
        assert f"removed stale {out / f'vehicle-{i}.plan'}" in err
        assert f"removed stale {out / f'vehicle-{i}.waypoints'}" in err


def test_a_replan_without_world_removes_the_earlier_world_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert _plan(out, "--uavs", "3", "--world") == 0
    assert (out / "world.json").is_file()
    capsys.readouterr()
    assert _plan(out, "--uavs", "3") == 0
    assert not (out / "world.json").exists()
    assert f"removed stale {out / 'world.json'}" in capsys.readouterr().err


def test_an_earlier_flight_is_refused_without_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert _plan(out, "--uavs", "6") == 0
    (out / "measurements.jsonl").write_text('{"flight": 1}\n')
    (out / "flight.tlog").write_bytes(b"\x00tlog")
    (out / "fixes.csv").write_text("target_id\n")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    assert _plan(out, "--uavs", "3") == 2
    err = capsys.readouterr().err
    assert (
        f"--out {out} holds an earlier flight's measurements.jsonl and flight.tlog; "
        in err
    )
    assert "--overwrite" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before, "unchanged"

    assert _plan(out, "--uavs", "3", "--overwrite") == 0
    err = capsys.readouterr().err
    for name in ("measurements.jsonl", "flight.tlog", "fixes.csv", "vehicle-6.plan"):
        assert not (out / name).exists()
        assert f"removed stale {out / name}" in err
    assert json.loads((out / "plan.json").read_text())["parameters"]["n_uavs"] == 3


@pytest.mark.parametrize(
    ("flag", "value", "says"),
    [
        ("--climb-speed", "0", "--climb-speed must be > 0"),
        ("--descent-speed", "-1", "--descent-speed must be > 0"),
        ("--land-speed", "nan", "--land-speed"),
        ("--land-alt-low", "-3", "--land-alt-low must be >= 0"),
        ("--rtl-loiter-s", "-1", "--rtl-loiter-s must be >= 0"),
        (
            "--takeoff-tolerance-s",
            "61",
            "--takeoff-tolerance-s must be between 0 and 60",
        ),
    ],
)
def test_a_timeline_the_vehicles_cannot_fly_is_refused_by_its_flag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str, value: str, says: str
) -> None:
    out = tmp_path / "out"
    assert _plan(out, "--uavs", "6", flag, value) == 2
    assert says in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("extra", [[], ["--accuracy-m", "30"]])
def test_plan_computes_the_predicted_accuracy_once(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    extra: list[str],
) -> None:
    """The summary line, report.md's section and table and the
    ``--accuracy-m`` check share one bound (25 s of CPU and 750 MiB at
    10 000 targets before it was shared)."""
    import gcs.report

    calls: list[int] = []
    real = gcs.report.plan_crlb

    def counted(*args: object, **kw: object) -> object:
        calls.append(1)
        return real(*args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(gcs.report, "plan_crlb", counted)
    out = tmp_path / "out"
    argv = ["plan", str(MISSIONS / "area.csv"), "--uavs", "12", "--out", str(out)]
    assert main([*argv, *extra]) == 0
    assert calls == [1]
    lines = capsys.readouterr().out.splitlines()
    summary = next(line for line in lines if line.startswith("predicted 1-sigma"))
    assert summary in (out / "report.md").read_text()
    if extra:  # the accuracy check's worst is the summary's
        worst = summary.split("worst ")[1].split(" m")[0]
        check = next(line for line in lines if "at the cruise layers (CRLB" in line)
        assert f"worst {worst} m" in check


def test_the_flights_gcs_fly_kept_are_flight_data_too(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An earlier flight that a later one moved aside (measurements.1.jsonl,
    flight.1.tlog) is refused like the latest, and removed with --overwrite."""
    out = tmp_path / "out"
    assert _plan(out, "--uavs", "6") == 0
    (out / "measurements.1.jsonl").write_text('{"flight": 1}\n')
    (out / "flight.1.tlog").write_bytes(b"\x00tlog")
    capsys.readouterr()
    assert _plan(out, "--uavs", "3") == 2
    err = capsys.readouterr().err
    assert (
        f"--out {out} holds an earlier flight's flight.1.tlog and "
        "measurements.1.jsonl; " in err
    )
    assert _plan(out, "--uavs", "3", "--overwrite") == 0
    err = capsys.readouterr().err
    for name in ("measurements.1.jsonl", "flight.1.tlog"):
        assert not (out / name).exists()
        assert f"removed stale {out / name}" in err


def test_the_round_budget_follows_the_time_limit_unless_given(tmp_path: Path) -> None:
    from gcs.params import resolve_params

    params, _, _ = resolve_params({"time-limit": 3.0})
    assert (params.iterations, params.round_budget) == (None, 600)
    params, _, _ = resolve_params({"time-limit": 3.0, "iterations": 5})
    assert params.round_budget == 5
    config = tmp_path / "mission.toml"
    config.write_text("iterations = 40\n")
    params, _, _ = resolve_params({"time-limit": 3.0}, config=config)
    assert params.round_budget == 40
