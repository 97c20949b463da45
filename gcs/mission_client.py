"""The ground side of the MAVLink mission protocol, as pure state machines.

Each transfer (:class:`Upload`, :class:`Download`, :class:`Clear`) is fed the
messages from its vehicle and the time (seconds, any monotonic clock: tests
inject it) and returns the messages to send. Nothing here touches a socket or
reads a clock; :func:`run_transfers` is the thin driver over a
:class:`gcs.link.Fleet` that runs one transfer per vehicle concurrently.

Protocol (formats.md §3, MAVLink spec "Mission Protocol"):

- upload: MISSION_COUNT, then serve MISSION_REQUEST_INT *and* the legacy
  MISSION_REQUEST by seq, in whatever order they come (repeats, backwards),
  until the MISSION_ACK. MISSION_COUNT is re-sent after :attr:`Timeouts.ack_s`
  without a request; after an item, the last item is re-sent after ``ack_s``
  without a further request; :attr:`Timeouts.retries` timeouts in a row fail
  with :class:`~gcs.errors.LinkTimeoutError`. MAV_MISSION_INVALID_SEQUENCE is
  not fatal (the vehicle re-requests); any other NACK raises
  :class:`~gcs.errors.MissionRejectedError` with the result and seq. If the
  final ACK never arrives after the last item, the transfer ends "unconfirmed"
  and the read-back comparison decides.
- download: MISSION_REQUEST_LIST (re-sent after ``ack_s``), MISSION_COUNT, then
  MISSION_REQUEST_INT per seq re-sent every :attr:`Timeouts.item_s`, then
  MISSION_ACK(ACCEPTED).
- clear: MISSION_CLEAR_ALL until the MISSION_ACK.
- parameters (:class:`ParamWrite`, the fence's ceiling and switches): one at a
  time, PARAM_SET (or PARAM_REQUEST_READ to only read) re-sent after ``ack_s``
  until the vehicle's PARAM_VALUE of that name, which is the read-back: a
  value other than the one set fails with
  :class:`~gcs.errors.MissionMismatchError`.

:func:`compare_missions` compares by meaning: ArduPilot keeps home in slot 0,
returns frame 0 for items without a position, and keeps only the params a
command uses (its docstring lists every rule and the behaviour behind it).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mavlink2

from gcs import mavlink
from gcs.errors import (
    GcsError,
    LinkTimeoutError,
    MissionMismatchError,
    MissionRejectedError,
)
from gcs.link import Fleet, Received
from gcs.mavlink import (
    AUTOPILOT_COMPID,
    BROADCAST_SYSID,
    GCS_SYSID,
    Message,
    StatusTexts,
)
from planner.types import MissionItem

if TYPE_CHECKING:
    from gcs.fence import ParamValue

__all__ = [
    "Clear",
    "Download",
    "ParamWrite",
    "Timeouts",
    "Transfer",
    "Upload",
    "compare_missions",
    "item_from_msg",
    "item_to_msg",
    "result_name",
    "run_transfers",
]

_ACCEPTED: int = mavlink2.MAV_MISSION_ACCEPTED
_INVALID_SEQUENCE: int = mavlink2.MAV_MISSION_INVALID_SEQUENCE
_NO_SPACE: int = mavlink2.MAV_MISSION_NO_SPACE
_FOR_US = (BROADCAST_SYSID, GCS_SYSID)
_REQUESTS = (
    mavlink2.MAVLink_mission_request_int_message,
    mavlink2.MAVLink_mission_request_message,
)


def result_name(result: int) -> str:
    """``MAV_MISSION_DENIED`` for 14, and so on."""
    return mavlink.enum_name("MAV_MISSION_RESULT", result)


@dataclass(frozen=True, slots=True, kw_only=True)
class Timeouts:
    """Protocol timeouts (s) and retries; defaults are the MAVLink spec's."""

    ack_s: float = 1.5
    item_s: float = 0.25
    retries: int = 5
    ready_s: float = 30.0
    """How long an upload answered NO_SPACE by a vehicle that is still booting
    (ArduPilot: "Only 0 items are supported") is retried."""
    ready_retry_s: float = 1.0


