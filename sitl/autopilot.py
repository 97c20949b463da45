"""One simulated vehicle's MAVLink behaviour, free of sockets and clocks.

:class:`SimVehicle` takes decoded messages and the time (wall seconds for the
protocol, the shared simulated clock for flight) and returns the messages to
send. It owns a :class:`~sitl.mission_server.MissionServer`, a
:class:`~sitl.vehicle.VehicleState` and the RSSI payload. The UDP driver
(:mod:`sitl.server`) only moves bytes.

Streams are scheduled in wall time, so a GCS sees the same rates whatever the
speedup; every ``time_boot_ms`` is the vehicle's *simulated* time since boot,
so positions and RSSI samples share one timeline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from planner.geo import LocalFrame
from planner.types import GeoPoint, MissionItem, World
from sitl import vehicle as fm
from sitl.mission_server import DEFAULT_CAPACITY, MissionServer
from sitl.modes import Autopilot, Mode, custom_mode_of, mode_from_set_mode, mode_name
from sitl.payload import REPLAY_COMMAND, PayloadLog
from sitl.radio import RadioChannel

__all__ = ["DEFAULT_HOME", "EnergyRecord", "SimVehicle", "VehicleConfig"]

DEFAULT_HOME = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
GCS_MISSION_MESSAGES = frozenset(
    {
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_CLEAR_ALL",
        "MISSION_ACK",
    }
)
FORCE_MAGIC = 21196  # ARM_DISARM param2: skip the checks
UINT16_MAX = 0xFFFF

RESULT_ACCEPTED: int = mavlink2.MAV_RESULT_ACCEPTED
RESULT_DENIED: int = mavlink2.MAV_RESULT_DENIED
RESULT_UNSUPPORTED: int = mavlink2.MAV_RESULT_UNSUPPORTED
RESULT_FAILED: int = mavlink2.MAV_RESULT_FAILED
RESULT_TEMPORARILY_REJECTED: int = mavlink2.MAV_RESULT_TEMPORARILY_REJECTED

CAPABILITIES = (
    mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)

# Default stream intervals in wall seconds, by message id.
DEFAULT_INTERVALS_S: dict[int, float] = {
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.2,
    mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: 0.5,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE: 0.5,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: 5.0,
    mavlink2.MAVLINK_MSG_ID_NAMED_VALUE_INT: 1.0,  # the payload's RSSI_N count
}


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleConfig:
    """What does not change while a vehicle runs."""

    sysid: int
    compid: int = 1
    autopilot: Autopilot = "ardupilot"
    home: GeoPoint = DEFAULT_HOME
    flight: fm.FlightParams = field(default_factory=fm.FlightParams)
    capacity: int = DEFAULT_CAPACITY
    gps_fix_delay_s: float = 0.0

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 254:
            raise ValueError(f"sysid {self.sysid} outside 1..254")


@dataclass(frozen=True, slots=True, kw_only=True)
class EnergyRecord:
    """Energy used by one vehicle so far, to compare a flight with its plan."""

    sysid: int
    sim_time_s: float
    energy_used_j: float
    horizontal_m: float
    hover_s: float
    remaining_pct: int


class SimVehicle:
    """A vehicle: mission server + flight model + payload + streams."""

    def __init__(
        self,
        config: VehicleConfig,
        *,
        world: World | None = None,
        now_s: float = 0.0,
    ) -> None:
        self.config = config
        self.frame = LocalFrame(config.home)
        self.radio: RadioChannel | None = None
        self.beacons_enu: tuple[tuple[int, tuple[float, float, float]], ...] = ()
        self._receiver_memo: tuple[fm.Vec3, fm.Vec3] | None = None
        self.range_m = 0.0
        if world is not None:
            self._set_world(world)
        home_item = self._home_item if config.autopilot == "ardupilot" else None
        self.missions = MissionServer(capacity=config.capacity, home_item=home_item)
        self.first_seq = 1 if config.autopilot == "ardupilot" else 0
        self.notes: list[str] = []
        self.energy_records: list[EnergyRecord] = []
        self._boot(now_s)

    # -- life cycle ----------------------------------------------------------

    def _boot(self, now_s: float) -> None:
        self.boot_wall_s = now_s
        self.state = fm.VehicleState(current_seq=self.first_seq)
        self.plan = fm.FlightPlan(first_seq=self.first_seq)
        self._rebuild_plan()
        self.intervals_s = dict(DEFAULT_INTERVALS_S)
        self.next_due_s = dict.fromkeys(self.intervals_s, now_s)
        self.reboot_requested = False
        self.critical = False
        # The payload's record restarts with time_boot_ms.
        self.payload = PayloadLog()

    def reboot(self, now_s: float) -> None:
        """Power-cycle: state and streams reset, stored missions survive."""
        self.notes.append(f"sysid {self.config.sysid}: reboot")
        self._boot(now_s)

    def _set_world(self, world: World) -> None:
        self.radio = RadioChannel.create(
            model=world.radio,
            shadowing_sigma_db=world.shadowing_sigma_db,
            quantization_db=world.quantization_db,
            seed=world.seed,
            sysid=self.config.sysid,
        )
        self.range_m = world.range_m
        beacons = []
        for b in world.beacons:
            enu = self.frame.to_enu(
                [
                    b.position.lat_deg,
                    b.position.lon_deg,
                    world.home.alt_m + b.position.alt_m,
                ]
            )
            beacons.append((b.number, (float(enu[0]), float(enu[1]), float(enu[2]))))
        self.beacons_enu = tuple(beacons)

    def _home_item(self) -> MissionItem:
        h = self.config.home
        return MissionItem(
            seq=0,
            frame=0,
            command=16,
            current=0,
            autocontinue=1,
            x_e7=round(h.lat_deg * 1e7),
            y_e7=round(h.lon_deg * 1e7),
            z_m=h.alt_m,
        )

    def _rebuild_plan(self) -> None:
        self.plan = fm.prepare_plan(
            self.missions.mission(0),
            frame=self.frame,
            home_alt_m=self.config.home.alt_m,
            first_seq=self.first_seq,
        )
        if not self.state.mission_running and not self.state.armed:
            self.state = replace(
                self.state, current_seq=self.first_seq, mission_complete=False
            )
        self.missions = self.missions.with_current(self.state.current_seq)

    # -- time ----------------------------------------------------------------

    def boot_ms(self) -> int:
        return int(self.state.time_s * 1000.0) & 0xFFFFFFFF

    def has_fix(self, now_s: float) -> bool:
        return now_s - self.boot_wall_s >= self.config.gps_fix_delay_s

    def tick(self, *, now_s: float, dt_sim_s: float) -> list[Any]:
        """Advance the flight by ``dt_sim_s`` and emit due streams and timeouts."""
        out: list[Any] = []
        if dt_sim_s > 0:
            self.state, events = fm.step(
                self.state, plan=self.plan, dt_s=dt_sim_s, params=self.config.flight
            )
            if self.state.mode is Mode.TAKEOFF and not self.state.queue:
                self.state = replace(self.state, mode=Mode.HOLD)
            out.extend(self._events(events))
        out.extend(self.payload.drain())
        self.missions, polled = self.missions.with_current(self.state.current_seq).poll(
            now_s=now_s
        )
        out.extend(polled.messages)
        for msg_id, interval in self.intervals_s.items():
            if interval <= 0 or now_s < self.next_due_s[msg_id]:
                continue
            # Stay on the nominal grid unless we fell a whole interval behind.
            due = self.next_due_s[msg_id] + interval
            self.next_due_s[msg_id] = due if due > now_s else now_s + interval
            msg = self._build(msg_id, now_s)
            if msg is not None:
                out.append(msg)
        return out

    def _events(self, events: list[fm.Event]) -> list[Any]:
        out: list[Any] = []
        for ev in events:
            if isinstance(ev, fm.ItemReached):
                out.append(mavlink2.MAVLink_mission_item_reached_message(seq=ev.seq))
            elif isinstance(ev, fm.CurrentChanged):
                self.missions = self.missions.with_current(ev.seq)
                out.append(self._mission_current())
            elif isinstance(ev, fm.HoverSample):
                out.extend(self._rssi(ev))
            elif isinstance(ev, fm.Landed):
                out.append(self._extended_sys_state())
                self._record_energy()
            elif isinstance(ev, fm.Text):
                if ev.severity <= fm.SEVERITY_CRITICAL:
                    self.critical = True
                out.append(self._text(ev.text, ev.severity))
        return out

    def _record_energy(self) -> None:
        rec = self.energy()
        self.energy_records.append(rec)
        self.notes.append(
            f"sysid {rec.sysid}: landed at t={rec.sim_time_s:.1f}s sim, energy used "
            f"{rec.energy_used_j:.1f} J ({rec.horizontal_m:.1f} m flown, "
            f"{rec.hover_s:.1f} s hovering), {rec.remaining_pct}% left"
        )

    def energy(self) -> EnergyRecord:
        s = self.state
        return EnergyRecord(
            sysid=self.config.sysid,
            sim_time_s=s.time_s,
            energy_used_j=s.consumed_j,
            horizontal_m=s.horizontal_m,
            hover_s=s.hover_s,
            remaining_pct=self.config.flight.battery.remaining_pct(s.consumed_j),
        )

    def _rssi(self, ev: fm.HoverSample) -> list[Any]:
        if self.radio is None:
            return []
        e, n, u = self._receiver_enu(ev.pos_enu)
        ms = int(ev.time_s * 1000.0) & 0xFFFFFFFF
        samples = []
        for number, (be, bn, bu) in self.beacons_enu:
            d = math.sqrt((e - be) ** 2 + (n - bn) ** 2 + (u - bu) ** 2)
            if d <= self.range_m:
                samples.append((number, self.radio.sample_dbm(d)))
        if not samples:
            return []
        return self.payload.record(ms, ev.seq, tuple(samples))

    # -- incoming ------------------------------------------------------------

    def handle(self, msg: Any, *, now_s: float) -> list[Any]:
        """React to one decoded message addressed to us (or broadcast)."""
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.config.sysid):
            return []
        tcomp = getattr(msg, "target_component", 0)
        if tcomp not in (0, self.config.compid):
            return []
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind in GCS_MISSION_MESSAGES:
            self.missions, reply = self.missions.handle(msg, src=src, now_s=now_s)
            if reply.changed == 0:
                self._rebuild_plan()
            return list(reply.messages)
        if kind == "COMMAND_LONG":
            params = (
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                msg.param5,
                msg.param6,
                msg.param7,
            )
            return self._command(int(msg.command), params, src, now_s)
        if kind == "COMMAND_INT":
            params = (
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                float(msg.x),
                float(msg.y),
                msg.z,
            )
            return self._command(int(msg.command), params, src, now_s)
        if kind == "SET_MODE":
            result, out = self._set_mode(float(msg.custom_mode), math.nan)
            return [_ack(mavlink2.MAVLINK_MSG_ID_SET_MODE, result, src), *out]
        if kind == "MISSION_SET_CURRENT":
            return self._set_current(int(msg.seq))[1]
        if kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ"):
            return [
                mavlink2.MAVLink_param_value_message(
                    param_id=b"SYSID_THISMAV",
                    param_value=float(self.config.sysid),
                    param_type=mavlink2.MAV_PARAM_TYPE_REAL32,
                    param_count=1,
                    param_index=0,
                )
            ]
        if kind == "PING" and msg.target_system == 0:
            return [
                mavlink2.MAVLink_ping_message(
                    time_usec=msg.time_usec,
                    seq=msg.seq,
                    target_system=src[0],
                    target_component=src[1],
                )
            ]
        return []

    def _command(
        self,
        command: int,
        p: tuple[float, ...],
        src: tuple[int, int],
        now_s: float,
    ) -> list[Any]:
        extra: list[Any] = []
        result = RESULT_UNSUPPORTED
        if command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            result, extra = self._arm_disarm(p[0], p[1], now_s)
        elif command == mavlink2.MAV_CMD_DO_SET_MODE:
            self.notes.append(
                f"sysid {self.config.sysid}: DO_SET_MODE {p[0]:g} {p[1]:g} {p[2]:g}"
            )
            result, extra = self._set_mode(p[1], p[2])
        elif command == mavlink2.MAV_CMD_MISSION_START:
            result, extra = self._mission_start(p[0])
        elif command == mavlink2.MAV_CMD_NAV_TAKEOFF:
            result, extra = self._takeoff(p[6])
        elif command == mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result, extra = self._change_mode(Mode.RTL)
        elif command == mavlink2.MAV_CMD_NAV_LAND:
            result, extra = self._change_mode(Mode.LAND)
        elif command == mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = _int_or(p[0], -1)
            result, extra = self._set_current(
                self.state.current_seq if seq == -1 else seq
            )
        elif command == mavlink2.MAV_CMD_DO_CHANGE_SPEED:
            if p[1] > 0:
                self.state = replace(self.state, speed_m_s=float(p[1]))
                result = RESULT_ACCEPTED
            else:
                result = RESULT_DENIED
        elif command == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            msg = self._build(_int_or(p[0], -1), now_s, requested=True)
            result = RESULT_ACCEPTED if msg is not None else RESULT_UNSUPPORTED
            extra = [msg] if msg is not None else []
        elif command == REPLAY_COMMAND:
            result = self._replay(p[4], p[5])
        elif command == mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result, extra = RESULT_ACCEPTED, [self._autopilot_version()]
        elif command == mavlink2.MAV_CMD_GET_HOME_POSITION:
            result, extra = RESULT_ACCEPTED, [self._home_position()]
        elif command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(_int_or(p[0], -1), p[1], now_s)
        elif command == mavlink2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if _int_or(p[0], 0) == 1 and self.state.landed:
                result = RESULT_ACCEPTED
                self.reboot_requested = True
            else:
                result = RESULT_DENIED
        return [_ack(command, result, src), *extra]

    def _replay(self, first_ms: float, last_ms: float) -> int:
        """Send a window of RSSI samples again (:mod:`sitl.payload`)."""
        if self.radio is None:
            return RESULT_UNSUPPORTED
        first, last = _int_or(first_ms, -1), _int_or(last_ms, -1)
        if first < 0 or last < first:
            return RESULT_DENIED
        if not self.payload.replay(first, last):
            return RESULT_TEMPORARILY_REJECTED
        return RESULT_ACCEPTED

    def _arm_disarm(self, p1: float, p2: float, now_s: float) -> tuple[int, list[Any]]:
        force = _int_or(p2, 0) == FORCE_MAGIC
        if _int_or(p1, 0) != 1:
            if self.state.armed and not self.state.landed and not force:
                return RESULT_DENIED, [self._text("Disarm: vehicle is airborne")]
            was = self.state.armed
            self.state = fm.disarm(self.state)
            return RESULT_ACCEPTED, [self._text("Disarmed")] if was else []
        if self.state.armed:
            return RESULT_ACCEPTED, []
        if not force:
            reason = None
            if not self.plan.has_items:
                reason = "PreArm: no mission loaded"
            elif not self.has_fix(now_s):
                reason = "PreArm: no GPS 3D fix"
            elif self.config.flight.battery.remaining_j(self.state.consumed_j) <= 0:
                reason = "PreArm: battery empty"
            if reason is not None:
                return RESULT_FAILED, [self._text(reason, fm.SEVERITY_CRITICAL)]
        self.state = fm.arm(self.state)
        out = [self._text("Armed")]
        if self.state.mode is Mode.AUTO:
            self.state, events = fm.begin_mission(
                self.state, plan=self.plan, first=None, params=self.config.flight
            )
            out.extend(self._events(events))
        return RESULT_ACCEPTED, out

    def _set_mode(self, custom: float, sub: float) -> tuple[int, list[Any]]:
        mode = mode_from_set_mode(self.config.autopilot, custom, sub)
        if mode is None:
            return RESULT_FAILED, [self._text("Mode change refused: unknown mode")]
        if mode is Mode.TAKEOFF:
            return self._takeoff(math.nan)
        return self._change_mode(mode)

    def _change_mode(self, mode: Mode) -> tuple[int, list[Any]]:
        if mode is Mode.AUTO and not self.plan.has_items:
            return RESULT_FAILED, [self._text("Mode AUTO refused: no mission")]
        changed = mode is not self.state.mode
        self.state, events = fm.set_mode(
            self.state, mode, plan=self.plan, params=self.config.flight
        )
        out = self._events(events)
        if changed:
            out.append(self._text(f"Mode {mode_name(mode, self.config.autopilot)}"))
        return RESULT_ACCEPTED, out

    def _mission_start(self, first: float) -> tuple[int, list[Any]]:
        if not self.plan.has_items:
            return RESULT_FAILED, [self._text("Mission start refused: no mission")]
        if not self.state.armed:
            return RESULT_DENIED, [self._text("Mission start refused: not armed")]
        start = _int_or(first, 0)
        if self.state.mission_running and start <= 0:
            return RESULT_ACCEPTED, []
        self.state, events = fm.begin_mission(
            self.state,
            plan=self.plan,
            first=start if start > 0 else None,
            params=self.config.flight,
        )
        return RESULT_ACCEPTED, [*self._events(events), self._text("Mission started")]

    def _takeoff(self, alt_m: float) -> tuple[int, list[Any]]:
        if not self.state.armed:
            return RESULT_DENIED, [self._text("Takeoff refused: not armed")]
        mode = Mode.GUIDED if self.config.autopilot == "ardupilot" else Mode.TAKEOFF
        self.state = replace(self.state, mode=mode)
        alt = float(alt_m) if math.isfinite(alt_m) and alt_m > 0 else None
        self.state = fm.takeoff(self.state, alt_m=alt, params=self.config.flight)
        return RESULT_ACCEPTED, [self._text("Taking off")]

    def _set_current(self, seq: int) -> tuple[int, list[Any]]:
        if not self.first_seq <= seq < len(self.plan.items):
            return RESULT_DENIED, [self._text(f"Set current refused: no item {seq}")]
        self.state, events = fm.set_current(
            self.state, seq, plan=self.plan, params=self.config.flight
        )
        self.missions = self.missions.with_current(seq)
        return RESULT_ACCEPTED, self._events(events)

    def _set_interval(self, msg_id: int, interval_us: float, now_s: float) -> int:
        if msg_id not in DEFAULT_INTERVALS_S:
            return RESULT_UNSUPPORTED
        us = _int_or(interval_us, 0)
        if us == 0:
            self.intervals_s[msg_id] = DEFAULT_INTERVALS_S[msg_id]
        elif us < 0:
            self.intervals_s[msg_id] = 0.0
        else:
            self.intervals_s[msg_id] = max(us / 1e6, 0.01)
        self.next_due_s[msg_id] = now_s
        return RESULT_ACCEPTED

    # -- outgoing ------------------------------------------------------------

    def _text(self, text: str, severity: int = fm.SEVERITY_INFO) -> Any:
        self.notes.append(f"sysid {self.config.sysid}: {text}")
        return mavlink2.MAVLink_statustext_message(
            severity=severity, text=text.encode()[:50], id=0, chunk_seq=0
        )

    def _build(self, msg_id: int, now_s: float, *, requested: bool = False) -> Any:
        s = self.state
        if msg_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
            return self._heartbeat()
        if msg_id == mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, alt_amsl = self._geodetic()
            ve, vn, vu = s.vel_enu_m_s
            return mavlink2.MAVLink_global_position_int_message(
                time_boot_ms=self.boot_ms(),
                lat=round(lat * 1e7),
                lon=round(lon * 1e7),
                alt=round(alt_amsl * 1000.0),
                relative_alt=round(s.pos_enu[2] * 1000.0),
                vx=_i16(vn * 100.0),
                vy=_i16(ve * 100.0),
                vz=_i16(-vu * 100.0),
                hdg=self._heading_cdeg(),
            )
        if msg_id == mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT:
            lat, lon, alt_amsl = self._geodetic()
            fix = 3 if self.has_fix(now_s) else 1
            ve, vn, _ = s.vel_enu_m_s
            return mavlink2.MAVLink_gps_raw_int_message(
                time_usec=int(s.time_s * 1e6),
                fix_type=fix,
                lat=round(lat * 1e7),
                lon=round(lon * 1e7),
                alt=round(alt_amsl * 1000.0),
                eph=80,
                epv=120,
                vel=min(round(math.hypot(ve, vn) * 100.0), UINT16_MAX - 1),
                cog=self._heading_cdeg(),
                satellites_visible=12 if fix == 3 else 0,
            )
        if msg_id == mavlink2.MAVLINK_MSG_ID_ATTITUDE:
            hdg = self._heading_cdeg()
            yaw = math.radians(hdg / 100.0) if hdg != UINT16_MAX else 0.0
            if yaw > math.pi:
                yaw -= 2 * math.pi
            return mavlink2.MAVLink_attitude_message(
                time_boot_ms=self.boot_ms(),
                roll=0.0,
                pitch=0.0,
                yaw=yaw,
                rollspeed=0.0,
                pitchspeed=0.0,
                yawspeed=0.0,
            )
        if msg_id == mavlink2.MAVLINK_MSG_ID_SYS_STATUS:
            pct = self._battery_pct()
            sensors = (
                mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO
                | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG
                | mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                | mavlink2.MAV_SYS_STATUS_SENSOR_GPS
            )
            return mavlink2.MAVLink_sys_status_message(
                onboard_control_sensors_present=sensors,
                onboard_control_sensors_enabled=sensors,
                onboard_control_sensors_health=sensors,
                load=100,
                voltage_battery=self._voltage_mv(),
                current_battery=-1,
                battery_remaining=pct,
                drop_rate_comm=0,
                errors_comm=0,
                errors_count1=0,
                errors_count2=0,
                errors_count3=0,
                errors_count4=0,
            )
        if msg_id == mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS:
            return mavlink2.MAVLink_battery_status_message(
                id=0,
                battery_function=mavlink2.MAV_BATTERY_FUNCTION_ALL,
                type=mavlink2.MAV_BATTERY_TYPE_LIPO,
                temperature=0x7FFF,
                voltages=[self._voltage_mv()] + [UINT16_MAX] * 9,
                current_battery=-1,
                current_consumed=-1,
                energy_consumed=int(s.consumed_j / 100.0),  # hJ
                battery_remaining=self._battery_pct(),
            )
        if msg_id == mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return self._extended_sys_state()
        if msg_id == mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT:
            return self._mission_current()
        if msg_id == mavlink2.MAVLINK_MSG_ID_HOME_POSITION:
            return self._home_position()
        if msg_id == mavlink2.MAVLINK_MSG_ID_NAMED_VALUE_INT:
            return self.payload.marker() if self.radio is not None else None
        if msg_id == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION and requested:
            return self._autopilot_version()
        return None

    def _heartbeat(self) -> Any:
        s = self.state
        base = (
            mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
            | mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )
        if s.mode in (Mode.AUTO, Mode.RTL, Mode.LAND, Mode.TAKEOFF):
            base |= mavlink2.MAV_MODE_FLAG_AUTO_ENABLED
        if s.mode in (Mode.GUIDED, Mode.HOLD):
            base |= mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
        if s.armed:
            base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        if self.critical and not s.landed:
            status = mavlink2.MAV_STATE_CRITICAL
        elif s.armed:
            status = mavlink2.MAV_STATE_ACTIVE
        else:
            status = mavlink2.MAV_STATE_STANDBY
        autopilot = (
            mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
            if self.config.autopilot == "ardupilot"
            else mavlink2.MAV_AUTOPILOT_PX4
        )
        return mavlink2.MAVLink_heartbeat_message(
            type=mavlink2.MAV_TYPE_QUADROTOR,
            autopilot=autopilot,
            base_mode=base,
            custom_mode=custom_mode_of(s.mode, self.config.autopilot),
            system_status=status,
            mavlink_version=3,
        )

    def _extended_sys_state(self) -> Any:
        s = self.state
        if s.landed:
            landed = mavlink2.MAV_LANDED_STATE_ON_GROUND
        elif s.queue and isinstance(s.queue[0], fm.Land):
            landed = mavlink2.MAV_LANDED_STATE_LANDING
        elif s.queue and isinstance(s.queue[0], fm.Climb) and s.pos_enu[2] < 1.0:
            landed = mavlink2.MAV_LANDED_STATE_TAKEOFF
        else:
            landed = mavlink2.MAV_LANDED_STATE_IN_AIR
        return mavlink2.MAVLink_extended_sys_state_message(
            vtol_state=mavlink2.MAV_VTOL_STATE_UNDEFINED, landed_state=landed
        )

    def _mission_current(self) -> Any:
        s = self.state
        n = len(self.plan.items) - self.first_seq
        if n <= 0:
            total, state = UINT16_MAX, mavlink2.MISSION_STATE_NO_MISSION
        elif s.mission_complete:
            total, state = n, mavlink2.MISSION_STATE_COMPLETE
        elif s.mission_running:
            total, state = n, mavlink2.MISSION_STATE_ACTIVE
        elif s.mode is Mode.AUTO or s.current_seq > self.first_seq:
            total, state = n, mavlink2.MISSION_STATE_PAUSED
        else:
            total, state = n, mavlink2.MISSION_STATE_NOT_STARTED
        return mavlink2.MAVLink_mission_current_message(
            seq=s.current_seq,
            total=total,
            mission_state=state,
            mission_mode=1 if s.mode is Mode.AUTO else 0,
        )

    def _home_position(self) -> Any:
        h = self.config.home
        return mavlink2.MAVLink_home_position_message(
            latitude=round(h.lat_deg * 1e7),
            longitude=round(h.lon_deg * 1e7),
            altitude=round(h.alt_m * 1000.0),
            x=0.0,
            y=0.0,
            z=0.0,
            q=[1.0, 0.0, 0.0, 0.0],
            approach_x=0.0,
            approach_y=0.0,
            approach_z=0.0,
            time_usec=int(self.state.time_s * 1e6),
        )

    def _autopilot_version(self) -> Any:
        return mavlink2.MAVLink_autopilot_version_message(
            capabilities=CAPABILITIES,
            flight_sw_version=(4 << 24) | (5 << 16) | (0 << 8) | 255,
            middleware_sw_version=0,
            os_sw_version=0,
            board_version=0,
            flight_custom_version=b"sitl\0\0\0\0",
            middleware_custom_version=b"\0" * 8,
            os_custom_version=b"\0" * 8,
            vendor_id=0,
            product_id=0,
            uid=self.config.sysid,
        )

    def _receiver_enu(self, pos: fm.Vec3) -> tuple[float, float, float]:
        """Where the antenna really is when the flight model is at ``pos``.

        The vehicle holds its altitude above home the way a barometer does,
        so the point it reports (``_geodetic``: lat/lon of the ground point,
        home AMSL + up) is where it is; the tangent plane's up drifts above that height with
        the square of the distance (0.7 m at 3 km). The RSSI geometry uses
        the reported point, so a geotag and its sample agree exactly.
        """
        if self._receiver_memo is not None and self._receiver_memo[0] == pos:
            return self._receiver_memo[1]  # a hover samples from one point
        lat, lon, h = self._geodetic_of(pos)
        e, n, u = (float(v) for v in self.frame.to_enu([lat, lon, h]))
        self._receiver_memo = (pos, (e, n, u))
        return e, n, u

    def _geodetic(self) -> tuple[float, float, float]:
        return self._geodetic_of(self.state.pos_enu)

    def _geodetic_of(self, pos: fm.Vec3) -> tuple[float, float, float]:
        e, n, u = pos
        # Over the ground point (e, n) as prepare_plan placed the waypoint,
        # not along the plane's tilted up (5 cm off at 100 m, 3 km out).
        lat, lon, _ = (float(v) for v in self.frame.to_geodetic([e, n, 0.0]))
        return lat, lon, self.config.home.alt_m + u

    def _heading_cdeg(self) -> int:
        ve, vn, _ = self.state.vel_enu_m_s
        if ve == 0.0 and vn == 0.0:
            return UINT16_MAX
        return round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0) % 36000

    def _battery_pct(self) -> int:
        return self.config.flight.battery.remaining_pct(self.state.consumed_j)

    def _voltage_mv(self) -> int:
        return 14_000 + round(2_800 * self._battery_pct() / 100.0)


def _ack(command: int, result: int, dst: tuple[int, int]) -> Any:
    return mavlink2.MAVLink_command_ack_message(
        command=command,
        result=result,
        progress=0,
        result_param2=0,
        target_system=dst[0],
        target_component=dst[1],
    )


def _int_or(value: float, default: int) -> int:
    """A command param as an int; NaN and infinities mean ``default``."""
    if not math.isfinite(value):
        return default
    return int(value)


def _i16(value: float) -> int:
    return max(-32768, min(32767, round(value)))
