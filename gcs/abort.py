"""Abort: every vehicle (or the ones named) home now, or down where it is.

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

:func:`abort_fleet` drives one per vehicle over an open :class:`gcs.link.Fleet`
(sockets, or memory links on a virtual clock); :func:`return_home` is
``gcs rtl``: it opens the links of a :class:`gcs.session.LinkOptions` the way
:func:`gcs.session.connect` does, but does not wait for every planned vehicle
before it starts: each vehicle is commanded as soon as it is heard, and one
that never answers is named with the others still brought home.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from gcs import mavlink
from gcs.errors import MissionFailedError
from gcs.flight import FlightPlan
from gcs.link import Fleet, Received, open_links, parse_endpoints
from gcs.mavlink import Message
from gcs.session import LinkOptions, Say, default_endpoints, quiet

__all__ = [
    "AbortFailedError",
    "AbortResult",
    "AbortState",
    "InterruptAborted",
    "VehicleAbort",
    "abort_fleet",
    "report_abort",
    "return_home",
]

_ARDUPILOT_RTL = 6
_ARDUPILOT_LAND = 9
_PX4_AUTO = 4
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
    """One vehicle commanded to RTL (or LAND with ``land``) and confirmed by
    its HEARTBEAT (pure: see the module docstring)."""

    sysid: int
    land: bool = False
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
        """RTL or LAND: what this abort asks for."""
        return _mode_name(self.land)

    @property
    def done(self) -> bool:
        return self.state in (AbortState.CONFIRMED, AbortState.FAILED)

    @property
    def confirmed(self) -> bool:
        return self.state is AbortState.CONFIRMED

    @property
    def px4(self) -> bool:
        return self.autopilot == mavlink2.MAV_AUTOPILOT_PX4

    def in_mode(self, custom_mode: int) -> bool:
        """Whether a HEARTBEAT's ``custom_mode`` is the mode asked for."""
        if self.px4:
            main = (custom_mode >> 16) & 0xFF
            sub = (custom_mode >> 24) & 0xFF
            return main == _PX4_AUTO and sub == (_PX4_LAND if self.land else _PX4_RTL)
        return custom_mode == (_ARDUPILOT_LAND if self.land else _ARDUPILOT_RTL)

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
        if self.px4:
            sub = _PX4_LAND if self.land else _PX4_RTL
            msg = mavlink.do_set_mode(self.sysid, _PX4_AUTO, sub)
        else:
            msg = mavlink.do_set_mode(
                self.sysid, _ARDUPILOT_LAND if self.land else _ARDUPILOT_RTL
            )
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
        if not self._dedicated:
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


def abort_fleet(
    fleet: Fleet,
    sysids: Collection[int],
    *,
    land: bool = False,
    heartbeat_timeout_s: float = 10.0,
    retries: int = RETRIES,
    on_message: Callable[[Received], None] | None = None,
    say: Say = quiet,
) -> AbortResult:
    """Command every vehicle in ``sysids`` to RTL (LAND with ``land``) over
    ``fleet`` and wait until each has confirmed or failed; what happens goes
    to ``say`` as it happens. A vehicle ``fleet`` has heard already is
    commanded at once."""
    now = fleet.clock()
    aborts = {
        s: VehicleAbort(
            sysid=s, land=land, heartbeat_timeout_s=heartbeat_timeout_s, retries=retries
        )
        for s in sorted(set(sysids))
    }
    said: dict[int, int] = {}

    def tell() -> None:
        for s, a in aborts.items():
            for event in a.events[said.get(s, 0) :]:
                say(f"rtl: {event}")
            said[s] = len(a.events)

    for s, a in aborts.items():
        a.start(now)
        heartbeat = fleet.heartbeat_of(s)
        if heartbeat is not None:
            for out in a.handle(heartbeat, now):
                fleet.send(out, s)
    say(
        f"rtl: commanding {len(aborts)} vehicle(s) to {_mode_name(land)}: sysid "
        + ", ".join(map(str, aborts))
    )
    while not all(a.done for a in aborts.values()):
        for rec in fleet.poll(0.02):
            if on_message is not None:
                on_message(rec)
            one = aborts.get(rec.sysid)
            if one is not None and rec.routable:
                for out in one.handle(rec.msg, rec.time_s):
                    fleet.send(out, rec.sysid)
        now = fleet.clock()
        for s, a in aborts.items():
            for out in a.poll(now):
                fleet.send(out, s)
        tell()
    for s, a in aborts.items():
        if a.cause is not None and a.state is AbortState.FAILED and a.tries == 0:
            hint = fleet.signing_hint(s)
            if hint is not None:
                a.cause += f" ({hint})"
    tell()
    return AbortResult(aborts=aborts, land=land)


def return_home(
    fp: FlightPlan,
    link: LinkOptions,
    *,
    sysids: Collection[int] | None = None,
    land: bool = False,
    say: Say = quiet,
) -> AbortResult:
    """``gcs rtl``: open the links to the plan's vehicles (``link``: the
    endpoints, signing key, and how long to wait for a vehicle's heartbeat)
    and :func:`abort_fleet` the plan's vehicles, or ``sysids``.

    Raises
    ------
    LinkError
        A link could not be opened.
    """
    endpoints = parse_endpoints(link.vehicles or default_endpoints(fp))
    links = open_links(endpoints, signing_key=link.signing_key)
    with Fleet(links) as fleet:
        return abort_fleet(
            fleet,
            fp.sysids if sysids is None else sysids,
            land=land,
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
