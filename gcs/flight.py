"""Flying the planned missions: the plan on disk, preflight, arm, start, monitor.

:func:`load_flight_plan` reads ``out/plan.json`` and rebuilds exactly the
missions ``gcs plan`` exported (same firmware, same hold times), the waypoint
map that attributes measurements, and each vehicle's planned energy.

:class:`VehicleFlight` is one vehicle's flight as a pure state machine (fed
messages and an injected time, returns the messages to send)::

    PREFLIGHT  heartbeat, 3D fix, battery >= planned energy + reserve
    ARMING     COMMAND_LONG ARM (400), retried while temporarily rejected
    STARTING   ArduPilot: DO_SET_MODE AUTO (3) then MISSION_START (300);
               PX4: DO_SET_MODE AUTO.MISSION (main 4, sub 4)
    FLYING     progress from MISSION_CURRENT, energy from BATTERY_STATUS,
               failures: early RTL, battery failsafe, link loss (reported
               after 3 s of silence, a failure if it lasts link_timeout_s)
    LANDED / FAILED

A vehicle that lands after an early RTL (battery failsafe) ends LANDED with a
``cause``: the flight failed for it, and the command exits 1 naming it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import UsageError
from planner.errors import InvalidScenarioError
from planner.mission import build_missions
from planner.planfile import load_plan
from planner.types import Firmware, GeoPoint, Mission, Plan

__all__ = [
    "FlightPlan",
    "Phase",
    "VehicleFlight",
    "WaypointInfo",
    "autopilot_id",
    "load_flight_plan",
]

VEHICLE_COMPID = 1
_ARDUPILOT_AUTO = 3
_ARDUPILOT_RTL = 6
_ARDUPILOT_LAND = 9
_PX4_AUTO = 4
_PX4_MISSION = 4
_PX4_RTL = 5
_PX4_LAND = 6


def autopilot_id(firmware: str) -> int:
    """HEARTBEAT.autopilot expected for ``firmware``."""
    if firmware == "px4":
        return int(mavlink2.MAV_AUTOPILOT_PX4)
    return int(mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA)


@dataclass(frozen=True, slots=True, kw_only=True)
class WaypointInfo:
    """A measurement waypoint of one vehicle: which target and anchor it serves."""

    sysid: int
    seq: int
    target: str
    target_index: int
    anchor: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    hold_s: float


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightPlan:
    """Everything the flight needs from ``out/plan.json``."""

    path: Path
    plan: Plan
    firmware: Firmware
    missions: Mapping[int, Mission]
    waypoints: Mapping[tuple[int, int], WaypointInfo]
    planned_energy_j: Mapping[int, float]
    budget_j: float
    home: GeoPoint

    @property
    def sysids(self) -> tuple[int, ...]:
        return tuple(sorted(self.missions))


def load_flight_plan(out_dir: Path) -> FlightPlan:
    """Read ``OUT/plan.json`` and rebuild the exported missions.

    Raises
    ------
    UsageError
        No plan.json, or one that is not valid (the message names the field).
    """
    path = out_dir / "plan.json" if out_dir.is_dir() else out_dir
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(
            f"{path}: no such file; run 'gcs plan CSV --out {out_dir}' first"
        ) from None
    except OSError as err:
        raise UsageError(f"{path}: cannot read ({err.strerror})") from None
    try:
        plan = load_plan(text, source=str(path))
    except InvalidScenarioError as err:
        raise UsageError(str(err)) from None
    doc = json.loads(text)
    firmware: Firmware = doc.get("missions", {}).get("firmware", "ardupilot")
    holds: dict[int, tuple[float, ...]] = {}
    planned: dict[int, float] = {}
    info: dict[tuple[int, int], WaypointInfo] = {}
    wmap = {
        (int(w["sysid"]), int(w["seq"])): w
        for w in doc.get("missions", {}).get("waypoint_map", [])
    }
    for v in doc["vehicles"]:
        sysid = int(v["sysid"])
        holds[sysid] = tuple(float(x["hold_s"]) for x in v["visits"])
        planned[sysid] = float(v["energy_j"]) + float(v.get("extra_hover_j", 0.0))
    missions = {
        m.sysid: m for m in build_missions(plan, firmware=firmware, holds_s=holds)
    }
    by_vehicle = {int(v["sysid"]): v["visits"] for v in doc["vehicles"]}
    for (sysid, seq), w in wmap.items():
        visits = by_vehicle[sysid]
        visit = next(
            x
            for x in visits
            if x["target_index"] == w["target_index"] and x["anchor"] == w["anchor"]
        )
        info[(sysid, seq)] = WaypointInfo(
            sysid=sysid,
            seq=seq,
            target=str(w["target"]),
            target_index=int(w["target_index"]),
            anchor=int(w["anchor"]),
            lat_deg=float(visit["lat_deg"]),
            lon_deg=float(visit["lon_deg"]),
            alt_m=float(visit["alt_m"]),
            hold_s=float(visit["hold_s"]),
        )
    return FlightPlan(
        path=path,
        plan=plan,
        firmware=firmware,
        missions=missions,
        waypoints=info,
        planned_energy_j=planned,
        budget_j=plan.params.energy.budget_j,
        home=plan.scenario.home,
    )


class Phase(Enum):
    RESUMING = "resuming"
    PREFLIGHT = "preflight"
    ARMING = "arming"
    STARTING = "starting"
    FLYING = "flying"
    LANDED = "landed"
    FAILED = "failed"


_RETRY_RESULTS = {
    int(mavlink2.MAV_RESULT_TEMPORARILY_REJECTED),
    int(mavlink2.MAV_RESULT_FAILED),
    int(mavlink2.MAV_RESULT_IN_PROGRESS),
}


@dataclass(slots=True)
class _Pending:
    command: int
    params: tuple[float, ...]
    sent_s: float
    tries: int = 1


@dataclass(slots=True)
class VehicleFlight:
    """One vehicle's preflight, arming, start and monitoring (pure)."""

    sysid: int
    firmware: str
    planned_j: float
    budget_j: float
    n_items: int
    reserve_j: float = 0.0
    preflight_timeout_s: float = 15.0
    arm_timeout_s: float = 20.0
    command_timeout_s: float = 1.5
    command_retries: int = 5
    link_timeout_s: float = 10.0
    phase: Phase = Phase.PREFLIGHT
    cause: str | None = None
    # telemetry
    heartbeat_seen: bool = False
    armed: bool = False
    custom_mode: int | None = None
    fix_type: int = 0
    consumed_j: float | None = None
    remaining_pct: int | None = None
    current_seq: int = 0
    landed_state: int = 0
    airborne_seen: bool = False
    armed_in_flight: bool = False
    last_text: str | None = None
    last_rssi: str | None = None
    _phase_start_s: float = 0.0
    _pending: _Pending | None = None
    _next_try_s: float = 0.0
    _start_step: int = 0
    lost_since_s: float | None = None
    events: list[str] = field(default_factory=list)

    @property
    def rtl_seq(self) -> int:
        return self.n_items - 1

    @property
    def done(self) -> bool:
        return self.phase in (Phase.LANDED, Phase.FAILED)

    @property
    def ok(self) -> bool:
        return self.phase is Phase.LANDED and self.cause is None

    @property
    def state_text(self) -> str:
        if self.phase is Phase.FAILED or (self.phase is Phase.LANDED and self.cause):
            return f"{self.phase.value}: {self.cause}"
        return str(self.phase.value)

    def start(self, now_s: float, *, resume: bool = False) -> list[Any]:
        self.phase = Phase.RESUMING if resume else Phase.PREFLIGHT
        self._phase_start_s = now_s
        return []

    # telemetry -----------------------------------------------------------
    def _observe(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.heartbeat_seen = True
            self.armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
            self.custom_mode = int(msg.custom_mode)
            if self.armed and self.phase is Phase.FLYING:
                self.armed_in_flight = True
        elif kind == "GPS_RAW_INT":
            self.fix_type = int(msg.fix_type)
        elif kind == "BATTERY_STATUS":
            if int(msg.energy_consumed) >= 0:
                self.consumed_j = 100.0 * int(msg.energy_consumed)  # hJ -> J
            if int(msg.battery_remaining) >= 0:
                self.remaining_pct = int(msg.battery_remaining)
        elif kind == "MISSION_CURRENT":
            self.current_seq = int(msg.seq)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = int(msg.landed_state)
            if self.landed_state in (
                mavlink2.MAV_LANDED_STATE_IN_AIR,
                mavlink2.MAV_LANDED_STATE_LANDING,
            ):
                self.airborne_seen = True
        elif kind == "GLOBAL_POSITION_INT":
            if int(msg.relative_alt) > 2000:
                self.airborne_seen = True
        elif (
            kind == "STATUSTEXT" and int(msg.severity) <= mavlink2.MAV_SEVERITY_WARNING
        ):
            text = msg.text
            if isinstance(text, bytes):
                text = text.decode(errors="replace")
            self.last_text = str(text).rstrip("\x00")

    @property
    def remaining_j(self) -> float | None:
        """Energy left, assuming the plan's battery (BATTERY_STATUS carries no
        capacity): the smaller of budget - consumed and budget x remaining %."""
        left = []
        if self.consumed_j is not None:
            left.append(self.budget_j - self.consumed_j)
        if self.remaining_pct is not None:
            left.append(self.budget_j * self.remaining_pct / 100.0)
        return min(left) if left else None

    @property
    def used_j(self) -> float | None:
        if self.consumed_j is not None:
            return self.consumed_j
        if self.remaining_pct is not None:
            return self.budget_j * (100 - self.remaining_pct) / 100.0
        return None

    def _in_rtl(self) -> bool:
        if self.custom_mode is None:
            return False
        if self.firmware == "px4":
            main = (self.custom_mode >> 16) & 0xFF
            sub = (self.custom_mode >> 24) & 0xFF
            return main == _PX4_AUTO and sub in (_PX4_RTL, _PX4_LAND)
        return self.custom_mode in (_ARDUPILOT_RTL, _ARDUPILOT_LAND)

    # commands ------------------------------------------------------------
    def _command(self, command: int, params: tuple[float, ...], now_s: float) -> Any:
        self._pending = _Pending(command, params, now_s)
        return self._command_msg(command, params)

    def _command_msg(self, command: int, params: tuple[float, ...]) -> Any:
        p = [*params, *([0.0] * (7 - len(params)))]
        return mavlink2.MAVLink_command_long_message(
            target_system=self.sysid,
            target_component=VEHICLE_COMPID,
            command=command,
            confirmation=0,
            param1=p[0],
            param2=p[1],
            param3=p[2],
            param4=p[3],
            param5=p[4],
            param6=p[5],
            param7=p[6],
        )

    def _fail(self, cause: str) -> list[Any]:
        self.phase = Phase.FAILED
        self.cause = cause
        self._pending = None
        self.events.append(f"sysid {self.sysid}: {cause}")
        return []

    def abort(self, cause: str) -> None:
        """Stop monitoring this vehicle with ``cause`` (e.g. the flight timed out)."""
        if not self.done:
            self._fail(cause)

    def link_lost(self, silent_s: float, now_s: float) -> None:
        """The link layer saw no heartbeat for ``silent_s``: report it now;
        fail if it does not come back within :attr:`link_timeout_s`."""
        if self.done or self.lost_since_s is not None:
            return
        self.lost_since_s = now_s - silent_s
        self.events.append(
            f"sysid {self.sysid}: link lost (no heartbeat for {silent_s:.1f} s)"
        )

    def _goto(self, phase: Phase, now_s: float) -> None:
        self.phase = phase
        self._phase_start_s = now_s
        self._pending = None
        self._next_try_s = now_s

    def _start_msgs(self, now_s: float) -> list[Any]:
        """The next command of the start sequence for this autopilot."""
        if self.firmware == "px4":
            return [
                self._command(
                    mavlink2.MAV_CMD_DO_SET_MODE,
                    (
                        float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                        float(_PX4_AUTO),
                        float(_PX4_MISSION),
                    ),
                    now_s,
                )
            ]
        if self._start_step == 0:
            return [
                self._command(
                    mavlink2.MAV_CMD_DO_SET_MODE,
                    (
                        float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
                        float(_ARDUPILOT_AUTO),
                    ),
                    now_s,
                )
            ]
        return [self._command(mavlink2.MAV_CMD_MISSION_START, (0.0, 0.0), now_s)]

    def handle(self, msg: Any, now_s: float) -> list[Any]:
        if int(msg.get_srcSystem()) != self.sysid:
            return []
        if self.lost_since_s is not None and msg.get_type() == "HEARTBEAT":
            self.events.append(
                f"sysid {self.sysid}: link restored after "
                f"{now_s - self.lost_since_s:.1f} s"
            )
            self.lost_since_s = None
        self._observe(msg)
        if (
            msg.get_type() == "COMMAND_ACK"
            and self._pending is not None
            and int(msg.command) == self._pending.command
        ):
            return self._on_ack(int(msg.result), now_s)
        return self.poll(now_s)

    def _on_ack(self, result: int, now_s: float) -> list[Any]:
        pending = self._pending
        assert pending is not None
        self._pending = None
        accepted = result == mavlink2.MAV_RESULT_ACCEPTED
        name = mavlink2.enums["MAV_RESULT"].get(result)
        rname = name.name if name is not None else str(result)
        if self.phase is Phase.ARMING:
            if accepted:
                self._goto(Phase.STARTING, now_s)
                return self._start_msgs(now_s)
            if result in _RETRY_RESULTS:
                self._next_try_s = now_s + 1.0
                return []
            why = f" ({self.last_text})" if self.last_text else ""
            return self._fail(f"arming refused: {rname}{why}")
        if self.phase is Phase.STARTING:
            if not accepted:
                why = f" ({self.last_text})" if self.last_text else ""
                return self._fail(
                    f"start refused: command {pending.command} {rname}{why}"
                )
            if self.firmware != "px4" and self._start_step == 0:
                self._start_step = 1
                return self._start_msgs(now_s)
            self._goto(Phase.FLYING, now_s)
        return []

    def poll(self, now_s: float) -> list[Any]:
        if self.done:
            return []
        if (
            self.lost_since_s is not None
            and now_s - self.lost_since_s >= self.link_timeout_s
        ):
            return self._fail(
                f"link lost (no heartbeat for {now_s - self.lost_since_s:.1f} s)"
            )
        elapsed = now_s - self._phase_start_s
        if self._pending is not None and now_s - self._pending.sent_s >= (
            self.command_timeout_s
        ):
            if self._pending.tries > self.command_retries:
                return self._fail(
                    f"no COMMAND_ACK for command {self._pending.command} after "
                    f"{self.command_retries} retries"
                )
            self._pending.tries += 1
            self._pending.sent_s = now_s
            return [self._command_msg(self._pending.command, self._pending.params)]
        if self.phase is Phase.RESUMING:
            if self.heartbeat_seen and self.landed_state:
                if (
                    self.armed
                    or self.landed_state != mavlink2.MAV_LANDED_STATE_ON_GROUND
                ):
                    self.airborne_seen = True
                    self.armed_in_flight = self.armed
                    self._goto(Phase.FLYING, now_s)
                else:
                    self._goto(Phase.LANDED, now_s)
            elif elapsed > self.preflight_timeout_s:
                return self._fail("no heartbeat and landed state after reconnecting")
            return []
        if self.phase is Phase.PREFLIGHT:
            remaining = self.remaining_j
            ready = self.heartbeat_seen and self.fix_type >= 3 and remaining is not None
            if ready and remaining is not None:
                need = self.planned_j + self.reserve_j
                if remaining < need:
                    return self._fail(
                        f"battery {remaining / 1000:.1f} kJ < planned "
                        f"{self.planned_j / 1000:.1f} kJ + reserve "
                        f"{self.reserve_j / 1000:.1f} kJ"
                    )
                self._goto(Phase.ARMING, now_s)
                return self.poll(now_s)
            if elapsed > self.preflight_timeout_s:
                missing = [
                    what
                    for what, ok in (
                        ("heartbeat", self.heartbeat_seen),
                        ("3D GPS fix", self.fix_type >= 3),
                        ("BATTERY_STATUS", remaining is not None),
                    )
                    if not ok
                ]
                return self._fail(
                    f"preflight: no {', '.join(missing)} after "
                    f"{self.preflight_timeout_s:.0f} s"
                )
            return []
        if self.phase is Phase.ARMING:
            if self._pending is None and now_s >= self._next_try_s:
                if elapsed > self.arm_timeout_s:
                    why = f": {self.last_text}" if self.last_text else ""
                    return self._fail(
                        f"arming refused for {self.arm_timeout_s:.0f} s{why}"
                    )
                return [
                    self._command(
                        mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0.0), now_s
                    )
                ]
            return []
        if self.phase is Phase.FLYING:
            if self._in_rtl() and self.current_seq < self.rtl_seq and not self.cause:
                why = f" ({self.last_text})" if self.last_text else ""
                self.cause = f"early RTL at item {self.current_seq}{why}"
                self.events.append(f"sysid {self.sysid}: {self.cause}")
            if (
                self.airborne_seen
                and self.armed_in_flight
                and not self.armed
                and self.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
            ):
                if self.current_seq < self.rtl_seq and not self.cause:
                    why = f" ({self.last_text})" if self.last_text else ""
                    self.cause = f"landed early at item {self.current_seq}{why}"
                self._goto(Phase.LANDED, now_s)
        return []

    def progress_text(self) -> str:
        return f"{min(self.current_seq, self.rtl_seq)}/{self.rtl_seq}"


def energy_text(j: float | None) -> str:
    return "-" if j is None or not math.isfinite(j) else f"{j / 1000:.1f}"
