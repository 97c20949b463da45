"""The vehicle side of the MAVLink mission protocol, as a pure state machine.

:class:`MissionServer` is an immutable value that never reads a clock or
touches a socket: every call gets ``now_s`` (monotonic wall seconds, injected)
and returns ``(next_server, output)``. The driver calls
:meth:`MissionServer.handle` for each mission message that reached this vehicle
and :meth:`MissionServer.poll` regularly for timeouts.

Behaviour (MAVLink mission protocol, with ArduPilot's choices where the spec
leaves room; ``formats.md`` §3):

- Upload: MISSION_COUNT → MISSION_REQUEST_INT(seq) → MISSION_ITEM_INT(seq) … →
  MISSION_ACK. The vehicle re-requests a missing item after
  :data:`RE_REQUEST_S` and gives up after :data:`UPLOAD_CANCEL_S` without
  progress (MISSION_ACK OPERATION_CANCELLED). Items that arrive twice are
  ignored; an item from the future gets INVALID_SEQUENCE and the transfer goes
  on. A new COUNT from the same uploader restarts the upload. An unsupported frame or command, NO_SPACE, or a NACK from the uploader
  ends the transfer, and the previous mission stays as it was: a new mission
  replaces the old one only when its last item has arrived.
- While one partner uploads, every other partner's COUNT, items, downloads and
  clears get DENIED. The same partner may restart with a new COUNT, and its
  MISSION_REQUEST_LIST abandons its own upload.
- Download: answers MISSION_REQUEST_LIST with MISSION_COUNT and serves
  MISSION_REQUEST_INT *and* the legacy MISSION_REQUEST with MISSION_ITEM_INT, by
  seq, in any order; it keeps no state, so it never waits for a final ACK.
- The final ACCEPTED ack of an upload is sent :data:`FINAL_ACK_COPIES` times:
  an uploader cannot recover a lost final ack (MAVSDK never re-sends after its
  last item), so copies are what survives a lossy link. A late duplicate of the
  last item also gets the ack again.
- ``home_item`` set (ArduPilot): seq 0 is home. Whatever is uploaded at seq 0
  is replaced by home, and an empty mission downloads as home alone.
- Mission types 0 (mission), 1 (fence) and 2 (rally) are stored separately.
  Anything else is UNSUPPORTED. Fence items are checked and kept as
  ArduPilot's ``MissionItemProtocol_Fence`` does (:func:`fence_stored`): the
  FENCE_* commands only (else UNSUPPORTED), global frames only (else
  UNSUPPORTED_FRAME), a finite param1 (a polygon's vertex count 0..255, else
  INVALID_PARAM1); read back with frame 0, z 0, autocontinue 0 and only
  param1 (a vertex count as a whole number). The vehicle enforces the fence
  (:mod:`sitl.autopilot`); rally points are stored, not used.
- ``stored_form`` (:mod:`sitl.storage`) turns each mission item into what the
  autopilot keeps of it (and so reads back), or refuses it with a result code.
- Until ``ready_at_s`` (the boot window) the mission store has no room:
  ArduPilot answers a non-empty MISSION_COUNT with STATUSTEXT "Only 0 items
  are supported" and NO_SPACE (MissionItemProtocol::handle_mission_count).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from planner.errors import InvalidScenarioError
from planner.types import MissionItem

__all__ = [
    "DEFAULT_CAPACITY",
    "FINAL_ACK_COPIES",
    "RE_REQUEST_S",
    "SUPPORTED_FRAMES",
    "UPLOAD_CANCEL_S",
    "MissionServer",
    "Output",
]

RE_REQUEST_S = 0.25
"""Re-request a missing item after this long: the devguide's 250 ms item timeout,
and under MAVSDK's 0.5 s timeout, so its retry budget is not spent on waiting."""
UPLOAD_CANCEL_S = 8.0
"""Abandon an upload after this long without a new item (ArduPilot's value)."""
DEFAULT_CAPACITY = 700
FINAL_ACK_COPIES = 4
LATE_ITEM_WINDOW_S = 5.0

