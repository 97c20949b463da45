"""Abort: every vehicle (or the ones named) home, or down where it is.

:class:`VehicleAbort` is one vehicle's abort as a pure state machine (fed
messages and an injected time, returns the messages to send)::

    WAITING     for the vehicle's HEARTBEAT (it tells the autopilot, and with
                it how modes are numbered), up to heartbeat_timeout_s
    COMMANDING  COMMAND_LONG DO_SET_MODE (176) to RTL, or LAND with ``land``:
                ArduPilot custom mode 6 / 9, PX4 AUTO.RTL / AUTO.LAND (main 4,
                sub 5 / 6); refused (DENIED, FAILED, UNSUPPORTED): the
                dedicated command instead, MAV_CMD_NAV_RETURN_TO_LAUNCH (20) /
                MAV_CMD_NAV_LAND (21); no COMMAND_ACK within command_timeout_s,
                or accepted but no HEARTBEAT in the mode within confirm_s:
                sent again, up to ``retries`` times
    CONFIRMED   a HEARTBEAT received after our command shows the mode (an ACK
                alone is not enough: the mode is what the vehicle flies)
    FAILED      with a ``cause`` naming what was missing or refused

:class:`HeldReturn` is the abort of a plan with separation measures, pure
as well: every vehicle first holds where it is (a :class:`VehicleAbort` with
``hold``), and once all are still, :func:`planner.returns.schedule_returns`
times their RTLs (or LANDs) from the reported positions so the ways home
keep the plan's minimum separation; each is then sent at its time on its own
clock.

:func:`abort_fleet` drives one :class:`VehicleAbort` per vehicle, or a
:class:`HeldReturn`, over an open :class:`gcs.link.Fleet` (sockets, or memory
links on a virtual clock); :func:`return_home` is
``gcs rtl``: it opens the links of a :class:`gcs.session.LinkOptions` the way
:func:`gcs.session.connect` does, but does not wait for every planned vehicle
before it starts: each vehicle is commanded as soon as it is heard, and one
that never answers is named with the others still brought home.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from gcs import mavlink
from gcs.errors import MissionFailedError
from gcs.flight import FlightPlan
from gcs.link import Fleet, Received, open_links, parse_endpoints
from gcs.mavlink import Message
from gcs.session import LinkOptions, Say, default_endpoints, quiet
from gcs.streams import StreamService
from gcs.vehicle_clock import BootClock
from planner.returns import Returns, abort_energy_j, schedule_returns
from planner.timing import default_hover_power_w

__all__ = [
    "SETTLE_S",
    "STILL_M_S",
    "AbortFailedError",
    "AbortResult",
    "AbortState",
    "HeldReturn",
    "InterruptAborted",
    "VehicleAbort",
    "abort_fleet",
    "report_abort",
    "return_home",
]

_ARDUPILOT_RTL = 6
_ARDUPILOT_LAND = 9
_ARDUPILOT_BRAKE = 17
_PX4_AUTO = 4
_PX4_LOITER = 3
_PX4_RTL = 5
_PX4_LAND = 6
COMMAND_TIMEOUT_S = 1.5
"""Wait this long for a COMMAND_ACK before sending again (as the flight's)."""
CONFIRM_S = 3.0
"""After an accepted command, wait this long (three 1 Hz heartbeats) for one
in the mode before sending again."""
RETRIES = 5
_REFUSED = {
    int(mavlink2.MAV_RESULT_DENIED),
    int(mavlink2.MAV_RESULT_FAILED),
    int(mavlink2.MAV_RESULT_UNSUPPORTED),
}


class AbortFailedError(MissionFailedError):
    """Some vehicles did not confirm the abort; ``failures`` maps sysid to why."""

    def __init__(self, message: str, *, failures: Mapping[int, str]):
        super().__init__(message)
        self.failures = dict(failures)


class InterruptAborted(KeyboardInterrupt):
    """Ctrl-C, after which every vehicle confirmed the abort (``gcs fly
    --rtl-on-interrupt``): still an interrupt (exit 130)."""


class AbortState(enum.Enum):
    WAITING = "waiting for heartbeat"
    COMMANDING = "commanding"
    CONFIRMED = "confirmed"
    FAILED = "failed"


def _mode_name(land: bool) -> str:
    return "LAND" if land else "RTL"


@dataclass(slots=True, kw_only=True)
class VehicleAbort:
    """One vehicle commanded to RTL (or LAND with ``land``, or with ``hold``
    to hold where it is: ArduPilot BRAKE (17), PX4 AUTO.LOITER, which have no
    dedicated command to fall back on) and confirmed by its HEARTBEAT (pure:
    see the module docstring)."""

    sysid: int
    land: bool = False
    hold: bool = False
    heartbeat_timeout_s: float = 10.0
    command_timeout_s: float = COMMAND_TIMEOUT_S
    confirm_s: float = CONFIRM_S
    retries: int = RETRIES
    state: AbortState = AbortState.WAITING
    cause: str | None = None
    autopilot: int | None = None
    custom_mode: int | None = None
    """The mode of the last HEARTBEAT heard."""
    armed: bool = False
    tries: int = 0
    """Commands sent (all kinds, retries included)."""
    refused: list[str] = field(default_factory=list)
    """The COMMAND_ACK results that refused a command, in order."""
    last_text: str | None = None
    _texts: mavlink.StatusTexts = field(default_factory=mavlink.StatusTexts)
    events: list[str] = field(default_factory=list)
    _start_s: float = 0.0
    _sent_s: float | None = None
    _accepted: bool = False
    _dedicated: bool = False
    """The DO_SET_MODE was refused: the NAV_RETURN_TO_LAUNCH / NAV_LAND command."""
    _command: mavlink.CommandLong | None = None

    @property
    def mode(self) -> str:
        """RTL, LAND or HOLD: what this abort asks for."""
        return "HOLD" if self.hold else _mode_name(self.land)

    @property
    def done(self) -> bool:
        return self.state in (AbortState.CONFIRMED, AbortState.FAILED)

    @property
    def confirmed(self) -> bool:
        return self.state is AbortState.CONFIRMED

    @property
    def px4(self) -> bool:
        return self.autopilot == mavlink2.MAV_AUTOPILOT_PX4

    def _numbers(self) -> tuple[int, int]:
        """The mode asked for: (ArduPilot custom mode, PX4 AUTO sub mode)."""
        if self.hold:
            return _ARDUPILOT_BRAKE, _PX4_LOITER
        if self.land:
            return _ARDUPILOT_LAND, _PX4_LAND
        return _ARDUPILOT_RTL, _PX4_RTL

    def in_mode(self, custom_mode: int) -> bool:
        """Whether a HEARTBEAT's ``custom_mode`` is the mode asked for."""
        ardupilot, px4_sub = self._numbers()
        if self.px4:
            main = (custom_mode >> 16) & 0xFF
            sub = (custom_mode >> 24) & 0xFF
            return main == _PX4_AUTO and sub == px4_sub
        return custom_mode == ardupilot

    def start(self, now_s: float) -> list[Message]:
        self._start_s = now_s
        return []

    def _build(self) -> mavlink.CommandLong:
        if self._dedicated:
            command = (
                mavlink2.MAV_CMD_NAV_LAND
                if self.land
                else mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH
            )
            return mavlink.command_long(self.sysid, command, confirmation=self.tries)
        ardupilot, px4_sub = self._numbers()
        if self.px4:
            msg = mavlink.do_set_mode(self.sysid, _PX4_AUTO, px4_sub)
        else:
            msg = mavlink.do_set_mode(self.sysid, ardupilot)
        msg.confirmation = min(self.tries, 255)
        return msg

    def _send(self, now_s: float) -> list[Message]:
        self._command = self._build()
        self._sent_s = now_s
        self._accepted = False
        self.tries += 1
        return [self._command]

    def _fail(self, cause: str) -> list[Message]:
        self.state = AbortState.FAILED
        self.cause = cause
        self.events.append(f"sysid {self.sysid}: {self.mode} not confirmed: {cause}")
        return []

    def handle(self, msg: Message, now_s: float) -> list[Message]:
        if int(msg.get_srcSystem()) != self.sysid or self.done:
            return []
        if isinstance(msg, mavlink2.MAVLink_heartbeat_message):
            if (
                int(msg.type) == mavlink2.MAV_TYPE_GCS
                or int(msg.autopilot) == mavlink2.MAV_AUTOPILOT_INVALID
            ):
                return []  # another ground station, a camera: not the autopilot
            self.autopilot = int(msg.autopilot)
            self.custom_mode = int(msg.custom_mode)
            self.armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
            if self.state is AbortState.WAITING:
                self.state = AbortState.COMMANDING
                return self._send(now_s)
            if self._sent_s is not None and self.in_mode(self.custom_mode):
                self.state = AbortState.CONFIRMED
                where = "in the air" if self.armed else "on the ground, disarmed"
                self.events.append(
                    f"sysid {self.sysid}: in {self.mode} ({where}), confirmed by its "
                    f"HEARTBEAT after {self.tries} command(s)"
                )
            return []
        if isinstance(msg, mavlink2.MAVLink_statustext_message):
            for text in self._texts.feed(msg):
                if int(msg.severity) <= mavlink2.MAV_SEVERITY_WARNING:
                    self.last_text = text
            return []
        if (
            isinstance(msg, mavlink2.MAVLink_command_ack_message)
            and self._command is not None
            and int(msg.command) == int(self._command.command)
        ):
            return self._on_ack(int(msg.result), now_s)
        return []

    def _on_ack(self, result: int, now_s: float) -> list[Message]:
        if result == mavlink2.MAV_RESULT_ACCEPTED:
            self._accepted = True
            return []
        if result not in _REFUSED:
            return []  # in progress, or temporarily rejected: sent again on time
        assert self._command is not None
        name = (
            "DO_SET_MODE"
            if not self._dedicated
            else ("NAV_LAND" if self.land else "NAV_RETURN_TO_LAUNCH")
        )
        self.refused.append(f"{name} {mavlink.enum_name('MAV_RESULT', result)}")
        if not self._dedicated and not self.hold:
            self._dedicated = True
            return self._send(now_s)
        why = f" ({self.last_text})" if self.last_text else ""
        return self._fail("refused: " + ", ".join(self.refused) + why)

    def poll(self, now_s: float) -> list[Message]:
        if self.done:
            return []
        if self.state is AbortState.WAITING:
            if now_s - self._start_s >= self.heartbeat_timeout_s:
                return self._fail(
                    f"no heartbeat in {self.heartbeat_timeout_s:.0f} s; is it on "
                    "and --vehicles right?"
                )
            return []
        assert self._sent_s is not None
        wait = self.confirm_s if self._accepted else self.command_timeout_s
        if now_s - self._sent_s < wait:
            return []
        if self.tries > self.retries:
            return self._fail(self._why_not())
        return self._send(now_s)

    def _why_not(self) -> str:
        sent = f"{self.tries} commands"
        if self._accepted:
            mode = "-" if self.custom_mode is None else str(self.custom_mode)
            what = f"accepted, but its HEARTBEAT still shows custom mode {mode}"
        elif self.refused:
            what = "refused: " + ", ".join(self.refused)
        else:
            what = "no COMMAND_ACK and no HEARTBEAT in the mode"
        why = f" ({self.last_text})" if self.last_text else ""
        return f"{what} after {sent}{why}"


@dataclass(frozen=True, slots=True, kw_only=True)
class AbortResult:
    """Each vehicle's abort, by sysid."""

    aborts: Mapping[int, VehicleAbort]
    land: bool = False

    @property
    def failures(self) -> dict[int, str]:
        return {
            s: a.cause or a.state.value
            for s, a in sorted(self.aborts.items())
            if not a.confirmed
        }


SETTLE_S = 10.0
"""After a vehicle confirms its hold, wait at most this long for a position
report at which it is still (:data:`STILL_M_S`); then its latest is used."""
STILL_M_S = 0.5
"""A held vehicle slower than this (m/s, GLOBAL_POSITION_INT) has stopped."""


@dataclass(frozen=True, slots=True)
class _Fix:
    """A vehicle's latest position report with an estimate, and when it came."""

    at: mavlink.GlobalPosition
    received_s: float


@dataclass(slots=True, kw_only=True)
class HeldReturn:
    """The abort of a plan with separation measures (pure: messages and an
    injected time in, messages to send out):

    1. every vehicle is held where it is (:class:`VehicleAbort` with
       ``hold``: BRAKE / AUTO.LOITER, confirmed by its HEARTBEAT);
    2. once each has stopped (:data:`STILL_M_S`, at most :data:`SETTLE_S`
       after its hold), :func:`planner.returns.schedule_returns` times the
       ways home from the held positions, so they keep the plan's minimum
       separation;
    3. each vehicle is sent to RTL (LAND with ``land``) when its delay has
       passed on its own clock (:class:`gcs.vehicle_clock.BootClock`),
       confirmed as :func:`abort_fleet` confirms it.

    A vehicle that refuses the hold or never confirms it is sent at once,
    outside the schedule (named in the events); one never heard fails as
    :class:`VehicleAbort` does.
    """

    fp: FlightPlan
    sysids: tuple[int, ...]
    land: bool = False
    heartbeat_timeout_s: float = 10.0
    retries: int = RETRIES
    settle_s: float = SETTLE_S
    holds: dict[int, VehicleAbort] = field(default_factory=dict)
    finals: dict[int, VehicleAbort] = field(default_factory=dict)
    """Each vehicle's RTL/LAND (failed with its hold's cause when never heard)."""
    returns: Returns | None = None
    events: list[str] = field(default_factory=list)
    _fix: dict[int, _Fix] = field(default_factory=dict)
    _home: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    """sysid -> its HOME_POSITION (ENU of the plan's home): where its RTL
    goes and what its relative altitude is above; the plan's launch point
    until heard."""
    _beat: dict[int, Message] = field(default_factory=dict)
    _clock: dict[int, BootClock] = field(default_factory=dict)
    _held_s: dict[int, float] = field(default_factory=dict)
    _due: dict[int, tuple[float | None, float]] = field(default_factory=dict)
    """sysid -> when it is sent home: (its time_boot_ms, else the gcs's s)."""
    _left: set[int] = field(default_factory=set)
    """The vehicles that left their hold by themselves (said once)."""
    _battery_pct: dict[int, int] = field(default_factory=dict)
    """sysid -> its last BATTERY_STATUS ``battery_remaining``."""

    def __post_init__(self) -> None:
        if self.fp.record.safety is None:
            raise ValueError("a held return needs a plan with separation measures")
        self.holds = {
            s: VehicleAbort(
                sysid=s,
                hold=True,
                heartbeat_timeout_s=self.heartbeat_timeout_s,
                retries=self.retries,
            )
            for s in self.sysids
        }
        self._clock = {s: BootClock() for s in self.sysids}

    @property
    def mode(self) -> str:
        return _mode_name(self.land)

    @property
    def done(self) -> bool:
        return len(self.finals) == len(self.sysids) and all(
            a.done for a in self.finals.values()
        )

    @property
    def holding(self) -> list[int]:
        """The vehicles held and not yet sent home."""
        return [s for s in self.sysids if s not in self.finals and s in self._held_s]

    def result(self) -> AbortResult:
        return AbortResult(aborts=dict(self.finals), land=self.land)

    @property
    def intro(self) -> str:
        return (
            f"holding {len(self.sysids)} vehicle(s) where they are, then sending "
            f"each to {self.mode} at its time, kept apart: sysid "
            + ", ".join(map(str, self.sysids))
        )

    def event_lists(self) -> list[list[str]]:
        """Its own events, then each hold's and each final abort's."""
        return [
            self.events,
            *(a.events for a in self.holds.values()),
            *(a.events for a in self.finals.values()),
        ]

    def start(self, now_s: float) -> list[tuple[int, Message]]:
        for hold in self.holds.values():
            hold.start(now_s)
        return []

    def handle(
        self, sysid: int, msg: Message, now_s: float
    ) -> list[tuple[int, Message]]:
        if sysid not in self.holds or int(msg.get_srcSystem()) != sysid:
            return []
        if isinstance(msg, mavlink2.MAVLink_heartbeat_message):
            self._beat[sysid] = msg
            self._check_still_held(sysid, msg)
        elif isinstance(msg, mavlink2.MAVLink_global_position_int_message):
            report = mavlink.global_position(msg)
            self._clock[sysid].observe(report.time_boot_ms, now_s)
            if report.estimated:
                self._fix[sysid] = _Fix(report, now_s)
        elif isinstance(msg, mavlink2.MAVLink_battery_status_message):
            if 0 <= int(msg.battery_remaining) <= 100:
                self._battery_pct[sysid] = int(msg.battery_remaining)
        elif isinstance(msg, mavlink2.MAVLink_home_position_message):
            home = self.fp.home
            e, n, _ = self.fp.plan.frame.to_enu(
                [msg.latitude / 1e7, msg.longitude / 1e7, home.alt_m]
            )
            up = msg.altitude / 1000.0 - home.alt_m
            if all(math.isfinite(v) for v in (e, n, up)):
                self._home[sysid] = (float(e), float(n), up)
        final = self.finals.get(sysid)
        if final is not None:
            return [(sysid, m) for m in final.handle(msg, now_s)]
        hold = self.holds[sysid]
        out = [(sysid, m) for m in hold.handle(msg, now_s)]
        return out + self._after_hold(sysid, now_s)

    def poll(self, now_s: float) -> list[tuple[int, Message]]:
        out: list[tuple[int, Message]] = []
        for s, hold in self.holds.items():
            if s not in self.finals and not hold.done:
                out += [(s, m) for m in hold.poll(now_s)]
                out += self._after_hold(s, now_s)
        if self.returns is None and self._settled(now_s):
            out += self._schedule(now_s)
        for s, due in list(self._due.items()):
            if self._reached(s, due, now_s):
                del self._due[s]
                out += self._send_home(s, now_s)
        for s, final in self.finals.items():
            out += [(s, m) for m in final.poll(now_s)]
        return out

    def _check_still_held(
        self, sysid: int, msg: mavlink2.MAVLink_heartbeat_message
    ) -> None:
        """A vehicle waiting for its time that leaves its hold by itself (a
        battery failsafe's RTL, a pilot's switch) is said once: the schedule
        of the others assumed it holds. It is not commanded again: a pilot's
        mode is the pilot's."""
        hold = self.holds[sysid]
        if (
            sysid in self.finals
            or sysid in self._left
            or not hold.confirmed
            or int(msg.type) == mavlink2.MAV_TYPE_GCS
            or int(msg.autopilot) == mavlink2.MAV_AUTOPILOT_INVALID
            or hold.in_mode(int(msg.custom_mode))
        ):
            return
        self._left.add(sysid)
        self.events.append(
            f"warning: sysid {sysid} left its hold before its time (custom mode "
            f"{int(msg.custom_mode)}): the others' returns were timed with it "
            "holding"
        )

    def _after_hold(self, sysid: int, now_s: float) -> list[tuple[int, Message]]:
        hold = self.holds[sysid]
        if hold.confirmed and sysid not in self._held_s:
            self._held_s[sysid] = now_s
        if hold.state is not AbortState.FAILED or sysid in self.finals:
            return []
        if hold.tries == 0:  # never heard: its abort failed as the hold did
            self.finals[sysid] = VehicleAbort(
                sysid=sysid, land=self.land, state=AbortState.FAILED, cause=hold.cause
            )
            return []
        return self._send_home(
            sysid, now_s, why=f"not held ({hold.cause}): sent now, outside the schedule"
        )

    def _settled(self, now_s: float) -> bool:
        """Every hold ended, and each held vehicle has stopped (or waited
        :attr:`settle_s` for it)."""
        if not all(h.done or s in self.finals for s, h in self.holds.items()):
            return False
        for s, since in self._held_s.items():
            fix = self._fix.get(s)
            still = (
                fix is not None
                and fix.received_s > since
                and fix.at.speed_m_s < STILL_M_S
            )
            if not still and now_s - since < self.settle_s:
                return False
        return True

    def _schedule(self, now_s: float) -> list[tuple[int, Message]]:
        safety = self.fp.record.safety
        assert safety is not None
        frame, home = self.fp.plan.frame, self.fp.home
        starts: dict[int, tuple[float, float, float]] = {}
        launch = {s: self._home.get(s, p) for s, p in safety.launch_enu.items()}
        out: list[tuple[int, Message]] = []
        for s in self.holding:
            fix = self._fix.get(s)
            if fix is None:
                out += self._send_home(
                    s,
                    now_s,
                    why="no position estimate reported: sent now, outside the schedule",
                )
                continue
            at = fix.at
            e, n, _ = frame.to_enu([at.lat_deg, at.lon_deg, home.alt_m])
            start = (float(e), float(n), launch[s][2] + at.relative_alt_m)
            if not all(math.isfinite(v) for v in start):
                out += self._send_home(
                    s,
                    now_s,
                    why=f"position {at.lat_deg:.7f}, {at.lon_deg:.7f} is not on "
                    "the map: sent now, outside the schedule",
                )
                continue
            starts[s] = start
        self.returns = schedule_returns(
            starts, launch, safety.timing, safety.params, land=self.land
        )
        for s, delay_s in self.returns.delays_s.items():
            boot = self._clock[s].boot_ms_now(now_s)
            due_ms = None if boot is None else boot + 1000.0 * delay_s
            self._due[s] = (due_ms, now_s + delay_s)
        self.events.append(_schedule_text(self.returns, self.mode))
        self.events += self._short_of_energy()
        sep = safety.params.min_separation_m
        delays = self.returns.delays_s
        for c in self.returns.conflicts:
            pair = f"warning: sysid {c.sysid_a} and {c.sysid_b}"
            if c.time_s <= min(delays[c.sysid_a], delays[c.sysid_b]):
                self.events.append(
                    f"{pair} hold only {c.distance_m:.1f} m apart ({sep:g} m "
                    "minimum): they were that close when stopped"
                )
                continue
            self.events.append(
                f"{pair} come within {c.distance_m:.1f} m ({sep:g} m minimum) "
                f"{c.time_s:+.0f} s into the return: no order of returns keeps "
                "them apart"
            )
        return out

    def _short_of_energy(self) -> list[str]:
        """A warning for each vehicle whose abort (its hold, its way home)
        needs more than its battery holds by its last BATTERY_STATUS: as a
        share of the plan's battery, so "about"."""
        assert self.returns is not None
        plan = self.fp.plan
        if plan.params.hover_s <= 0:
            return []  # no hover power to charge the holds with
        energy = plan.params.energy
        hover_w = default_hover_power_w(plan)
        out = []
        for s, tr in self.returns.trajectories.items():
            pct = self._battery_pct.get(s)
            if pct is None:
                continue
            delay_s = self.returns.delays_s[s]
            need_j = abort_energy_j(
                tr,
                delay_s,
                move_j_per_m=energy.move_j_per_m,
                hover_w=hover_w,
                vertical_j_per_m=energy.vertical_j_per_m,
            )
            left_j = self.fp.budget_j * pct / 100.0
            if need_j > left_j:
                out.append(
                    f"warning: sysid {s}: holding {delay_s:.0f} s and its way home "
                    f"need about {need_j / 1000:.1f} kJ, and {pct} % of the "
                    f"{self.fp.budget_j / 1000:.0f} kJ battery is "
                    f"{left_j / 1000:.1f} kJ: its battery failsafe may come first"
                )
        return out

    def _reached(
        self, sysid: int, due: tuple[float | None, float], now_s: float
    ) -> bool:
        due_ms, due_s = due
        if due_ms is not None:
            boot = self._clock[sysid].boot_ms_now(now_s)
            if boot is not None:
                return boot >= due_ms - 1e-6
        return now_s >= due_s

    def _send_home(
        self, sysid: int, now_s: float, *, why: str | None = None
    ) -> list[tuple[int, Message]]:
        if why is not None:
            self.events.append(f"sysid {sysid}: {why}")
        a = VehicleAbort(
            sysid=sysid,
            land=self.land,
            heartbeat_timeout_s=self.heartbeat_timeout_s,
            retries=self.retries,
        )
        self.finals[sysid] = a
        a.start(now_s)
        beat = self._beat.get(sysid)
        return [] if beat is None else [(sysid, m) for m in a.handle(beat, now_s)]


def _schedule_text(returns: Returns, mode: str) -> str:
    """``schedule of the RTLs, kept apart: sysid 3 now, sysid 1 in 21 s; all
    down about 162 s after the hold``."""
    parts = [
        f"sysid {s} " + ("now" if d <= 0 else f"in {d:.0f} s")
        for s, d in sorted(returns.delays_s.items(), key=lambda x: (x[1], x[0]))
    ]
    if not parts:
        return f"schedule: no vehicle to send to {mode}"
    kept = "kept apart" if not returns.conflicts else "kept apart where it can be"
    return (
        f"schedule of the {mode}s, {kept}: "
        + ", ".join(parts)
        + f"; all down about {returns.end_s:.0f} s after the hold"
    )


@dataclass(slots=True, kw_only=True)
class _AtOnce:
    """Every vehicle commanded at once, each as soon as it is heard: one
    :class:`VehicleAbort` each, with :class:`HeldReturn`'s interface."""

    sysids: tuple[int, ...]
    land: bool = False
    heartbeat_timeout_s: float = 10.0
    retries: int = RETRIES
    finals: dict[int, VehicleAbort] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.finals = {
            s: VehicleAbort(
                sysid=s,
                land=self.land,
                heartbeat_timeout_s=self.heartbeat_timeout_s,
                retries=self.retries,
            )
            for s in self.sysids
        }

    @property
    def intro(self) -> str:
        return (
            f"commanding {len(self.sysids)} vehicle(s) to {_mode_name(self.land)}: "
            "sysid " + ", ".join(map(str, self.sysids))
        )

    @property
    def done(self) -> bool:
        return all(a.done for a in self.finals.values())

    @property
    def holding(self) -> list[int]:
        return []

    def result(self) -> AbortResult:
        return AbortResult(aborts=dict(self.finals), land=self.land)

    def event_lists(self) -> list[list[str]]:
        return [a.events for a in self.finals.values()]

    def start(self, now_s: float) -> list[tuple[int, Message]]:
        for a in self.finals.values():
            a.start(now_s)
        return []

    def handle(
        self, sysid: int, msg: Message, now_s: float
    ) -> list[tuple[int, Message]]:
        one = self.finals.get(sysid)
        return [] if one is None else [(sysid, m) for m in one.handle(msg, now_s)]

    def poll(self, now_s: float) -> list[tuple[int, Message]]:
        return [(s, m) for s, a in self.finals.items() for m in a.poll(now_s)]


def abort_fleet(
    fleet: Fleet,
    sysids: Collection[int],
    *,
    land: bool = False,
    plan: FlightPlan | None = None,
    heartbeat_timeout_s: float = 10.0,
    retries: int = RETRIES,
    on_message: Callable[[Received], None] | None = None,
    say: Say = quiet,
) -> AbortResult:
    """Command every vehicle in ``sysids`` to RTL (LAND with ``land``) over
    ``fleet`` and wait until each has confirmed or failed; what happens goes
    to ``say`` as it happens. With ``plan`` (one with separation measures)
    and more than one vehicle, the vehicles are held first and sent one by
    one (:class:`HeldReturn`); otherwise all at once, each commanded as soon
    as it is heard. A vehicle ``fleet`` has heard already is commanded at
    once.

    Raises
    ------
    KeyboardInterrupt
        Ctrl-C, after saying which vehicles are left holding.
    """
    chosen = tuple(sorted(set(sysids)))
    machine: HeldReturn | _AtOnce
    if plan is not None and plan.record.safety is not None and len(chosen) > 1:
        machine = HeldReturn(
            fp=plan,
            sysids=chosen,
            land=land,
            heartbeat_timeout_s=heartbeat_timeout_s,
            retries=retries,
        )
    else:
        machine = _AtOnce(
            sysids=chosen,
            land=land,
            heartbeat_timeout_s=heartbeat_timeout_s,
            retries=retries,
        )
    said: dict[int, int] = {}  # id of an event list -> how many were said

    def tell() -> None:
        for events in machine.event_lists():
            for event in events[said.get(id(events), 0) :]:
                say(f"rtl: {event}")
            said[id(events)] = len(events)

    def send(out: list[tuple[int, Message]]) -> None:
        for sysid, msg in out:
            fleet.send(msg, sysid)

    now = fleet.clock()
    send(machine.start(now))
    for s in chosen:
        beat = fleet.heartbeat_of(s)
        if beat is not None:
            send(machine.handle(s, beat, now))
    say(f"rtl: {machine.intro}")
    try:
        while not machine.done:
            for rec in fleet.poll(0.02):
                if on_message is not None:
                    on_message(rec)
                if rec.routable:
                    send(machine.handle(rec.sysid, rec.msg, rec.time_s))
            send(machine.poll(fleet.clock()))
            tell()
    except KeyboardInterrupt:
        tell()
        left = machine.holding
        if left:
            say(
                "rtl: interrupted: sysid "
                + ", ".join(map(str, left))
                + " still hold where they are: 'gcs rtl' again times their "
                "returns from where they are now, 'gcs rtl --now' sends them at "
                "once"
            )
        raise
    for s, a in machine.finals.items():
        if a.cause is not None and a.state is AbortState.FAILED and a.tries == 0:
            hint = fleet.signing_hint(s)
            if hint is not None:
                a.cause += f" ({hint})"
    tell()
    return machine.result()


def return_home(
    fp: FlightPlan,
    link: LinkOptions,
    *,
    sysids: Collection[int] | None = None,
    land: bool = False,
    now: bool = False,
    say: Say = quiet,
) -> AbortResult:
    """``gcs rtl``: open the links to the plan's vehicles (``link``: the
    endpoints, signing key, and how long to wait for a vehicle's heartbeat)
    and :func:`abort_fleet` the plan's vehicles, or ``sysids``: held and
    sent home one by one, or with ``now`` all at once. The fleet asks each
    vehicle for its position reports (:mod:`gcs.streams`), as ``gcs fly``
    does.

    Raises
    ------
    LinkError
        A link could not be opened.
    """
    chosen = fp.sysids if sysids is None else tuple(sysids)
    endpoints = parse_endpoints(link.vehicles or default_endpoints(fp))
    links = open_links(endpoints, signing_key=link.signing_key)
    streams = StreamService(only=frozenset(chosen))
    with Fleet(links, streams=streams) as fleet:
        return abort_fleet(
            fleet,
            chosen,
            land=land,
            plan=None if now else fp,
            heartbeat_timeout_s=link.connect_timeout_s,
            say=say,
        )


def report_abort(result: AbortResult, *, say: Say = quiet) -> int:
    """Say how many vehicles confirmed; 0, or raise naming each that did not.

    Raises
    ------
    AbortFailedError
        A vehicle did not confirm the mode (exit 1).
    """
    mode = _mode_name(result.land)
    failures = result.failures
    n = len(result.aborts)
    say(f"rtl: {n - len(failures)} of {n} vehicle(s) confirmed {mode}")
    if failures:
        raise AbortFailedError(
            f"{mode} not confirmed by {len(failures)} vehicle(s): "
            + "; ".join(f"sysid {s}: {c}" for s, c in failures.items()),
            failures=failures,
        )
    return 0
