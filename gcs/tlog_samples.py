"""RSSI samples from a MAVLink telemetry log (``.tlog``), as journal records.

A ``.tlog`` (MAVProxy, QGroundControl, Mission Planner, our ``flight.tlog``)
is a sequence of records, each an 8-byte big-endian timestamp in
microseconds followed by one MAVLink 1 or 2 frame. Frames are decoded with
the generated ``pymavlink.dialects.v20.common`` dialect (one ``MAVLink``
object per call; no ``mavutil`` globals, no environment variables).

From the log we take, per vehicle (source sysid):

- ``NAMED_VALUE_FLOAT`` named ``RSSI<N>``: one sample of beacon ``N`` in dBm
  at the vehicle's ``time_boot_ms`` (DESIGN.md, "RSSI");
- ``GLOBAL_POSITION_INT``: the track. A sample is geotagged with the track
  interpolated linearly at its ``time_boot_ms`` (held at the ends). A sample
  of a measurement hover is different: the vehicle is stationary, and
  interpolating towards a fix taken on the way in or out would drag the
  geotag along the leg (at a high simulator speedup the fixes can be seconds
  of flight apart). So it takes the stationary fix (ground speed at most
  0.5 m/s) nearest in time that lies within 5 m of the hold position and
  within 10 s; with no such fix, the hold position itself (the planned
  waypoint, when given), else the interpolated track;
- ``MISSION_CURRENT`` and ``MISSION_ITEM_REACHED``: the mission item in
  progress (REACHED k, sent when item k is done, makes k + 1 current). Each
  sample is attributed to the item current when it arrived (the payload only
  samples while hovering, and the vehicle announces the next item after its
  last sample), and through the plan's waypoint map
  ``(sysid, seq) -> (target, anchor)`` to a measurement hover.

- ``DEBUG_VECT`` named ``RSSI<N>``: a sample the payload sent again on
  request (docs/sitl.md, "RSSI delivery"): ``x`` = dBm, ``y`` = the mission
  item it hovered at, which attributes it instead of the item current when
  the replay arrived.

A record cut short at the end of the file (a crash while logging) is
ignored; garbage elsewhere is an error naming the file and byte offset.

:func:`iter_tlog_messages` is the record and frame parser itself; other
readers of the log (:mod:`gcs.flight_log`) use it too.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from gcs.collect import STATIONARY_M_S
from gcs.errors import UsageError
from gcs.journal import Sample
from gcs.rssi_names import beacon_of, item_of

__all__ = [
    "HoldPositions",
    "TlogRead",
    "TlogScan",
    "WaypointMap",
    "iter_tlog_messages",
    "read_tlog_bytes",
    "read_tlog_samples",
    "tlog_samples_from_bytes",
]

WaypointMap = Mapping[tuple[int, int], tuple[str, int, int]]
"""``(sysid, seq) -> (target name, target index, anchor index)``."""

HoldPositions = Mapping[tuple[int, int], tuple[float, float, float]]
"""``(sysid, seq) -> (lat_deg, lon_deg, alt_m above home)`` of each measurement hold."""

_HOLD_RADIUS_M = 5.0
_HOLD_WINDOW_MS = 10_000
_V2 = 0xFD
_V1 = 0xFE


@dataclass(frozen=True, slots=True, kw_only=True)
class TlogRead:
    """What the log held.

    ``samples`` in log order, unique by ``(sysid, time_boot_ms, beacon)``;
    ``duplicates`` repeats dropped; ``unlocated`` RSSI samples of a vehicle
    that never reported a position (dropped); ``bad_frames`` frames with a bad
    CRC or of unknown type; ``truncated`` true if the last record was cut.
    """

    samples: tuple[Sample, ...]
    frames: int
    bad_frames: int
    duplicates: int
    unlocated: int
    truncated: bool


@dataclass(frozen=True, slots=True)
class _Fix:
    time_ms: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    speed_m_s: float


@dataclass(frozen=True, slots=True)
class _Raw:
    sysid: int
    time_ms: int
    beacon: int
    rssi_dbm: float
    seq: int | None
    received_s: float


def _frame_length(data: bytes, p: int) -> int | None:
    """Length of the frame at ``p``, None if the header runs past the end."""
    magic = data[p]
    if magic == _V2:
        if p + 3 > len(data):
            return None
        signed = data[p + 2] & 0x01
        return 10 + data[p + 1] + 2 + (13 if signed else 0)
    if magic == _V1:
        if p + 2 > len(data):
            return None
        return 6 + data[p + 1] + 2
    return -1


@dataclass(slots=True)
class TlogScan:
    """Counters of one pass of :func:`iter_tlog_messages`, filled as it goes.

    ``frames`` records read, ``bad_frames`` frames with a bad CRC or of an
    unknown type, ``truncated`` true if the last record was cut short,
    ``first_us`` the timestamp of the first decodable frame (µs).
    """

    frames: int = 0
    bad_frames: int = 0
    truncated: bool = False
    first_us: int | None = None


def iter_tlog_messages(
    data: bytes, scan: TlogScan, *, source: str = "<tlog>"
) -> Iterator[tuple[int, Any]]:
    """``(timestamp µs, message)`` for every decodable message of tlog ``data``.

    One ``MAVLink`` object of the generated common dialect per call. Bad
    frames are counted in ``scan`` and skipped; a torn last record ends the
    pass (``scan.truncated``).

    Raises
    ------
    UsageError
        ``SOURCE: byte OFFSET: ...`` when a record does not start a MAVLink
        frame (not a tlog, or corrupted).
    """
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    off = 0
    while off < len(data):
        if off + 9 > len(data):
            scan.truncated = True
            return
        stamp_us = int.from_bytes(data[off : off + 8], "big")
        p = off + 8
        length = _frame_length(data, p)
        if length is None or (length > 0 and p + length > len(data)):
            scan.truncated = True
            return
        if length < 0:
            raise UsageError(
                f"{source}: byte {p}: 0x{data[p]:02x} does not start a MAVLink "
                "frame; is this a .tlog (8-byte timestamp + frame per record)?"
            )
        frame = data[p : p + length]
        off = p + length
        scan.frames += 1
        try:
            msgs = mav.parse_buffer(bytearray(frame)) or []
        except mavlink2.MAVError:
            scan.bad_frames += 1
            continue
        if scan.first_us is None:
            scan.first_us = stamp_us
        for msg in msgs:
            kind = msg.get_type()
            if kind in ("BAD_DATA", "UNKNOWN") or kind.startswith("UNKNOWN"):
                scan.bad_frames += 1
                continue
            yield stamp_us, msg


def tlog_samples_from_bytes(
    data: bytes,
    *,
    waypoint_map: WaypointMap | None = None,
    hold_positions: HoldPositions | None = None,
    source: str = "<tlog>",
) -> TlogRead:
    """Parse tlog bytes; see the module docstring.

    ``waypoint_map`` attributes samples to (target, anchor) hovers and
    ``hold_positions`` gives each hover's planned position (both from
    ``plan.json``; without them no sample is a hover sample, or hover
    samples are tagged from the track alone).

    Raises
    ------
    UsageError
        ``SOURCE: byte OFFSET: ...`` when a record does not start a MAVLink
        frame (not a tlog, or corrupted).
    """
    wmap: WaypointMap = waypoint_map or {}
    fixes: dict[int, list[_Fix]] = {}
    current: dict[int, int] = {}
    raws: list[_Raw] = []
    scan = TlogScan()
    for stamp_us, msg in iter_tlog_messages(data, scan, source=source):
        first_us = scan.first_us if scan.first_us is not None else stamp_us
        kind = msg.get_type()
        sysid = int(msg.get_srcSystem())
        if kind == "GLOBAL_POSITION_INT":
            speed = math.sqrt(msg.vx**2 + msg.vy**2 + msg.vz**2) / 100.0
            fixes.setdefault(sysid, []).append(
                _Fix(
                    int(msg.time_boot_ms),
                    msg.lat / 1e7,
                    msg.lon / 1e7,
                    msg.relative_alt / 1000.0,
                    speed,
                )
            )
        elif kind == "MISSION_CURRENT":
            current[sysid] = int(msg.seq)
        elif kind == "MISSION_ITEM_REACHED":
            # Item k done (at the end of its hold): k + 1 is in progress.
            current[sysid] = max(current.get(sysid, 0), int(msg.seq) + 1)
        elif kind == "NAMED_VALUE_FLOAT":
            number = beacon_of(msg.name)
            if number is None or not math.isfinite(msg.value):
                continue
            raws.append(
                _Raw(
                    sysid,
                    int(msg.time_boot_ms),
                    number,
                    float(msg.value),
                    current.get(sysid),
                    (stamp_us - first_us) / 1e6,
                )
            )
        elif kind == "DEBUG_VECT":
            # A payload's replay of a lost sample, with the item it
            # hovered at (gcs.delivery).
            number = beacon_of(msg.name)
            item = item_of(msg.y)
            if number is None or item is None or not math.isfinite(msg.x):
                continue
            raws.append(
                _Raw(
                    sysid,
                    int(msg.time_usec) // 1000,
                    number,
                    float(msg.x),
                    item,
                    (stamp_us - first_us) / 1e6,
                )
            )
    for track in fixes.values():
        track.sort(key=lambda f: f.time_ms)
    times = {sysid: [f.time_ms for f in track] for sysid, track in fixes.items()}
    samples: list[Sample] = []
    seen: set[tuple[int, int, int]] = set()
    duplicates = unlocated = 0
    for r in raws:
        key = (r.sysid, r.time_ms, r.beacon)
        if key in seen:
            duplicates += 1
            continue
        seen.add(key)
        ref = wmap.get((r.sysid, r.seq)) if r.seq is not None else None
        vehicle_track = fixes.get(r.sysid)
        if not vehicle_track:
            unlocated += 1
            continue
        hold = None
        if ref is not None and r.seq is not None and hold_positions is not None:
            hold = hold_positions.get((r.sysid, r.seq))
        lat, lon, alt = _geotag(
            vehicle_track, times[r.sysid], r.time_ms, hover=ref is not None, hold=hold
        )
        samples.append(
            Sample(
                sysid=r.sysid,
                time_boot_ms=r.time_ms,
                beacon=r.beacon,
                rssi_dbm=r.rssi_dbm,
                lat_deg=lat,
                lon_deg=lon,
                alt_m=alt,
                seq=r.seq,
                target=None if ref is None else ref[0],
                target_index=None if ref is None else ref[1],
                anchor=None if ref is None else ref[2],
                hover=ref is not None,
                received_s=r.received_s,
            )
        )
    return TlogRead(
        samples=tuple(samples),
        frames=scan.frames,
        bad_frames=scan.bad_frames,
        duplicates=duplicates,
        unlocated=unlocated,
        truncated=scan.truncated,
    )


def _near(f: _Fix, hold: tuple[float, float, float]) -> bool:
    north = (f.lat_deg - hold[0]) * 111_132.0
    east = (f.lon_deg - hold[1]) * 111_320.0 * math.cos(math.radians(hold[0]))
    return math.hypot(north, east) <= _HOLD_RADIUS_M


def _geotag(
    track: list[_Fix],
    times: list[int],
    t_ms: int,
    *,
    hover: bool,
    hold: tuple[float, float, float] | None = None,
) -> tuple[float, float, float]:
    if hold is not None:
        lo = bisect.bisect_left(times, t_ms - _HOLD_WINDOW_MS)
        hi = bisect.bisect_right(times, t_ms + _HOLD_WINDOW_MS)
        inside = [
            f for f in track[lo:hi] if f.speed_m_s <= STATIONARY_M_S and _near(f, hold)
        ]
        if inside:
            f = min(inside, key=lambda f: abs(f.time_ms - t_ms))
            return f.lat_deg, f.lon_deg, f.alt_m
        return hold
    i = bisect.bisect_right(times, t_ms)
    if i == 0:
        f = track[0]
        return f.lat_deg, f.lon_deg, f.alt_m
    if i == len(track):
        f = track[-1]
        return f.lat_deg, f.lon_deg, f.alt_m
    a, b = track[i - 1], track[i]
    if hover:
        still_a = a.speed_m_s <= STATIONARY_M_S
        still_b = b.speed_m_s <= STATIONARY_M_S
        if still_a != still_b:
            f = a if still_a else b
            return f.lat_deg, f.lon_deg, f.alt_m
    span = b.time_ms - a.time_ms
    w = (t_ms - a.time_ms) / span if span > 0 else 0.0
    return (
        a.lat_deg + w * (b.lat_deg - a.lat_deg),
        a.lon_deg + w * (b.lon_deg - a.lon_deg),
        a.alt_m + w * (b.alt_m - a.alt_m),
    )


def read_tlog_samples(
    path: Path,
    *,
    waypoint_map: WaypointMap | None = None,
    hold_positions: HoldPositions | None = None,
) -> TlogRead:
    """Read ``path`` (a ``.tlog``) into journal samples.

    Raises
    ------
    UsageError
        The file cannot be read or is not a tlog (message names the file).
    """
    data = read_tlog_bytes(path)
    return tlog_samples_from_bytes(
        data, waypoint_map=waypoint_map, hold_positions=hold_positions, source=str(path)
    )


def read_tlog_bytes(path: Path) -> bytes:
    """The bytes of the log at ``path``.

    Raises
    ------
    UsageError
        The file does not exist or cannot be read (the message names it).
    """
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise UsageError(f"{path}: no such file") from None
    except OSError as err:
        raise UsageError(f"{path}: cannot read ({err.strerror})") from None