MISSION_TYPES = (0, 1, 2)
MISSION_TYPE_ALL = 255
SUPPORTED_FRAMES = frozenset({0, 2, 3, 5, 6, 10, 11})
FENCE_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
"""The global frames ArduPilot takes a fence item in."""
FENCE_RETURN_POINT = 5000
FENCE_POLYGON_INCLUSION = 5001
FENCE_POLYGON_EXCLUSION = 5002
FENCE_CIRCLE_INCLUSION = 5003
FENCE_CIRCLE_EXCLUSION = 5004
FENCE_COMMANDS = frozenset(
    {
        FENCE_RETURN_POINT,
        FENCE_POLYGON_INCLUSION,
        FENCE_POLYGON_EXCLUSION,
        FENCE_CIRCLE_INCLUSION,
        FENCE_CIRCLE_EXCLUSION,
    }
)
KNOWN_COMMANDS = frozenset(int(k) for k in mavlink2.enums["MAV_CMD"])

Partner = tuple[int, int]
"""(sysid, compid) of the GCS on the other end."""

ACCEPTED = mavlink2.MAV_MISSION_ACCEPTED
ERROR = mavlink2.MAV_MISSION_ERROR
UNSUPPORTED_FRAME = mavlink2.MAV_MISSION_UNSUPPORTED_FRAME
UNSUPPORTED = mavlink2.MAV_MISSION_UNSUPPORTED
NO_SPACE = mavlink2.MAV_MISSION_NO_SPACE
INVALID = mavlink2.MAV_MISSION_INVALID
INVALID_PARAM1 = mavlink2.MAV_MISSION_INVALID_PARAM1
INVALID_SEQUENCE = mavlink2.MAV_MISSION_INVALID_SEQUENCE
DENIED = mavlink2.MAV_MISSION_DENIED
OPERATION_CANCELLED = mavlink2.MAV_MISSION_OPERATION_CANCELLED


@dataclass(frozen=True, slots=True, kw_only=True)
class Output:
    """What one call produced: messages to send, and which mission type changed."""

    messages: tuple[Any, ...] = ()
    changed: int | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class _Upload:
    partner: Partner
    mission_type: int
    count: int
    items: tuple[MissionItem, ...]
    last_progress_s: float
    last_request_s: float

    @property
    def expected(self) -> int:
        return len(self.items)


@dataclass(frozen=True, slots=True, kw_only=True)
class _Completed:
    partner: Partner
    mission_type: int
    count: int
    at_s: float


_EMPTY: tuple[tuple[MissionItem, ...], ...] = ((), (), ())


