"""`gcs locate` end to end: plan, synthesise the flight's RSSI, locate, compare.

The RSSI here comes from a forward model written in this test (pymap3d for
geodesy, eq. 1 spelled out), independent of planner.localize and of sitl, so
a sign or unit error in the localization cannot cancel out.
"""

from __future__ import annotations

import csv
import json
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.cli import main
from tests.conftest import MISSIONS

HZ = 5
SAMPLES_PER_HOVER = 10


def plan_small(out: Path, *extra: str) -> None:
    args = ["plan", str(MISSIONS / "small.csv"), "--uavs", "6", "--out", str(out)]
    assert main([*args, "--world", *extra]) == 0


def forward_dbm(d_m: float, radio: dict[str, float]) -> float:
    return radio["p0_dbm"] - 10.0 * radio["exponent"] * math.log10(
        max(d_m, radio["d0_m"]) / radio["d0_m"]
    )


def synthesise(
    out: Path, *, sigma_db: float = 0.0, seed: int = 0
) -> list[dict[str, Any]]:
    """Journal records for every hover of the plan, plus some noise in the data:
    samples of other beacons heard in a hover and samples while transiting."""
    plan = json.loads((out / "plan.json").read_text())
    world = json.loads((out / "world.json").read_text())
    home = world["home"]
    rng = np.random.default_rng(seed)
    visits = {
        (v["sysid"], x["target_index"], x["anchor"]): x
        for v in plan["vehicles"]
        for x in v["visits"]
    }
    beacons = world["beacons"]
    records: list[dict[str, Any]] = []
    for k, e in enumerate(plan["missions"]["waypoint_map"]):
        wp = visits[(e["sysid"], e["target_index"], e["anchor"])]
        # What GLOBAL_POSITION_INT carries: 1e-7 deg, mm.
        lat = round(wp["lat_deg"] * 1e7) / 1e7
        lon = round(wp["lon_deg"] * 1e7) / 1e7
        alt = round(wp["alt_m"] * 1000) / 1000
        for j in range(SAMPLES_PER_HOVER):
            t_ms = 10_000 * k + 1000 * j // HZ
            for b in beacons:
                east, north, up = pymap3d.geodetic2enu(
                    b["lat_deg"], b["lon_deg"], home["alt_m"] + b["alt_m"],
                    lat, lon, home["alt_m"] + alt,
                )  # fmt: skip
                d = math.sqrt(east**2 + north**2 + up**2)
                if d > world["range_m"]:
                    continue
                value = forward_dbm(d, world["radio"])
                if sigma_db:
                    value += float(rng.normal(0.0, sigma_db))
                records.append(
                    {
                        "v": 1, "sysid": e["sysid"], "time_boot_ms": t_ms,
                        "beacon": b["number"], "rssi_dbm": value,
                        "lat_deg": lat, "lon_deg": lon, "alt_m": alt,
                        "seq": e["seq"], "target": e["target"],
                        "target_index": e["target_index"], "anchor": e["anchor"],
                        "hover": True, "received_s": t_ms / 1000.0 / 20,
                    }
                )  # fmt: skip
        # in transit towards the next waypoint: kept in the journal, not used
        records.append(
            {
                **records[-1], "time_boot_ms": 10_000 * k + 5000,
                "lat_deg": lat + 1e-4, "rssi_dbm": -200.0, "hover": False,
                "seq": e["seq"] + 1, "target": None, "target_index": None,
                "anchor": None,
            }
        )  # fmt: skip
    return records


def write_journal(out: Path, records: list[dict[str, Any]], tail: str = "") -> None:
    text = "".join(json.dumps(r) + "\n" for r in records)
    (out / "measurements.jsonl").write_text(text + tail)


