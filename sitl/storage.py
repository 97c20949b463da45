"""What an autopilot keeps of an uploaded mission item, and so reads back.

A vehicle does not store MISSION_ITEM_INT fields; it converts each item into
its own command record and rebuilds a MISSION_ITEM_INT from that record on a
download. What does not fit the record is lost, so a download can differ from
the upload and a GCS must compare missions by meaning.

- ArduPilot (``AP_Mission::mavlink_int_to_mission_cmd`` and
  ``mission_cmd_to_mavlink_int``, libraries/AP_Mission/AP_Mission.cpp): a
  position is kept only for commands ``stored_in_location``; its altitude is
  an int32 in cm (``z * 100.0f`` truncated); the frame collapses to 0
  (GLOBAL: uploaded 0, 2 or 5), 3 (RELATIVE_ALT: 3 or 6) or 10 (TERRAIN_ALT:
  10 or 11). Any other frame is UNSUPPORTED_FRAME, checked for positional
  commands only. Items without a position read back frame 0 and x = y = z = 0.
  Each command keeps only some params, most in a uint16 ``p1``: a copter
  NAV_WAYPOINT keeps param1 (whole hold seconds) and drops params 2-4 (yaw,
  acceptance and pass radius), NAV_TAKEOFF keeps param1 only, etc.
- PX4 (``MavlinkMissionManager::parse_mavlink_mission_item`` and
  ``format_mavlink_mission_item``, src/modules/mavlink/mavlink_mission.cpp):
  positional items keep their float params and read back in the ``_INT``
  frame of their altitude reference (5 GLOBAL_INT, 6 RELATIVE_ALT_INT, both
  for MISSION_REQUEST_INT); other commands read back as frame 2 (MISSION).

Only what our mission files and the flight model use is modelled exactly;
other commands keep their params as uploaded.
"""

from __future__ import annotations

import math
import struct
from dataclasses import replace

from pymavlink.dialects.v20 import common as mavlink2

from planner.types import MissionItem

__all__ = ["ardupilot_stored", "px4_stored"]

UNSUPPORTED_FRAME: int = mavlink2.MAV_MISSION_UNSUPPORTED_FRAME

# AP_Mission::stored_in_location
_AP_LOCATION = frozenset({16, 17, 18, 19, 21, 22, 30, 31, 82, 92, 179, 189, 191, 201})
_AP_ABSOLUTE = frozenset({0, 2, 5})  # MISSION, GLOBAL, GLOBAL_INT
_AP_RELATIVE = frozenset({3, 6})
_AP_TERRAIN = frozenset({10, 11})
_PX4_POSITIONAL = frozenset({16, 17, 18, 19, 21, 22, 31, 82, 84, 85})


def _f32(value: float) -> float:
    """``value`` as a C float (MAVLink's param type)."""
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def _u16(value: float) -> float:
    """A float param stored in ArduPilot's uint16 ``p1`` (NaN: 0, C truncation)."""
    if not math.isfinite(value):
        return 0.0
    return float(max(0, min(0xFFFF, int(value))))


def _i8(value: float) -> float:
    if not math.isfinite(value):
        return 0.0
    return float(max(-128, min(127, int(value))))


def ardupilot_stored(item: MissionItem) -> MissionItem | int:
    """The item as ArduCopter stores it and reads it back, or a MAV_MISSION_RESULT."""
    cmd = item.command
    p1, p2, p3, p4 = item.param1, item.param2, item.param3, item.param4
    params: tuple[float, float, float, float]
    if cmd in (16, 22, 82, 92, 179, 201):  # WAYPOINT, TAKEOFF, SPLINE, ...: p1
        params = (_u16(p1), 0.0, 0.0, 0.0)
    elif cmd == 17:  # LOITER_UNLIM: radius in p1, direction in the sign
        radius = _u16(abs(p3))
        params = (0.0, 0.0, -radius if p3 < 0 else radius, 0.0)
    elif cmd == 19:  # LOITER_TIME
        params = (_u16(p1), 0.0, -1.0 if p3 < 0 else 1.0, 1.0 if p4 > 0 else 0.0)
    elif cmd == 21:  # LAND: abort altitude, yaw direction
        params = (_u16(p1), 0.0, 0.0, -1.0 if p4 < 0 else 1.0)
    elif cmd == 20:  # RETURN_TO_LAUNCH: nothing
        params = (0.0, 0.0, 0.0, 0.0)
    elif cmd == 93:  # NAV_DELAY: float seconds, int8 time of day
        params = (_f32(p1), _i8(p2), _i8(p3), _i8(p4))
    elif cmd == 178:  # DO_CHANGE_SPEED: uint8 type, float speed, int8 throttle
        params = (float(_u16(p1)) % 256, _f32(p2), _i8(p3), 0.0)
    else:
        params = (p1, p2, p3, p4)
    if cmd not in _AP_LOCATION:
        return replace(
            item,
            frame=0,
            param1=params[0],
            param2=params[1],
            param3=params[2],
            param4=params[3],
            x_e7=0,
            y_e7=0,
            z_m=0.0,
            current=0,
            autocontinue=1,
        )
    if item.frame in _AP_ABSOLUTE:
        frame = 0
    elif item.frame in _AP_RELATIVE:
        frame = 3
    elif item.frame in _AP_TERRAIN:
        frame = 10
    else:
        return UNSUPPORTED_FRAME
    if not math.isfinite(item.z_m):
        return int(mavlink2.MAV_MISSION_INVALID_PARAM7)
    alt_cm = int(_f32(_f32(item.z_m) * 100.0))  # C: (int32_t)(packet.z * 100.0f)
    return replace(
        item,
        frame=frame,
        param1=params[0],
        param2=params[1],
        param3=params[2],
        param4=params[3],
        z_m=_f32(alt_cm * _f32(0.01)),
        current=0,
        autocontinue=1,
    )


def px4_stored(item: MissionItem) -> MissionItem | int:
    """The item as PX4 stores it and reads it back (MISSION_REQUEST_INT)."""
    if item.command not in _PX4_POSITIONAL:
        return replace(item, frame=2, current=0)
    if item.frame in (0, 5):
        frame = 5
    elif item.frame in (3, 6):
        frame = 6
    elif item.frame in (10, 11):
        frame = 11
    else:
        return UNSUPPORTED_FRAME
    return replace(item, frame=frame, z_m=_f32(item.z_m), current=0)
