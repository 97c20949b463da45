"""Flight records for the energy calibration, from ``OUT/plan.json`` + a tlog.

:func:`read_flight_records` decodes a flight's telemetry log (frames parsed
by :func:`gcs.tlog.iter_tlog_messages`) into one
:class:`planner.calibration.FlightRecord` per planned vehicle. From each
vehicle (source sysid) it takes:

- ``GLOBAL_POSITION_INT``: the track (vehicle ``time_boot_ms``, lat/lon
  projected to the plan's ENU frame, ``relative_alt``); one sample per fix;
  a fix at lat = lon = 0 is a vehicle with no position estimate yet (an
  ArduPilot just booted) and is skipped;
- ``BATTERY_STATUS`` (battery id 0): ``energy_consumed`` (hJ), or when that
  is unknown (-1) ``current_consumed`` (mAh) times the pack voltage;
  ``battery_remaining`` (%). A reading carries no vehicle time, so its log
  timestamp is mapped onto the vehicle clock through the fixes around it
  (the simulator's clock runs faster than the log's when sped up), and the
  energy at each fix is interpolated linearly between readings;
- ``MISSION_CURRENT``: the mission item in progress at each fix;
- ``PARAM_VALUE`` of the capacity parameter (ArduPilot ``BATT_CAPACITY``,
  PX4 ``BAT1_CAPACITY``, mAh; the gcs reads it before arming): the capacity
  in J is that charge times the flight's mean voltage (``energy_consumed /
  current_consumed``, else the mean reported pack voltage).

The mission's roles (takeoff, measurement waypoints and their holds, RTL),
the planned tour and energy come from ``plan.json``
(:func:`gcs.flight.load_flight_plan`, a view of the plan's record).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import UsageError
from gcs.flight import CAPACITY_PARAM, FlightPlan, load_flight_plan
from gcs.mavlink import global_position, text_of
from gcs.tlog import TlogScan, iter_tlog_messages, read_tlog_bytes
from planner.calibration import FlightRecord, TelemetrySample
from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.mission import MavCmd

__all__ = ["FlightLog", "flight_records_from_bytes", "read_flight_records"]

_UINT16_UNKNOWN = 0xFFFF
_CAPACITY_NAMES = frozenset(CAPACITY_PARAM.values())


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightLog:
    """The records of one flight (one per planned vehicle) and its plan."""

    flight_plan: FlightPlan
    tlog: Path
    records: tuple[FlightRecord, ...]
    silent: tuple[int, ...] = ()
    """Planned sysids that sent nothing at all in the log (not flown; skipped)."""


@dataclass(slots=True)
class _Battery:
    stamp_us: int
    energy_j: float
    remaining_pct: float | None


@dataclass(slots=True)
class _Vehicle:
    messages: int = 0
    fixes: list[tuple[int, int, float, float, float]] = field(default_factory=list)
    """``(stamp_us, time_boot_ms, lat_deg, lon_deg, relative_alt_m)``."""
    battery: list[_Battery] = field(default_factory=list)
    battery_seen: bool = False
    current: list[tuple[int, int]] = field(default_factory=list)
    """``(stamp_us, seq)`` of MISSION_CURRENT."""
    capacity_mah: float | None = None
    voltages_v: list[float] = field(default_factory=list)
    last_charge_mah: float | None = None
    last_energy_reported_j: float | None = None


def _decode(data: bytes, sysids: set[int], source: str) -> dict[int, _Vehicle]:
    out = {s: _Vehicle() for s in sysids}
    scan = TlogScan()
    for stamp_us, msg in iter_tlog_messages(data, scan, source=source):
        v = out.get(int(msg.get_srcSystem()))
        if v is None:
            continue  # the gcs's own frames, other systems
        v.messages += 1
        if isinstance(msg, mavlink2.MAVLink_global_position_int_message):
            g = global_position(msg)
            if not g.estimated:
                continue  # no position estimate yet
            v.fixes.append(
                (stamp_us, g.time_boot_ms, g.lat_deg, g.lon_deg, g.relative_alt_m)
            )
        elif isinstance(msg, mavlink2.MAVLink_mission_current_message):
            v.current.append((stamp_us, int(msg.seq)))
        elif isinstance(msg, mavlink2.MAVLink_sys_status_message):
            if int(msg.voltage_battery) not in (0, _UINT16_UNKNOWN):
                v.voltages_v.append(msg.voltage_battery / 1000.0)
        elif isinstance(msg, mavlink2.MAVLink_param_value_message):
            if text_of(msg.param_id) in _CAPACITY_NAMES and msg.param_value > 0:
                v.capacity_mah = float(msg.param_value)
        elif isinstance(msg, mavlink2.MAVLink_battery_status_message) and msg.id == 0:
            v.battery_seen = True
            volts = int(msg.voltages[0])
            if volts not in (0, _UINT16_UNKNOWN):
                v.voltages_v.append(volts / 1000.0)
            charge = int(msg.current_consumed)
            if charge >= 0:
                v.last_charge_mah = float(charge)
            if int(msg.energy_consumed) >= 0:
                energy = 100.0 * int(msg.energy_consumed)  # hJ -> J
                v.last_energy_reported_j = energy
            elif charge >= 0 and v.voltages_v:
                energy = charge * 3.6 * v.voltages_v[-1]  # mAh x V -> J
            else:
                continue
            remaining = int(msg.battery_remaining)
            v.battery.append(
                _Battery(stamp_us, energy, float(remaining) if remaining >= 0 else None)
            )
    return out


def _capacity_j(v: _Vehicle) -> float | None:
    if v.capacity_mah is None:
        return None
    if v.last_energy_reported_j and v.last_charge_mah:
        volts = v.last_energy_reported_j / (v.last_charge_mah * 3.6)
    elif v.voltages_v:
        volts = float(np.mean(v.voltages_v))
    else:
        return None
    return v.capacity_mah * 3.6 * volts


def _samples(v: _Vehicle, frame: LocalFrame) -> tuple[TelemetrySample, ...]:
    fixes = sorted(v.fixes, key=lambda f: (f[0], f[1]))
    stamps = np.array([f[0] for f in fixes], dtype=np.float64)
    boot_s = np.array([f[1] / 1000.0 for f in fixes])
    # Battery readings onto the vehicle clock, through the fixes around them.
    b_stamps = np.array([b.stamp_us for b in v.battery], dtype=np.float64)
    b_time = np.interp(b_stamps, stamps, boot_s)
    b_energy = np.array([b.energy_j for b in v.battery])
    order = np.argsort(b_time, kind="stable")
    b_time, b_energy = b_time[order], b_energy[order]
    enu = frame.to_enu(np.array([[f[2], f[3], frame.origin.alt_m] for f in fixes]))
    cur_stamps = [c[0] for c in v.current]
    bat_stamps = [b.stamp_us for b in v.battery]
    by_time: dict[float, TelemetrySample] = {}
    for k, f in enumerate(fixes):
        i = bisect.bisect_right(cur_stamps, f[0])
        j = bisect.bisect_right(bat_stamps, f[0])
        t = float(boot_s[k])
        by_time[t] = TelemetrySample(
            time_s=t,
            energy_consumed_j=float(np.interp(t, b_time, b_energy)),
            east_m=float(enu[k, 0]),
            north_m=float(enu[k, 1]),
            relative_alt_m=f[4],
            seq=v.current[i - 1][1] if i else None,
            remaining_pct=v.battery[j - 1].remaining_pct if j else None,
        )
    return tuple(by_time[t] for t in sorted(by_time))


def _record(fp: FlightPlan, sysid: int, v: _Vehicle, label: str) -> FlightRecord:
    if not v.battery_seen:
        raise UsageError(
            f"{label}: no BATTERY_STATUS from the vehicle; the calibration needs "
            "its energy_consumed (request the stream, or log the whole flight)"
        )
    if not v.battery:
        raise UsageError(
            f"{label}: BATTERY_STATUS reports neither energy_consumed nor "
            "current_consumed with a voltage"
        )
    if len(v.fixes) < 2:
        raise UsageError(f"{label}: no GLOBAL_POSITION_INT track from the vehicle")
    mission = fp.missions[sysid]
    takeoff = next(i.seq for i in mission.items if i.command == MavCmd.NAV_TAKEOFF)
    rtl = next(i.seq for i in mission.items if i.command == MavCmd.NAV_RETURN_TO_LAUNCH)
    seqs = sorted(seq for (s, seq) in fp.waypoints if s == sysid)
    route = fp.plan.route(sysid)
    try:
        return FlightRecord(
            label=label,
            sysid=sysid,
            samples=_samples(v, fp.plan.frame),
            waypoints_enu=route.waypoints_enu,
            waypoint_seqs=tuple(seqs),
            holds_s=tuple(fp.waypoints[(sysid, s)].hold_s for s in seqs),
            takeoff_seq=takeoff,
            return_seq=rtl,
            # Its own cruise layer (the plan's separation), not the plan's
            # measurement altitude: what it climbed to and came down from.
            altitude_m=fp.record.altitudes_m.get(sysid, fp.plan.params.altitude_m),
            planned_length_m=route.tour_length_m,
            planned_energy_j=fp.planned_energy_j[sysid],
            capacity_j=_capacity_j(v),
        )
    except InvalidScenarioError as err:
        raise UsageError(str(err)) from None


def flight_records_from_bytes(
    fp: FlightPlan, data: bytes, *, source: str = "<tlog>"
) -> tuple[tuple[FlightRecord, ...], tuple[int, ...]]:
    """``(records, silent sysids)`` from tlog bytes (module docstring).

    One record per planned vehicle that sent anything; the vehicles that sent
    nothing at all were not flown and are returned apart.

    Raises
    ------
    UsageError
        Not a tlog, no planned vehicle in it, or a vehicle without
        BATTERY_STATUS or track (the message names ``source`` and the sysid).
    """
    vehicles = _decode(data, set(fp.sysids), source)
    flown = [s for s in fp.sysids if vehicles[s].messages]
    if not flown:
        raise UsageError(
            f"{source}: no message from any planned vehicle (sysids "
            f"{', '.join(map(str, fp.sysids))}); is it this plan's flight log?"
        )
    records = tuple(_record(fp, s, vehicles[s], f"{source} sysid {s}") for s in flown)
    return records, tuple(s for s in fp.sysids if not vehicles[s].messages)


def read_flight_records(out_dir: Path, *, tlog: Path | None = None) -> FlightLog:
    """Read ``OUT/plan.json`` and ``OUT/flight.tlog`` (or ``tlog``).

    Raises
    ------
    UsageError
        A missing or invalid plan.json or tlog (the message names the file).
    """
    fp = load_flight_plan(out_dir)
    path = tlog if tlog is not None else fp.path.parent / "flight.tlog"
    data = read_tlog_bytes(path)
    if not data:
        raise UsageError(f"{path}: empty; no flight was logged")
    records, silent = flight_records_from_bytes(fp, data, source=str(path))
    return FlightLog(flight_plan=fp, tlog=path, records=records, silent=silent)
