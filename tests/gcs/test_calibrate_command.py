"""`gcs calibrate` and gcs.flight_log on synthetic tlogs of real MAVLink bytes."""

from __future__ import annotations

import argparse
import shutil
import struct
import tomllib
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.cli import main
from gcs.commands.options import add_plan_arguments, params_from_args
from gcs.errors import UsageError
from gcs.flight import load_flight_plan
from gcs.flight_log import flight_records_from_bytes, read_flight_records
from gcs.params import config_text
from planner.calibration import fit_energy_model
from planner.geo import LocalFrame
from tests.conftest import MISSIONS
from tests.flight_synth import Truth, fly

T0_US = 1_765_700_000_000_000
SPEEDUP = 4.0  # the vehicle clock runs 4x the log's, as a sped-up simulator
TRUTH = Truth(capacity_j=3300 * 3.6 * 12.6)  # BATT_CAPACITY 3300 mAh at 12.6 V
VOLTS = 12.6


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan") / "out"
    argv = ["plan", str(MISSIONS / "small.csv"), "--uavs", "6", "--iterations", "5"]
    assert main([*argv, "--out", str(out)]) == 0
    return out / "plan.json"


def _flight_dir(planned: Path, tmp_path: Path) -> Path:
    out = tmp_path / "flight"
    out.mkdir()
    shutil.copy(planned, out / "plan.json")
    return out


def tlog_bytes(
    out: Path,
    *,
    battery: bool = True,
    capacity: bool = False,
    grounded: bool = False,
    skip: tuple[int, ...] = (),
    booting: bool = False,
) -> bytes:
    """A whole fleet's synthetic flight as .tlog records (gcs frames included)."""
    fp = load_flight_plan(out)
    frame = LocalFrame(fp.home)
    records: list[tuple[int, bytes]] = []
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    for sysid in fp.sysids:
        if sysid in skip:
            continue
        mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        route = fp.plan.route(sysid)
        # Each at its own cruise layer, as the separated plan flies it.
        layer = fp.record.altitudes_m.get(sysid, fp.plan.params.altitude_m)
        pts = fly(
            TRUTH,
            route.waypoints_enu[:, :2].tolist(),
            altitude_m=layer,
            hold_s=2.0,
            dt_s=0.5,
        )
        enu = np.array([[p.east_m, p.north_m, p.alt_m] for p in pts])
        geo = frame.to_geodetic(enu)
        offset_us = sysid * 1000  # interleave the vehicles
        if capacity:
            msg = mavlink2.MAVLink_param_value_message(
                param_id=b"BATT_CAPACITY", param_value=3300.0,
                param_type=mavlink2.MAV_PARAM_TYPE_REAL32, param_count=1,
                param_index=0,
            )  # fmt: skip
            records.append((T0_US, bytes(msg.pack(mav))))
        if booting:  # ArduPilot before its EKF has a position: lat = lon = 0
            for t_ms in (100, 300, 500):
                msg = mavlink2.MAVLink_global_position_int_message(
                    t_ms, 0, 0, 0, 0, 0, 0, 0, 0
                )
                records.append((T0_US - 10_000_000 + t_ms, bytes(msg.pack(mav))))
        for k, p in enumerate(pts):
            stamp = T0_US + offset_us + round(p.time_s / SPEEDUP * 1e6)
            alt = 0.3 if grounded else p.alt_m
            msgs = [
                mavlink2.MAVLink_global_position_int_message(
                    time_boot_ms=round(p.time_s * 1000),
                    lat=round(geo[k, 0] * 1e7),
                    lon=round(geo[k, 1] * 1e7),
                    alt=round((fp.home.alt_m + alt) * 1000),
                    relative_alt=round(alt * 1000),
                    vx=0,
                    vy=0,
                    vz=0,
                    hdg=0,
                )
            ]
            if k % 2 == 0:
                msgs.append(
                    mavlink2.MAVLink_mission_current_message(seq=p.seq, total=9)
                )
            if battery and k % 2 == 0:
                used = p.energy_j / TRUTH.capacity_j
                msgs.append(
                    mavlink2.MAVLink_battery_status_message(
                        id=0,
                        battery_function=0,
                        type=1,
                        temperature=0x7FFF,
                        voltages=[round(VOLTS * 1000)] + [0xFFFF] * 9,
                        current_battery=-1,
                        current_consumed=round(p.energy_j / (3.6 * VOLTS)),
                        energy_consumed=int(p.energy_j / 100),
                        battery_remaining=round(100 * (1 - used)),
                    )
                )
            for msg in msgs:
                records.append((stamp, bytes(msg.pack(mav))))
            if k % 4 == 0:  # the gcs's own frames are in the log too
                hb = mavlink2.MAVLink_heartbeat_message(
                    type=6, autopilot=8, base_mode=0, custom_mode=0,
                    system_status=4, mavlink_version=3,
                )  # fmt: skip
                records.append((stamp, bytes(hb.pack(gcs))))
    records.sort(key=lambda r: r[0])
    return b"".join(struct.pack(">Q", t) + f for t, f in records)


