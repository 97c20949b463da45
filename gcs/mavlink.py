"""The gcs's typed MAVLink boundary: its ids, the message type, and a builder
for every message the gcs sends.

Messages are the generated classes of the common dialect
(``pymavlink.dialects.v20.common``, typed since pymavlink 2.4.50), never
mavutil's. Every builder here fills in the ids by name (the GCS is sysid
:data:`GCS_SYSID`, compid :data:`GCS_COMPID`; it addresses a vehicle's
autopilot, compid :data:`AUTOPILOT_COMPID`), sets ``target_system`` (DESIGN.md:
"every message sets target_system") and takes its arguments by keyword past
the target, so a COMMAND_LONG is built one way, with its unused params zero.

A received message is a :data:`Message` (the dialect's ``MAVLink_message``).
Code that reads its fields narrows it first with ``isinstance`` against the
dialect's class (``mavlink2.MAVLink_heartbeat_message``...): decoded messages
are instances of exactly those classes, since the gcs decodes with this one
dialect only (DESIGN.md: common dialect only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TypeAlias

from pymavlink.dialects.v20 import common as mavlink2

from planner.types import MissionItem

__all__ = [
    "AUTOPILOT_COMPID",
    "BROADCAST_SYSID",
    "GCS_COMPID",
    "GCS_SYSID",
    "MAVLINK_VERSION",
    "MAX_TEXT_CHUNKS",
    "CommandLong",
    "GlobalPosition",
    "Message",
    "StatusTexts",
    "arm",
    "command_int",
    "command_long",
    "disarm",
    "do_set_mode",
    "enum_name",
    "global_position",
    "heartbeat",
    "mission_ack",
    "mission_clear_all",
    "mission_count",
    "mission_item_int",
    "mission_request_int",
    "mission_request_list",
    "mission_start",
    "param_request_read",
    "param_set",
    "request_data_stream",
    "request_message",
    "set_message_interval",
    "statustext",
    "text_of",
]

GCS_SYSID = 255
"""Our system id (DESIGN.md), the usual ground-station one."""
GCS_COMPID = 190
"""Our component id: MAV_COMP_ID_MISSIONPLANNER."""
AUTOPILOT_COMPID = 1
"""The component every vehicle message is addressed to: MAV_COMP_ID_AUTOPILOT1."""
BROADCAST_SYSID = 0
"""``target_system`` 0: every system."""
MAVLINK_VERSION = 3
"""HEARTBEAT.mavlink_version: the version of the protocol definition."""

Message: TypeAlias = mavlink2.MAVLink_message
"""A MAVLink message of the common dialect, to send or decoded."""

CommandLong: TypeAlias = mavlink2.MAVLink_command_long_message

_COMMAND_PARAMS = 7


# -- reading ------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class GlobalPosition:
    """A GLOBAL_POSITION_INT in units: the vehicle's ``time_boot_ms``, WGS84
    degrees, ``alt_m`` AMSL, ``relative_alt_m`` above its home, and its
    speed over ground and up or down (m/s)."""

    time_boot_ms: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    relative_alt_m: float
    speed_m_s: float

    @property
    def estimated(self) -> bool:
        """False for the zeros ArduPilot sends before it has a position
        estimate (latitude and longitude both 0)."""
        return not (self.lat_deg == 0 and self.lon_deg == 0)


def global_position(
    msg: mavlink2.MAVLink_global_position_int_message,
) -> GlobalPosition:
    """The one reading of a GLOBAL_POSITION_INT (1e-7 degrees, millimetres,
    cm/s) every part of the gcs goes through."""
    vx, vy, vz = int(msg.vx), int(msg.vy), int(msg.vz)
    return GlobalPosition(
        time_boot_ms=int(msg.time_boot_ms),
        lat_deg=int(msg.lat) / 1e7,
        lon_deg=int(msg.lon) / 1e7,
        alt_m=int(msg.alt) / 1000.0,
        relative_alt_m=int(msg.relative_alt) / 1000.0,
        speed_m_s=math.sqrt(vx * vx + vy * vy + vz * vz) / 100.0,
    )


def text_of(value: str | bytes) -> str:
    """A char[] field (STATUSTEXT.text, PARAM_VALUE.param_id) as a string.

    pymavlink gives bytes or str depending on how the message was made, and
    NUL-pads fixed-length fields.
    """
    if isinstance(value, bytes):
        value = value.decode(errors="replace")
    return str(value).rstrip("\x00")


def statustext(msg: mavlink2.MAVLink_statustext_message) -> str:
    """A STATUSTEXT's text, without the padding and surrounding blanks."""
    return text_of(msg.text).strip()


