"""gcs.tlog_samples: RSSI samples out of a standard MAVLink .tlog."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import UsageError
from gcs.tlog_samples import read_tlog_samples, tlog_samples_from_bytes

T0_US = 1_765_700_000_000_000
WAYPOINTS = {(1, 2): ("T03", 2, 1), (2, 5): ("T01", 0, 0)}


class Log:
    """Writes tlog records: 8-byte big-endian µs timestamp + one MAVLink frame."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.mavs: dict[int, mavlink2.MAVLink] = {}
        self.t_us = T0_US

    def send(self, sysid: int, msg: object, *, dt_ms: int = 10) -> bytes:
        mav = self.mavs.setdefault(
            sysid, mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        )
        frame = bytes(msg.pack(mav))  # type: ignore[attr-defined]
        self.t_us += dt_ms * 1000
        self.data += struct.pack(">Q", self.t_us) + frame
        return frame

    def gpi(self, sysid: int, t_ms: int, lat: float, lon: float, alt: float,
            speed_cm_s: int = 0) -> None:  # fmt: skip
        self.send(
            sysid,
            mavlink2.MAVLink_global_position_int_message(
                time_boot_ms=t_ms, lat=round(lat * 1e7), lon=round(lon * 1e7),
                alt=round((488 + alt) * 1000), relative_alt=round(alt * 1000),
                vx=speed_cm_s, vy=0, vz=0, hdg=0,
            ),
        )  # fmt: skip

    def rssi(self, sysid: int, t_ms: int, beacon: int, dbm: float) -> None:
        self.send(
            sysid,
            mavlink2.MAVLink_named_value_float_message(
                time_boot_ms=t_ms, name=f"RSSI{beacon}".encode(), value=dbm
            ),
        )

    def current(self, sysid: int, seq: int) -> None:
        self.send(
            sysid,
            mavlink2.MAVLink_mission_current_message(seq=seq, total=10),
        )


