"""MAVLink 2 signing, and the RSSI payload with a world file, over real UDP."""

from __future__ import annotations

import json
import math
import signal
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from planner.geo import LocalFrame
from planner.types import Beacon, GeoPoint, MissionItem, PathLossModel, World
from planner.worldfile import dump_world as world_to_json  # the writer gcs uses
from sitl.autopilot import DEFAULT_BOOT_S, DEFAULT_HOME, VehicleConfig
from sitl.radio import path_loss_dbm
from sitl.server import ServerConfig
from tests.sitl_harness import (
    MavClient,
    SimProcess,
    read_back,
    running_simulator,
    same_items,
)

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]

KEY = bytes(range(32))
FRAME = LocalFrame(DEFAULT_HOME)


def small_mission(hold: float = 0.0) -> list[MissionItem]:
    lat, lon, _ = FRAME.to_geodetic([30.0, 40.0, 0.0])
    return [
        MissionItem(
            seq=0, frame=0, command=16, x_e7=473977420, y_e7=85455940, z_m=488.0
        ),
        MissionItem(seq=1, frame=3, command=22, z_m=20.0),
        MissionItem(
            seq=2,
            frame=3,
            command=16,
            param1=hold,
            x_e7=round(lat * 1e7),
            y_e7=round(lon * 1e7),
            z_m=20.0,
        ),
        MissionItem(seq=3, frame=3, command=20),
    ]


def test_signing_rejects_unsigned_commands_and_missions() -> None:
    config = ServerConfig(  # about signing, not the boot window: ready at once
        vehicles=(VehicleConfig(sysid=1, boot_s=0.0),), base_port=0, signing_key=KEY
    )
    with running_simulator(config) as sim:
        addr = ("127.0.0.1", sim.ports[1])
        with MavClient(remote=addr) as plain:
            plain.heartbeat()  # heartbeats may be unsigned: the vehicle learns our address
            hb = plain.wait_for("HEARTBEAT", sysid=1, timeout_s=3)
            assert hb is not None
            assert hb._header.incompat_flags & mavlink2.MAVLINK_IFLAG_SIGNED
            assert plain.command(1, 512, 148.0, timeout_s=1.0) == -1
            text = plain.wait_for("STATUSTEXT", sysid=1, timeout_s=2)
            assert text is not None
            assert "unsigned" in str(text.text)
            assert plain.upload(1, small_mission(), timeout_s=1.5) == -1
        with MavClient(remote=addr, signing_key=KEY) as signed:
            signed.heartbeat()
            assert signed.command(1, 512, 148.0) == 0
            items = small_mission()
            assert signed.upload(1, items) == 0
            got = signed.download(1)
            assert got is not None
            assert same_items(got[1:], read_back(items)[1:])
        with MavClient(remote=addr, signing_key=bytes(32)) as wrong:
            wrong.heartbeat()
            assert wrong.command(1, 400, 1.0, timeout_s=1.0) == -1
        st = sim.stats()["vehicles"]["1"]
    assert st["unsigned_rejected"] >= 3
    assert not sim.vehicle(1).state.armed


def test_rssi_payload_from_world_file_matches_eq1(tmp_path: Path) -> None:
    lat_b, lon_b, _ = FRAME.to_geodetic([80.0, 40.0, 0.0])
    world = World(
        home=DEFAULT_HOME,
        beacons=(
            Beacon(
                number=17,
                name="T17",
                position=GeoPoint(lat_deg=lat_b, lon_deg=lon_b, alt_m=0.0),
            ),
            Beacon(
                number=2,
                name="FAR",
                position=GeoPoint(lat_deg=47.45, lon_deg=8.6, alt_m=0.0),
            ),
        ),
        radio=PathLossModel(p0_dbm=-40.0, d0_m=1.0, exponent=2.0),
        range_m=500.0,
    )
    path = tmp_path / "world.json"
    path.write_text(world_to_json(world))
    energy_log = tmp_path / "energy.jsonl"
    with (
        SimProcess(
            [
                "--base-port",
                "0",
                "--world",
                str(path),
                "--speedup",
                "20",
                "--rssi-hz",
                "5",
                "--energy-log",
                str(energy_log),
            ]
        ) as sim,
        MavClient(remote=("127.0.0.1", sim.ports[1])) as c,
    ):
        # A fresh vehicle with the default boot window, driven as a GCS must:
        # ask for the streams, retry NO_SPACE until its mission store is up,
        # and wait for a position before arming.
        c.heartbeat()
        assert set(c.request_streams(1).values()) == {0}
        started = time.monotonic()
        assert c.upload(1, small_mission(hold=2.0), retry_no_space=True) == 0
        assert c.upload_attempts > 1  # refused (NO_SPACE) while booting
        assert time.monotonic() - started < DEFAULT_BOOT_S + 2.0
        assert c.wait_ready(1, timeout_s=10)
        assert c.command(1, 400, 1.0) == 0
        assert c.command(1, 300) == 0
        samples = []
        positions = []
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            for m in c.poll(0.1):
                if m.get_type() == "NAMED_VALUE_FLOAT":
                    samples.append(m)
                elif m.get_type() == "GLOBAL_POSITION_INT":
                    positions.append(m)
                elif m.get_type() == "MISSION_ITEM_REACHED" and m.seq == 3:
                    deadline = 0.0
        assert sim.stop(sig=signal.SIGTERM) == 0
    records = [json.loads(line) for line in energy_log.read_text().splitlines()]
    assert records[-1]["sysid"] == 1
    # hover power for the 2 s hold and for the vertical legs: the climb to
    # 20 m at 5 m/s, RTL's 5 s loiter and the landing, 10 m at 3 m/s and the
    # last 10 m at 0.5 m/s (docs/sitl.md, "Battery")
    assert records[-1]["hover_s"] == pytest.approx(
        2.0 + 20.0 / 5.0 + 5.0 + 10.0 / 3.0 + 10.0 / 0.5
    )
    assert records[-1]["energy_used_j"] == pytest.approx(
        13.19 * records[-1]["horizontal_m"] + 154.355 * records[-1]["hover_s"],
        rel=1e-6,
    )
    assert len(samples) == 10  # 2 s hover x 5 Hz, only the beacon in range
    assert {s.name for s in samples} == {"RSSI17"}
    item = small_mission()[2]
    hover = FRAME.to_enu([item.x_e7 / 1e7, item.y_e7 / 1e7, DEFAULT_HOME.alt_m])
    beacon = FRAME.to_enu([lat_b, lon_b, DEFAULT_HOME.alt_m])
    d = math.dist((hover[0], hover[1], 20.0), beacon)
    for s in samples:
        assert s.value == pytest.approx(path_loss_dbm(d, world.radio), abs=1e-3)
        assert s.value == pytest.approx(-40.0 - 20.0 * math.log10(d), abs=1e-3)
    # geotagging works: a position report shares the sample's boot-time clock
    t0 = samples[0].time_boot_ms
    near = min(positions, key=lambda p: abs(p.time_boot_ms - t0))
    assert abs(near.time_boot_ms - t0) < 2000 * 20 / 5
    assert near.relative_alt == pytest.approx(20_000, abs=50)