_TEXT_BYTES = 50  # STATUSTEXT.text
MAX_TEXT_CHUNKS = 32
"""Chunks joined into one text at most (1 600 bytes; ArduPilot queues fewer):
a stream of chunks that never ends is cut there, not held."""


class StatusTexts:
    """STATUSTEXTs as their sender meant them: chunks joined.

    A text longer than 50 bytes arrives in chunks of one nonzero ``id``
    (``chunk_seq`` 0, 1, ...), the last one shorter than 50 bytes (its NUL;
    an empty chunk when the text fills the one before): ArduPilot's
    ``GCS::send_textv``, PX4's long texts. ``id`` 0 (and MAVLink 1, which
    has no id) is a whole text. Chunks are joined in arrival order; a
    component's open text is given as it is when another chunked text of
    that component begins (its end was lost), or at :data:`MAX_TEXT_CHUNKS`.
    """

    def __init__(self) -> None:
        self._open: dict[tuple[int, int], list[str]] = {}

    def feed(self, msg: mavlink2.MAVLink_statustext_message) -> list[str]:
        """The texts this message completes (none while a text is open)."""
        chunk_id = int(getattr(msg, "id", 0) or 0)
        if chunk_id == 0:
            return [statustext(msg)]
        piece = text_of(msg.text)
        component = int(msg.get_srcComponent())
        key = (component, chunk_id)
        done = [
            "".join(self._open.pop(k)).strip()
            for k in [k for k in self._open if k[0] == component and k != key]
        ]
        pieces = self._open.setdefault(key, [])
        pieces.append(piece)
        if len(piece.encode()) < _TEXT_BYTES or len(pieces) >= MAX_TEXT_CHUNKS:
            done.append("".join(self._open.pop(key)).strip())
        return [t for t in done if t]


def enum_name(enum: str, value: int) -> str:
    """The dialect's name of ``value`` in ``enum`` (``MAV_RESULT``, 4 ->
    ``MAV_RESULT_FAILED``); ``"<enum> <value>"`` for a value it does not know."""
    entry = mavlink2.enums[enum].get(value)
    return entry.name if entry is not None else f"{enum} {value}"


# -- the GCS's own ------------------------------------------------------------


def heartbeat() -> mavlink2.MAVLink_heartbeat_message:
    """Our 1 Hz HEARTBEAT: a GCS, no autopilot, active."""
    return mavlink2.MAVLink_heartbeat_message(
        type=mavlink2.MAV_TYPE_GCS,
        autopilot=mavlink2.MAV_AUTOPILOT_INVALID,
        base_mode=0,
        custom_mode=0,
        system_status=mavlink2.MAV_STATE_ACTIVE,
        mavlink_version=MAVLINK_VERSION,
    )


# -- commands -----------------------------------------------------------------


def command_long(
    target_system: int,
    command: int,
    *params: float,
    confirmation: int = 0,
    target_component: int = AUTOPILOT_COMPID,
) -> CommandLong:
    """COMMAND_LONG ``command`` with ``params`` (param1 first; the rest 0).

    ``confirmation`` counts the retransmissions of the same command (0 first).

    Raises
    ------
    ValueError
        More than seven params.
    """
    if len(params) > _COMMAND_PARAMS:
        raise ValueError(f"COMMAND_LONG has 7 params, got {len(params)}")
    p = [float(x) for x in params] + [0.0] * (_COMMAND_PARAMS - len(params))
    return mavlink2.MAVLink_command_long_message(
        target_system=target_system,
        target_component=target_component,
        command=command,
        confirmation=confirmation,
        param1=p[0],
        param2=p[1],
        param3=p[2],
        param4=p[3],
        param5=p[4],
        param6=p[5],
        param7=p[6],
    )