@dataclass(frozen=True, slots=True, kw_only=True)
class MissionServer:
    """One vehicle's stored missions and its one transfer in progress.

    Immutable: :meth:`handle` and :meth:`poll` return the next server with the
    output, ``step(event, now) -> (state, messages)`` style.
    """

    capacity: int = DEFAULT_CAPACITY
    home_item: Callable[[], MissionItem] | None = None
    stored_form: Callable[[MissionItem], MissionItem | int] | None = None
    ready_at_s: float = 0.0
    no_space_text: bool = False
    current_seq: int = 0
    stored: tuple[tuple[MissionItem, ...], ...] = _EMPTY  # by mission type 0, 1, 2
    upload: _Upload | None = None
    completed: _Completed | None = None

    # -- queries -----------------------------------------------------------

    def mission(self, mission_type: int = 0) -> tuple[MissionItem, ...]:
        """The stored items of ``mission_type``, as a download would return them."""
        items = self.stored[mission_type]
        if mission_type == 0 and self.home_item is not None:
            return (self.home_item(), *items[1:])
        return items

    @property
    def busy(self) -> bool:
        return self.upload is not None

    def with_current(self, seq: int) -> MissionServer:
        """The same server, flagging ``seq`` as current in downloads."""
        return self if seq == self.current_seq else replace(self, current_seq=seq)

    # -- events ------------------------------------------------------------

    def handle(
        self, msg: Any, *, src: Partner, now_s: float
    ) -> tuple[MissionServer, Output]:
        """React to one mission-protocol message from ``src``."""
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            return self._on_count(msg, src, now_s)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(msg, src, now_s)
        if kind == "MISSION_REQUEST_LIST":
            return self._on_request_list(msg, src)
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(msg, src)
        if kind == "MISSION_CLEAR_ALL":
            return self._on_clear(msg, src)
        if kind == "MISSION_ACK":
            return self._on_ack(msg, src)
        return self, Output()

    def poll(self, *, now_s: float) -> tuple[MissionServer, Output]:
        """Timeouts: re-request the missing item, or give the upload up."""
        up = self.upload
        if up is None:
            return self, Output()
        if now_s - up.last_progress_s >= UPLOAD_CANCEL_S:
            ack = _ack(up.partner, OPERATION_CANCELLED, up.mission_type)
            return replace(self, upload=None), Output(messages=(ack,))
        if now_s - up.last_request_s >= RE_REQUEST_S:
            req = _request(up.partner, up.expected, up.mission_type)
            return (
                replace(self, upload=replace(up, last_request_s=now_s)),
                Output(messages=(req,)),
            )
        return self, Output()

    # -- upload ------------------------------------------------------------

    def _on_count(
        self, msg: Any, src: Partner, now_s: float
    ) -> tuple[MissionServer, Output]:
        mtype = _mission_type(msg)
        if mtype not in MISSION_TYPES:
            return self, _reply(_ack(src, UNSUPPORTED, mtype))
        up = self.upload
        if up is not None and up.partner != src:
            return self, _reply(_ack(src, DENIED, mtype))
        count = int(msg.count)
        # A COUNT from the current uploader restarts its upload from seq 0: an
        # uploader that gave up and starts again expects exactly that, and a
        # duplicated datagram is already dropped by the link layer.
        idle = replace(self, upload=None)
        room = 0 if mtype == 0 and now_s < self.ready_at_s else self.capacity
        if count > room:
            nack = _ack(src, NO_SPACE, mtype)
            if not self.no_space_text:
                return idle, _reply(nack)
            text = mavlink2.MAVLink_statustext_message(
                severity=mavlink2.MAV_SEVERITY_WARNING,
                text=f"Only {room} items are supported".encode(),
                id=0,
                chunk_seq=0,
            )
            return idle, Output(messages=(text, nack))
        if count == 0:
            return idle._store(mtype, ()), Output(
                messages=(_ack(src, ACCEPTED, mtype),), changed=mtype
            )
        upload = _Upload(
            partner=src,
            mission_type=mtype,
            count=count,
            items=(),
            last_progress_s=now_s,
            last_request_s=now_s,
        )
        return replace(self, upload=upload), _reply(_request(src, 0, mtype))

    def _on_item(
        self, msg: Any, src: Partner, now_s: float
    ) -> tuple[MissionServer, Output]:
        mtype = _mission_type(msg)
        seq = int(msg.seq)
        up = self.upload
        if up is None:
            done = self.completed
            if (
                done is not None
                and done.partner == src
                and done.mission_type == mtype
                and seq == done.count - 1
                and now_s - done.at_s <= LATE_ITEM_WINDOW_S
            ):
                return self, _reply(_ack(src, ACCEPTED, mtype))
            return self, Output()
        if up.partner != src:
            return self, _reply(_ack(src, DENIED, mtype))
        if mtype != up.mission_type:
            return self, _reply(_ack(src, ERROR, mtype))
        if seq < up.expected:
            return self, Output()  # a duplicate of an item we already have
        if seq > up.expected or seq >= up.count:
            return self, _reply(_ack(src, INVALID_SEQUENCE, mtype))
        idle = replace(self, upload=None)
        try:
            item = item_from_message(msg, mtype)
        except InvalidScenarioError:
            return idle, _reply(_ack(src, INVALID, mtype))
        if mtype == 1:
            kept_fence = fence_stored(item)
            if isinstance(kept_fence, int):
                return idle, _reply(_ack(src, kept_fence, mtype))
            item = kept_fence
        if mtype == 0 and not (seq == 0 and self.home_item is not None):
            if item.command not in KNOWN_COMMANDS:
                return idle, _reply(_ack(src, UNSUPPORTED, mtype))
            if self.stored_form is not None:
                kept = self.stored_form(item)
                if isinstance(kept, int):
                    return idle, _reply(_ack(src, kept, mtype))
                item = kept
            elif item.frame not in SUPPORTED_FRAMES:
                return idle, _reply(_ack(src, UNSUPPORTED_FRAME, mtype))
        items = (*up.items, item)
        if len(items) < up.count:
            nxt = replace(up, items=items, last_progress_s=now_s, last_request_s=now_s)
            return replace(self, upload=nxt), _reply(_request(src, len(items), mtype))
        done = _Completed(partner=src, mission_type=mtype, count=up.count, at_s=now_s)
        ack = _ack(src, ACCEPTED, mtype)
        return replace(idle._store(mtype, items), completed=done), Output(
            messages=(ack,) * FINAL_ACK_COPIES, changed=mtype
        )

    def _on_ack(self, msg: Any, src: Partner) -> tuple[MissionServer, Output]:
        up = self.upload
        if up is not None and up.partner == src and int(msg.type) != ACCEPTED:
            return replace(self, upload=None), Output()  # the uploader gave up
        return self, Output()

    # -- download, clear ---------------------------------------------------

    def _after_upload_check(self, src: Partner) -> MissionServer | None:
        """None if an upload by another partner blocks ``src``; else the server
        with any upload by ``src`` itself abandoned (it moved on)."""
        up = self.upload
        if up is None:
            return self
        if up.partner != src:
            return None
        return replace(self, upload=None)

    def _on_request_list(self, msg: Any, src: Partner) -> tuple[MissionServer, Output]:
        mtype = _mission_type(msg)
        if mtype not in MISSION_TYPES:
            return self, _reply(_ack(src, UNSUPPORTED, mtype))
        server = self._after_upload_check(src)
        if server is None:
            return self, _reply(_ack(src, DENIED, mtype))
        count = len(server.mission(mtype))
        return server, _reply(
            mavlink2.MAVLink_mission_count_message(
                target_system=src[0],
                target_component=src[1],
                count=count,
                mission_type=mtype,
            )
        )

    def _on_request(self, msg: Any, src: Partner) -> tuple[MissionServer, Output]:
        mtype = _mission_type(msg)
        if mtype not in MISSION_TYPES:
            return self, _reply(_ack(src, UNSUPPORTED, mtype))
        up = self.upload
        if up is not None and up.partner != src:
            return self, _reply(_ack(src, DENIED, mtype))
        items = self.mission(mtype)
        seq = int(msg.seq)
        if seq >= len(items):
            return self, _reply(_ack(src, INVALID_SEQUENCE, mtype))
        current = 1 if (mtype == 0 and seq == self.current_seq) else 0
        return self, _reply(
            item_message(items[seq], target=src, mission_type=mtype, current=current)
        )

    def _on_clear(self, msg: Any, src: Partner) -> tuple[MissionServer, Output]:
        mtype = _mission_type(msg)
        if mtype != MISSION_TYPE_ALL and mtype not in MISSION_TYPES:
            return self, _reply(_ack(src, UNSUPPORTED, mtype))
        server = self._after_upload_check(src)
        if server is None:
            return self, _reply(_ack(src, DENIED, mtype))
        for t in MISSION_TYPES if mtype == MISSION_TYPE_ALL else (mtype,):
            server = server._store(t, ())
        return server, Output(
            messages=(_ack(src, ACCEPTED, mtype),),
            changed=0 if mtype == MISSION_TYPE_ALL else mtype,
        )

    def _store(self, mtype: int, items: tuple[MissionItem, ...]) -> MissionServer:
        if mtype == 0 and self.home_item is not None and items:
            items = (self.home_item(), *items[1:])
        stored = tuple(items if t == mtype else self.stored[t] for t in MISSION_TYPES)
        return replace(self, stored=stored)