def item_to_msg(
    sysid: int, item: MissionItem, *, compid: int = AUTOPILOT_COMPID
) -> mavlink2.MAVLink_mission_item_int_message:
    """A MISSION_ITEM_INT for ``item`` addressed to ``sysid``
    (:func:`gcs.mavlink.mission_item_int`)."""
    return mavlink.mission_item_int(sysid, item, target_component=compid)


def item_from_msg(msg: mavlink2.MAVLink_mission_item_int_message) -> MissionItem:
    """A :class:`MissionItem` from a received MISSION_ITEM_INT."""
    return MissionItem(
        seq=int(msg.seq),
        frame=int(msg.frame),
        command=int(msg.command),
        current=int(msg.current),
        autocontinue=int(msg.autocontinue),
        param1=float(msg.param1),
        param2=float(msg.param2),
        param3=float(msg.param3),
        param4=float(msg.param4),
        x_e7=int(msg.x),
        y_e7=int(msg.y),
        z_m=float(msg.z),
        mission_type=int(getattr(msg, "mission_type", 0)),
    )


def _same_float(a: float, b: float, tol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tol * max(1.0, abs(a), abs(b))


# Commands whose x/y/z are a position (MAV_CMD docs); the rest carry none,
# and ArduPilot reads them back with frame 0 and zeros whatever was uploaded.
_POSITIONAL = frozenset({16, 17, 18, 19, 21, 22, 31, 82, 84, 85})
# MISSION_ITEM_INT frames and the float-item frames they stand for.
_FRAME_ALIAS = {5: 0, 6: 3, 11: 10}
# The params each command's meaning rests on (index 1..4). Others are unused
# or, on ArduPilot, not stored at all (AP_Mission keeps one 16-bit p1).
_MEANINGFUL_PARAMS: dict[int, tuple[int, ...]] = {
    16: (1,),  # NAV_WAYPOINT: hold time
    17: (3,),  # NAV_LOITER_UNLIM: radius
    18: (1, 3),  # NAV_LOITER_TURNS: turns, radius
    19: (1, 3),  # NAV_LOITER_TIME: time, radius
    20: (),  # NAV_RETURN_TO_LAUNCH
    21: (),  # NAV_LAND
    22: (),  # NAV_TAKEOFF (copter ignores the pitch)
}
_Z_TOL_M = 0.02  # ArduPilot stores altitudes in whole centimetres


def _whole_seconds(firmware: str, command: int, index: int) -> bool:
    """ArduCopter keeps a waypoint's hold time as whole seconds (AP_Mission p1)."""
    return firmware == "ardupilot" and command == 16 and index == 1


def compare_missions(
    expected: Sequence[MissionItem],
    actual: Sequence[MissionItem],
    *,
    firmware: str = "ardupilot",
    tol: float = 1e-4,
) -> list[str]:
    """Differences in meaning between the planned and the read-back mission.

    The rules, each from how autopilots store missions:

    - ArduPilot's seq 0 is its home, whatever was uploaded there: skipped.
    - ``current`` says which item is active: ignored.
    - A frame and its ``_INT`` twin (5/0, 6/3, 11/10) mean the same.
    - Commands without a position (RTL, DO_*...): frame and x/y/z ignored
      (ArduPilot returns frame 0 and zeros for them).
    - Positions: lat/lon within 1e-7 degree (one int unit), z within 2 cm.
    - Params: only those the command means something by (hold time, loiter
      radius...), compared within ``tol`` relative; ArduCopter stores a
      waypoint's hold time in whole seconds, so it is compared truncated.
      For commands not in the table every param counts.
    """
    if len(expected) != len(actual):
        return [f"{len(actual)} items on board, {len(expected)} planned"]
    diffs: list[str] = []
    for e, a in zip(expected, actual, strict=True):
        if firmware == "ardupilot" and e.seq == 0:
            continue
        bad = [
            name
            for name in ("seq", "command", "autocontinue", "mission_type")
            if getattr(e, name) != getattr(a, name)
        ]
        if e.command == a.command and e.command in _POSITIONAL:
            if _FRAME_ALIAS.get(e.frame, e.frame) != _FRAME_ALIAS.get(a.frame, a.frame):
                bad.append("frame")
            bad += [
                n for n in ("x_e7", "y_e7") if abs(getattr(e, n) - getattr(a, n)) > 1
            ]
            if not (abs(e.z_m - a.z_m) <= _Z_TOL_M or _same_float(e.z_m, a.z_m, tol)):
                bad.append("z_m")
        elif (
            e.command == a.command
            and e.command not in _MEANINGFUL_PARAMS
            and e.frame != a.frame
        ):
            bad.append("frame")
        for index in _MEANINGFUL_PARAMS.get(e.command, (1, 2, 3, 4)):
            name = f"param{index}"
            want, got = getattr(e, name), getattr(a, name)
            if _whole_seconds(firmware, e.command, index) and math.isfinite(want):
                want = float(math.trunc(want))
            if not _same_float(want, got, tol):
                bad.append(name)
        for name in bad:
            diffs.append(
                f"seq {e.seq}: {name} is {getattr(a, name)!r}, planned "
                f"{getattr(e, name)!r}"
            )
    return diffs


@dataclass(slots=True)
class Transfer:
    """Common state of one transfer with one vehicle."""

    sysid: int
    mission_type: int = 0
    timeouts: Timeouts = field(default_factory=Timeouts)
    compid: int = AUTOPILOT_COMPID
    """The component the transfer talks to (the autopilot)."""
    done: bool = False
    error: GcsError | None = None
    retries_used: int = 0
    vehicle_text: str | None = None
    """The vehicle's last STATUSTEXT during this transfer (for messages)."""
    _texts: StatusTexts = field(default_factory=StatusTexts)
    _deadline_s: float = math.inf
    _misses: int = 0

    # The driver's interface ----------------------------------------------
    def start(self, now_s: float) -> list[Message]:
        raise NotImplementedError

    def handle(self, msg: Message, now_s: float) -> list[Message]:
        raise NotImplementedError

    def poll(self, now_s: float) -> list[Message]:
        """Re-send on timeout; fail after the allowed retries."""
        if self.done or now_s < self._deadline_s:
            return []
        self._misses += 1
        self.retries_used += 1
        if self._misses > self.timeouts.retries:
            return self._on_give_up(now_s)
        return self._resend(now_s)

    @property
    def progress(self) -> tuple[int, int]:
        """(items done, items total); total 0 while unknown."""
        return (0, 0)

    # helpers -------------------------------------------------------------
    def _mine(self, msg: Message) -> bool:
        return (
            int(msg.get_srcSystem()) == self.sysid
            and int(getattr(msg, "mission_type", 0)) == self.mission_type
            and int(getattr(msg, "target_system", BROADCAST_SYSID)) in _FOR_US
        )

    def _note_text(self, msg: Message) -> None:
        if (
            isinstance(msg, mavlink2.MAVLink_statustext_message)
            and int(msg.get_srcSystem()) == self.sysid
        ):
            for text in self._texts.feed(msg):
                self.vehicle_text = text

    def _said(self) -> str:
        return f' (the vehicle says "{self.vehicle_text}")' if self.vehicle_text else ""

    def _arm(self, now_s: float, timeout_s: float) -> None:
        self._deadline_s = now_s + timeout_s

    def _progressed(self) -> None:
        self._misses = 0

    def _fail(self, err: GcsError) -> list[Message]:
        self.done = True
        self.error = err
        self._deadline_s = math.inf
        return []

    def _finish(self) -> None:
        self.done = True
        self._deadline_s = math.inf

    def _resend(self, now_s: float) -> list[Message]:
        raise NotImplementedError

    def _on_give_up(self, now_s: float) -> list[Message]:
        return self._fail(
            LinkTimeoutError(
                f"sysid {self.sysid}: no answer to the mission protocol after "
                f"{self.timeouts.retries} retries; is the vehicle connected?"
            )
        )

    def _ack(self, result: int = _ACCEPTED) -> Message:
        return mavlink.mission_ack(
            self.sysid,
            result,
            mission_type=self.mission_type,
            target_component=self.compid,
        )


@dataclass(slots=True)
class Upload(Transfer):
    """Upload ``items`` (seq 0..n-1) to vehicle ``sysid``."""

    items: tuple[MissionItem, ...] = ()
    confirmed: bool = False
    served: set[int] = field(default_factory=set)
    not_ready_s: float = 0.0
    """How long the vehicle's mission store was not ready (NO_SPACE at boot)."""
    _last_sent: int | None = None
    _started_s: float | None = None
    _waiting_since_s: float | None = None

    @property
    def progress(self) -> tuple[int, int]:
        return (len(self.served), len(self.items))

    def _count(self) -> Message:
        return mavlink.mission_count(
            self.sysid,
            len(self.items),
            mission_type=self.mission_type,
            target_component=self.compid,
        )

    def _item(self, seq: int) -> Message:
        return mavlink.mission_item_int(
            self.sysid, self.items[seq], target_component=self.compid
        )

    @property
    def waiting(self) -> bool:
        """The vehicle answered NO_SPACE while booting; the upload retries."""
        return self._waiting_since_s is not None

    def start(self, now_s: float) -> list[Message]:
        self._started_s = now_s
        self._arm(now_s, self.timeouts.ack_s)
        return [self._count()]

    def _resend(self, now_s: float) -> list[Message]:
        self._arm(now_s, self.timeouts.ack_s)
        if self._waiting_since_s is not None:
            return [self._count()]
        if self._last_sent is None:
            return [self._count()]
        return [self._item(self._last_sent)]

    def _no_space(self, now_s: float) -> list[Message]:
        """NO_SPACE: a store of 0 items is a vehicle still booting; retry then."""
        text = self.vehicle_text or ""
        booting = "Only 0 items" in text or not text.startswith("Only ")
        started = now_s if self._started_s is None else self._started_s
        if booting and now_s - started < self.timeouts.ready_s:
            if self._waiting_since_s is None:
                self._waiting_since_s = now_s
            self.not_ready_s = now_s - self._waiting_since_s
            self._last_sent = None
            self.served.clear()
            # An answer, though "not yet": only silence counts towards giving up.
            self._progressed()
            self._arm(now_s, self.timeouts.ready_retry_s)
            return []
        waited = ""
        if self._waiting_since_s is not None:
            self.not_ready_s = now_s - self._waiting_since_s
            waited = (
                f" after waiting {self.not_ready_s:.0f} s for the vehicle to be ready"
            )
        return self._fail(
            MissionRejectedError(
                f"sysid {self.sysid} has no room for the {len(self.items)} "
                f"mission items: MAV_MISSION_NO_SPACE{waited}{self._said()}",
                sysid=self.sysid,
                result=_NO_SPACE,
                seq=self._last_sent,
            )
        )

    def _on_give_up(self, now_s: float) -> list[Message]:
        if self._last_sent == len(self.items) - 1 and self.items:
            # Every item was served; only the final ACK is missing. The
            # read-back comparison decides whether the mission is on board.
            self._finish()
            return []
        return super(Upload, self)._on_give_up(now_s)

    def handle(self, msg: Message, now_s: float) -> list[Message]:
        self._note_text(msg)
        if self.done or not self._mine(msg):
            return []
        if isinstance(msg, _REQUESTS):
            seq = int(msg.seq)
            if not 0 <= seq < len(self.items):
                return []
            if self._waiting_since_s is not None:
                self.not_ready_s = now_s - self._waiting_since_s
                self._waiting_since_s = None
            self._progressed()
            self.served.add(seq)
            self._last_sent = seq
            self._arm(now_s, self.timeouts.ack_s)
            return [self._item(seq)]
        if isinstance(msg, mavlink2.MAVLink_mission_ack_message):
            result = int(msg.type)
            if result == _ACCEPTED:
                if self._last_sent is None and self.items:
                    return []  # a stale ACK from an earlier transfer
                self.confirmed = True
                self._finish()
                return []
            if result == _INVALID_SEQUENCE:
                return []  # recoverable: the vehicle asks for the right item again
            if result == _NO_SPACE:
                return self._no_space(now_s)
            return self._fail(
                MissionRejectedError(
                    f"sysid {self.sysid} rejected the mission upload at "
                    f"seq {self._last_sent}: {result_name(result)}{self._said()}",
                    sysid=self.sysid,
                    result=result,
                    seq=self._last_sent,
                )
            )
        return []


@dataclass(slots=True)
class Download(Transfer):
    """Read the mission back from vehicle ``sysid``; ``items`` when done."""

    count: int | None = None
    received: dict[int, MissionItem] = field(default_factory=dict)

    @property
    def items(self) -> tuple[MissionItem, ...]:
        return tuple(self.received[i] for i in sorted(self.received))

    @property
    def progress(self) -> tuple[int, int]:
        return (len(self.received), self.count or 0)

    def _list(self) -> Message:
        return mavlink.mission_request_list(
            self.sysid, mission_type=self.mission_type, target_component=self.compid
        )

    def _request(self, seq: int) -> Message:
        return mavlink.mission_request_int(
            self.sysid,
            seq,
            mission_type=self.mission_type,
            target_component=self.compid,
        )

    def start(self, now_s: float) -> list[Message]:
        self._arm(now_s, self.timeouts.ack_s)
        return [self._list()]

    def _next(self) -> int:
        return len(self.received)

    def _resend(self, now_s: float) -> list[Message]:
        if self.count is None:
            self._arm(now_s, self.timeouts.ack_s)
            return [self._list()]
        self._arm(now_s, self.timeouts.item_s)
        return [self._request(self._next())]

    def handle(self, msg: Message, now_s: float) -> list[Message]:
        self._note_text(msg)
        if self.done or not self._mine(msg):
            return []
        if isinstance(msg, mavlink2.MAVLink_mission_count_message):
            if self.count is not None:
                return []
            self.count = int(msg.count)
            self._progressed()
            if self.count == 0:
                self._finish()
                return [self._ack()]
            self._arm(now_s, self.timeouts.item_s)
            return [self._request(0)]
        if (
            isinstance(msg, mavlink2.MAVLink_mission_item_int_message)
            and self.count is not None
        ):
            seq = int(msg.seq)
            if seq != self._next() or seq >= self.count:
                return []
            self.received[seq] = item_from_msg(msg)
            self._progressed()
            if len(self.received) == self.count:
                self._finish()
                return [self._ack()]
            self._arm(now_s, self.timeouts.item_s)
            return [self._request(self._next())]
        if (
            isinstance(msg, mavlink2.MAVLink_mission_ack_message)
            and int(msg.type) != _ACCEPTED
        ):
            result = int(msg.type)
            return self._fail(
                MissionRejectedError(
                    f"sysid {self.sysid} refused the mission download: "
                    f"{result_name(result)}{self._said()}",
                    sysid=self.sysid,
                    result=result,
                    seq=None if self.count is None else self._next(),
                )
            )
        return []


@dataclass(slots=True)
class Clear(Transfer):
    """MISSION_CLEAR_ALL until the vehicle acknowledges."""

    def _clear(self) -> Message:
        return mavlink.mission_clear_all(
            self.sysid, mission_type=self.mission_type, target_component=self.compid
        )

    def start(self, now_s: float) -> list[Message]:
        self._arm(now_s, self.timeouts.ack_s)
        return [self._clear()]

    def _resend(self, now_s: float) -> list[Message]:
        self._arm(now_s, self.timeouts.ack_s)
        return [self._clear()]

    def handle(self, msg: Message, now_s: float) -> list[Message]:
        self._note_text(msg)
        if (
            self.done
            or not self._mine(msg)
            or not isinstance(msg, mavlink2.MAVLink_mission_ack_message)
        ):
            return []
        result = int(msg.type)
        if result == _ACCEPTED:
            self._finish()
            return []
        return self._fail(
            MissionRejectedError(
                f"sysid {self.sysid} refused to clear its mission: {result_name(result)}",
                sysid=self.sysid,
                result=result,
                seq=None,
            )
        )


_PARAM_INT32 = int(mavlink2.MAV_PARAM_TYPE_INT32)
_PARAM_REAL32 = int(mavlink2.MAV_PARAM_TYPE_REAL32)


def _param_wire(value: float, integer: bool, firmware: str) -> float:
    """The float a PARAM_SET carries: PX4 sends an integer's bytes, ArduPilot
    its value (cast on the vehicle)."""
    if integer and firmware == "px4":
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return value


def _param_decoded(msg: mavlink2.MAVLink_param_value_message, firmware: str) -> float:
    value = float(msg.param_value)
    if firmware == "px4" and int(msg.param_type) in (
        int(mavlink2.MAV_PARAM_TYPE_INT32),
        int(mavlink2.MAV_PARAM_TYPE_UINT32),
        int(mavlink2.MAV_PARAM_TYPE_INT8),
        int(mavlink2.MAV_PARAM_TYPE_UINT8),
        int(mavlink2.MAV_PARAM_TYPE_INT16),
        int(mavlink2.MAV_PARAM_TYPE_UINT16),
    ):
        return float(struct.unpack("<i", struct.pack("<f", value))[0])
    return value


@dataclass(slots=True)
class ParamWrite(Transfer):
    """Set ``params`` one at a time, each read back from the vehicle's
    PARAM_VALUE answer; with ``write`` False only read and compare them."""

    params: tuple[ParamValue, ...] = ()
    firmware: str = "ardupilot"
    write: bool = True
    read_back: dict[str, float] = field(default_factory=dict)

    @property
    def progress(self) -> tuple[int, int]:
        return (len(self.read_back), len(self.params))

    def _ask(self, now_s: float) -> list[Message]:
        if len(self.read_back) >= len(self.params):
            self._finish()
            return []
        p = self.params[len(self.read_back)]
        self._arm(now_s, self.timeouts.ack_s)
        if not self.write:
            return [mavlink.param_request_read(self.sysid, p.name)]
        ptype = _PARAM_INT32 if p.integer else _PARAM_REAL32
        wire = _param_wire(p.value, p.integer, self.firmware)
        return [mavlink.param_set(self.sysid, p.name, wire, ptype)]

    def start(self, now_s: float) -> list[Message]:
        return self._ask(now_s)

    def _resend(self, now_s: float) -> list[Message]:
        return self._ask(now_s)

    def _on_give_up(self, now_s: float) -> list[Message]:
        name = self.params[len(self.read_back)].name
        return self._fail(
            LinkTimeoutError(
                f"sysid {self.sysid}: no PARAM_VALUE for {name} after "
                f"{self.timeouts.retries} retries; does the vehicle have that "
                "parameter (a fence)?"
            )
        )

    def handle(self, msg: Message, now_s: float) -> list[Message]:
        self._note_text(msg)
        if (
            self.done
            or not isinstance(msg, mavlink2.MAVLink_param_value_message)
            or int(msg.get_srcSystem()) != self.sysid
        ):
            return []
        p = self.params[len(self.read_back)]
        if mavlink.text_of(msg.param_id) != p.name:
            return []
        got = _param_decoded(msg, self.firmware)
        self.read_back[p.name] = got
        self._progressed()
        if not math.isclose(got, p.value, rel_tol=1e-6, abs_tol=1e-6):
            verb = "kept" if self.write else "has"
            return self._fail(
                MissionMismatchError(
                    f"sysid {self.sysid} {verb} {p.name} = {got:g}, the plan "
                    f"sets {p.value:g}{self._said()}"
                )
            )
        return self._ask(now_s)


def run_transfers(
    fleet: Fleet,
    transfers: Mapping[int, Transfer],
    *,
    on_progress: Callable[[Mapping[int, Transfer]], None] | None = None,
    on_message: Callable[[Received], None] | None = None,
    max_s: float = 120.0,
) -> None:
    """Drive ``transfers`` (sysid -> transfer) over ``fleet`` until all are done.

    Thin driver: poll the fleet, feed each message to its vehicle's transfer,
    send what comes back, tick timeouts. ``max_s`` bounds the loop even if a
    transfer misbehaves.
    """
    now = fleet.clock()
    for sysid, t in transfers.items():
        for out in t.start(now):
            fleet.send(out, sysid)
    end = now + max_s
    last_report = -math.inf
    while not all(t.done for t in transfers.values()):
        for rec in fleet.poll(0.02):
            if on_message is not None:
                on_message(rec)
            tr = transfers.get(rec.sysid)
            if tr is not None:
                for out in tr.handle(rec.msg, rec.time_s):
                    fleet.send(out, rec.sysid)
        now = fleet.clock()
        for sysid, t in transfers.items():
            for out in t.poll(now):
                fleet.send(out, sysid)
        if on_progress is not None and now - last_report >= 0.5:
            last_report = now
            on_progress(transfers)
        if now >= end:
            for sysid, t in transfers.items():
                if not t.done:
                    t.error = LinkTimeoutError(
                        f"sysid {sysid}: mission transfer still running after {max_s:.0f} s"
                    )
                    t.done = True
    if on_progress is not None:
        on_progress(transfers)