def command_int(
    target_system: int,
    command: int,
    *params: float,
    frame: int = mavlink2.MAV_FRAME_MISSION,
    x: int = 0,
    y: int = 0,
    z: float = 0.0,
    target_component: int = AUTOPILOT_COMPID,
) -> mavlink2.MAVLink_command_int_message:
    """COMMAND_INT ``command`` with ``params`` (param1..param4; the rest 0) and
    the integer ``x``, ``y`` (positions in degE7, or any integer argument).

    Raises
    ------
    ValueError
        More than four params.
    """
    if len(params) > 4:
        raise ValueError(f"COMMAND_INT has 4 float params, got {len(params)}")
    p = [float(v) for v in params] + [0.0] * (4 - len(params))
    return mavlink2.MAVLink_command_int_message(
        target_system=target_system,
        target_component=target_component,
        frame=frame,
        command=command,
        current=0,
        autocontinue=0,
        param1=p[0],
        param2=p[1],
        param3=p[2],
        param4=p[3],
        x=x,
        y=y,
        z=z,
    )


def set_message_interval(
    target_system: int, message_id: int, interval_s: float, *, confirmation: int = 0
) -> CommandLong:
    """MAV_CMD_SET_MESSAGE_INTERVAL (511): send ``message_id`` every
    ``interval_s`` seconds."""
    return command_long(
        target_system,
        mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
        float(message_id),
        interval_s * 1e6,
        confirmation=confirmation,
    )


def request_message(target_system: int, message_id: int) -> CommandLong:
    """MAV_CMD_REQUEST_MESSAGE (512): send ``message_id`` once."""
    return command_long(
        target_system, mavlink2.MAV_CMD_REQUEST_MESSAGE, float(message_id)
    )


def do_set_mode(
    target_system: int, custom_mode: int, custom_submode: int | None = None
) -> CommandLong:
    """MAV_CMD_DO_SET_MODE (176) to an autopilot-specific mode.

    ArduPilot: ``custom_mode`` is the flight mode number (GUIDED 4, AUTO 3).
    PX4: ``custom_mode`` is the main mode, ``custom_submode`` the sub mode
    (AUTO.MISSION: 4, 4).
    """
    params = [float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(custom_mode)]
    if custom_submode is not None:
        params.append(float(custom_submode))
    return command_long(target_system, mavlink2.MAV_CMD_DO_SET_MODE, *params)


def arm(target_system: int) -> CommandLong:
    """MAV_CMD_COMPONENT_ARM_DISARM (400): arm, with the vehicle's checks."""
    return command_long(target_system, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)


def disarm(target_system: int) -> CommandLong:
    """MAV_CMD_COMPONENT_ARM_DISARM (400) 0: disarm (refused in the air)."""
    return command_long(target_system, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)


def mission_start(
    target_system: int, first_item: int = 0, last_item: int = 0
) -> CommandLong:
    """MAV_CMD_MISSION_START (300); 0, 0: the whole mission from its current item."""
    return command_long(
        target_system,
        mavlink2.MAV_CMD_MISSION_START,
        float(first_item),
        float(last_item),
    )


# -- telemetry and parameters -------------------------------------------------


def request_data_stream(
    target_system: int, stream_id: int, rate_hz: int, *, start: bool = True
) -> mavlink2.MAVLink_request_data_stream_message:
    """The legacy REQUEST_DATA_STREAM for vehicles that refuse
    SET_MESSAGE_INTERVAL (a MAV_DATA_STREAM group at ``rate_hz``)."""
    return mavlink2.MAVLink_request_data_stream_message(
        target_system=target_system,
        target_component=AUTOPILOT_COMPID,
        req_stream_id=stream_id,
        req_message_rate=rate_hz,
        start_stop=1 if start else 0,
    )