def fence_stored(item: MissionItem) -> MissionItem | int:
    """A fence item as ArduPilot keeps it (AC_PolyFenceItem: type, lat/lon,
    a vertex count or a radius), or the MAV_MISSION_RESULT refusing it."""
    if item.frame not in FENCE_FRAMES:
        return int(UNSUPPORTED_FRAME)
    if not math.isfinite(item.param1):
        return int(INVALID_PARAM1)
    if item.command not in FENCE_COMMANDS:
        return int(UNSUPPORTED)
    p1 = 0.0
    if item.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
        if not 0 <= item.param1 <= 255:
            return int(INVALID_PARAM1)
        p1 = float(int(item.param1))
    elif item.command != FENCE_RETURN_POINT:
        p1 = float(item.param1)  # a circle's radius
    return MissionItem(
        seq=item.seq,
        frame=0,
        command=item.command,
        current=0,
        autocontinue=0,
        param1=p1,
        x_e7=item.x_e7,
        y_e7=item.y_e7,
        z_m=0.0,
        mission_type=1,
    )


def _mission_type(msg: Any) -> int:
    return int(getattr(msg, "mission_type", 0))


def _reply(message: Any) -> Output:
    return Output(messages=(message,))


def _ack(dst: Partner, result: int, mission_type: int) -> Any:
    return mavlink2.MAVLink_mission_ack_message(
        target_system=dst[0],
        target_component=dst[1],
        type=result,
        mission_type=mission_type,
    )


