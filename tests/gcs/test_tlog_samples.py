"""gcs.tlog_samples: RSSI samples out of a standard MAVLink .tlog, replayed
through the flight's collector (gcs.collect) on the log's clock."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import UsageError
from gcs.flight import WaypointInfo
from gcs.tlog_samples import read_tlog_samples, tlog_samples_from_bytes

T0_US = 1_765_700_000_000_000
DEG_PER_M = 1 / 111_195.0  # latitude degrees per metre, near enough
WP1 = WaypointInfo(
    sysid=1, seq=2, target="T03", target_index=2, anchor=1,
    lat_deg=47.001, lon_deg=8.0, alt_m=100.0, hold_s=4.0,
)  # fmt: skip
WP2 = WaypointInfo(
    sysid=2, seq=5, target="T01", target_index=0, anchor=0,
    lat_deg=47.0, lon_deg=8.1, alt_m=50.0, hold_s=2.0,
)  # fmt: skip
WAYPOINTS = {(1, 2): WP1, (2, 5): WP2}


class Log:
    """Writes tlog records: 8-byte big-endian µs timestamp + one MAVLink frame.

    The log's clock follows the vehicles' (speedup 1): a message about
    vehicle time ``t_ms`` is logged at ``T0 + t_ms``, unless told ``at_ms``.
    """

    def __init__(self) -> None:
        self.data = bytearray()
        self.mavs: dict[int, mavlink2.MAVLink] = {}
        self.t_us = T0_US

    def send(self, sysid: int, msg: object, *, at_ms: int | None = None) -> bytes:
        mav = self.mavs.setdefault(
            sysid, mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        )
        frame = bytes(msg.pack(mav))  # type: ignore[attr-defined]
        if at_ms is not None:
            self.t_us = max(self.t_us, T0_US + 1000 * at_ms)
        self.data += struct.pack(">Q", self.t_us) + frame
        return frame

    def gpi(self, sysid: int, t_ms: int, lat: float, lon: float, alt: float,
            speed_cm_s: int = 0, *, at_ms: int | None = None) -> None:  # fmt: skip
        self.send(
            sysid,
            mavlink2.MAVLink_global_position_int_message(
                time_boot_ms=t_ms, lat=round(lat * 1e7), lon=round(lon * 1e7),
                alt=round((488 + alt) * 1000), relative_alt=round(alt * 1000),
                vx=speed_cm_s, vy=0, vz=0, hdg=0,
            ),
            at_ms=t_ms if at_ms is None else at_ms,
        )  # fmt: skip

    def rssi(self, sysid: int, t_ms: int, beacon: int, dbm: float,
             *, at_ms: int | None = None) -> None:  # fmt: skip
        self.send(
            sysid,
            mavlink2.MAVLink_named_value_float_message(
                time_boot_ms=t_ms, name=f"RSSI{beacon}".encode(), value=dbm
            ),
            at_ms=t_ms if at_ms is None else at_ms,
        )

    def replayed(self, sysid: int, t_ms: int, beacon: int, dbm: float, seq: int,
                 *, at_ms: int) -> None:  # fmt: skip
        self.send(
            sysid,
            mavlink2.MAVLink_debug_vect_message(
                f"RSSI{beacon}".encode(), t_ms * 1000, dbm, float(seq), 0.0
            ),
            at_ms=at_ms,
        )

    def current(self, sysid: int, seq: int, *, at_ms: int) -> None:
        self.send(
            sysid, mavlink2.MAVLink_mission_current_message(seq=seq, total=10),
            at_ms=at_ms,
        )  # fmt: skip


def north(lat: float, m: float) -> float:
    return lat + m * DEG_PER_M


def flight() -> Log:
    """Vehicle 1 flies north at 10 m/s, holds 4 s at WP1 (10..14 s), flies on.
    Vehicle 2 flies at a 20x simulator speedup, has no report inside its 2 s
    hold at WP2 (reports 20 m either side, 2 + 2 + 2 s apart) and heard its
    item only as REACHED 4."""
    log = Log()
    # GCS traffic is in a tlog too and must be ignored, even an RSSI name.
    log.send(255, mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    log.send(
        255, mavlink2.MAVLink_named_value_float_message(1, b"RSSI1", -1.0), at_ms=1
    )
    lat = WP1.lat_deg
    log.gpi(1, 0, north(lat, -100), 8.0, 100.0, speed_cm_s=1000)
    log.rssi(1, 500, 3, -70.0)  # before any mission item: not a hover
    log.current(1, 2, at_ms=600)
    for t in range(1000, 10_000, 1000):  # the leg in
        log.gpi(1, t, north(lat, -100 + t / 100), 8.0, 100.0, speed_cm_s=1000)
    for t in range(10_000, 14_001, 1000):  # holding at the waypoint
        log.gpi(1, t, lat, 8.0, 100.0)
        for beacon, dt in ((3, 500), (3, 500), (4, 500)):  # a duplicate (same key)
            if t < 14_000:
                log.rssi(1, t + dt, beacon, -80.0 - beacon)
    log.send(1, mavlink2.MAVLink_mission_item_reached_message(seq=2), at_ms=14_000)
    for t in range(15_000, 20_001, 1000):  # the leg out
        log.gpi(1, t, north(lat, (t - 14_000) / 100), 8.0, 100.0, speed_cm_s=1000)
        if t == 16_000:
            log.rssi(1, 16_500, 3, -81.0)  # after the hover: seq 3 is no measurement
    log.rssi(1, 21_000, 3, math.nan)  # a broken payload: dropped and counted
    # vehicle 2
    log.send(2, mavlink2.MAVLink_mission_item_reached_message(seq=4), at_ms=21_000)
    lat2 = WP2.lat_deg
    log.gpi(2, 22_000, north(lat2, -20), 8.1, 50.0, speed_cm_s=1000, at_ms=21_100)
    log.rssi(2, 25_000, 1, -60.0, at_ms=21_250)  # mid-hold
    log.rssi(2, 23_000, 2, -66.0, at_ms=21_260)  # 10 m before arriving: on the leg
    log.gpi(2, 28_000, north(lat2, 20), 8.1, 50.0, speed_cm_s=1000, at_ms=21_400)
    # a replay of a sample lost live, with the item it hovered at
    log.replayed(2, 24_600, 1, -61.0, seq=5, at_ms=21_500)
    log.replayed(2, 25_000, 1, -60.0, seq=5, at_ms=21_500)  # held already
    return log


def test_samples_are_geotagged_and_attributed() -> None:
    got = tlog_samples_from_bytes(bytes(flight().data), waypoints=WAYPOINTS)
    assert (got.duplicates, got.not_finite, got.unlocated) == (5, 1, 0)
    assert not got.truncated
    s = {x.key: x for x in got.samples}
    assert len(s) == len(got.samples) == 13
    early = s[(1, 500, 3)]
    assert (early.seq, early.hover, early.target) == (None, False, None)
    assert (early.lat_deg - WP1.lat_deg) / DEG_PER_M == pytest.approx(-95.0, abs=0.01)
    hover = s[(1, 10_500, 3)]
    assert (hover.seq, hover.target, hover.target_index, hover.anchor) == (
        2, "T03", 2, 1,
    )  # fmt: skip
    assert hover.hover
    assert hover.rssi_dbm == pytest.approx(-83.0)
    # the stationary report, not interpolated along the leg in
    assert hover.lat_deg == pytest.approx(WP1.lat_deg, abs=1e-9)
    assert hover.alt_m == pytest.approx(100.0)
    other = s[(1, 13_500, 4)]
    assert other.hover  # in the hover; localization checks the beacon
    assert other.target == "T03"
    after = s[(1, 16_500, 3)]
    assert (after.seq, after.hover, after.target) == (3, False, None)
    assert (after.lat_deg - WP1.lat_deg) / DEG_PER_M == pytest.approx(25.0, abs=0.01)
    # vehicle 2: the flown path through the hold (2 s to arrive, 2 s held)
    v2 = s[(2, 25_000, 1)]
    assert (v2.seq, v2.target, v2.hover) == (5, "T01", True)
    assert (v2.lat_deg, v2.lon_deg, v2.alt_m) == (WP2.lat_deg, WP2.lon_deg, 50.0)
    leg = s[(2, 23_000, 2)]
    assert (leg.seq, leg.hover) == (5, False)
    assert (leg.lat_deg - WP2.lat_deg) / DEG_PER_M == pytest.approx(-10.0, abs=0.01)
    lost = s[(2, 24_600, 1)]
    assert (lost.seq, lost.target, lost.hover, lost.rssi_dbm) == (5, "T01", True, -61.0)
    # received_s: seconds of the log's clock since its first frame
    assert hover.received_s == pytest.approx(10.5)
    assert v2.received_s > hover.received_s


def test_without_waypoints_no_sample_is_a_hover() -> None:
    got = tlog_samples_from_bytes(bytes(flight().data))
    assert len(got.samples) == 13
    assert not any(x.hover or x.target for x in got.samples)


def test_truncated_last_record_and_bad_crc_are_tolerated(tmp_path: Path) -> None:
    log = flight()
    data = bytearray(log.data)
    # Flip a payload byte of the first record's frame (the GCS heartbeat):
    # its CRC no longer holds.
    data[8 + 12] ^= 0xFF
    path = tmp_path / "flight.tlog"
    path.write_bytes(bytes(data) + struct.pack(">Q", T0_US) + b"\xfd\x10\x00")
    got = read_tlog_samples(path, waypoints=WAYPOINTS)
    assert got.truncated
    assert got.bad_frames == 1
    assert len(got.samples) == 13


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


def test_a_hover_sample_uses_the_stationary_report_nearest_the_waypoint() -> None:
    """Inside the hold, the report where the vehicle stopped (1.1 cm off the
    waypoint) places the sample, not the slow reports while it settled."""
    log = Log()
    lat = WP1.lat_deg
    log.current(1, 2, at_ms=0)
    log.gpi(1, 8000, north(lat, -10), 8.0, 100.0, speed_cm_s=1000)  # arriving
    log.gpi(1, 9500, north(lat, -1.5), 8.0, 100.0, speed_cm_s=40)  # settling
    log.rssi(1, 10_000, 3, -80.0)
    log.gpi(1, 11_000, lat + 1e-7, 8.0, 100.0, at_ms=10_300)  # stopped
    log.gpi(1, 15_000, north(lat, 10), 8.0, 100.0, speed_cm_s=1000, at_ms=10_600)
    got = tlog_samples_from_bytes(bytes(log.data), waypoints=WAYPOINTS)
    (s,) = got.samples
    assert s.hover
    assert s.lat_deg == pytest.approx(lat + 1e-7, abs=1e-9)