def param_request_read(
    target_system: int, name: str
) -> mavlink2.MAVLink_param_request_read_message:
    """PARAM_REQUEST_READ of parameter ``name`` (by name: index -1)."""
    return mavlink2.MAVLink_param_request_read_message(
        target_system=target_system,
        target_component=AUTOPILOT_COMPID,
        param_id=name.encode(),
        param_index=-1,
    )


def param_set(
    target_system: int, name: str, wire_value: float, param_type: int
) -> mavlink2.MAVLink_param_set_message:
    """PARAM_SET of parameter ``name``; ``wire_value`` is already encoded for
    the autopilot (PX4 sends integers byte-wise in the float field)."""
    return mavlink2.MAVLink_param_set_message(
        target_system=target_system,
        target_component=AUTOPILOT_COMPID,
        param_id=name.encode(),
        param_value=wire_value,
        param_type=param_type,
    )


# -- the mission protocol -----------------------------------------------------


def mission_count(
    target_system: int,
    count: int,
    *,
    mission_type: int = 0,
    target_component: int = AUTOPILOT_COMPID,
) -> mavlink2.MAVLink_mission_count_message:
    """MISSION_COUNT: an upload of ``count`` items starts."""
    return mavlink2.MAVLink_mission_count_message(
        target_system=target_system,
        target_component=target_component,
        count=count,
        mission_type=mission_type,
    )


def mission_item_int(
    target_system: int,
    item: MissionItem,
    *,
    target_component: int = AUTOPILOT_COMPID,
) -> mavlink2.MAVLink_mission_item_int_message:
    """MISSION_ITEM_INT for ``item`` (field for field)."""
    return mavlink2.MAVLink_mission_item_int_message(
        target_system=target_system,
        target_component=target_component,
        seq=item.seq,
        frame=item.frame,
        command=item.command,
        current=item.current,
        autocontinue=item.autocontinue,
        param1=item.param1,
        param2=item.param2,
        param3=item.param3,
        param4=item.param4,
        x=item.x_e7,
        y=item.y_e7,
        z=item.z_m,
        mission_type=item.mission_type,
    )


def mission_request_list(
    target_system: int,
    *,
    mission_type: int = 0,
    target_component: int = AUTOPILOT_COMPID,
) -> mavlink2.MAVLink_mission_request_list_message:
    """MISSION_REQUEST_LIST: a download starts."""
    return mavlink2.MAVLink_mission_request_list_message(
        target_system=target_system,
        target_component=target_component,
        mission_type=mission_type,
    )


def mission_request_int(
    target_system: int,
    seq: int,
    *,
    mission_type: int = 0,
    target_component: int = AUTOPILOT_COMPID,
) -> mavlink2.MAVLink_mission_request_int_message:
    """MISSION_REQUEST_INT for item ``seq`` of a download."""
    return mavlink2.MAVLink_mission_request_int_message(
        target_system=target_system,
        target_component=target_component,
        seq=seq,
        mission_type=mission_type,
    )


def mission_ack(
    target_system: int,
    result: int = mavlink2.MAV_MISSION_ACCEPTED,
    *,
    mission_type: int = 0,
    target_component: int = AUTOPILOT_COMPID,
) -> mavlink2.MAVLink_mission_ack_message:
    """MISSION_ACK with ``result`` (a MAV_MISSION_RESULT) ending a download."""
    return mavlink2.MAVLink_mission_ack_message(
        target_system=target_system,
        target_component=target_component,
        type=result,
        mission_type=mission_type,
    )


def mission_clear_all(
    target_system: int,
    *,
    mission_type: int = 0,
    target_component: int = AUTOPILOT_COMPID,
) -> mavlink2.MAVLink_mission_clear_all_message:
    """MISSION_CLEAR_ALL: delete the vehicle's mission."""
    return mavlink2.MAVLink_mission_clear_all_message(
        target_system=target_system,
        target_component=target_component,
        mission_type=mission_type,
    )