def _request(dst: Partner, seq: int, mission_type: int) -> Any:
    return mavlink2.MAVLink_mission_request_int_message(
        target_system=dst[0],
        target_component=dst[1],
        seq=seq,
        mission_type=mission_type,
    )


def item_message(
    it: MissionItem,
    *,
    target: tuple[int, int],
    mission_type: int = 0,
    current: int | None = None,
) -> Any:
    """MISSION_ITEM_INT for ``it`` (field for field; ``current`` overrides)."""
    return mavlink2.MAVLink_mission_item_int_message(
        target_system=target[0],
        target_component=target[1],
        seq=it.seq,
        frame=it.frame,
        command=it.command,
        current=it.current if current is None else current,
        autocontinue=it.autocontinue,
        param1=it.param1,
        param2=it.param2,
        param3=it.param3,
        param4=it.param4,
        x=it.x_e7,
        y=it.y_e7,
        z=it.z_m,
        mission_type=mission_type,
    )


def item_from_message(msg: Any, mission_type: int) -> MissionItem:
    """A MISSION_ITEM_INT, or a legacy float MISSION_ITEM scaled to degE7."""
    frame = int(msg.frame)
    if msg.get_type() == "MISSION_ITEM" and frame != 2:
        if not (math.isfinite(msg.x) and math.isfinite(msg.y)):
            raise InvalidScenarioError("MISSION_ITEM x/y must be finite")
        x, y = round(msg.x * 1e7), round(msg.y * 1e7)
    else:
        x, y = int(msg.x), int(msg.y)
    return MissionItem(
        seq=int(msg.seq),
        frame=frame,
        command=int(msg.command),
        current=int(msg.current),
        autocontinue=int(msg.autocontinue),
        param1=float(msg.param1),
        param2=float(msg.param2),
        param3=float(msg.param3),
        param4=float(msg.param4),
        x_e7=x,
        y_e7=y,
        z_m=float(msg.z),
        mission_type=mission_type,
    )