def flight() -> Log:
    log = Log()
    # GCS traffic is in a tlog too and must be ignored.
    log.send(255, mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    log.rssi(1, 500, 3, -70.0)  # before any mission item: not a hover
    log.current(1, 2)
    log.gpi(1, 0, 47.0, 8.0, 100.0, speed_cm_s=1000)  # moving in
    log.gpi(1, 4000, 47.001, 8.0, 100.0)  # hovering at the waypoint
    for t in (3000, 3200, 3200):  # a duplicate (same key)
        log.rssi(1, t, 3, -80.0)
    log.rssi(1, 3200, 4, -95.0)  # another beacon heard in the same hover
    log.gpi(1, 6000, 47.001, 8.0, 100.0)
    log.current(1, 3)
    log.rssi(1, 6500, 3, -81.0)  # after the hover: seq 3 is not a measurement
    log.gpi(1, 7000, 47.002, 8.0, 100.0, speed_cm_s=1000)
    # vehicle 2 hovers at seq 5 between two moving fixes: interpolated; it
    # heard no MISSION_CURRENT 5, but item 4 was reported done
    log.send(2, mavlink2.MAVLink_mission_item_reached_message(seq=4))
    log.gpi(2, 1000, 47.0, 8.1, 50.0, speed_cm_s=800)
    log.gpi(2, 2000, 47.0, 8.2, 60.0, speed_cm_s=800)
    log.rssi(2, 1250, 1, -60.0)
    return log


def test_samples_are_geotagged_and_attributed() -> None:
    got = tlog_samples_from_bytes(bytes(flight().data), waypoint_map=WAYPOINTS)
    assert got.duplicates == 1
    assert not got.truncated
    s = {(x.sysid, x.time_boot_ms, x.beacon): x for x in got.samples}
    assert len(s) == 6
    early = s[(1, 500, 3)]
    assert early.seq is None
    assert not early.hover
    assert early.target is None
    hover = s[(1, 3000, 3)]
    assert (hover.seq, hover.target, hover.target_index, hover.anchor) == (
        2, "T03", 2, 1,
    )  # fmt: skip
    assert hover.hover
    assert hover.rssi_dbm == pytest.approx(-80.0)
    # the stationary fix, not 3/4 of the way along the inbound leg
    assert hover.lat_deg == pytest.approx(47.001)
    assert hover.alt_m == pytest.approx(100.0)
    other = s[(1, 3200, 4)]
    assert other.hover  # in the hover; localization checks the beacon
    assert other.target == "T03"
    after = s[(1, 6500, 3)]
    assert after.seq == 3
    assert not after.hover
    assert after.lat_deg == pytest.approx(47.0015)  # interpolated
    v2 = s[(2, 1250, 1)]
    assert v2.target == "T01"
    assert v2.lon_deg == pytest.approx(8.125)
    assert v2.alt_m == pytest.approx(52.5)
    assert v2.received_s > hover.received_s > 0


def test_truncated_last_record_and_bad_crc_are_tolerated(tmp_path: Path) -> None:
    log = flight()
    data = bytearray(log.data)
    # Flip a payload byte of the first record's frame: its CRC no longer holds.
    data[8 + 12] ^= 0xFF
    path = tmp_path / "flight.tlog"
    path.write_bytes(bytes(data) + struct.pack(">Q", T0_US) + b"\xfd\x10\x00")
    got = read_tlog_samples(path, waypoint_map=WAYPOINTS)
    assert got.truncated
    assert got.bad_frames == 1
    assert len(got.samples) == 6


def test_not_a_tlog_names_the_file_and_offset(tmp_path: Path) -> None:
    path = tmp_path / "x.tlog"
    path.write_bytes(struct.pack(">Q", T0_US) + b"hello, world" * 3)
    with pytest.raises(UsageError, match=r"x\.tlog: byte 8: 0x68"):
        read_tlog_samples(path)
    with pytest.raises(UsageError, match="no such file"):
        read_tlog_samples(tmp_path / "absent.tlog")


def test_vehicle_without_positions_is_counted() -> None:
    log = Log()
    log.rssi(9, 100, 1, -70.0)
    got = tlog_samples_from_bytes(bytes(log.data))
    assert got.samples == ()
    assert got.unlocated == 1


def test_hover_samples_use_a_fix_inside_the_hold_or_the_hold_itself() -> None:
    log = Log()
    log.current(1, 2)
    log.gpi(1, 0, 47.0, 8.0, 100.0, speed_cm_s=1000)  # on the leg in
    log.rssi(1, 2500, 3, -80.0)
    log.gpi(1, 3000, 47.0010001, 8.0, 100.0)  # stationary, 1.1 cm off the hold
    log.gpi(1, 9000, 47.002, 8.0, 100.0, speed_cm_s=1000)  # on the leg out
    log.rssi(1, 8900, 3, -80.0)
    # vehicle 2: no report inside its hold at all
    log.current(2, 5)
    log.gpi(2, 0, 47.0, 8.1, 100.0, speed_cm_s=1000)
    log.gpi(2, 8000, 47.0, 8.2, 100.0, speed_cm_s=1000)
    log.rssi(2, 4000, 1, -60.0)
    holds = {(1, 2): (47.001, 8.0, 100.0), (2, 5): (47.0, 8.15, 100.0)}
    got = tlog_samples_from_bytes(
        bytes(log.data), waypoint_map=WAYPOINTS, hold_positions=holds
    )
    s = {(x.sysid, x.time_boot_ms): x for x in got.samples}
    assert s[(1, 2500)].lat_deg == pytest.approx(47.0010001, abs=1e-9)
    assert s[(1, 8900)].lat_deg == pytest.approx(47.0010001, abs=1e-9)
    assert (s[(2, 4000)].lat_deg, s[(2, 4000)].lon_deg) == (47.0, 8.15)
    assert s[(2, 4000)].alt_m == 100.0
