"""Flying the planned missions: the plan on disk, preflight, arm, start, monitor.

:func:`load_flight_plan` reads ``out/plan.json`` (:func:`gcs.plan_files.read_plan_file`)
into a :class:`FlightPlan`: a view of its :class:`~planner.planfile.PlanRecord`
with exactly the missions ``gcs plan`` exported (same firmware, same hold
times), the waypoint map that attributes measurements, and each vehicle's
planned energy.

:class:`VehicleFlight` is one vehicle's flight as a pure state machine (fed
messages and an injected time, returns the messages to send)::

    PREFLIGHT  heartbeat, 3D fix, home set (HOME_POSITION), BATTERY_STATUS;
               the battery's capacity parameter (ArduPilot BATT_CAPACITY, PX4
               BAT1_CAPACITY) when the vehicle answers; energy left (from the
               vehicle's own capacity when known) >= planned + reserve
    ARMING     ArduPilot: DO_SET_MODE GUIDED (4) first, a mode that needs a
               position estimate, so the vehicle arms only once its EKF has
               one (AUTO would otherwise be refused after arming: "Mode
               change to AUTO failed: requires position"); then COMMAND_LONG
               ARM (400); both retried while refused for a reason the
               vehicle may clear (checks still settling) until arm_timeout_s;
               the vehicle's "PreArm: ..." texts name why
    STARTING   ArduPilot: DO_SET_MODE AUTO (3) then MISSION_START (300);
               PX4: DO_SET_MODE AUTO.MISSION (main 4, sub 4). A vehicle
               that disarms on the ground before it is seen airborne (an
               autopilot disarms one left idle: ArduPilot DISARM_DELAY, PX4
               COM_DISARM_PRFLT; a real ArduCopter still accepts a
               MISSION_START then, and stays on the ground) goes back to
               ARMING, at most MAX_REARMS times
    FLYING     progress (counted from the first send of the command that
               takes off: its ACK may be lost, and at 100 x the retried
               command can arrive after the landing) = the highest item reached
               (MISSION_ITEM_REACHED, "Reached command #N", MISSION_CURRENT
               while in the air; ArduPilot resets MISSION_CURRENT to 0 after
               it disarms), energy from BATTERY_STATUS; failures: early RTL
               (only once the vehicle was seen in AUTO: a vehicle still in RTL
               from an earlier landing has not failed; after a fence-breach
               STATUSTEXT, "sent home by its fence"), battery failsafe,
               link loss (reported after 3 s of silence, a failure if it
               lasts link_timeout_s)
    LANDED     ON_GROUND and disarmed after having been airborne
    FAILED

``--resume`` starts in RESUMING instead: a vehicle in the air flies on
(FLYING); one on the ground that the flight's log shows in the air earlier
has landed (LANDED; still armed: FLYING until it disarms). One the log never
shows in the air, or one armed on the ground still at its takeoff item with
no log to tell, never took off: the gcs that armed it stopped before its
start. A resumed gcs starts no vehicle (its slot has passed, and a late
takeoff would fly beside vehicles timed for another moment), so it waits
:data:`RESUME_TAKEOFF_WAIT_S` of the vehicle's time for a takeoff already
commanded, disarms it if it is armed, and fails it with that cause. With
``start_late`` (``--resume --start-late``) it is :attr:`VehicleFlight.late`
instead: disarmed on the ground, it waits in RESUMING until the fleet's
driver calls :meth:`VehicleFlight.begin_late` (every vehicle that flew is
down), then flies from PREFLIGHT as a fresh start, in its own slot.

A vehicle that lands after an early RTL (battery failsafe) ends LANDED with a
``cause``: the flight failed for it, and the command exits 1 naming it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mavlink2

from gcs import mavlink
from gcs.mavlink import Message
from gcs.plan_files import plan_path, read_plan_file
from gcs.proximity import FlatFrame
from gcs.timeline import ExpectedParam
from gcs.vehicle_clock import BootClock
from planner.planfile import PlanRecord
from planner.types import Firmware, GeoPoint, MeasurementWaypoint, Mission, Plan

__all__ = [
    "AIRBORNE_M",
    "CAPACITY_PARAM",
    "DISARM_PARAM",
    "MAX_REARMS",
    "RESUME_TAKEOFF_WAIT_S",
    "FlightPlan",
    "Phase",
    "VehicleFlight",
    "WaypointInfo",
    "autopilot_id",
    "is_airborne_report",
    "load_flight_plan",
]

_ARDUPILOT_AUTO = 3
_ARDUPILOT_GUIDED = 4
_ARDUPILOT_RTL = 6
_ARDUPILOT_LAND = 9
_PX4_AUTO = 4
_PX4_MISSION = 4
_PX4_RTL = 5
_PX4_LAND = 6


_REACHED_TEXT = re.compile(r"^Reached command #(\d+)")
_PREARM = "pre-arm checks passing"
CAPACITY_PARAM = {"ardupilot": "BATT_CAPACITY", "px4": "BAT1_CAPACITY"}
"""The battery-capacity parameter (mAh) of each firmware."""
DISARM_PARAM = {"ardupilot": "DISARM_DELAY", "px4": "COM_DISARM_PRFLT"}
"""Each firmware's auto-disarm delay (s) for a vehicle armed and idle on the
ground (0, and PX4's negative values, turn it off)."""
_DISARM_MARGIN_S = 1.0
_PARAM_RETRY_S = 1.0
_ARMING_TEXT_FRESH_S = 5.0
_PARAM_WAIT_S = 5.0
MAX_REARMS = 3
"""How often a vehicle that disarmed on the ground before its takeoff is
armed again before its flight fails."""
RESUME_TAKEOFF_WAIT_S = 5.0
"""A resumed gcs waits this long (vehicle time) for a vehicle armed on the
ground to take off (its start may have gone out just before the earlier gcs
stopped) before it counts the vehicle as never started."""
CAPACITY_WARN_FRACTION = 0.15
"""Warn when the vehicle's battery and the plan's differ by more than this:
the estimate at the nominal 3.7 V per cell is good to about that (a pack
delivers its charge at 3.7 to 4.2 V per cell; ArduPilot SITL at a constant
12.6 V, 13 % above its 3S nominal)."""


def autopilot_id(firmware: str) -> int:
    """HEARTBEAT.autopilot expected for ``firmware``."""
    if firmware == "px4":
        return int(mavlink2.MAV_AUTOPILOT_PX4)
    return int(mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA)


WaypointInfo = MeasurementWaypoint
"""The measurement waypoint type (:class:`planner.types.MeasurementWaypoint`)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightPlan:
    """Everything the flight needs from ``out/plan.json``: a view of its record.

    ``missions`` are keyed by sysid; ``planned_energy_j`` includes any
    ``--sync`` hover energy.
    """

    path: Path
    record: PlanRecord
    plan: Plan = field(init=False)
    firmware: Firmware = field(init=False)
    missions: Mapping[int, Mission] = field(init=False)
    waypoints: Mapping[tuple[int, int], WaypointInfo] = field(init=False)
    planned_energy_j: Mapping[int, float] = field(init=False)
    budget_j: float = field(init=False)
    home: GeoPoint = field(init=False)
    ceiling_m: float = field(init=False)
    """The altitude ceiling above home (the plan's ``ceiling_m``; 120 m for a
    plan that records none): the fence's (:mod:`gcs.fence`)."""
    launch_points: Mapping[int, GeoPoint] = field(init=False)
    """sysid -> its launch point (altitude above home), where the plan records
    them (empty otherwise: every vehicle launches from home)."""
    takeoff_s: Mapping[int, float] = field(init=False)
    """sysid -> when it takes off, seconds after the first (the plan's
    stagger, :mod:`planner.separation`; all 0 for a plan without one)."""
    takeoff_tolerance_s: float | None = field(init=False)
    """How far off its slot a takeoff may be and the separation still hold
    (None: a plan without separation)."""

    def __post_init__(self) -> None:
        r = self.record
        for name, value in (
            ("plan", r.plan),
            ("firmware", r.firmware),
            ("missions", MappingProxyType({m.sysid: m for m in r.missions})),
            ("waypoints", r.waypoints),
            ("planned_energy_j", MappingProxyType(r.planned_energy_j)),
            ("budget_j", r.plan.params.energy.budget_j),
            ("home", r.plan.scenario.home),
            ("ceiling_m", float(r.ceiling_m)),
            ("launch_points", MappingProxyType(dict(r.launch_points))),
            ("takeoff_s", MappingProxyType(dict(r.takeoff_s))),
            (
                "takeoff_tolerance_s",
                None if r.safety is None else r.safety.params.takeoff_tolerance_s,
            ),
        ):
            object.__setattr__(self, name, value)

    @property
    def sysids(self) -> tuple[int, ...]:
        return tuple(sorted(self.missions))


def load_flight_plan(out_dir: Path) -> FlightPlan:
    """Read ``OUT/plan.json`` (or the plan file ``out_dir``) into a :class:`FlightPlan`.

    Raises
    ------
    UsageError
        No plan.json, or one that is not valid (the message names the field).
    """
    return FlightPlan(path=plan_path(out_dir), record=read_plan_file(out_dir))


_AIRBORNE_STATES = frozenset(
    {mavlink2.MAV_LANDED_STATE_IN_AIR, mavlink2.MAV_LANDED_STATE_LANDING}
)
AIRBORNE_M = 2.0
"""Above its home by more than this (GLOBAL_POSITION_INT.relative_alt), a
vehicle is in the air."""


def is_airborne_report(msg: Message) -> bool:
    """Whether a vehicle's report says it is in the air: EXTENDED_SYS_STATE
    in the air or landing, or GLOBAL_POSITION_INT more than 2 m above home
    (a vehicle that streams no landed state)."""
    if isinstance(msg, mavlink2.MAVLink_extended_sys_state_message):
        return int(msg.landed_state) in _AIRBORNE_STATES
    if isinstance(msg, mavlink2.MAVLink_global_position_int_message):
        return int(msg.relative_alt) > 1000.0 * AIRBORNE_M
    return False


class Phase(Enum):
    RESUMING = "resuming"
    PREFLIGHT = "preflight"
    ARMING = "arming"
    STARTING = "starting"
    FLYING = "flying"
    LANDED = "landed"
    FAILED = "failed"


# The MAVLink boundary (gcs.mavlink); these belong in the import block at the
# top of the module.

_ARMING_TEXTS = ("PreArm", "Arm: ", "Arming denied", "Preflight Fail")
"""How the autopilots' arming checks begin their STATUSTEXTs."""

_RETRY_RESULTS = {
    int(mavlink2.MAV_RESULT_TEMPORARILY_REJECTED),
    int(mavlink2.MAV_RESULT_FAILED),
    int(mavlink2.MAV_RESULT_IN_PROGRESS),
}


@dataclass(slots=True)
class _Pending:
    """A COMMAND_LONG waiting for its COMMAND_ACK (re-sent as it is)."""

    msg: mavlink.CommandLong
    sent_s: float
    tries: int = 1

    @property
    def command(self) -> int:
        return int(self.msg.command)


@dataclass(slots=True)
class VehicleFlight:
    """One vehicle's preflight, arming, start and monitoring (pure)."""

    sysid: int
    firmware: str
    planned_j: float
    budget_j: float
    n_items: int
    reserve_j: float = 0.0
    preflight_timeout_s: float = 60.0
    arm_timeout_s: float = 30.0
    command_timeout_s: float = 1.5
    command_retries: int = 5
    link_timeout_s: float = 10.0
    need_home: bool = True
    capacity_param: str | None = None
    """Ask the vehicle for this battery-capacity parameter (mAh) in preflight."""
    disarm_param: str | None = None
    """Ask the vehicle for this auto-disarm delay (s) in preflight
    (:data:`DISARM_PARAM`), and warn when it would end before
    :attr:`arm_lead_s` plus 1 s: the vehicle then disarms before its takeoff."""
    expected_params: tuple[ExpectedParam, ...] = ()
    """Parameters read in preflight that must hold the plan's values (the
    vehicle fails preflight naming the one that does not; one it does not
    answer for is warned about)."""
    slot_s: float = 0.0
    """Its takeoff, seconds after the fleet's go (the plan's stagger) plus
    :attr:`arm_lead_s`, on the vehicle's own clock (``time_boot_ms``: a
    simulator running faster than real time waits as many of its seconds as
    the plan says)."""
    arm_lead_s: float = 0.0
    """It arms and switches to AUTO this long (vehicle time) before its
    takeoff (0 alone: it takes off once armed; a fleet's flight sets
    :attr:`gcs.fleet_flight.FlightOptions.arm_lead_s`) and sends the command
    that takes off (ArduPilot MISSION_START, PX4 the mission mode) at the
    takeoff itself: one round trip left in the
    takeoff time instead of four, which a simulator at 100 x stretches to
    seconds of its time. Under ArduCopter's DISARM_DELAY (10 s), after which a
    vehicle left idle on the ground disarms."""
    go_s: float | None = 0.0
    """When the fleet went, on the driver's clock (None: not yet; a fleet's
    driver calls :meth:`go` once every vehicle is ready). Alone, a vehicle
    goes as soon as it is ready."""
    launch: GeoPoint | None = None
    """Its planned launch point (None: not checked); ``alt_m`` is unused."""
    home_tolerance_m: float = 3.0
    """Its own home (HOME_POSITION) must be this close to :attr:`launch`
    (horizontally), else it fails preflight: the plan's separation assumes
    each vehicle starts where it was planned to."""
    ready: bool = False
    """Preflight passed: it waits for its slot (:attr:`slot_s` after go)."""
    flew_before: bool | None = None
    """``--resume``: whether the flight's log shows this vehicle in the air
    (:func:`is_airborne_report`) before the earlier gcs stopped; None: no log
    tells."""
    start_late: bool = False
    """``--resume --start-late``: a vehicle that never took off starts over
    (disarmed first when armed) instead of failing, and is :attr:`late`."""
    late: bool = False
    """Starting over after ``--resume``: it waits in RESUMING until the
    fleet's driver calls :meth:`begin_late` (every vehicle that flew is
    down), then flies from PREFLIGHT in its own slot."""
    phase: Phase = Phase.PREFLIGHT
    cause: str | None = None
    takeoff_late_s: float | None = None
    """How much later than its slot (plus the arm lead) the vehicle accepted
    the command that takes off, in its own seconds (negative: earlier; None:
    not started, or no clock to tell)."""
    # telemetry
    heartbeat_seen: bool = False
    armed: bool = False
    custom_mode: int | None = None
    fix_type: int = 0
    home_seen: bool = False
    home_latlon: tuple[float, float] | None = None
    prearm_ok: bool | None = None
    """SYS_STATUS's pre-arm bit: None while the vehicle does not report it."""
    consumed_j: float | None = None
    remaining_pct: int | None = None
    voltage_v: float | None = None
    capacity_mah: float | None = None
    current_seq: int = 0
    reached_seq: int = -1
    """The highest item the vehicle said it reached (MISSION_ITEM_REACHED)."""
    flown_seq: int = 0
    """The highest MISSION_CURRENT heard while flying in AUTO."""
    landed_state: int = 0
    airborne_seen: bool = False
    armed_in_flight: bool = False
    auto_seen: bool = False
    last_text: str | None = None
    fence_breach: str | None = None
    """The vehicle's fence-breach text ("Polygon fence breached"), once heard
    in flight: an early RTL after it is the fence sending the vehicle home."""
    prearm_texts: list[str] = field(default_factory=list)
    """Every distinct arming-check text, in the order first heard."""
    _arming_heard_s: dict[str, float] = field(default_factory=dict)
    _texts: mavlink.StatusTexts = field(default_factory=mavlink.StatusTexts)
    last_rssi: str | None = None
    _phase_start_s: float = 0.0
    _clock: BootClock = field(default_factory=BootClock)  # its time_boot_ms
    _go_boot_ms: float | None = None  # ... when the fleet went
    _pending: _Pending | None = None
    _next_try_s: float = 0.0
    _start_step: int = 0
    _position_mode_ok: bool = False
    _param_asks: int = 0
    _param_next_s: float = 0.0
    _capacity_checked: bool = False
    _params_checked: bool = False
    param_values: dict[str, float] = field(default_factory=dict)
    """What the vehicle answered for :attr:`expected_params`."""
    disarm_delay_s: float | None = None
    """What the vehicle answered for :attr:`disarm_param`."""
    lost_since_s: float | None = None
    rearms: int = 0
    """Times it disarmed on the ground before its takeoff and was armed again."""
    _disarmed_beats: int = 0  # HEARTBEATs in a row that said disarmed (since the arm)
    _resumed: bool = False  # started by --resume
    _resume_wait: tuple[float, float | None] | None = None  # (gcs s, boot ms)
    _not_started: str | None = None  # the cause, while its disarm is pending
    _takeoff_sent: bool = False  # the command that takes off went out
    events: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def rtl_seq(self) -> int:
        return self.n_items - 1

    @property
    def progress_seq(self) -> int:
        """How far the mission got: the item in progress or last reached."""
        return min(self.rtl_seq, max(self.flown_seq, self.reached_seq))

    @property
    def _mission_flown(self) -> bool:
        """Its last item before the RTL is done (or the RTL itself began): an
        RTL from here is the mission's own. PX4 switches to its RTL mode for
        the mission's RTL item, and its heartbeat may say so before
        MISSION_CURRENT names the item."""
        return self.progress_seq >= self.rtl_seq or self.reached_seq >= self.rtl_seq - 1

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
        if self.late and self.phase is Phase.RESUMING:
            return "waits to start late"
        return str(self.phase.value)

    @property
    def nominal_voltage_v(self) -> float | None:
        """The pack's nominal voltage: 3.7 V per LiPo cell, the cells counted
        from the reported voltage (at most 4.25 V each); a full pack reads
        4.2 V per cell, so its voltage would overstate the energy by 13 %."""
        if self.voltage_v is None:
            return None
        return 3.7 * math.ceil(self.voltage_v / 4.25)

    @property
    def capacity_j(self) -> float | None:
        """The vehicle's own battery: its capacity parameter (mAh) at its
        nominal voltage."""
        volts = self.nominal_voltage_v
        if self.capacity_mah is None or volts is None:
            return None
        return self.capacity_mah * 3.6 * volts

    def go(self, now_s: float) -> None:
        """The fleet goes now: this vehicle arms :attr:`slot_s` seconds of its
        own clock from here."""
        self.go_s = now_s
        self._go_boot_ms = self._clock.boot_ms_now(now_s)

    def _late_s(self, now_s: float) -> float | None:
        """Vehicle seconds since its takeoff was due (None without its clock)."""
        boot_ms = self._clock.boot_ms_now(now_s)
        if self._go_boot_ms is None or boot_ms is None:
            return None
        due_ms = self._go_boot_ms + 1000.0 * (self.slot_s + self.arm_lead_s)
        return (boot_ms - due_ms) / 1000.0

    def _home_offset_m(self) -> float | None:
        """How far its own home is from its planned launch point (None: one
        of them unknown, or a home at 0, 0: no position estimate yet)."""
        if self.launch is None or self.home_latlon is None:
            return None
        lat, lon = self.home_latlon
        if lat == 0 and lon == 0:
            return None
        e, n, _ = FlatFrame(self.launch).to_enu(lat, lon, self.launch.alt_m)
        return math.hypot(e, n)

    def _in_slot(self, now_s: float, *, lead_s: float = 0.0) -> bool:
        """Its slot has come (``lead_s`` seconds later: the takeoff's moment)."""
        if self.go_s is None:
            return False
        boot_ms = self._clock.boot_ms_now(now_s)
        due_s = self.slot_s + lead_s
        if self._go_boot_ms is not None and boot_ms is not None:
            # Predicted from the latest report at the vehicle's rate, not the
            # latest report itself: a simulator at 100 x reports once per 2 s
            # of its time, which would start a slot up to 2 s late.
            return boot_ms >= self._go_boot_ms + 1000.0 * due_s
        return now_s >= self.go_s + due_s

    def start(self, now_s: float, *, resume: bool = False) -> list[Message]:
        self.phase = Phase.RESUMING if resume else Phase.PREFLIGHT
        self._resumed = resume
        self._phase_start_s = now_s
        return []

    # telemetry -----------------------------------------------------------
    def _observe(self, msg: Message, now_s: float) -> None:
        if isinstance(msg, mavlink2.MAVLink_global_position_int_message):
            # The position stream's clock only: a payload's RSSI reports carry
            # their samples' times, replays of old ones among them.
            self._clock.observe(int(msg.time_boot_ms), now_s)
            if self.go_s is not None and self._go_boot_ms is None:
                # The fleet went before this vehicle's clock was heard: its
                # slot counts from its first report after the go (a little
                # late), not in the gcs's seconds, which a simulator at 100 x
                # would stretch a hundredfold.
                self._go_boot_ms = self._clock.boot_ms_now(now_s)
        if isinstance(msg, mavlink2.MAVLink_heartbeat_message):
            self.heartbeat_seen = True
            self.armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
            self.custom_mode = int(msg.custom_mode)
            self._disarmed_beats = 0 if self.armed else self._disarmed_beats + 1
            if self._flying:
                if self.armed:
                    self.armed_in_flight = True
                if self._in_auto():
                    self.auto_seen = True
        elif isinstance(msg, mavlink2.MAVLink_gps_raw_int_message):
            self.fix_type = int(msg.fix_type)
        elif isinstance(msg, mavlink2.MAVLink_home_position_message):
            self.home_seen = True
            self.home_latlon = (msg.latitude / 1e7, msg.longitude / 1e7)
        elif isinstance(msg, mavlink2.MAVLink_battery_status_message):
            if int(msg.energy_consumed) >= 0:
                self.consumed_j = 100.0 * int(msg.energy_consumed)  # hJ -> J
            if int(msg.battery_remaining) >= 0:
                self.remaining_pct = int(msg.battery_remaining)
            cells = [int(v) for v in msg.voltages if 0 < int(v) < 0xFFFF]
            if cells:
                # One entry is the pack voltage on ArduPilot; cells add up.
                self.voltage_v = sum(cells) / 1000.0
        elif isinstance(msg, mavlink2.MAVLink_sys_status_message):
            if self.voltage_v is None and 0 < int(msg.voltage_battery) < 0xFFFF:
                self.voltage_v = int(msg.voltage_battery) / 1000.0
            bit = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
            if int(msg.onboard_control_sensors_present) & bit:
                self.prearm_ok = bool(int(msg.onboard_control_sensors_health) & bit)
        elif isinstance(msg, mavlink2.MAVLink_param_value_message):
            name = mavlink.text_of(msg.param_id)
            value = float(msg.param_value)
            if name == self.capacity_param:
                if math.isfinite(value) and value > 0:
                    self.capacity_mah = value
            elif name == self.disarm_param:
                if math.isfinite(value):
                    self.disarm_delay_s = value
            elif math.isfinite(value) and any(
                p.name == name for p in self.expected_params
            ):
                self.param_values[name] = value
        elif isinstance(msg, mavlink2.MAVLink_mission_current_message):
            self.current_seq = int(msg.seq)
            # Resumed, its AUTO part may be over (sent home by 'gcs rtl'):
            # the item it left the mission at still says how far it got.
            if self._flying and self.armed and (self.auto_seen or self._resumed):
                self.flown_seq = max(self.flown_seq, self.current_seq)
        elif isinstance(msg, mavlink2.MAVLink_mission_item_reached_message):
            if self._flying:
                self.reached_seq = max(self.reached_seq, int(msg.seq))
        elif isinstance(msg, mavlink2.MAVLink_extended_sys_state_message):
            self.landed_state = int(msg.landed_state)
            self.airborne_seen = self.airborne_seen or is_airborne_report(msg)
        elif isinstance(msg, mavlink2.MAVLink_global_position_int_message):
            self.airborne_seen = self.airborne_seen or is_airborne_report(msg)
        elif isinstance(msg, mavlink2.MAVLink_statustext_message):
            for text in self._texts.feed(msg):
                self._on_text(text, int(msg.severity), now_s)

    def _on_text(self, text: str, severity: int, now_s: float) -> None:
        """A whole STATUSTEXT (its chunks joined: :class:`gcs.mavlink.StatusTexts`)."""
        reached = _REACHED_TEXT.match(text)
        if reached and self._flying:
            self.reached_seq = max(self.reached_seq, int(reached[1]))
        # ArduPilot's arming checks: "PreArm: ..." (reported while
        # disarmed) and "Arm: ..." (the answer to an arm attempt); PX4's
        # "Arming denied..." and "Preflight Fail: ...".
        arming = text.startswith(_ARMING_TEXTS)
        if arming:
            self._arming_heard_s[text] = now_s
        if arming and text not in self.prearm_texts:
            self.prearm_texts.append(text)
            if self.phase in (Phase.PREFLIGHT, Phase.ARMING):
                self.events.append(f"sysid {self.sysid}: {text}")
        if _is_fence_breach(text) and self._flying:
            if self.fence_breach is None:
                self.events.append(
                    f"sysid {self.sysid}: {text}: its fence sends it home"
                )
            self.fence_breach = text
            if self.cause is not None and self.cause.startswith("early RTL"):
                # ArduCopter's HEARTBEAT in RTL may arrive before its text.
                self.cause = self._fence_cause()
                self.events.append(f"sysid {self.sysid}: {self.cause}")
        if severity <= mavlink2.MAV_SEVERITY_WARNING:
            self.last_text = text

    @property
    def _flying(self) -> bool:
        """Its flight is under way: FLYING, or the command that takes off sent."""
        return self.phase is Phase.FLYING or (
            self.phase is Phase.STARTING and self._takeoff_sent
        )

    @property
    def remaining_j(self) -> float | None:
        """Energy left: from the vehicle's own capacity when it told us, else
        the plan's battery; the smaller of capacity - consumed and capacity x
        remaining %."""
        capacity = self.capacity_j or self.budget_j
        left = []
        if self.consumed_j is not None:
            left.append(capacity - self.consumed_j)
        if self.remaining_pct is not None:
            left.append(capacity * self.remaining_pct / 100.0)
        return min(left) if left else None

    @property
    def used_j(self) -> float | None:
        if self.consumed_j is not None:
            return self.consumed_j
        if self.remaining_pct is not None:
            return (self.capacity_j or self.budget_j) * (100 - self.remaining_pct) / 100
        return None

    def _in_auto(self) -> bool:
        if self.custom_mode is None:
            return False
        if self.firmware == "px4":
            main = (self.custom_mode >> 16) & 0xFF
            sub = (self.custom_mode >> 24) & 0xFF
            return main == _PX4_AUTO and sub == _PX4_MISSION
        return self.custom_mode == _ARDUPILOT_AUTO

    def _in_rtl(self) -> bool:
        if self.custom_mode is None:
            return False
        if self.firmware == "px4":
            main = (self.custom_mode >> 16) & 0xFF
            sub = (self.custom_mode >> 24) & 0xFF
            return main == _PX4_AUTO and sub in (_PX4_RTL, _PX4_LAND)
        return self.custom_mode in (_ARDUPILOT_RTL, _ARDUPILOT_LAND)

    # commands ------------------------------------------------------------
    def _command(self, msg: mavlink.CommandLong, now_s: float) -> Message:
        """Send ``msg`` and wait for its COMMAND_ACK (re-sent on silence)."""
        self._pending = _Pending(msg, now_s)
        return msg

    def _fail(self, cause: str) -> list[Message]:
        self.phase = Phase.FAILED
        self.cause = cause
        self._pending = None
        self.events.append(f"sysid {self.sysid}: {cause}")
        return []

    def _why(self) -> str:
        """The vehicle's own reasons: its PreArm texts, else its last warning."""
        if self._arming_heard_s:
            # The checks still failing: those repeated lately, not one that
            # cleared long ago (ArduPilot repeats a failing check).
            latest = max(self._arming_heard_s.values())
            recent = [
                t
                for t, at in sorted(self._arming_heard_s.items(), key=lambda x: x[1])
                if latest - at <= _ARMING_TEXT_FRESH_S
            ]
            return "; ".join(recent[-3:])
        return self.last_text or ""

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

    def _start_msgs(self, now_s: float) -> list[Message]:
        """The next command of the start sequence for this autopilot (none
        while the one that takes off waits for its moment)."""
        takes_off = self.firmware == "px4" or self._start_step == 1
        if takes_off and not self._in_slot(now_s, lead_s=self.arm_lead_s):
            return []
        if self.firmware == "px4":
            self._takeoff_sent = True
            auto_mission = mavlink.do_set_mode(self.sysid, _PX4_AUTO, _PX4_MISSION)
            return [self._command(auto_mission, now_s)]
        if self._start_step == 0:
            auto = mavlink.do_set_mode(self.sysid, _ARDUPILOT_AUTO)
            return [self._command(auto, now_s)]
        self._takeoff_sent = True
        return [self._command(mavlink.mission_start(self.sysid), now_s)]

    def _disarmed_before_takeoff(self) -> bool:
        """Armed (STARTING comes only from its ACK; a resumed FLYING vehicle
        is airborne_seen), then disarmed again on the ground, never seen
        airborne: two HEARTBEATs in a row since the ACK say so (one could be
        an older one, reordered; an autopilot may disarm before its next
        HEARTBEAT says it was armed)."""
        return (
            self.phase in (Phase.STARTING, Phase.FLYING)
            and self._disarmed_beats >= 2
            and not self.airborne_seen
        )

    def _rearm(self, now_s: float) -> list[Message]:
        """Back to ARMING after a disarm before the takeoff (its slot has
        passed by then: it starts as soon as it is armed and in AUTO)."""
        if self.rearms >= MAX_REARMS:
            return self._fail(
                f"disarmed on the ground before its takeoff {self.rearms + 1} times"
            )
        self.rearms += 1
        self.events.append(
            f"sysid {self.sysid}: disarmed on the ground before its takeoff (an "
            "autopilot disarms a vehicle left idle: ArduPilot DISARM_DELAY, PX4 "
            "COM_DISARM_PRFLT); arming it again"
        )
        self._takeoff_sent = self._position_mode_ok = False
        self._start_step = 0
        self._goto(Phase.ARMING, now_s)
        return self.poll(now_s)

    def handle(self, msg: Message, now_s: float) -> list[Message]:
        if int(msg.get_srcSystem()) != self.sysid:
            return []
        if self.lost_since_s is not None and isinstance(
            msg, mavlink2.MAVLink_heartbeat_message
        ):
            self.events.append(
                f"sysid {self.sysid}: link restored after "
                f"{now_s - self.lost_since_s:.1f} s"
            )
            self.lost_since_s = None
        self._observe(msg, now_s)
        if (
            isinstance(msg, mavlink2.MAVLink_command_ack_message)
            and self._pending is not None
            and int(msg.command) == self._pending.command
        ):
            return self._on_ack(int(msg.result), now_s)
        return self.poll(now_s)

    def _on_ack(self, result: int, now_s: float) -> list[Message]:
        pending = self._pending
        assert pending is not None
        if result == mavlink2.MAV_RESULT_IN_PROGRESS:
            return []  # a final ACK follows
        self._pending = None
        accepted = result == mavlink2.MAV_RESULT_ACCEPTED
        rname = mavlink.enum_name("MAV_RESULT", result)
        why = f" ({self._why()})" if self._why() else ""
        if self.phase is Phase.ARMING:
            setting_mode = pending.command == mavlink2.MAV_CMD_DO_SET_MODE
            if accepted and setting_mode:
                self._position_mode_ok = True
                return self.poll(now_s)
            if accepted:
                self._disarmed_beats = 0  # counted from the arm on
                self._goto(Phase.STARTING, now_s)
                return self._start_msgs(now_s)
            if result in _RETRY_RESULTS:
                self._next_try_s = now_s + 1.0
                return []
            what = "GUIDED refused" if setting_mode else "arming refused"
            return self._fail(f"{what}: {rname}{why}")
        if self.phase is Phase.RESUMING and self._not_started is not None:
            if accepted and self.start_late:
                return self._start_over(now_s)
            if accepted:
                return self._fail(f"{self._not_started}; disarmed it on the ground")
            return self._fail(
                f"{self._not_started}; its disarm was refused ({rname}{why}): disarm it"
            )
        if self.phase is Phase.STARTING:
            if not accepted:
                return self._fail(
                    f"start refused: command {pending.command} {rname}{why}"
                )
            if self.firmware != "px4" and self._start_step == 0:
                self._start_step = 1
                return self._start_msgs(now_s)
            self.takeoff_late_s = self._late_s(now_s)
            self._goto(Phase.FLYING, now_s)
        return []

    def _missing(self, remaining: float | None) -> list[str]:
        return [
            what
            for what, ok in (
                ("heartbeat", self.heartbeat_seen),
                ("3D GPS fix", self.fix_type >= 3),
                ("home position", self.home_seen or not self.need_home),
                ("BATTERY_STATUS", remaining is not None),
                # A vehicle that says whether it is ready to arm (ArduPilot's
                # SYS_STATUS pre-arm bit) is waited for: arming it earlier is
                # refused, and each retry costs its takeoff slot a second.
                (_PREARM, self.prearm_ok is not False),
            )
            if not ok
        ]

    @property
    def waiting_for(self) -> list[str]:
        """What preflight still waits for (empty once it is past preflight)."""
        if self.phase is not Phase.PREFLIGHT:
            return []
        return self._missing(self.remaining_j)

    def _check_disarm_delay(self) -> None:
        """Warn when the vehicle would disarm itself within the arm lead:
        it would then be armed again (:meth:`_rearm`), off its slot."""
        delay = self.disarm_delay_s
        needed_s = self.arm_lead_s + _DISARM_MARGIN_S
        if delay is None or delay <= 0 or self.arm_lead_s <= 0 or delay >= needed_s:
            return
        self.warnings.append(
            f"sysid {self.sysid}: {self.disarm_param} is {delay:g} s, too short "
            f"for its {self.arm_lead_s:g} s arm lead (it needs {needed_s:g} s or "
            "more): it will disarm on the ground before its takeoff and be armed "
            "again, off its slot; fly with --arm-lead-s "
            f"{max(delay - _DISARM_MARGIN_S, 0.0):g} or less, or set "
            f"{self.disarm_param} 0 (off) or at least {needed_s:g}"
        )
        self.events.append(self.warnings[-1])

    def _check_capacity(self) -> None:
        """Warn once when the vehicle's battery is not the plan's."""
        capacity = self.capacity_j
        if self._capacity_checked:
            return
        self._capacity_checked = True
        if capacity is None:
            if self.capacity_param is not None:
                # Say so: the energy check below then rests on the plan's battery.
                self.warnings.append(
                    f"sysid {self.sysid}: no {self.capacity_param} within "
                    f"{_PARAM_WAIT_S:.0f} s; the battery check uses the plan's "
                    f"{self.budget_j / 1000:.0f} kJ and the vehicle's % left"
                )
                self.events.append(self.warnings[-1])
            return
        if abs(capacity - self.budget_j) > CAPACITY_WARN_FRACTION * self.budget_j:
            self.warnings.append(
                f"sysid {self.sysid}: its battery holds about "
                f"{capacity / 1000:.0f} kJ ({self.capacity_param} "
                f"{self.capacity_mah:.0f} mAh at {self.nominal_voltage_v:.1f} V), "
                "the plan "
                f"assumes {self.budget_j / 1000:.0f} kJ; plan with --battery-j "
                f"{capacity:.0f}, or fit the model to a flight with 'gcs calibrate'"
            )
            self.events.append(self.warnings[-1])

    def _unanswered(self) -> list[str]:
        """The parameters preflight still asks for."""
        names = [
            p.name for p in self.expected_params if p.name not in self.param_values
        ]
        if self.capacity_param is not None and self.capacity_mah is None:
            names.insert(0, self.capacity_param)
        if self.disarm_param is not None and self.disarm_delay_s is None:
            names.append(self.disarm_param)
        return names

    def _param_problem(self) -> str | None:
        """The first expected parameter the vehicle holds otherwise; warns
        once about those it did not answer for."""
        for p in self.expected_params:
            got = self.param_values.get(p.name)
            if got is None:
                self.warnings.append(
                    f"sysid {self.sysid}: no {p.name} within {_PARAM_WAIT_S:.0f} s; "
                    "it is assumed to fly the plan's timeline"
                )
                self.events.append(self.warnings[-1])
                continue
            problem = p.problem(got)
            if problem is not None:
                return problem
        return None

    def _preflight(self, now_s: float, elapsed: float) -> list[Message]:
        out: list[Message] = []
        wanted = self._unanswered()
        asking = bool(wanted) and self.heartbeat_seen and elapsed < _PARAM_WAIT_S
        if asking and now_s >= self._param_next_s:
            self._param_asks += 1
            self._param_next_s = now_s + _PARAM_RETRY_S
            out += [mavlink.param_request_read(self.sysid, name) for name in wanted]
        remaining = self.remaining_j
        missing = self._missing(remaining)
        if not missing and remaining is not None and not asking:
            if not self._params_checked:
                self._params_checked = True
                problem = self._param_problem()
                if problem is not None:
                    return self._fail(problem)
                self._check_disarm_delay()
            self._check_capacity()
            need = self.planned_j + self.reserve_j
            if remaining < need:
                source = (
                    f" (its own battery, {self.capacity_param})"
                    if self.capacity_j is not None
                    else ""
                )
                return self._fail(
                    f"battery {remaining / 1000:.1f} kJ{source} < planned "
                    f"{self.planned_j / 1000:.1f} kJ + reserve "
                    f"{self.reserve_j / 1000:.1f} kJ"
                )
            off_m = self._home_offset_m()
            if off_m is not None and off_m > self.home_tolerance_m:
                assert self.launch is not None
                return self._fail(
                    f"its home is {off_m:.1f} m from its planned launch point "
                    f"{self.launch.lat_deg:.7f}, {self.launch.lon_deg:.7f} (more "
                    f"than --home-tolerance-m {self.home_tolerance_m:g}): place it "
                    "there, or give where it stands as its launch row and re-plan"
                )
            self.ready = True
            if not self._in_slot(now_s):
                return out  # ready; arms in its takeoff slot
            self._goto(Phase.ARMING, now_s)
            return out + self.poll(now_s)
        if missing == [_PREARM] and elapsed > self.arm_timeout_s:
            # Ready but for its own checks: as long as an arming refusal is
            # waited for, and named by the vehicle's reasons.
            why = f": {self._why()}" if self._why() else ""
            return self._fail(
                f"pre-arm checks failing for {self.arm_timeout_s:.0f} s{why}"
            )
        if elapsed > self.preflight_timeout_s:
            return self._fail(
                f"preflight: no {', '.join(missing)} after "
                f"{self.preflight_timeout_s:.0f} s"
            )
        return out

    def poll(self, now_s: float) -> list[Message]:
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
            if self._pending.tries > self.command_retries and self._not_started:
                return self._fail(
                    f"{self._not_started}; it did not answer its disarm: disarm it"
                )
            if self._pending.tries > self.command_retries:
                return self._fail(
                    f"no COMMAND_ACK for command {self._pending.command} after "
                    f"{self.command_retries} retries"
                )
            self._pending.tries += 1
            self._pending.sent_s = now_s
            return [self._pending.msg]
        if self.phase is Phase.RESUMING:
            if self._not_started is not None or self.late:
                return []  # its disarm is pending, or it waits to start late
            if self.heartbeat_seen and self.landed_state:
                return self._resume(now_s)
            if elapsed > self.preflight_timeout_s:
                return self._fail("no heartbeat and landed state after reconnecting")
            return []
        if self.phase is Phase.PREFLIGHT:
            return self._preflight(now_s, elapsed)
        if self._disarmed_before_takeoff():
            return self._rearm(now_s)
        if self.phase is Phase.ARMING:
            if self._pending is None and now_s >= self._next_try_s:
                if elapsed > self.arm_timeout_s:
                    why = f": {self._why()}" if self._why() else ""
                    what = (
                        "arming refused"
                        if self._position_mode_ok or self.firmware == "px4"
                        else "no position estimate (GUIDED refused)"
                    )
                    return self._fail(f"{what} for {self.arm_timeout_s:.0f} s{why}")
                if self.firmware != "px4" and not self._position_mode_ok:
                    guided = mavlink.do_set_mode(self.sysid, _ARDUPILOT_GUIDED)
                    return [self._command(guided, now_s)]
                return [self._command(mavlink.arm(self.sysid), now_s)]
            return []
        if self.phase is Phase.STARTING:
            if self._pending is None:
                return self._start_msgs(now_s)
            return []
        if self.phase is Phase.FLYING:
            if (
                self.auto_seen
                and self._in_rtl()
                and not self._mission_flown
                and not self.cause
            ):
                if self.fence_breach is not None:
                    self.cause = self._fence_cause()
                else:
                    why = f" ({self.last_text})" if self.last_text else ""
                    self.cause = f"early RTL at item {self.progress_seq}{why}"
                self.events.append(f"sysid {self.sysid}: {self.cause}")
            if (
                self.airborne_seen
                and self.armed_in_flight
                and not self.armed
                and self.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
            ):
                if not self._mission_flown and not self.cause:
                    why = f" ({self.last_text})" if self.last_text else ""
                    self.cause = f"landed early at item {self.progress_seq}{why}"
                self._goto(Phase.LANDED, now_s)
        return []

    def _resume(self, now_s: float) -> list[Message]:
        """Where a vehicle heard again after ``--resume`` is in its flight
        (the module's docstring, RESUMING)."""
        on_ground = self.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
        flew = self.flew_before or (
            self.flew_before is None and self.current_seq > self._takeoff_seq
        )
        if not on_ground or (self.armed and flew):
            # In the air, or landed and not yet disarmed: it flies on.
            self.airborne_seen = True
            self.armed_in_flight = self.armed
            self.auto_seen = self._in_auto()
            self._goto(Phase.FLYING, now_s)
            return []
        if flew or (self.flew_before is None and not self.armed):
            if not flew:
                self.events.append(
                    f"sysid {self.sysid}: disarmed on the ground, and no flight "
                    "log tells whether it flew: counted as landed"
                )
            self._goto(Phase.LANDED, now_s)
            return []
        if self.armed and not self._waited_for_takeoff(now_s):
            return []
        cause = "never took off: the earlier gcs stopped before its start"
        if not self.start_late:
            cause += ", and --resume starts no vehicle"
        if not self.armed:
            return self._start_over(now_s) if self.start_late else self._fail(cause)
        self._not_started = cause
        return [self._command(mavlink.disarm(self.sysid), now_s)]

    def _start_over(self, now_s: float) -> list[Message]:
        """``--start-late``: a vehicle that never took off, disarmed on the
        ground, is :attr:`late`: it waits (still RESUMING) until the fleet's
        driver calls :meth:`begin_late`."""
        self.late = True
        self._resumed = False
        self._not_started = None
        self._pending = None
        self.events.append(
            f"sysid {self.sysid}: never took off: it starts once every vehicle "
            "that flew is down (--start-late)"
        )
        return []

    def begin_late(self, now_s: float) -> None:
        """The air is clear: a :attr:`late` vehicle's flight begins, from
        preflight, and it takes off :attr:`slot_s` after its own go."""
        if self.done or not self.late or self.phase is not Phase.RESUMING:
            return
        self.go_s = None
        self._go_boot_ms = None
        self.events.append(f"sysid {self.sysid}: starting late: preflight")
        self._goto(Phase.PREFLIGHT, now_s)

    @property
    def known_down(self) -> bool:
        """Its last reports say disarmed on the ground."""
        return not self.armed and (
            self.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
        )

    @property
    def _takeoff_seq(self) -> int:
        """Its takeoff item: ArduPilot's 1 (item 0 is its home), PX4's 0."""
        return 0 if self.firmware == "px4" else 1

    def _waited_for_takeoff(self, now_s: float) -> bool:
        """:data:`RESUME_TAKEOFF_WAIT_S` of the vehicle's time (the gcs's
        without its clock) have passed since it was first heard on the ground
        after ``--resume``, and it is still there."""
        boot_ms = self._clock.boot_ms_now(now_s)
        if self._resume_wait is None:
            self._resume_wait = (now_s, boot_ms)
        since_s, since_ms = self._resume_wait
        if since_ms is not None and boot_ms is not None:
            return boot_ms - since_ms >= 1000.0 * RESUME_TAKEOFF_WAIT_S
        return now_s - since_s >= RESUME_TAKEOFF_WAIT_S

    def _fence_cause(self) -> str:
        return (
            f"sent home by its fence at item {self.progress_seq} ({self.fence_breach})"
        )

    def progress_text(self) -> str:
        return f"{self.progress_seq}/{self.rtl_seq}"


def _is_fence_breach(text: str) -> bool:
    """ArduPilot's "Polygon fence breached", "Max Alt and Polygon fences
    breached" (AC_Fence::print_fence_message), and a "Geofence ..." breach or
    violation."""
    low = text.lower()
    return ("fence" in low and "breached" in low) or (
        "geofence" in low and ("violation" in low or "breach" in low)
    )


def energy_text(j: float | None) -> str:
    return "-" if j is None or not math.isfinite(j) else f"{j / 1000:.1f}"
