"""Flight modes and how each autopilot numbers them on the wire.

Internally a vehicle is in one of a few :class:`Mode` values. ArduPilot copter
puts its mode number in HEARTBEAT ``custom_mode``; PX4 packs a main mode in
byte 2 and a sub mode in byte 3 (``main << 16 | sub << 24``). DO_SET_MODE
carries the same numbers in param2 (ArduPilot custom mode, PX4 main mode) and
param3 (PX4 sub mode).
"""

from __future__ import annotations

import enum
from typing import Literal

__all__ = [
    "AP_COPTER_MODE_NUMBERS",
    "PX4_MAIN_AUTO",
    "PX4_MAIN_MODES",
    "Autopilot",
    "Mode",
    "custom_mode_of",
    "mode_from_set_mode",
    "mode_name",
    "mode_numbers",
]

Autopilot = Literal["ardupilot", "px4"]


class Mode(enum.Enum):
    """What the vehicle is doing, independent of the autopilot's numbering."""

    MANUAL = "manual"  # on the ground after boot (ArduPilot STABILIZE, PX4 POSCTL)
    GUIDED = "guided"  # hold position, take commands (ArduPilot GUIDED)
    HOLD = "hold"  # hold position (ArduPilot LOITER, PX4 AUTO.LOITER)
    TAKEOFF = "takeoff"  # PX4 AUTO.TAKEOFF
    AUTO = "auto"  # fly the mission
    RTL = "rtl"
    LAND = "land"


# ArduPilot copter custom modes (ArduCopter/mode.h).
_AP_NUMBERS: dict[Mode, int] = {
    Mode.MANUAL: 0,  # STABILIZE
    Mode.AUTO: 3,
    Mode.GUIDED: 4,
    Mode.HOLD: 5,  # LOITER
    Mode.RTL: 6,
    Mode.LAND: 9,
    Mode.TAKEOFF: 4,  # ArduPilot takes off in GUIDED
}
_AP_FROM_NUMBER: dict[int, Mode] = {
    0: Mode.MANUAL,
    2: Mode.HOLD,  # ALT_HOLD: hold here
    3: Mode.AUTO,
    4: Mode.GUIDED,
    5: Mode.HOLD,
    6: Mode.RTL,
    9: Mode.LAND,
    16: Mode.HOLD,  # POSHOLD
    17: Mode.HOLD,  # BRAKE
}

AP_COPTER_MODE_NUMBERS = frozenset({0, 1, 2, 3, 4, 5, 6, 7, 9, *range(11, 29)})
"""ArduCopter's mode numbers (Mode::Number); any other is "No such mode"."""

# PX4 (px4_custom_mode.h): main modes and AUTO sub modes.
PX4_MAIN_MODES = frozenset(range(1, 9))
"""MANUAL, ALTCTL, POSCTL, AUTO, ACRO, OFFBOARD, STABILIZED, RATTITUDE."""
_PX4_MAIN_POSCTL = 3
_PX4_MAIN_AUTO = 4
PX4_MAIN_AUTO = _PX4_MAIN_AUTO
_PX4_SUB: dict[Mode, int] = {
    Mode.TAKEOFF: 2,
    Mode.HOLD: 3,  # LOITER
    Mode.AUTO: 4,  # MISSION
    Mode.RTL: 5,
    Mode.LAND: 6,
}
_PX4_FROM_SUB: dict[int, Mode] = {v: k for k, v in _PX4_SUB.items()}

_NAMES: dict[Autopilot, dict[Mode, str]] = {
    "ardupilot": {
        Mode.MANUAL: "STABILIZE",
        Mode.GUIDED: "GUIDED",
        Mode.HOLD: "LOITER",
        Mode.TAKEOFF: "GUIDED",
        Mode.AUTO: "AUTO",
        Mode.RTL: "RTL",
        Mode.LAND: "LAND",
    },
    "px4": {
        Mode.MANUAL: "POSCTL",
        Mode.GUIDED: "AUTO.LOITER",
        Mode.HOLD: "AUTO.LOITER",
        Mode.TAKEOFF: "AUTO.TAKEOFF",
        Mode.AUTO: "AUTO.MISSION",
        Mode.RTL: "AUTO.RTL",
        Mode.LAND: "AUTO.LAND",
    },
}


def custom_mode_of(mode: Mode, autopilot: Autopilot) -> int:
    """HEARTBEAT ``custom_mode`` for ``mode``."""
    if autopilot == "ardupilot":
        return _AP_NUMBERS[mode]
    if mode is Mode.MANUAL:
        return _PX4_MAIN_POSCTL << 16
    sub = _PX4_SUB.get(mode, _PX4_SUB[Mode.HOLD])
    return (_PX4_MAIN_AUTO << 16) | (sub << 24)


def mode_numbers(
    autopilot: Autopilot, custom_mode: float, custom_sub_mode: float
) -> tuple[int, int] | None:
    """DO_SET_MODE param2/param3 (or SET_MODE custom_mode) as ``(main, sub)``
    (ArduPilot: sub 0); None when they are not numbers."""
    try:
        main = int(custom_mode)
        sub = int(custom_sub_mode) if custom_sub_mode == custom_sub_mode else 0
    except (ValueError, OverflowError):
        return None
    if autopilot == "ardupilot":
        return main, 0
    if main > 0xFFFF:  # SET_MODE style: the packed custom_mode word
        main, sub = (main >> 16) & 0xFF, (main >> 24) & 0xFF
    return main, sub


def mode_from_set_mode(
    autopilot: Autopilot, custom_mode: float, custom_sub_mode: float
) -> Mode | None:
    """Decode DO_SET_MODE param2/param3 (or SET_MODE custom_mode); None = a
    mode this simulator does not fly (or none at all: :func:`mode_numbers`)."""
    numbers = mode_numbers(autopilot, custom_mode, custom_sub_mode)
    if numbers is None:
        return None
    main, sub = numbers
    if autopilot == "ardupilot":
        return _AP_FROM_NUMBER.get(main)
    if main == _PX4_MAIN_POSCTL:
        return Mode.HOLD
    if main == _PX4_MAIN_AUTO:
        # PX4's commander: AUTO without a sub mode is the mission
        return Mode.AUTO if sub == 0 else _PX4_FROM_SUB.get(sub)
    return None


def mode_name(mode: Mode, autopilot: Autopilot) -> str:
    """The name a GCS shows for ``mode`` (ArduPilot ``AUTO``, PX4 ``AUTO.MISSION``)."""
    return _NAMES[autopilot][mode]
