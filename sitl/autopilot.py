"""One simulated vehicle's MAVLink behaviour, free of sockets and clocks.

:class:`SimVehicle` takes decoded messages and the time (wall seconds for the
protocol, the shared simulated clock for flight) and returns the messages to
send. It owns a :class:`~sitl.mission_server.MissionServer`, a
:class:`~sitl.vehicle.VehicleState` and the RSSI payload. The UDP driver
(:mod:`sitl.server`) only moves bytes.

Streams are scheduled on the vehicle's own (simulated) clock, as a real
ArduPilot or PX4 SITL schedules them: a 1 Hz stream arrives ``speedup`` times
a wall second, but at most once per :meth:`SimVehicle.tick` (a scheduler
sends each due message once per loop), so no stream exceeds the tick rate in
wall time. Every ``time_boot_ms`` is the same simulated time since boot, so
positions and RSSI samples share one timeline.

What is sent unasked follows the autopilot (docs/sitl.md, "Streams"): an
ArduPilot sends HEARTBEAT only until a GCS asks (SET_MESSAGE_INTERVAL,
REQUEST_DATA_STREAM, REQUEST_MESSAGE); a PX4 streams its "Normal" set.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from planner.geo import LocalFrame
from planner.types import GeoPoint, MissionItem, World
from sitl import vehicle as fm
from sitl.mission_server import DEFAULT_CAPACITY, MissionServer
from sitl.modes import (
    AP_COPTER_MODE_NUMBERS,
    PX4_MAIN_AUTO,
    PX4_MAIN_MODES,
    Autopilot,
    Mode,
    custom_mode_of,
    mode_from_set_mode,
    mode_name,
    mode_numbers,
)
from sitl.payload import REPLAY_COMMAND, PayloadLog
from sitl.radio import RadioChannel
from sitl.storage import ardupilot_stored, px4_stored

__all__ = [
    "AP_STREAM_GROUPS",
    "DEFAULT_BOOT_S",
    "DEFAULT_HOME",
    "EnergyRecord",
    "SimVehicle",
    "VehicleConfig",
]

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

_AP_SAYS_REACHED = frozenset({16, 19})  # NAV_WAYPOINT, NAV_LOITER_TIME
# AP_Mission::Mission_Command::type(): the name in "Mission: N NAME", which
# AP_Mission::start_command sends as each item starts.
_AP_COMMAND_NAMES = {
    16: "WP",
    17: "LoitUnlim",
    18: "LoitTurns",
    19: "LoitTime",
    20: "RTL",
    21: "Land",
    22: "Takeoff",
    93: "Delay",
    112: "CondDelay",
    114: "CondDist",
    115: "CondYaw",
    177: "Jump",
    178: "ChangeSpeed",
    179: "SetHome",
    183: "SetServo",
    201: "SetROI",
    203: "DigiCamCtrl",
    206: "SetCamTrigDst",
}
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

DEFAULT_BOOT_S = 5.0
"""Wall seconds after boot with no mission store, no 3D fix and no home
(ArduCopter SITL answers uploads with NO_SPACE for several seconds)."""

_ID = mavlink2  # MAVLINK_MSG_ID_* constants
HEARTBEAT = _ID.MAVLINK_MSG_ID_HEARTBEAT
GLOBAL_POSITION_INT = _ID.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
GPS_RAW_INT = _ID.MAVLINK_MSG_ID_GPS_RAW_INT
ATTITUDE = _ID.MAVLINK_MSG_ID_ATTITUDE
SYS_STATUS = _ID.MAVLINK_MSG_ID_SYS_STATUS
BATTERY_STATUS = _ID.MAVLINK_MSG_ID_BATTERY_STATUS
EXTENDED_SYS_STATE = _ID.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
MISSION_CURRENT = _ID.MAVLINK_MSG_ID_MISSION_CURRENT
HOME_POSITION = _ID.MAVLINK_MSG_ID_HOME_POSITION
AUTOPILOT_VERSION = _ID.MAVLINK_MSG_ID_AUTOPILOT_VERSION
MISSION_ITEM_REACHED = _ID.MAVLINK_MSG_ID_MISSION_ITEM_REACHED

# Stream intervals (seconds of the vehicle's clock) right after boot. ArduPilot: SRx_* are 0 on the
# SITL link, so only HEARTBEAT goes out until a GCS asks. PX4: its "Normal"
# mode defaults (Mavlink::configure_streams_to_default, mavlink_main.cpp);
# MISSION_CURRENT comes from its mission manager.
AP_BOOT_INTERVALS_S: dict[int, float] = {HEARTBEAT: 1.0}
PX4_BOOT_INTERVALS_S: dict[int, float] = {
    HEARTBEAT: 1.0,
    GLOBAL_POSITION_INT: 1 / 5.0,
    GPS_RAW_INT: 1.0,
    ATTITUDE: 1 / 15.0,
    SYS_STATUS: 1.0,
    BATTERY_STATUS: 1 / 0.5,
    EXTENDED_SYS_STATE: 1.0,
    HOME_POSITION: 1 / 0.5,
    MISSION_CURRENT: 1.0,
}

# What the ArduCopter MAV_DATA_STREAM groups hold of the messages we send
# (STREAM_*_msgs, ArduCopter/GCS_MAVLink_Copter.cpp). EXTENDED_SYS_STATE and
# HOME_POSITION are in no group: SET_MESSAGE_INTERVAL or REQUEST_MESSAGE only.
AP_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    mavlink2.MAV_DATA_STREAM_RAW_SENSORS: (),
    mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS: (
        SYS_STATUS,
        MISSION_CURRENT,
        GPS_RAW_INT,
    ),
    mavlink2.MAV_DATA_STREAM_RC_CHANNELS: (),
    mavlink2.MAV_DATA_STREAM_RAW_CONTROLLER: (),
    mavlink2.MAV_DATA_STREAM_POSITION: (GLOBAL_POSITION_INT,),
    mavlink2.MAV_DATA_STREAM_EXTRA1: (ATTITUDE,),
    mavlink2.MAV_DATA_STREAM_EXTRA2: (),
    mavlink2.MAV_DATA_STREAM_EXTRA3: (BATTERY_STATUS,),
}
_AP_MAX_STREAM_HZ = 50  # SRx_* range

# MAVLink ids ArduPilot can schedule (GCS_MAVLINK::mavlink_id_to_ap_message_id,
# GCS_Common.cpp); anything else: DENIED and "No ap_message for mavlink id (N)".
_AP_MAPPED_NAMES = [
    "HEARTBEAT",
    "ATTITUDE",
    "ATTITUDE_QUATERNION",
    "GLOBAL_POSITION_INT",
    "HOME_POSITION",
    "GPS_GLOBAL_ORIGIN",
    "SYS_STATUS",
    "POWER_STATUS",
    "MCU_STATUS",
    "MEMINFO",
    "NAV_CONTROLLER_OUTPUT",
    "MISSION_CURRENT",
    "VFR_HUD",
    "SERVO_OUTPUT_RAW",
    "RC_CHANNELS",
    "RC_CHANNELS_RAW",
    "RAW_IMU",
    "SCALED_IMU",
    "SCALED_IMU2",
    "SCALED_IMU3",
    "SCALED_PRESSURE",
    "SCALED_PRESSURE2",
    "SCALED_PRESSURE3",
    "GPS_RAW_INT",
    "GPS_RTK",
    "GPS2_RAW",
    "GPS2_RTK",
    "SYSTEM_TIME",
    "RC_CHANNELS_SCALED",
    "PARAM_VALUE",
    "FENCE_STATUS",
    "AHRS",
    "SIMSTATE",
    "AHRS2",
    "HWSTATUS",
    "WIND",
    "RANGEFINDER",
    "DISTANCE_SENSOR",
    "TERRAIN_REQUEST",
    "BATTERY2",
    "CAMERA_FEEDBACK",
    "GIMBAL_DEVICE_ATTITUDE_STATUS",
    "AUTOPILOT_STATE_FOR_GIMBAL_DEVICE",
    "OPTICAL_FLOW",
    "MAG_CAL_PROGRESS",
    "MAG_CAL_REPORT",
    "EKF_STATUS_REPORT",
    "LOCAL_POSITION_NED",
    "PID_TUNING",
    "VIBRATION",
    "RPM",
    "MISSION_ITEM_REACHED",
    "ATTITUDE_TARGET",
    "POSITION_TARGET_GLOBAL_INT",
    "POSITION_TARGET_LOCAL_NED",
    "ADSB_VEHICLE",
    "BATTERY_STATUS",
    "AOA_SSA",
    "DEEPSTALL",
    "EXTENDED_SYS_STATE",
    "AUTOPILOT_VERSION",
    "EFI_STATUS",
    "GENERATOR_STATUS",
    "WINCH_STATUS",
    "ESC_TELEMETRY_1_TO_4",
    "HIGH_LATENCY2",
    "AIS_VESSEL",
    "UAVIONIX_ADSB_OUT_STATUS",
]
AP_MESSAGE_IDS = frozenset(
    int(getattr(mavlink2, f"MAVLINK_MSG_ID_{n}"))
    for n in _AP_MAPPED_NAMES
    if hasattr(mavlink2, f"MAVLINK_MSG_ID_{n}")
)
# Messages we can build; PX4 accepts an interval for these (it has a stream).
BUILDABLE_IDS = frozenset(
    {
        HEARTBEAT,
        GLOBAL_POSITION_INT,
        GPS_RAW_INT,
        ATTITUDE,
        SYS_STATUS,
        BATTERY_STATUS,
        EXTENDED_SYS_STATE,
        MISSION_CURRENT,
        HOME_POSITION,
        AUTOPILOT_VERSION,
    }
)
# ArduCopter modes whose ``requires_GPS()`` is true, as we model them (GUIDED,
# LOITER / POSHOLD / BRAKE, AUTO, RTL; ALT_HOLD, STABILIZE and LAND are not).
_AP_POSITION_MODES = frozenset(
    {Mode.GUIDED, Mode.TAKEOFF, Mode.HOLD, Mode.AUTO, Mode.RTL}
)
_AP_ALT_HOLD = 2
_PX4_BY_COMMAND = "%s by external command"
"""PX4's commander on an arm or disarm by MAVLink command (arm_disarm_reason_str)."""
_PX4_GCS_COMPONENT = mavlink2.MAV_COMP_ID_MISSIONPLANNER
"""PX4 explains a refused mode change only to this component (printRejectMode):
QGroundControl's, and this project's gcs's."""
_PX4_GF_RETURN = 3
_TEXT_BYTES = 50  # STATUSTEXT.text
_FENCE_INCLUSION = 5001
_FENCE_EXCLUSION = 5002
_FENCE_CIRCLE_INCLUSION = 5003
_FENCE_CIRCLE_EXCLUSION = 5004
PAYLOAD_COUNT_INTERVAL_S = 1.0
MIN_SCHEDULER_STEP_S = 1.0 / 400.0
"""ArduCopter's main loop rate (400 Hz): no stream is sent more often."""
MAX_SCHEDULER_STEPS = 400
"""Scheduler steps per wall-clock tick at most (a tick that long slows streams)."""
_STEP_EPS_S = 1e-9
"""The payload script repeats its RSSI_N count on its own timer: a Lua
script's ``gcs:send_named_int`` goes out unasked, whatever the stream rates."""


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
    boot_s: float = DEFAULT_BOOT_S

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 254:
            raise ValueError(f"sysid {self.sysid} outside 1..254")
        for name in ("gps_fix_delay_s", "boot_s"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0")

    @property
    def ready_after_s(self) -> float:
        """Wall seconds after boot until the mission store, fix and home exist."""
        return max(self.boot_s, self.gps_fix_delay_s)


@dataclass(frozen=True, slots=True, kw_only=True)
class EnergyRecord:
    """Energy used by one vehicle so far, to compare a flight with its plan."""

    sysid: int
    sim_time_s: float
    energy_used_j: float
    horizontal_m: float
    hover_s: float
    remaining_pct: int


_AP_FLIGHT_PARAMS: dict[str, tuple[str, float]] = {
    "WPNAV_SPEED": ("cruise_speed_m_s", 100.0),
    "WPNAV_SPEED_UP": ("climb_speed_m_s", 100.0),
    "WPNAV_SPEED_DN": ("descent_speed_m_s", 100.0),
    "LAND_SPEED": ("land_speed_m_s", 100.0),
    "LAND_ALT_LOW": ("land_alt_low_m", 100.0),
    "RTL_ALT": ("rtl_alt_m", 100.0),
    "RTL_LOIT_TIME": ("rtl_loiter_s", 1000.0),
    "RTL_SPEED": ("rtl_speed_m_s", 100.0),
    "RTL_CLIMB_MIN": ("rtl_climb_min_m", 100.0),
    "RTL_ALT_FINAL": ("rtl_final_alt_m", 100.0),
    "RTL_CONE_SLOPE": ("rtl_cone_slope", 1.0),
    "DISARM_DELAY": ("disarm_delay_s", 1.0),
}
"""ArduCopter's flight parameters (cm/s, cm, ms, s) -> the FlightParams field
and the factor from its unit: the simulated copter flies what they say."""
AP_RTL_CONE_SLOPE = 3.0
"""ArduCopter's RTL_CONE_SLOPE default: near home an RTL climbs at most 3 m
per metre of its way home (none straight over it)."""
AP_ARMING_DELAY_S = 2.0
"""ArduCopter's ARM_DELAY_MS (Copter's config.h): its motors stay still for
2 s after arming, so a takeoff (AUTO or GUIDED) starts no earlier."""
_PX4_FLIGHT_PARAMS: tuple[str, ...] = (
    "MPC_XY_CRUISE",
    "MPC_TKO_SPEED",
    "MPC_Z_V_AUTO_UP",
    "MPC_Z_VEL_MAX_UP",
    "MPC_Z_V_AUTO_DN",
    "MPC_Z_VEL_MAX_DN",
    "MPC_LAND_SPEED",
    "MPC_LAND_ALT1",
    "MPC_LAND_ALT2",
    "RTL_RETURN_ALT",
    "RTL_DESCEND_ALT",
    "RTL_LAND_DELAY",
    "RTL_CONE_ANG",
    "RTL_MIN_DIST",
    "NAV_ACC_RAD",
    "COM_DISARM_PRFLT",
    "COM_DISARM_LAND",
)
"""PX4's flight parameters (m/s, m, s, degrees) the simulated copter flies
by (:func:`px4_flight_values`)."""
PX4_DISARM_LAND_S = 2.0
"""PX4's COM_DISARM_LAND default: a vehicle disarms 2 s after touchdown."""
PX4_DESCEND_ALT_M = 500.0
"""The simulator's RTL_DESCEND_ALT (PX4's highest; PX4's own default is
30 m): a loiter over home stays at the height the vehicle came home at, as
the plan's timeline has it. The other PX4 defaults are the flight model's
(its speeds, landing and RTL), RTL_CONE_ANG and RTL_MIN_DIST PX4's."""


def px4_flight_values(p: Mapping[str, float]) -> dict[str, Any]:
    """The flight model's fields from PX4's parameters, as PX4 flies them:
    FlightTaskAuto's takeoff (MPC_TKO_SPEED below MPC_LAND_ALT1, then
    MPC_Z_V_AUTO_UP, both capped by MPC_Z_VEL_MAX_UP) and landing (the
    descent speed MPC_Z_V_AUTO_DN, capped by MPC_Z_VEL_MAX_DN; between
    MPC_LAND_ALT1 and MPC_LAND_ALT2 the speed interpolated from
    MPC_Z_VEL_MAX_DN down to MPC_LAND_SPEED, and no faster than the descent;
    ALT1 raised to ALT2 when below), the RTL's return height, descent,
    delay (< 0: loiters without end) and cone, NAV_ACC_RAD (a waypoint's
    hold starts inside it), and the auto-disarms
    (COM_DISARM_PRFLT < 0 off; COM_DISARM_LAND <= 0 never)."""
    up_max, down_max = p["MPC_Z_VEL_MAX_UP"], p["MPC_Z_VEL_MAX_DN"]
    descent = min(p["MPC_Z_V_AUTO_DN"], down_max)
    land = min(p["MPC_LAND_SPEED"], down_max)
    alt2 = p["MPC_LAND_ALT2"]
    alt1 = max(p["MPC_LAND_ALT1"], alt2)
    top = alt1
    if down_max > descent and down_max > land:
        top = alt2 + (alt1 - alt2) * max(descent - land, 0.0) / (down_max - land)
    delay = p["RTL_LAND_DELAY"]
    return {
        "cruise_speed_m_s": p["MPC_XY_CRUISE"],
        "climb_speed_m_s": min(p["MPC_Z_V_AUTO_UP"], up_max),
        "takeoff_speed_m_s": min(p["MPC_TKO_SPEED"], up_max),
        "takeoff_slow_m": alt1,
        "descent_speed_m_s": descent,
        "land_speed_m_s": land,
        "land_alt_low_m": alt2,
        "land_alt_high_m": top,
        "rtl_alt_m": p["RTL_RETURN_ALT"],
        "rtl_descend_alt_m": p["RTL_DESCEND_ALT"],
        "rtl_loiter_s": math.inf if delay < 0 else delay,
        "rtl_cone_deg": p["RTL_CONE_ANG"],
        "rtl_min_dist_m": p["RTL_MIN_DIST"],
        "nav_acc_rad_m": p["NAV_ACC_RAD"],
        "rtl_item_is_mode": True,
        "disarm_delay_s": max(p["COM_DISARM_PRFLT"], 0.0),
        "landed_armed_s": (
            p["COM_DISARM_LAND"] if p["COM_DISARM_LAND"] > 0 else math.inf
        ),
    }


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
        self.ardupilot = config.autopilot == "ardupilot"
        self.missions = MissionServer(
            capacity=config.capacity,
            home_item=self._home_item if self.ardupilot else None,
            stored_form=ardupilot_stored if self.ardupilot else px4_stored,
            no_space_text=self.ardupilot,
        )
        self.first_seq = 1 if self.ardupilot else 0
        self.notes: list[str] = []
        self.energy_records: list[EnergyRecord] = []
        # Parameters live in EEPROM: they survive a reboot.
        self.params: dict[str, float] = self._default_params()
        self.flight = self._flight_params()
        self._boot(now_s)

    # -- life cycle ----------------------------------------------------------

    def _boot(self, now_s: float) -> None:
        self.boot_wall_s = now_s
        self.state = fm.VehicleState(current_seq=self.first_seq)
        self.plan = fm.FlightPlan(first_seq=self.first_seq)
        self._rebuild_plan()
        # Stream settings are RAM only: a reboot forgets what a GCS asked for.
        self.boot_intervals_s = dict(
            AP_BOOT_INTERVALS_S if self.ardupilot else PX4_BOOT_INTERVALS_S
        )
        self.intervals_s = dict(self.boot_intervals_s)
        # The item an ArduCopter announced when AUTO started its mission on the
        # ground; the takeoff that begins it later (MISSION_START) says nothing.
        self._announced_seq: int | None = None
        self._takeoff_alt_m: float | None = None  # PX4: NAV_TAKEOFF's, disarmed
        self._text_id = 0  # the last chunked STATUSTEXT's id
        # The custom mode a HEARTBEAT shows while the vehicle flies the mode
        # asked for: several real modes fly as one here (BRAKE, POSHOLD and
        # ALT_HOLD as LOITER, PX4's POSCTL as AUTO.LOITER), and the autopilot
        # reports the one it was set to.
        self._shown_mode: tuple[Mode, int] | None = None
        # When each stream is next due, on the vehicle's clock (state.time_s).
        self.next_due_s = dict.fromkeys(self.intervals_s, self.state.time_s)
        self.count_due_s = now_s
        self.missions = replace(
            self.missions, upload=None, ready_at_s=now_s + self.config.boot_s
        )
        self.reboot_requested = False
        self.critical = False
        # The payload's record restarts with time_boot_ms.
        self.payload = PayloadLog()
        self._rebuild_fence()

    def _rebuild_fence(self) -> None:
        """The fence to enforce, from the stored fence plan and the parameters.

        ArduPilot: FENCE_ENABLE 1 turns on what FENCE_TYPE names (1 max
        altitude FENCE_ALT_MAX above home, 2 the FENCE_RADIUS circle around
        home, 4 the stored polygons and circles); FENCE_ACTION 0 only reports.
        PX4: GF_ACTION other than 0 turns on GF_MAX_VER_DIST, GF_MAX_HOR_DIST
        (each when > 0) and the stored fence; only 3 (Return) is acted on.
        """
        p = self.params
        if self.ardupilot:
            types = int(p["FENCE_TYPE"]) if int(p["FENCE_ENABLE"]) == 1 else 0
            action = int(p["FENCE_ACTION"])
            alt_max, radius = p["FENCE_ALT_MAX"], p["FENCE_RADIUS"]
            margin = p["FENCE_MARGIN"]
        else:
            gf_action = int(p["GF_ACTION"])
            alt_max, radius, margin = p["GF_MAX_VER_DIST"], p["GF_MAX_HOR_DIST"], 0.0
            types = 0
            if gf_action != 0:
                types = fm.FENCE_POLYGON
                types |= fm.FENCE_ALT_MAX if alt_max > 0 else 0
                types |= fm.FENCE_CIRCLE if radius > 0 else 0
            action = 1 if gf_action == _PX4_GF_RETURN else 0
        inclusion, exclusion, inc_circles, exc_circles = self._fence_shapes()
        self.fence = fm.FenceModel(
            types=types,
            alt_max_m=alt_max,
            radius_m=radius,
            margin_m=margin,
            action=action,
            inclusion=inclusion,
            exclusion=exclusion,
            inclusion_circles=inc_circles,
            exclusion_circles=exc_circles,
        )
        self.state = replace(self.state, rtl_ceiling_m=self.fence.rtl_ceiling_m)

    def _fence_shapes(
        self,
    ) -> tuple[
        tuple[tuple[tuple[float, float], ...], ...],
        tuple[tuple[tuple[float, float], ...], ...],
        tuple[tuple[float, float, float], ...],
        tuple[tuple[float, float, float], ...],
    ]:
        """The stored fence plan in the local frame: polygons are runs of
        vertices, each item's param1 the run's length (AC_PolyFence_loader)."""
        items = self.missions.mission(1)
        if not items:
            return (), (), (), ()
        enu = self.frame.to_enu(
            [[it.x_e7 / 1e7, it.y_e7 / 1e7, self.config.home.alt_m] for it in items]
        )
        en = [(float(r[0]), float(r[1])) for r in enu]
        polygons: dict[int, list[tuple[tuple[float, float], ...]]] = {
            _FENCE_INCLUSION: [],
            _FENCE_EXCLUSION: [],
        }
        circles: dict[int, list[tuple[float, float, float]]] = {
            _FENCE_CIRCLE_INCLUSION: [],
            _FENCE_CIRCLE_EXCLUSION: [],
        }
        i = 0
        while i < len(items):
            it = items[i]
            if it.command in polygons:
                n = max(int(it.param1), 1)
                run = items[i : i + n]
                if len(run) == n and all(r.command == it.command for r in run):
                    polygons[it.command].append(tuple(en[i : i + n]))
                i += n
                continue
            if it.command in circles:
                circles[it.command].append((*en[i], float(it.param1)))
            i += 1
        return (
            tuple(polygons[_FENCE_INCLUSION]),
            tuple(polygons[_FENCE_EXCLUSION]),
            tuple(circles[_FENCE_CIRCLE_INCLUSION]),
            tuple(circles[_FENCE_CIRCLE_EXCLUSION]),
        )

    def reboot(self, now_s: float) -> None:
        """Power-cycle: state and streams reset, stored missions survive."""
        self.notes.append(f"sysid {self.config.sysid}: reboot")
        self._boot(now_s)

    def _set_world(self, world: World) -> None:
        self.radio = RadioChannel.from_world(world, sysid=self.config.sysid)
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
        """A 3D fix, and with it home (both wait for the boot window)."""
        return now_s - self.boot_wall_s >= self.config.ready_after_s

    def tick(self, *, now_s: float, dt_sim_s: float) -> list[Any]:
        """Advance the flight by ``dt_sim_s`` and emit due streams and timeouts.

        The flight advances from one stream's due time to the next (at most
        :data:`MAX_SCHEDULER_STEPS` steps, none shorter than
        :data:`MIN_SCHEDULER_STEP_S`), each step followed by the streams due
        then: an autopilot's scheduler loop runs on its own clock,
        so a stream keeps its rate in vehicle time however long the wall-clock
        tick was (a 100 x speedup, a loaded machine). One report per tick
        instead left whole hovers without a position report.
        """
        out: list[Any] = []
        end_s = self.state.time_s + dt_sim_s
        steps = 0
        while dt_sim_s > 0 and self.state.time_s < end_s - _STEP_EPS_S:
            steps += 1
            step = end_s - self.state.time_s
            if steps < MAX_SCHEDULER_STEPS:  # else the rest in one step
                step = min(
                    step,
                    max(self._next_due_s() - self.state.time_s, MIN_SCHEDULER_STEP_S),
                )
            was_armed = self.state.armed
            self.state, events = fm.step(
                self.state,
                plan=self.plan,
                dt_s=step,
                params=self.flight,
                fence=self.fence,
            )
            if self.state.mode is Mode.TAKEOFF and not self.state.queue:
                self.state = replace(self.state, mode=Mode.HOLD)
            out.extend(self._events(events))
            if was_armed and not self.state.armed:
                self._after_disarm()
                auto_disarmed = any(isinstance(ev, fm.AutoDisarmed) for ev in events)
                if auto_disarmed and self.state.mode is Mode.AUTO:
                    # the real ArduCopter SITL: "Disarming motors", then its
                    # mission starts again ("Mission: 1 Takeoff")
                    out.extend(self._announce_start())
            if self.state.time_s < end_s - _STEP_EPS_S:
                out.extend(self._due_streams(now_s))
        out.extend(self.payload.drain())
        if self.radio is not None and now_s >= self.count_due_s:
            self.count_due_s = max(self.count_due_s + PAYLOAD_COUNT_INTERVAL_S, now_s)
            out.append(self.payload.marker())
        self.missions, polled = self.missions.with_current(self.state.current_seq).poll(
            now_s=now_s
        )
        out.extend(polled.messages)
        out.extend(self._due_streams(now_s))
        return out

    def _next_due_s(self) -> float:
        """When the next stream is due (vehicle seconds; inf with none)."""
        return min(
            (self.next_due_s[m] for m, i in self.intervals_s.items() if i > 0),
            default=math.inf,
        )

    def _due_streams(self, now_s: float) -> list[Any]:
        """The stream messages due at the vehicle's current time."""
        out: list[Any] = []
        sim_now = self.state.time_s
        for msg_id, interval in self.intervals_s.items():
            if interval <= 0 or sim_now < self.next_due_s[msg_id] - _STEP_EPS_S:
                continue
            # At most one of each per scheduler step (an ArduPilot sends a due
            # message once per scheduler loop); stay on the nominal grid unless
            # the step was longer than the interval.
            due = self.next_due_s[msg_id] + interval
            self.next_due_s[msg_id] = due if due > sim_now else sim_now + interval
            msg = self._build(msg_id, now_s)
            if msg is not None:
                out.append(msg)
        return out

    def _events(self, events: list[fm.Event]) -> list[Any]:
        out: list[Any] = []
        for ev in events:
            if isinstance(ev, fm.ItemReached):
                # Sent on every channel whatever the stream rates
                # (GCS::send_mission_item_reached_message), with ArduPilot's text.
                out.append(mavlink2.MAVLink_mission_item_reached_message(seq=ev.seq))
                if self.ardupilot and self._says_reached(ev.seq):
                    out.extend(self._text(f"Reached command #{ev.seq}"))
            elif isinstance(ev, fm.CurrentChanged):
                self.missions = self.missions.with_current(ev.seq)
                if not self.ardupilot:  # PX4's mission manager sends it on change
                    out.append(self._mission_current())
                elif ev.command is not None:
                    announced, self._announced_seq = self._announced_seq, None
                    if ev.seq != announced:
                        out.extend(self._mission_text(ev.seq, ev.command))
            elif isinstance(ev, fm.HoverSample):
                out.extend(self._rssi(ev))
            elif isinstance(ev, fm.Landed):
                self._record_energy()
                # ArduCopter disarms on touchdown (AP_Arming_Copter::disarm);
                # PX4's commander says it landed (landDetectorUpdate) and
                # disarms COM_DISARM_LAND later (handleAutoDisarm)
                if not self.ardupilot:
                    out.extend(self._text("Landing detected"))
                if ev.disarmed:
                    out.extend(self._text(self._disarmed_text("Disarmed by landing")))
            elif isinstance(ev, fm.LandDisarmed):
                out.extend(self._text(self._disarmed_text("Disarmed by landing")))
            elif isinstance(ev, fm.AutoDisarmed):
                px4 = "Disarmed by auto preflight disarming"
                out.extend(self._text(self._disarmed_text(px4)))
            elif isinstance(ev, fm.MissionComplete):
                if not self.ardupilot:  # ArduCopter says nothing here
                    # PX4's navigator (MissionBase::advance_mission)
                    where = "landed" if self.state.landed else "loitering"
                    out.extend(self._text(f"Mission finished, {where}"))
            elif isinstance(ev, fm.FenceBreach):
                what = (
                    "report only"
                    if ev.action is None
                    else mode_name(ev.action, self.config.autopilot)
                )
                self.notes.append(
                    f"sysid {self.config.sysid}: {fm.fence_names(ev.bits)} breached "
                    f"{ev.distance_m:.1f} m outside at t={ev.time_s:.1f}s sim: {what}"
                )
            elif isinstance(ev, fm.Text):
                if ev.severity <= fm.SEVERITY_CRITICAL:
                    self.critical = True
                out.extend(self._text(ev.text, ev.severity))
        return out

    def _after_disarm(self) -> None:
        """ArduCopter resets the mission on disarm: MISSION_CURRENT back to 0."""
        if not self.ardupilot:
            return
        self.state = replace(
            self.state, current_seq=0, mission_running=False, mission_complete=False
        )
        self.missions = self.missions.with_current(0)

    def _announce_start(self) -> list[Any]:
        """An ArduCopter on the ground whose AUTO starts its mission
        (``ModeAuto::init``): the item it starts at is current and announced
        ("Mission: 1 Takeoff"); the takeoff waits for MISSION_START."""
        if not self.ardupilot or not self.plan.has_items:
            return []
        seq = fm.resume_seq(self.state, self.plan)
        if seq >= len(self.plan.items):
            return []
        self.state = replace(self.state, current_seq=seq)
        self.missions = self.missions.with_current(seq)
        self._announced_seq = seq
        return self._mission_text(seq, self.plan.items[seq].command)

    def _mission_text(self, seq: int, command: int) -> list[Any]:
        """ArduCopter's "Mission: N NAME" as item ``seq`` starts."""
        return self._text(f"Mission: {seq} {_AP_COMMAND_NAMES.get(command, '?')}")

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
                dbm = self.radio.measure_dbm(number, (e - be, n - bn, u - bu))
                if dbm is not None:
                    samples.append((number, dbm))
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
            if reply.changed is not None:
                self._rebuild_fence()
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
            result, out = self._set_mode(float(msg.custom_mode), math.nan, now_s, src)
            # PX4's receiver turns SET_MODE into DO_SET_MODE, and acks that
            acked = (
                mavlink2.MAVLINK_MSG_ID_SET_MODE
                if self.ardupilot
                else mavlink2.MAV_CMD_DO_SET_MODE
            )
            return [_ack(acked, result, src), *out]
        if kind == "MISSION_SET_CURRENT":
            result, out = self._set_current(int(msg.seq))
            if (
                self.ardupilot
            ):  # the reply GCS_MAVLINK::handle_mission_set_current sends
                out.append(self._mission_current())
            elif result != RESULT_ACCEPTED:  # PX4's MavlinkMissionManager
                text = "WPM: WP CURR CMD: Not in list"
                out.extend(self._text(text, fm.SEVERITY_CRITICAL))
            return out
        if kind == "REQUEST_DATA_STREAM":
            self._request_data_stream(msg)
            return []
        if kind == "PARAM_REQUEST_LIST":
            return [self._param_value(i) for i in range(len(self.params))]
        if kind == "PARAM_REQUEST_READ":
            index = self._param_index(msg.param_id, int(msg.param_index))
            return [] if index is None else [self._param_value(index)]
        if kind == "PARAM_SET":
            index = self._param_index(msg.param_id, -1)
            if index is None or not math.isfinite(msg.param_value):
                return []
            name = list(self.params)[index]
            self.params[name] = self._decode_param(name, msg.param_value)
            if name.startswith(("FENCE_", "GF_")):
                self._rebuild_fence()
            if name in (_AP_FLIGHT_PARAMS if self.ardupilot else _PX4_FLIGHT_PARAMS):
                self.flight = self._flight_params()
            return [self._param_value(index)]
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
            result, extra = self._set_mode(p[1], p[2], now_s, src)
        elif command == mavlink2.MAV_CMD_MISSION_START:
            if self.ardupilot and (_int_or(p[0], 0) != 0 or _int_or(p[1], 0) != 0):
                result = RESULT_DENIED  # ArduCopter: first/last item not supported
            else:
                result, extra = self._mission_start(p[0], now_s, src)
        elif command == mavlink2.MAV_CMD_NAV_TAKEOFF:
            result, extra = self._takeoff(p[6], now_s)
        elif command == mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result, extra = self._change_mode(Mode.RTL, now_s, src=src)
            if result == RESULT_ACCEPTED and not self.ardupilot:
                extra.extend(self._text("Returning to launch"))
        elif command == mavlink2.MAV_CMD_NAV_LAND:
            result, extra = self._change_mode(Mode.LAND, now_s, src=src)
            if result == RESULT_ACCEPTED and not self.ardupilot:
                extra.extend(self._text("Landing at current position"))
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
            result, extra = self._request_message(_int_or(p[0], -1), now_s)
        elif command == REPLAY_COMMAND:
            result = self._replay(p[4], p[5])
        elif command == mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result, extra = RESULT_ACCEPTED, [self._autopilot_version()]
        elif command == mavlink2.MAV_CMD_GET_HOME_POSITION:
            if self.has_fix(now_s):
                result, extra = RESULT_ACCEPTED, [self._home_position()]
            else:
                result = RESULT_FAILED  # no home yet
        elif command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            result, extra = self._set_interval(_int_or(p[0], -1), p[1])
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
                if self.ardupilot:  # AP_Arming_Copter::disarm: no text
                    return RESULT_FAILED, []
                # PX4's Commander::disarm, and its ARM_DISARM answer
                text = "Disarming denied: not landed"
                return RESULT_TEMPORARILY_REJECTED, self._text(
                    text, fm.SEVERITY_CRITICAL
                )
            was = self.state.armed
            self.state = fm.disarm(self.state)
            said = self._text(self._disarmed_text(_PX4_BY_COMMAND % "Disarmed"))
            return RESULT_ACCEPTED, said if was else []
        if self.state.armed:
            return RESULT_ACCEPTED, []
        if not force:
            refused = self._arm_refusal(now_s)
            if refused is not None:
                return refused
        return RESULT_ACCEPTED, self._arm(_PX4_BY_COMMAND % "Armed")

    def _arm_refusal(self, now_s: float) -> tuple[int, list[Any]] | None:
        """The answer to an arm the checks refuse (None: they pass).
        ArduCopter names the check; PX4's commander answers
        TEMPORARILY_REJECTED and sends the check itself as an event only."""
        reason = self._prearm_failure(now_s)
        if reason is None:
            return None
        if self.ardupilot:
            return RESULT_FAILED, self._text(reason, fm.SEVERITY_CRITICAL)
        text = "Arming denied: Resolve system health failures first"
        return RESULT_TEMPORARILY_REJECTED, self._text(text, fm.SEVERITY_CRITICAL)

    def _arm(self, px4_text: str) -> list[Any]:
        """Arm (the checks passed), with what the vehicle says; in AUTO the
        mission starts."""
        self.state = fm.arm(self.state)
        out = self._text("Arming motors" if self.ardupilot else px4_text)
        if not self.ardupilot and self.state.mode is Mode.TAKEOFF:  # it takes off
            alt, self._takeoff_alt_m = self._takeoff_alt_m, None
            self.state = fm.takeoff(self.state, alt_m=alt, params=self.flight)
        if self.state.mode is Mode.AUTO:
            self.state, events = fm.begin_mission(
                self.state, plan=self.plan, first=None, params=self.flight
            )
            out.extend(self._events(events))
        return out

    def _prearm_failure(self, now_s: float, *, mode: bool = True) -> str | None:
        """Why arming is refused (ArduPilot's wording), or None; ``mode`` False
        leaves out the mode's own refusal (the periodic pre-arm checks)."""
        battery = self.config.flight.battery
        if not self.has_fix(now_s):
            return "PreArm: Need Position Estimate"
        if self.ardupilot:
            auto = self.state.mode is Mode.AUTO
            if auto and not self.plan.has_items:  # Mode::requires_mission
                return f"{'Arm' if mode else 'PreArm'}: Mode requires mission"
            if mode and auto:
                return "Arm: Mode not armable"  # ModeAuto::allows_arming
            # AP_BattMonitor_Backend::arming_checks
            if self.params["BATT_ARM_VOLT"] > battery.voltage_v(self.state.consumed_j):
                return "PreArm: Battery 1 below minimum arming voltage"
            left_mah = battery.capacity_mah - battery.consumed_mah(
                self.state.consumed_j
            )
            if self.params["BATT_ARM_MAH"] > left_mah:
                return "PreArm: Battery 1 below minimum arming capacity"
        elif self.state.mode is Mode.AUTO and not self.plan.has_items:
            return "No valid mission available"  # PX4's modeCheck, an event
        if battery.remaining_j(self.state.consumed_j) <= 0:
            return "PreArm: Battery 1 below minimum arming capacity"
        return None

    def _set_mode(
        self, custom: float, sub: float, now_s: float, src: tuple[int, int]
    ) -> tuple[int, list[Any]]:
        mode = mode_from_set_mode(self.config.autopilot, custom, sub)
        if mode is None:
            return self._unflown_mode(mode_numbers(self.config.autopilot, custom, sub))
        if mode is Mode.TAKEOFF:
            return self._takeoff(math.nan, now_s)
        # ALT_HOLD (2) holds here without a position; LOITER, POSHOLD, BRAKE need one.
        needs = not (self.ardupilot and _int_or(custom, -1) == _AP_ALT_HOLD)
        result, out = self._change_mode(mode, now_s, needs_position=needs, src=src)
        if result == RESULT_ACCEPTED and self.state.mode is mode:
            numbers = mode_numbers(self.config.autopilot, custom, sub)
            assert numbers is not None  # mode_from_set_mode decoded them
            main, sub_mode = numbers
            # PX4's AUTO sub modes are one each here; its POSCTL is not
            if self.ardupilot:
                self._shown_mode = (mode, main)
            elif main != PX4_MAIN_AUTO:
                self._shown_mode = (mode, (main << 16) | (sub_mode << 24))
        return result, out

    def _unflown_mode(self, numbers: tuple[int, int] | None) -> tuple[int, list[Any]]:
        """A mode this simulator does not fly. One the autopilot has not either
        is answered as the autopilot answers it: ArduCopter FAILED with "No
        such mode N" (AP_Vehicle::notify_no_such_mode); PX4 ACCEPTED with no
        change for an unknown main mode (its DO_SET_MODE handler matches
        none), TEMPORARILY_REJECTED with "Unsupported auto mode" for an
        unknown AUTO sub mode. A real mode it does not fly (ACRO, PX4's
        OFFBOARD...) is refused, FAILED, in the simulator's own words."""
        main = numbers[0] if numbers is not None else -1
        if self.ardupilot and main not in AP_COPTER_MODE_NUMBERS:
            text = f"No such mode {main & 0xFF}"
            return RESULT_FAILED, self._text(text, fm.SEVERITY_WARNING)
        if not self.ardupilot and main not in PX4_MAIN_MODES:
            return RESULT_ACCEPTED, []
        if not self.ardupilot and main == PX4_MAIN_AUTO:
            text = "Unsupported auto mode"
            return RESULT_TEMPORARILY_REJECTED, self._text(text, fm.SEVERITY_CRITICAL)
        return RESULT_FAILED, self._text("Mode change refused: unknown mode")

    def _position_refusal(self, mode: Mode, now_s: float) -> list[Any] | None:
        """ArduCopter's ``Copter::set_mode``: an armed vehicle without a position
        estimate refuses a mode that ``requires_GPS()``. Disarmed it accepts any
        mode (``ignore_checks = !motors->armed()``): arming checks again."""
        if (
            not self.ardupilot
            or mode not in _AP_POSITION_MODES
            or not self.state.armed
            or self.has_fix(now_s)
        ):
            return None
        name = mode_name(mode, self.config.autopilot)
        return self._text(
            f"Mode change to {name} failed: requires position", fm.SEVERITY_WARNING
        )

    def _change_mode(
        self,
        mode: Mode,
        now_s: float,
        *,
        needs_position: bool = True,
        src: tuple[int, int],
    ) -> tuple[int, list[Any]]:
        refusal = self._position_refusal(mode, now_s) if needs_position else None
        if refusal is not None:
            return RESULT_FAILED, refusal
        if mode is Mode.AUTO and not self.plan.has_items:
            refused = self._auto_refused(src)
            if refused is not None:
                return refused
        changed = mode is not self.state.mode
        self._shown_mode = None
        self.state, events = fm.set_mode(
            self.state,
            mode,
            plan=self.plan,
            params=self.flight,
            lift_off=not self.ardupilot,
        )
        out = self._events(events)
        if mode is not Mode.AUTO:
            self._announced_seq = None
        elif changed and self.state.landed and not self.state.mission_running:
            out.extend(self._announce_start())  # measured on the real SITL
        # neither autopilot says a mode change (their HEARTBEAT does)
        return RESULT_ACCEPTED, out

    def _auto_refused(self, src: tuple[int, int]) -> tuple[int, list[Any]] | None:
        """The refusal of AUTO without a mission (None: accepted). Both accept
        it while disarmed (ArduCopter's ``Copter::set_mode`` ignores the mode's
        checks, PX4's ``UserModeIntention::change`` allows any mode), so the
        arming checks refuse it later. Armed, ArduCopter's ``ModeAuto::init``
        fails (FAILED, ``mode_change_failed``'s words) and PX4 answers
        TEMPORARILY_REJECTED, explained only to a ground station of component
        190 (``printRejectMode``)."""
        if not self.state.armed:
            return None
        if self.ardupilot:
            text = "Mode change to AUTO failed: init failed"
            return RESULT_FAILED, self._text(text, fm.SEVERITY_WARNING)
        return RESULT_TEMPORARILY_REJECTED, self._px4_reject_mode(src)

    def _px4_reject_mode(self, src: tuple[int, int]) -> list[Any]:
        """PX4's ``printRejectMode`` for the mission mode."""
        if src[1] != _PX4_GCS_COMPONENT:
            return []
        text = "Switching to Mission is currently not available"
        return self._text(text, fm.SEVERITY_CRITICAL)

    def _mission_start(
        self, first: float, now_s: float, src: tuple[int, int]
    ) -> tuple[int, list[Any]]:
        """MISSION_START. ArduCopter's handler only needs AUTO to be set, which
        a disarmed vehicle always allows: it switches, starts the mission
        (its first item's "Mission: N NAME") and stays on the ground. PX4's
        commander needs a mission and a first item in it, then switches to
        the mission mode and arms (:meth:`_px4_mission_start`)."""
        if not self.ardupilot:
            return self._px4_mission_start(first, now_s, src)
        if not self.plan.has_items:
            refused = self._auto_refused(src)
            if refused is not None:
                return refused
        if not self.state.armed:
            return RESULT_ACCEPTED, self._start_disarmed()
        return self._start_armed(first, now_s)

    def _px4_mission_start(
        self, first: float, now_s: float, src: tuple[int, int]
    ) -> tuple[int, list[Any]]:
        """PX4's VEHICLE_CMD_MISSION_START: DENIED without a mission (with its
        text) or for a first item outside it (without); a disarmed vehicle
        is armed, as by an arm command with its checks (TEMPORARILY_REJECTED
        when they fail), and starts."""
        if not self.plan.has_items:
            text = "Mission start denied! No valid mission"
            return RESULT_DENIED, self._text(text, fm.SEVERITY_CRITICAL)
        if not (math.isfinite(first) and -1 <= first < len(self.plan.items)):
            return RESULT_DENIED, []
        if self.state.armed:
            return self._start_armed(first, now_s)
        refused = self._arm_refusal(now_s)
        if refused is not None:
            return RESULT_TEMPORARILY_REJECTED, [
                *refused[1],
                *self._px4_reject_mode(src),
            ]
        self.state = replace(self.state, mode=Mode.AUTO)
        return RESULT_ACCEPTED, self._arm("Armed by mission start")

    def _start_armed(self, first: float, now_s: float) -> tuple[int, list[Any]]:
        """MISSION_START on an armed vehicle: the mission from ``first``."""
        refusal = self._position_refusal(Mode.AUTO, now_s)  # it switches to AUTO
        if refusal is not None:
            return RESULT_FAILED, refusal
        start = _int_or(first, 0)
        if self.state.mission_running and start <= 0:
            return RESULT_ACCEPTED, []
        self.state, events = fm.begin_mission(
            self.state,
            plan=self.plan,
            first=start if start > 0 else None,
            params=self.flight,
        )
        # ArduCopter's answer is the ACK and the first item's "Mission: N NAME"
        return RESULT_ACCEPTED, self._events(events)

    def _start_disarmed(self) -> list[Any]:
        """An ArduCopter's MISSION_START while disarmed: AUTO, at its first
        item. The real SITL announces that item twice when the command
        switched it to AUTO (the mode's start, then the command's), and not
        at all when it was in AUTO already."""
        was_auto = self.state.mode is Mode.AUTO
        self.state = replace(
            self.state, mode=Mode.AUTO, mission_running=False, mission_complete=False
        )
        if was_auto:
            return []
        self.state = replace(self.state, current_seq=self.first_seq)
        said = self._announce_start()
        seq = self._announced_seq
        if not said or seq is None:  # no mission: nothing to announce
            return said
        return [*said, *self._mission_text(seq, self.plan.items[seq].command)]

    def _takeoff(self, alt_m: float, now_s: float) -> tuple[int, list[Any]]:
        alt = float(alt_m) if math.isfinite(alt_m) and alt_m > 0 else None
        if not self.state.armed:
            if self.ardupilot:  # ModeGuided::do_user_takeoff: no text
                return RESULT_FAILED, []
            # PX4: the takeoff mode, accepted while disarmed; arming takes off
            self.state = replace(self.state, mode=Mode.TAKEOFF)
            self._takeoff_alt_m = alt
            return RESULT_ACCEPTED, []
        refusal = self._position_refusal(Mode.GUIDED, now_s)
        if refusal is not None:
            return RESULT_FAILED, refusal
        mode = Mode.GUIDED if self.config.autopilot == "ardupilot" else Mode.TAKEOFF
        self.state = replace(self.state, mode=mode)
        self.state = fm.takeoff(self.state, alt_m=alt, params=self.flight)
        return RESULT_ACCEPTED, []

    def _set_current(self, seq: int) -> tuple[int, list[Any]]:
        if not self.first_seq <= seq < len(self.plan.items):
            if self.ardupilot:  # AP_Mission::set_current_cmd refused: no text
                return RESULT_DENIED, []
            return RESULT_FAILED, []  # PX4's navigator, without a text
        self.state, events = fm.set_current(
            self.state, seq, plan=self.plan, params=self.flight
        )
        self.missions = self.missions.with_current(seq)
        return RESULT_ACCEPTED, self._events(events)

    def _set_interval(self, msg_id: int, interval_us: float) -> tuple[int, list[Any]]:
        """MAV_CMD_SET_MESSAGE_INTERVAL (GCS_MAVLINK::set_message_interval)."""
        if self.ardupilot:
            if msg_id not in AP_MESSAGE_IDS:
                text = self._text(f"No ap_message for mavlink id ({msg_id})")
                return RESULT_DENIED, text
        elif msg_id not in BUILDABLE_IDS or msg_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
            # PX4: no stream of that name, and never the HEARTBEAT's rate
            return RESULT_FAILED, []
        us = _int_or(interval_us, 0)
        if us == 0:  # the default: for ArduPilot on this link, mostly off
            self._stream(msg_id, self.boot_intervals_s.get(msg_id, 0.0))
        elif us < 0:
            self._stream(msg_id, 0.0)
        else:
            self._stream(msg_id, min(max(us / 1e6, 0.001), 60.0))
        return RESULT_ACCEPTED, []

    def _stream(self, msg_id: int, interval_s: float) -> None:
        """Send ``msg_id`` every ``interval_s`` vehicle seconds (<= 0: stop),
        the first one at the next tick."""
        if interval_s <= 0:
            self.intervals_s.pop(msg_id, None)
            return
        self.intervals_s[msg_id] = interval_s
        self.next_due_s[msg_id] = self.state.time_s

    def _request_data_stream(self, msg: Any) -> None:
        """REQUEST_DATA_STREAM sets a whole group's rate; no ack (ArduPilot only)."""
        if not self.ardupilot or int(msg.start_stop) not in (0, 1):
            return
        hz = min(int(msg.req_message_rate), _AP_MAX_STREAM_HZ) if msg.start_stop else 0
        stream = int(msg.req_stream_id)
        if stream == mavlink2.MAV_DATA_STREAM_ALL:
            groups = tuple(AP_STREAM_GROUPS.values())
        elif stream in AP_STREAM_GROUPS:
            groups = (AP_STREAM_GROUPS[stream],)
        else:
            return
        for group in groups:
            for msg_id in group:
                self._stream(msg_id, 1.0 / hz if hz > 0 else 0.0)

    def _request_message(self, msg_id: int, now_s: float) -> tuple[int, list[Any]]:
        """MAV_CMD_REQUEST_MESSAGE: one copy now, if there is one to send."""
        if self.ardupilot and msg_id not in AP_MESSAGE_IDS:
            return RESULT_FAILED, []
        if msg_id not in BUILDABLE_IDS:
            return (RESULT_ACCEPTED if self.ardupilot else RESULT_UNSUPPORTED), []
        msg = self._build(msg_id, now_s)
        # ArduPilot accepts and sends nothing when it has nothing (no home yet).
        return RESULT_ACCEPTED, [msg] if msg is not None else []

    # -- parameters ----------------------------------------------------------

    def _flight_params(self) -> fm.FlightParams:
        """The flight model as its parameters say (ArduPilot: the speeds,
        landing, RTL and auto-disarm ArduCopter reads from WPNAV_*, LAND_*,
        RTL_*, DISARM_DELAY; PX4: :func:`px4_flight_values`)."""
        if self.ardupilot:
            values: dict[str, Any] = {
                field_name: self.params[name] / scale
                for name, (field_name, scale) in _AP_FLIGHT_PARAMS.items()
            }
            # ArduCopter constrains DISARM_DELAY to 0..127 s; < 0 is off
            values["disarm_delay_s"] = min(max(values["disarm_delay_s"], 0.0), 127.0)
            values["arming_delay_s"] = AP_ARMING_DELAY_S
        else:
            values = px4_flight_values(self.params)
        try:
            return replace(self.config.flight, **values)
        except ValueError:
            return self.flight  # a value the flight model refuses: keep the last

    def _default_params(self) -> dict[str, float]:
        battery = self.config.flight.battery
        if self.ardupilot:
            flight = self.config.flight
            # The fence's: ArduCopter's defaults (off, all but the floor).
            return {
                **{
                    name: round(getattr(flight, field_name) * scale, 6)
                    for name, (field_name, scale) in _AP_FLIGHT_PARAMS.items()
                },
                "RTL_CONE_SLOPE": AP_RTL_CONE_SLOPE,
                "SYSID_THISMAV": float(self.config.sysid),
                "BATT_CAPACITY": float(round(battery.capacity_mah)),
                "BATT_ARM_VOLT": 0.0,
                "BATT_ARM_MAH": 0.0,
                "FENCE_ENABLE": 0.0,
                "FENCE_TYPE": 7.0,
                "FENCE_ACTION": 1.0,
                "FENCE_ALT_MAX": 100.0,
                "FENCE_RADIUS": 300.0,
                "FENCE_MARGIN": 2.0,
            }
        f = self.config.flight
        return {
            "MPC_XY_CRUISE": f.cruise_speed_m_s,
            "MPC_TKO_SPEED": f.climb_speed_m_s,
            "MPC_Z_V_AUTO_UP": f.climb_speed_m_s,
            "MPC_Z_VEL_MAX_UP": f.climb_speed_m_s,
            "MPC_Z_V_AUTO_DN": f.descent_speed_m_s,
            "MPC_Z_VEL_MAX_DN": f.descent_speed_m_s,
            "MPC_LAND_SPEED": f.land_speed_m_s,
            "MPC_LAND_ALT1": f.land_alt_low_m,
            "MPC_LAND_ALT2": f.land_alt_low_m,
            "RTL_RETURN_ALT": f.rtl_alt_m,
            "RTL_DESCEND_ALT": PX4_DESCEND_ALT_M,
            "RTL_LAND_DELAY": f.rtl_loiter_s,
            "RTL_CONE_ANG": 45.0,
            "RTL_MIN_DIST": 10.0,
            "NAV_ACC_RAD": 10.0,
            "COM_DISARM_PRFLT": f.disarm_delay_s,
            "COM_DISARM_LAND": PX4_DISARM_LAND_S,
            "MAV_SYS_ID": float(self.config.sysid),
            "BAT1_CAPACITY": float(round(battery.capacity_mah)),
            "BAT1_N_CELLS": 4.0,
            "GF_ACTION": 2.0,
            "GF_MAX_VER_DIST": 0.0,
            "GF_MAX_HOR_DIST": 0.0,
        }

    _INT_PARAMS = frozenset(
        {
            "SYSID_THISMAV",
            "BATT_CAPACITY",
            "BATT_ARM_MAH",
            "MAV_SYS_ID",
            "BAT1_N_CELLS",
            "FENCE_ENABLE",
            "FENCE_TYPE",
            "FENCE_ACTION",
            "GF_ACTION",
            "LAND_SPEED",
            "LAND_ALT_LOW",
            "RTL_ALT",
            "RTL_LOIT_TIME",
            "RTL_SPEED",
            "RTL_CLIMB_MIN",
            "RTL_ALT_FINAL",
            "RTL_CONE_ANG",
            "DISARM_DELAY",
        }
    )

    def _param_type(self, name: str) -> int:
        if name in self._INT_PARAMS and name != "BAT1_CAPACITY":
            return int(mavlink2.MAV_PARAM_TYPE_INT32)
        return int(mavlink2.MAV_PARAM_TYPE_REAL32)

    def _param_index(self, param_id: Any, index: int) -> int | None:
        names = list(self.params)
        if index >= 0:
            return index if index < len(names) else None
        name = param_id.decode() if isinstance(param_id, bytes) else str(param_id)
        name = name.rstrip("\0")
        return names.index(name) if name in names else None

    def _param_value(self, index: int) -> Any:
        name = list(self.params)[index]
        value = self.params[name]
        ptype = self._param_type(name)
        wire = value
        if not self.ardupilot and ptype == mavlink2.MAV_PARAM_TYPE_INT32:
            # PX4 sends integers byte-wise in the float field; ArduPilot casts.
            wire = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        return mavlink2.MAVLink_param_value_message(
            param_id=name.encode(),
            param_value=wire,
            param_type=ptype,
            param_count=len(self.params),
            param_index=index,
        )

    def _decode_param(self, name: str, wire: float) -> float:
        if self._param_type(name) == mavlink2.MAV_PARAM_TYPE_INT32:
            if not self.ardupilot:
                return float(struct.unpack("<i", struct.pack("<f", wire))[0])
            return float(int(wire))
        return float(wire)

    # -- outgoing ------------------------------------------------------------

    def _says_reached(self, seq: int) -> bool:
        """ArduCopter's text comes from ``verify_nav_wp`` and
        ``verify_loiter_time`` only: a takeoff, an RTL or a landing is
        reported by MISSION_ITEM_REACHED alone."""
        items = self.plan.items
        return 0 <= seq < len(items) and items[seq].command in _AP_SAYS_REACHED

    def _disarmed_text(self, px4: str) -> str:
        """What the vehicle says when it disarms: ArduCopter's
        ``AP_Arming_Copter::disarm`` text, or this PX4 flavour's ``px4``."""
        return "Disarming motors" if self.ardupilot else px4

    def _text(self, text: str, severity: int = fm.SEVERITY_INFO) -> list[Any]:
        """STATUSTEXT: one message (id 0) up to 50 bytes; a longer text in
        chunks of 50 with one id and their ``chunk_seq``, the last one ended
        by a NUL (an empty chunk when the text fills the one before), as
        ArduPilot's ``GCS::send_textv`` (and PX4) send it."""
        self.notes.append(f"sysid {self.config.sysid}: {text}")
        data = text.encode()
        if len(data) <= _TEXT_BYTES:
            return [
                mavlink2.MAVLink_statustext_message(
                    severity=severity, text=data, id=0, chunk_seq=0
                )
            ]
        self._text_id = self._text_id % 0xFFFF + 1  # 1..65535: 0 means one chunk
        pieces = [data[k : k + _TEXT_BYTES] for k in range(0, len(data), _TEXT_BYTES)]
        if len(pieces[-1]) == _TEXT_BYTES:
            pieces.append(b"")
        return [
            mavlink2.MAVLink_statustext_message(
                severity=severity, text=piece, id=self._text_id, chunk_seq=seq
            )
            for seq, piece in enumerate(pieces)
        ]

    def _build(self, msg_id: int, now_s: float) -> Any:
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
            health = sensors
            if self.ardupilot:
                # ArduPilot's "ready to arm" bit (GCS_MAVLINK::send_sys_status):
                # healthy while its pre-arm checks pass.
                sensors |= mavlink2.MAV_SYS_STATUS_PREARM_CHECK
                health = sensors
                if self._prearm_failure(now_s, mode=False) is not None:
                    health &= ~mavlink2.MAV_SYS_STATUS_PREARM_CHECK
            return mavlink2.MAVLink_sys_status_message(
                onboard_control_sensors_present=sensors,
                onboard_control_sensors_enabled=sensors,
                onboard_control_sensors_health=health,
                load=100,
                voltage_battery=self._voltage_mv(),
                current_battery=self._current_ca(),
                battery_remaining=pct,
                drop_rate_comm=0,
                errors_comm=0,
                errors_count1=0,
                errors_count2=0,
                errors_count3=0,
                errors_count4=0,
            )
        if msg_id == mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS:
            battery = self.config.flight.battery
            return mavlink2.MAVLink_battery_status_message(
                id=0,
                battery_function=mavlink2.MAV_BATTERY_FUNCTION_ALL,
                type=mavlink2.MAV_BATTERY_TYPE_LIPO,
                temperature=0x7FFF,
                voltages=[self._voltage_mv()] + [UINT16_MAX] * 9,
                current_battery=self._current_ca(),
                current_consumed=round(battery.consumed_mah(s.consumed_j)),  # mAh
                energy_consumed=round(s.consumed_j / 100.0),  # hJ
                battery_remaining=self._battery_pct(),
            )
        if msg_id == mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return self._extended_sys_state()
        if msg_id == mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT:
            return self._mission_current()
        if msg_id == mavlink2.MAVLINK_MSG_ID_HOME_POSITION:
            return self._home_position() if self.has_fix(now_s) else None
        if msg_id == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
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
            custom_mode=self._custom_mode(),
            system_status=status,
            mavlink_version=3,
        )

    def _custom_mode(self) -> int:
        """HEARTBEAT ``custom_mode``: the number the mode was set by while the
        vehicle still flies that mode (:attr:`_shown_mode`), else its own."""
        shown = self._shown_mode
        if shown is not None and shown[0] is self.state.mode:
            return shown[1]
        self._shown_mode = None
        return custom_mode_of(self.state.mode, self.config.autopilot)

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
        battery = self.config.flight.battery
        return round(battery.voltage_v(self.state.consumed_j) * 1000.0)

    def _current_ca(self) -> int:
        """Battery current in cA (10 mA), from the power the flight draws now."""
        battery = self.config.flight.battery
        power = fm.power_w(self.state, self.flight)
        amps = power / battery.voltage_v(self.state.consumed_j)
        return min(round(amps * 100.0), 32767)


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