def test_help_explains_the_model(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["calibrate", "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert "vertical-j-per-m x 2 x altitude" in text
    assert "BATTERY_STATUS" in text
    assert "--config mission.toml" in text


def test_records_from_a_tlog_map_the_vehicle_clock(
    planned: Path, tmp_path: Path
) -> None:
    out = _flight_dir(planned, tmp_path)
    fp = load_flight_plan(out)
    records, silent = flight_records_from_bytes(fp, tlog_bytes(out, skip=(6,)))
    assert silent == (6,)
    assert [r.sysid for r in records] == [1, 2, 3, 4, 5]
    r = records[0]
    assert r.takeoff_seq == 1
    assert r.return_seq == r.waypoint_seqs[-1] + 1
    pts = fly(
        TRUTH,
        fp.plan.route(1).waypoints_enu[:, :2].tolist(),
        altitude_m=fp.record.altitudes_m[1],
        dt_s=0.5,
    )
    assert r.samples[-1].time_s == pytest.approx(pts[-1].time_s, abs=1e-3)
    # energy interpolated between the 1 Hz hJ readings, on the vehicle clock
    mid = len(pts) // 2
    assert r.samples[mid].energy_consumed_j == pytest.approx(pts[mid].energy_j, abs=150)
    assert r.samples[mid].east_m == pytest.approx(pts[mid].east_m, abs=0.05)
    cal = fit_energy_model(records, hover_s=2.0, prior=fp.plan.params.energy)
    assert cal.model.move_j_per_m == pytest.approx(TRUTH.move_j_per_m, rel=0.01)
    assert cal.model.vertical_j_per_m == pytest.approx(
        TRUTH.vertical_j_per_m(100.0), rel=0.02
    )
    assert cal.model.measure_j == pytest.approx(TRUTH.hover_w * 2, rel=0.15)
    assert cal.max_abs_error_pct < 1.0


def test_each_record_climbs_to_its_own_cruise_layer(
    planned: Path, tmp_path: Path
) -> None:
    """The separated plan puts the vehicles on layers (100 and 110 m): each
    record's altitude, what the fitted vertical term multiplies, is its own."""
    out = _flight_dir(planned, tmp_path)
    fp = load_flight_plan(out)
    records, _ = flight_records_from_bytes(fp, tlog_bytes(out))
    layers = {r.sysid: r.altitude_m for r in records}
    assert layers == dict(fp.record.altitudes_m)
    assert sorted(set(layers.values())) == [100.0, 110.0]


def test_fixes_without_a_position_estimate_are_not_part_of_the_track(
    planned: Path, tmp_path: Path
) -> None:
    """A gcs that connects while an ArduPilot boots logs GLOBAL_POSITION_INT
    at lat = lon = 0: 5 000 km of 'flight' in the climb if taken as a fix."""
    out = _flight_dir(planned, tmp_path)
    fp = load_flight_plan(out)
    records, _ = flight_records_from_bytes(fp, tlog_bytes(out, booting=True))
    assert all(abs(x.north_m) < 10_000 for r in records for x in r.samples)
    cal = fit_energy_model(records, hover_s=2.0, prior=fp.plan.params.energy)
    assert cal.model.vertical_j_per_m == pytest.approx(
        TRUTH.vertical_j_per_m(100.0), rel=0.02
    )
    assert cal.max_abs_error_pct < 1.0


def test_calibrate_writes_a_mission_toml_that_plan_reads_back(
    planned: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = _flight_dir(planned, tmp_path)
    (out / "flight.tlog").write_bytes(tlog_bytes(out, capacity=True))
    toml = tmp_path / "mission.toml"
    toml.write_text('uavs = 6\nmethod = "tdca"\ne-mo = 1.0\n')
    assert main(["calibrate", str(out), "--out", str(toml)]) == 0
    text = capsys.readouterr().out
    assert "predicted kJ" in text
    assert "vertical-j-per-m" in text
    doc = tomllib.loads(toml.read_text())
    assert set(doc) == {"uavs", "method", "e-mo", "e-p", "e-eta",
                        "vertical-j-per-m", "hover-s"}  # fmt: skip
    assert doc["uavs"] == 6  # the file's own settings stay
    assert doc["method"] == "tdca"
    parser = argparse.ArgumentParser()
    add_plan_arguments(parser)
    params, _, _ = params_from_args(parser.parse_args(["--config", str(toml)]))
    e = params.energy
    assert e.move_j_per_m == doc["e-mo"]
    assert e.move_j_per_m == pytest.approx(TRUTH.move_j_per_m, rel=0.01)
    assert e.vertical_j_per_m == pytest.approx(TRUTH.vertical_j_per_m(100.0), rel=0.02)
    # BATT_CAPACITY x the flight's mean voltage (energy / charge)
    assert e.budget_j == pytest.approx(TRUTH.capacity_j, rel=0.01)
    assert params.method == "tdca"
    assert params.hover_s == 2.0
    report = (out / "calibration.md").read_text()
    assert "capacity parameter" in report


def test_a_second_plan_with_the_fitted_model_predicts_its_flight(
    planned: Path, tmp_path: Path
) -> None:
    out = _flight_dir(planned, tmp_path)
    (out / "flight.tlog").write_bytes(tlog_bytes(out))
    toml = tmp_path / "mission.toml"
    assert main(["calibrate", str(out), "--out", str(toml)]) == 0
    second = tmp_path / "second"
    argv = ["plan", str(MISSIONS / "small.csv"), "--uavs", "9", "--iterations", "5"]
    # a battery the synthetic fleet could fly this plan on (the flag wins); one
    # cruise layer (the ceiling at the altitude): the same 100 m for every
    # vehicle, as the first flight's fit was made on two
    flags = ["--config", str(toml), "--e-eta", "1e6", "--out", str(second),
             "--ceiling-m", "105"]  # fmt: skip
    assert main([*argv, *flags]) == 0
    (second / "flight.tlog").write_bytes(tlog_bytes(second))
    log = read_flight_records(second)
    fp = log.flight_plan
    for r in log.records:
        measured = r.samples[-1].energy_consumed_j - r.samples[0].energy_consumed_j
        assert fp.planned_energy_j[r.sysid] == pytest.approx(measured, rel=0.02)


def _no_output(out: Path, toml: Path) -> None:
    assert not toml.exists()
    assert not (out / "calibration.md").exists()


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("no-tlog", "flight.tlog: no such file"),
        ("empty", "flight.tlog: empty"),
        ("corrupt", "does not start a MAVLink frame"),
        ("no-battery", "sysid 1: no BATTERY_STATUS"),
        ("grounded", "sysid 1: never took off"),
        ("other", "no message from any planned vehicle"),
    ],
)
def test_bad_input_exits_2_and_writes_nothing(
    planned: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    case: str,
    message: str,
) -> None:
    out = _flight_dir(planned, tmp_path)
    tlog = out / "flight.tlog"
    if case == "empty":
        tlog.write_bytes(b"")
    elif case == "corrupt":
        tlog.write_bytes(b"\x00" * 8 + b"garbage, not a frame" * 4)
    elif case == "no-battery":
        tlog.write_bytes(tlog_bytes(out, battery=False))
    elif case == "grounded":
        tlog.write_bytes(tlog_bytes(out, grounded=True))
    elif case == "other":
        tlog.write_bytes(tlog_bytes(out, skip=(1, 2, 3, 4, 5, 6)) or _gcs_only())
    toml = tmp_path / "mission.toml"
    assert main(["calibrate", str(out), "--out", str(toml)]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert str(out) in err
    _no_output(out, toml)


def _gcs_only() -> bytes:
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    hb = mavlink2.MAVLink_heartbeat_message(
        type=6, autopilot=8, base_mode=0, custom_mode=0, system_status=4,
        mavlink_version=3,
    )  # fmt: skip
    return struct.pack(">Q", T0_US) + bytes(hb.pack(gcs))


def test_no_plan_json_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["calibrate", str(tmp_path), "--out", str(tmp_path / "m.toml")]) == 2
    assert "plan.json: no such file" in capsys.readouterr().err
    assert not (tmp_path / "m.toml").exists()


def test_a_bad_existing_mission_toml_is_refused_before_writing(
    planned: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = _flight_dir(planned, tmp_path)
    (out / "flight.tlog").write_bytes(tlog_bytes(out))
    toml = tmp_path / "mission.toml"
    toml.write_text("colour = 3\n")
    assert main(["calibrate", str(out), "--out", str(toml)]) == 2
    assert "unknown setting 'colour'" in capsys.readouterr().err
    assert toml.read_text() == "colour = 3\n"
    assert not (out / "calibration.md").exists()


def test_config_text_round_trips_through_the_config_reader(tmp_path: Path) -> None:
    toml = tmp_path / "m.toml"
    values = {"e-mo": 35.123456789, "vertical-j-per-m": 0.1 + 0.2, "uavs": 9,
              "method": "fair", "home": "47.1,8.2,400"}  # fmt: skip
    toml.write_text(config_text(values, header="fitted\nby a test"))
    parser = argparse.ArgumentParser()
    add_plan_arguments(parser)
    params, _, home = params_from_args(parser.parse_args(["--config", str(toml)]))
    assert params.energy.move_j_per_m == 35.123456789
    assert params.energy.vertical_j_per_m == 0.1 + 0.2
    assert params.n_uavs == 9
    assert home is not None
    assert home.alt_m == 400.0
    with pytest.raises(ValueError, match="not a mission parameter"):
        config_text({"colour": 1.0})
    # the flag works on the command line too
    args = parser.parse_args(["--vertical-j-per-m", "12.5"])
    assert params_from_args(args)[0].energy.vertical_j_per_m == 12.5


def test_usage_error_names_the_file(planned: Path, tmp_path: Path) -> None:
    out = _flight_dir(planned, tmp_path)
    with pytest.raises(UsageError, match=r"flight\.tlog"):
        read_flight_records(out)