def read_fixes(out: Path) -> list[dict[str, str]]:
    with (out / "fixes.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def truth_errors(out: Path, fixes: list[dict[str, str]]) -> dict[str, float]:
    world = json.loads((out / "world.json").read_text())
    home = world["home"]
    truth = {b["name"]: b for b in world["beacons"]}
    errors = {}
    for row in fixes:
        b = truth[row["name"]]
        e, n, _ = pymap3d.geodetic2enu(
            float(row["lat_deg"]), float(row["lon_deg"]), home["alt_m"],
            b["lat_deg"], b["lon_deg"], home["alt_m"],
        )  # fmt: skip
        errors[row["name"]] = math.hypot(e, n)
    return errors


def test_noise_free_flight_locates_every_target_within_half_a_metre(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    plan_small(out, "--truth-offset-m", "25", "--world-seed", "2")
    records = synthesise(out)
    # a duplicated sample and a line torn by a crash must not matter
    write_journal(out, [*records, records[3]], tail='{"v": 1, "sysid": 2, "ti')
    capsys.readouterr()
    assert main(["locate", str(out)]) == 0
    captured = capsys.readouterr()
    fixes = read_fixes(out)
    assert [r["name"] for r in fixes] == [f"S{i}" for i in range(1, 9)]
    assert {r["status"] for r in fixes} == {"ok"}
    assert list(fixes[0]) == [
        "name", "beacon", "lat_deg", "lon_deg", "alt_m", "error_m", "residual_m",
        "samples", "unused_samples", "hovers", "status",
    ]  # fmt: skip
    for r in fixes:
        assert int(r["samples"]) == 3 * SAMPLES_PER_HOVER
        assert int(r["hovers"]) == 3
        assert int(r["unused_samples"]) >= 1  # heard in transit
        assert abs(float(r["alt_m"])) < 1e-6
    errors = truth_errors(out, fixes)
    assert max(errors.values()) < 0.5, errors
    # and the displacement was real: the CSV positions are 25 m off
    assert "mean error" in captured.out
    # no shadowing: nothing to say about the 1-sigma estimate's coverage
    assert "noise-free world (no error estimate to check)" in captured.out
    assert "estimate covers" not in captured.out
    assert "1 duplicates dropped" in captured.err
    assert "torn last line ignored" in captured.err
    # solving the height too (Fig. 3's root below the UAVs) works as well
    assert main(["locate", str(out), "--free-altitude"]) == 0
    free = read_fixes(out)
    assert max(truth_errors(out, free).values()) < 0.5
    assert max(abs(float(r["alt_m"])) for r in free) < 0.5
    geo = json.loads((out / "fixes.geojson").read_text())
    assert geo["type"] == "FeatureCollection"
    assert len(geo["features"]) == 8
    lon, lat = geo["features"][0]["geometry"]["coordinates"]
    assert lat == pytest.approx(float(fixes[0]["lat_deg"]))
    assert lon == pytest.approx(float(fixes[0]["lon_deg"]))


def to_tlog(records: list[dict[str, Any]], home_alt_m: float) -> bytes:
    """The same flight as a telemetry log (positions, mission current, RSSI)."""
    mavs: dict[int, mavlink2.MAVLink] = {}
    data = bytearray()
    t_us = 1_765_700_000_000_000
    last_seq: dict[int, int] = {}
    for r in sorted(records, key=lambda r: (r["sysid"], r["time_boot_ms"])):
        if not r["hover"]:
            continue
        s = r["sysid"]
        mav = mavs.setdefault(s, mavlink2.MAVLink(None, srcSystem=s, srcComponent=1))
        msgs = []
        if last_seq.get(s) != r["seq"]:
            last_seq[s] = r["seq"]
            msgs.append(mavlink2.MAVLink_mission_current_message(seq=r["seq"], total=9))
        msgs.append(
            mavlink2.MAVLink_global_position_int_message(
                time_boot_ms=r["time_boot_ms"], lat=round(r["lat_deg"] * 1e7),
                lon=round(r["lon_deg"] * 1e7),
                alt=round((home_alt_m + r["alt_m"]) * 1000),
                relative_alt=round(r["alt_m"] * 1000), vx=0, vy=0, vz=0, hdg=0,
            )
        )  # fmt: skip
        msgs.append(
            mavlink2.MAVLink_named_value_float_message(
                time_boot_ms=r["time_boot_ms"], name=f"RSSI{r['beacon']}".encode(),
                value=r["rssi_dbm"],
            )
        )  # fmt: skip
        for m in msgs:
            t_us += 1000
            data += struct.pack(">Q", t_us) + bytes(m.pack(mav))
    return bytes(data)


def test_tlog_replay_gives_the_same_fixes_as_the_journal(tmp_path: Path) -> None:
    out = tmp_path / "out"
    plan_small(out, "--truth-offset-m", "10", "--shadowing-db", "3")
    records = synthesise(out, sigma_db=3.0, seed=11)
    write_journal(out, records)
    assert main(["locate", str(out)]) == 0
    from_journal = read_fixes(out)
    (out / "flight.tlog").write_bytes(to_tlog(records, 488.0))
    assert main(["locate", str(out), "--tlog", str(out / "flight.tlog")]) == 0
    from_tlog = read_fixes(out)
    for a, b in zip(from_journal, from_tlog, strict=True):
        assert a["status"] == b["status"] == "ok"
        assert float(a["lat_deg"]) == pytest.approx(float(b["lat_deg"]), abs=1e-8)
        assert float(a["lon_deg"]) == pytest.approx(float(b["lon_deg"]), abs=1e-8)
        assert a["error_m"] == b["error_m"]
        assert a["samples"] == b["samples"]
    # with 3 dB shadowing the estimate is metres, not zero
    assert all(float(r["error_m"]) > 1.0 for r in from_journal)


def test_a_target_without_its_three_hovers_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    plan_small(out)
    records = [
        r for r in synthesise(out) if not (r["target"] == "S4" and r["anchor"] == 2)
    ]
    write_journal(out, records)
    assert main(["locate", str(out)]) == 1
    rows = {r["name"]: r for r in read_fixes(out)}
    assert rows["S4"]["status"] == "too-few-measurements"
    assert rows["S4"]["lat_deg"] == ""
    assert rows["S1"]["status"] == "ok"
    assert "not located: S4" in capsys.readouterr().err


def test_bad_input_exits_2_with_file_and_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main(["locate", str(out)]) == 2
    assert "plan.json: no such file" in capsys.readouterr().err
    plan_small(out)
    records = synthesise(out)[:5]
    text = "".join(json.dumps(r) + "\n" for r in records)
    (out / "measurements.jsonl").write_text(text + "garbage\n" + text)
    capsys.readouterr()
    assert main(["locate", str(out)]) == 2
    assert f"{out / 'measurements.jsonl'}:6: not JSON" in capsys.readouterr().err
    assert not (out / "fixes.csv").exists()


def test_plan_world_flags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    plan_small(out, "--shadowing-db", "2.5", "--world-seed", "9")
    world = json.loads((out / "world.json").read_text())
    assert world["shadowing_sigma_db"] == 2.5
    assert world["seed"] == 9
    args = ["plan", str(MISSIONS / "small.csv"), "--uavs", "6"]
    assert main([*args, "--out", str(tmp_path / "b"), "--truth-offset-m", "5"]) == 2
    assert "add --world" in capsys.readouterr().err
    assert main([*args, "--out", str(tmp_path / "c")]) == 0
    assert not (tmp_path / "c" / "world.json").exists()


def test_fixes_map_draws_each_fix_and_the_truth(tmp_path: Path) -> None:
    """fixes.png is written with the fixes; the map puts each located target
    once, where fixes.csv says, each true position as a cross, and states the
    error to truth in the title and, per target, in the inset."""
    from gcs.map_png import fixes_scene
    from planner.geo import LocalFrame
    from planner.planfile import load_plan
    from planner.types import GeoPoint

    out = tmp_path / "out"
    plan_small(out, "--truth-offset-m", "25", "--world-seed", "2")
    write_journal(out, synthesise(out))
    assert main(["locate", str(out)]) == 0
    assert (out / "fixes.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    plan = load_plan((out / "plan.json").read_text())
    rows = [
        (
            r["name"],
            GeoPoint(
                lat_deg=float(r["lat_deg"]),
                lon_deg=float(r["lon_deg"]),
                alt_m=float(r["alt_m"]),
            ),
            float(r["error_m"]),
        )
        for r in read_fixes(out)
    ]
    world = json.loads((out / "world.json").read_text())
    truth = {
        b["name"]: GeoPoint(
            lat_deg=b["lat_deg"], lon_deg=b["lon_deg"], alt_m=b["alt_m"]
        )
        for b in world["beacons"]
    }
    scene = fixes_scene(plan, [*rows, ("S9", None, math.nan)], truth=truth)
    (drawn,) = scene.layer("fixes")
    frame = LocalFrame(plan.scenario.home)
    want = np.array([frame.point_to_enu(p)[:2] for _, p, _ in rows])
    np.testing.assert_allclose(np.asarray(drawn.points_enu), want, atol=1e-6)
    (crosses,) = scene.layer("truth")
    true = np.array([frame.point_to_enu(p)[:2] for p in truth.values()])
    np.testing.assert_allclose(np.asarray(crosses.points_enu), true, atol=1e-6)
    assert "fixes (8/9 located)" in scene.legend
    assert "true positions" in scene.legend
    assert scene.title[-1].startswith("located 8/9: error to truth mean")
    assert scene.inset is not None
    assert scene.inset.names == tuple(name for name, _, _ in rows)
    errors = [
        math.dist(frame.point_to_enu(p)[:2], frame.point_to_enu(truth[n])[:2])
        for n, p, _ in rows
    ]
    np.testing.assert_allclose(scene.inset.error_m, errors, atol=1e-6)
    assert scene.inset.sigma_m == tuple(e for _, _, e in rows)
    png = (out / "fixes.png").read_bytes()
    assert struct.unpack(">II", png[16:24]) == (1100, 800)
