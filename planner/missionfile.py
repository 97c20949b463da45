"""Mission files other tools read: QGroundControl ``.plan`` and QGC WPL ``.waypoints``.

Pure text in, text out: the callers in :mod:`gcs` read and write the files.
The rules followed are those of ``docs/formats.md`` (sources in
``reference/formats.md`` §1.10, §2 and Appendix A):

Writing
    - ``.plan``: all three top-level objects, versions 1/2/2/2, home only in
      ``plannedHomePosition`` (AMSL), SimpleItems with exactly 7 params, NaN as
      ``null``, boolean ``autoContinue``, ``doJumpId`` = 1-based index,
      ``firmwareType`` 3 (ArduPilot) or 12 (PX4), keys sorted like Qt writes them.
      No altitude trio: QGC then takes the altitude mode from the frame.
    - ``.waypoints``: ``QGC WPL 110``, 12 tab-separated fields, row 0 = home
      (frame 0, AMSL, current 1), items from row 1, lat/lon with 8 decimals
      written exactly from the 1e7 integers, params with 8, altitude with 6,
      LF line endings and a final newline.

Reading
    - ``.plan``: SimpleItems; ComplexItems are skipped and named in
      :attr:`MissionFile.notes`; QGC's loader rules on the top-level objects.
    - WPL 110 and 120: tabs or spaces, LF or CRLF, ``nan``, ``#`` comments, blank
      lines, a missing final newline. In 110, row 0 is the home position when it
      is a NAV_WAYPOINT (or Mission Planner's all-zero command 0 row, meaning
      "no home"); any other row 0 is kept as the first item.
    - Items in a global frame need finite latitude, longitude and altitude
      (NaN/null refused), except a ``.plan`` altitude left null by QGC's
      AltitudeMode 3 (calc above terrain), kept as NaN with a note. At most
      :data:`MAX_ITEMS` items (rows for WPL), counted before they are parsed.
    - Every param1-4 and altitude (and the home altitude) must fit the
      float32 MISSION_ITEM_INT carries (:data:`FLOAT32_MAX`; NaN stays NaN):
      1e300 or Infinity would reach the vehicle as infinity.

Every problem raises :class:`~planner.errors.InvalidScenarioError` with the file
and line (``FILE:LINE: what is wrong``).
"""

from __future__ import annotations

import bisect
import json
import json.decoder
import json.scanner
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

from planner.errors import InvalidScenarioError
from planner.mission import (
    MavAutopilot,
    MavCmd,
    MavFrame,
    MavType,
    deg_to_e7,
    home_item,
)
from planner.types import Firmware, GeoPoint, Mission, MissionItem

__all__ = [
    "FLOAT32_MAX",
    "GLOBAL_FRAMES",
    "MAX_ITEMS",
    "FileFormat",
    "MissionFile",
    "mission_to_plan",
    "mission_to_wpl",
    "parse_mission_file",
    "parse_plan",
    "parse_wpl",
]

FileFormat = Literal["plan", "wpl110", "wpl120"]

GLOBAL_FRAMES: frozenset[int] = frozenset({0, 3, 5, 6, 10, 11})
"""Frames whose x/y are latitude/longitude (x 1e7 on the wire, degrees in files)."""

MAX_ITEMS = 65_535
"""Most items one mission can hold: MAVLink's MISSION_COUNT ``count`` is a uint16."""

FLOAT32_MAX = 3.4028234663852886e38
"""Largest magnitude of MISSION_ITEM_INT's float fields (param1-4, z): a float32."""

_FIRMWARE_TYPES: dict[int, Firmware] = {
    MavAutopilot.ARDUPILOTMEGA: "ardupilot",
    MavAutopilot.PX4: "px4",
}
_WPL_FIELDS = (
    "INDEX",
    "CURRENT",
    "FRAME",
    "COMMAND",
    "PARAM1",
    "PARAM2",
    "PARAM3",
    "PARAM4",
    "LATITUDE",
    "LONGITUDE",
    "ALTITUDE",
    "AUTOCONTINUE",
)


@dataclass(frozen=True, slots=True, kw_only=True)
class MissionFile:
    """What a mission file holds, before it becomes a vehicle's :class:`Mission`.

    ``home`` is the planned home (AMSL altitude) or None when the file has none;
    ``items`` are the mission items without home, numbered from 1 as QGC numbers
    them, with ``current`` as the file gave it; ``firmware`` comes from a
    ``.plan``'s ``firmwareType`` (None for WPL files and other autopilots);
    ``notes`` name what was skipped or adjusted (for example complex items).
    """

    source: str
    format: FileFormat
    home: GeoPoint | None
    items: tuple[MissionItem, ...]
    firmware: Firmware | None = None
    notes: tuple[str, ...] = ()

    def to_mission(
        self, *, sysid: int = 1, firmware: Firmware | None = None
    ) -> Mission:
        """The items as one vehicle's mission, shaped as ``build_missions`` shapes it.

        ``firmware`` (default: the file's, else ArduPilot) decides seq 0: for
        ArduPilot a home placeholder (NAV_WAYPOINT, frame 0, AMSL; all zero when
        the file has no home), for PX4 the first item. ``current`` is 1 on seq 0.
        """
        fw = firmware or self.firmware or "ardupilot"
        items: list[MissionItem] = []
        if fw == "ardupilot":
            items.append(
                home_item(self.home)
                if self.home is not None
                else MissionItem(
                    seq=0, frame=MavFrame.GLOBAL, command=MavCmd.NAV_WAYPOINT
                )
            )
        for item in self.items:
            items.append(_renumber(item, len(items), current=0))
        if len(items) > MAX_ITEMS:
            raise InvalidScenarioError(
                f"{len(items)} items as the {fw} mission (home at seq 0), more than "
                f"the {MAX_ITEMS} a MAVLink mission holds; split the mission",
                source=self.source,
            )
        if items:
            items[0] = _renumber(items[0], 0, current=1)
        return Mission(sysid=sysid, items=tuple(items))


def _renumber(item: MissionItem, seq: int, *, current: int) -> MissionItem:
    return replace(item, seq=seq, current=current)


# --------------------------------------------------------------------------- writing


def _e7_text(value_e7: int) -> str:
    """An exact 8-decimal text of ``value_e7 / 1e7`` (no float rounding)."""
    sign = "-" if value_e7 < 0 else ""
    whole, frac = divmod(abs(value_e7), 10_000_000)
    return f"{sign}{whole}.{frac:07d}0"


def _xy_float(item: MissionItem, value: int) -> float:
    return value / 1e7 if item.frame in GLOBAL_FRAMES else float(value)


def _xy_text(item: MissionItem, value: int) -> str:
    return _e7_text(value) if item.frame in GLOBAL_FRAMES else f"{value}.00000000"


def _json_number(value: float) -> float | int | None:
    if math.isnan(value):
        return None
    if not math.isfinite(value):
        raise InvalidScenarioError(f"{value} cannot be written to a .plan file")
    return int(value) if value.is_integer() and abs(value) < 2**53 else value


def _items_without_home(
    mission: Mission, firmware: Firmware
) -> tuple[MissionItem, ...]:
    return mission.items[1:] if firmware == "ardupilot" else mission.items


def mission_to_plan(
    mission: Mission,
    *,
    firmware: Firmware,
    home: GeoPoint,
    cruise_speed_m_s: float = 15.0,
    hover_speed_m_s: float = 5.0,
    fence_e7: Sequence[tuple[int, int]] = (),
) -> str:
    """One vehicle's mission as QGroundControl ``.plan`` JSON text.

    For ArduPilot, seq 0 (the home placeholder) is dropped: home lives in
    ``plannedHomePosition`` and QGC re-adds it on upload. ``home.alt_m`` is AMSL.
    ``fence_e7``: the vehicle's inclusion polygon (lat, lon degE7), written as
    the plan's geoFence (QGC uploads it with the mission; none: an empty one).
    """
    items = []
    for jump_id, item in enumerate(_items_without_home(mission, firmware), start=1):
        params = [
            item.param1,
            item.param2,
            item.param3,
            item.param4,
            _xy_float(item, item.x_e7),
            _xy_float(item, item.y_e7),
            item.z_m,
        ]
        items.append(
            {
                "autoContinue": bool(item.autocontinue),
                "command": int(item.command),
                "doJumpId": jump_id,
                "frame": int(item.frame),
                "params": [_json_number(float(p)) for p in params],
                "type": "SimpleItem",
            }
        )
    doc = {
        "fileType": "Plan",
        "geoFence": {
            "circles": [],
            "polygons": [
                {
                    "inclusion": True,
                    "polygon": [[lat / 1e7, lon / 1e7] for lat, lon in fence_e7],
                    "version": 1,
                }
            ]
            if fence_e7
            else [],
            "version": 2,
        },
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": _json_number(cruise_speed_m_s),
            "firmwareType": int(
                MavAutopilot.ARDUPILOTMEGA
                if firmware == "ardupilot"
                else MavAutopilot.PX4
            ),
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": _json_number(hover_speed_m_s),
            "items": items,
            "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_m],
            "vehicleType": int(MavType.QUADROTOR),
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    return json.dumps(doc, indent=4, sort_keys=True, allow_nan=False) + "\n"


def _float_text(value: float, decimals: int) -> str:
    if math.isnan(value):
        return "nan"
    if not math.isfinite(value):
        raise InvalidScenarioError(f"{value} cannot be written to a .waypoints file")
    text = f"{value:.{decimals}f}"
    return "0." + "0" * decimals if text == "-0." + "0" * decimals else text


def _wpl_row(
    seq: int, current: int, item: MissionItem | None, home: GeoPoint | None
) -> str:
    if item is None:
        assert home is not None
        fields = [
            str(seq),
            str(current),
            str(int(MavFrame.GLOBAL)),
            str(int(MavCmd.NAV_WAYPOINT)),
            *(_float_text(0.0, 8) for _ in range(4)),
            _e7_text(deg_to_e7(home.lat_deg)),
            _e7_text(deg_to_e7(home.lon_deg)),
            _float_text(home.alt_m, 6),
            "1",
        ]
    else:
        fields = [
            str(seq),
            str(current),
            str(int(item.frame)),
            str(int(item.command)),
            *(
                _float_text(p, 8)
                for p in (item.param1, item.param2, item.param3, item.param4)
            ),
            _xy_text(item, item.x_e7),
            _xy_text(item, item.y_e7),
            _float_text(item.z_m, 6),
            str(int(item.autocontinue)),
        ]
    return "\t".join(fields)


def mission_to_wpl(mission: Mission, *, firmware: Firmware, home: GeoPoint) -> str:
    """One vehicle's mission as ``QGC WPL 110`` text (row 0 = ``home``, AMSL)."""
    rows = ["QGC WPL 110", _wpl_row(0, 1, None, home)]
    for seq, item in enumerate(_items_without_home(mission, firmware), start=1):
        rows.append(_wpl_row(seq, 0, item, None))
    return "\n".join(rows) + "\n"


# --------------------------------------------------------------------------- reading


def parse_mission_file(text: str, *, source: str) -> MissionFile:
    """Parse ``.plan`` JSON or QGC WPL text, told apart by content, not by name."""
    body = text.removeprefix("\ufeff")
    if body.lstrip()[:1] in ("{", "["):
        return parse_plan(body, source=source)
    return parse_wpl(body, source=source)


# ---- .plan


class _JsonObject(dict[str, Any]):
    """A JSON object that remembers where it and each of its keys start."""

    __slots__ = ("key_pos", "pos")

    def __init__(self, value: Mapping[str, Any], pos: int, key_pos: dict[str, int]):
        super().__init__(value)
        self.pos = pos
        self.key_pos = key_pos


_KEY_OR_NESTED = re.compile(r'["{\[]')
_STRING_BODY = re.compile(r'(?:[^"\\]|\\.)*"', re.S)
_NOT_SPACE = re.compile(r"[^ \t\r\n]")


def _key_positions(
    s: str, start: int, stop: int, spans: Mapping[int, int]
) -> dict[str, int]:
    """Offsets of the keys of the object whose body is ``s[start:stop]``.

    ``spans`` maps the offset of every nested object or array already parsed
    to the offset just past it, so each character is scanned at one level only
    (the parse stays linear in the file size).
    """
    out: dict[str, int] = {}
    i = start
    while (m := _KEY_OR_NESTED.search(s, i, stop)) is not None:
        i = m.start()
        if s[i] != '"':
            i = spans[i]
            continue
        end = _STRING_BODY.match(s, i + 1)
        assert end is not None  # the decoder accepted this string
        j = end.end()  # just past the closing quote
        colon = _NOT_SPACE.search(s, j, stop)
        if colon is not None and s[colon.start()] == ":":
            raw = s[i + 1 : j - 1]
            out.setdefault(json.loads(s[i:j]) if "\\" in raw else raw, i)
        i = j
    return out


def _load_json(text: str) -> Any:
    """``json.loads`` whose objects are :class:`_JsonObject` (offsets of keys)."""
    spans: dict[int, int] = {}

    def parse_object(
        s_and_end: tuple[str, int],
        strict: bool,
        scan_once: Callable[[str, int], tuple[Any, int]],
        object_hook: Any,
        object_pairs_hook: Any,
        memo: dict[str, str] | None = None,
    ) -> tuple[_JsonObject, int]:
        s, end = s_and_end
        value, new_end = json.decoder.JSONObject(  # type: ignore[attr-defined]
            s_and_end, strict, scan_once, object_hook, object_pairs_hook, memo
        )
        spans[end - 1] = new_end
        keys = _key_positions(s, end, new_end - 1, spans)
        return _JsonObject(value, end - 1, keys), new_end

    def parse_array(
        s_and_end: tuple[str, int], scan_once: Callable[[str, int], tuple[Any, int]]
    ) -> tuple[list[Any], int]:
        value, new_end = json.decoder.JSONArray(  # type: ignore[attr-defined]
            s_and_end, scan_once
        )
        spans[s_and_end[1] - 1] = new_end
        return value, new_end

    decoder = json.JSONDecoder()
    decoder.parse_object = parse_object  # type: ignore[attr-defined]
    decoder.parse_array = parse_array  # type: ignore[attr-defined]
    decoder.scan_once = json.scanner.py_make_scanner(decoder)  # type: ignore[attr-defined]
    return decoder.decode(text)


class _Plan:
    """Helpers that turn a parsed JSON tree into located errors."""

    def __init__(self, text: str, source: str) -> None:
        self.text = text
        self.source = source
        self._line_starts: list[int] | None = None

    def line_of(self, pos: int) -> int:
        if self._line_starts is None:  # built once: a count per call is O(n^2)
            self._line_starts = [m.end() for m in re.finditer("\n", self.text)]
        return bisect.bisect_right(self._line_starts, pos) + 1

    def error(
        self, obj: _JsonObject, key: str | None, message: str
    ) -> InvalidScenarioError:
        pos = obj.key_pos.get(key, obj.pos) if key is not None else obj.pos
        return InvalidScenarioError(message, source=self.source, line=self.line_of(pos))

    def require(self, obj: _JsonObject, key: str, where: str) -> Any:
        if key not in obj:
            raise self.error(obj, None, f"{where} is missing the required key {key!r}")
        return obj[key]

    def obj(self, obj: _JsonObject, key: str, where: str) -> _JsonObject:
        value = self.require(obj, key, where)
        if not isinstance(value, _JsonObject):
            raise self.error(
                obj, key, f"{where}: {key!r} must be an object, not {_kind(value)}"
            )
        return value

    def number(self, obj: _JsonObject, key: str, where: str) -> float:
        value = self.require(obj, key, where)
        if not _is_number(value):
            raise self.error(
                obj, key, f"{where}: {key!r} must be a number, not {_kind(value)}"
            )
        return float(value)

    def integer(self, obj: _JsonObject, key: str, where: str, upper: int) -> int:
        value = self.number(obj, key, where)
        if not value.is_integer() or not 0 <= value <= upper:
            raise self.error(
                obj, key, f"{where}: {key!r} is {value:g}, not an integer 0..{upper}"
            )
        return int(value)


def _non_finite(value: object) -> str:
    if value is None:
        return "null"
    return "NaN" if isinstance(value, float) and math.isnan(value) else f"{value!r}"


def _over_float32(value: float) -> bool:
    """True for a value a float32 field cannot carry (NaN can: it stays NaN)."""
    return not math.isnan(value) and not abs(value) <= FLOAT32_MAX


def _float32_message(name: str, value: float) -> str:
    return (
        f"{name} {value:g} does not fit the float32 a MAVLink mission item carries "
        f"(at most {FLOAT32_MAX:.1e} in magnitude)"
    )


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _kind(value: object) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, str):
        return repr(value)
    return f"the number {value!r}"


def _check_versioned(
    p: _Plan, top: _JsonObject, key: str, lists: Sequence[str]
) -> None:
    """QGC's geoFence/rallyPoints rule: version 1 or none is skipped, else 2 + lists."""
    obj = p.obj(top, key, "plan")
    version = obj.get("version")
    if key == "geoFence" and version is None:
        return
    if version == 1 and _is_number(version):
        return
    missing = [k for k in ("version", *lists) if k not in obj]
    if missing:
        raise p.error(
            obj,
            None,
            f"{key} is missing the required keys {', '.join(missing)} "
            "(QGroundControl rejects the plan)",
        )
    if not _is_number(version) or version != 2:
        raise p.error(obj, "version", f"{key} version {version!r} is not 1 or 2")
    for name in lists:
        if not isinstance(obj[name], list):
            raise p.error(obj, name, f"{key}: {name!r} must be an array")


def parse_plan(text: str, *, source: str) -> MissionFile:
    """Parse QGroundControl ``.plan`` JSON text (see the module docstring)."""
    _refuse_too_many_plan_items(text, source)
    try:
        top = _load_json(text)
    except json.JSONDecodeError as err:
        raise InvalidScenarioError(
            f"not valid JSON: {err.msg} (column {err.colno})",
            source=source,
            line=err.lineno,
        ) from None
    except RecursionError:
        raise InvalidScenarioError(
            "JSON nested too deeply", source=source, line=1
        ) from None
    if not isinstance(top, _JsonObject):
        raise InvalidScenarioError(
            f"a .plan file holds a JSON object, not {_kind(top)}", source=source, line=1
        )
    p = _Plan(text, source)
    file_type = p.require(top, "fileType", "plan")
    if file_type != "Plan":
        raise p.error(
            top, "fileType", f"fileType is {_kind(file_type)}, expected 'Plan'"
        )
    version = p.number(top, "version", "plan")
    if version != 1:
        raise p.error(
            top, "version", f"plan version {version:g} is not supported; expected 1"
        )
    if not isinstance(p.require(top, "groundStation", "plan"), str):
        raise p.error(top, "groundStation", "groundStation must be a string")
    mission = p.obj(top, "mission", "plan")
    _check_versioned(p, top, "geoFence", ("circles", "polygons"))
    _check_versioned(p, top, "rallyPoints", ("points",))

    if "version" in mission:
        mversion = p.number(mission, "version", "mission")
        if mversion != 2:
            raise p.error(
                mission,
                "version",
                f"mission version {mversion:g} is not supported; expected 2",
            )
    firmware_type = p.integer(mission, "firmwareType", "mission", 255)
    firmware = _FIRMWARE_TYPES.get(firmware_type)
    notes: list[str] = []
    if firmware is None:
        notes.append(
            f"firmwareType {firmware_type} is neither ArduPilot (3) nor PX4 (12)"
        )
    home = _planned_home(p, mission, notes)
    raw_items = p.require(mission, "items", "mission")
    if not isinstance(raw_items, list):
        raise p.error(mission, "items", "mission: 'items' must be an array")
    items: list[MissionItem] = []
    for n, raw in enumerate(raw_items, start=1):
        if not isinstance(raw, _JsonObject):
            raise p.error(mission, "items", f"item {n} is {_kind(raw)}, not an object")
        item = _plan_item(p, raw, n, len(items) + 1, notes)
        if item is not None:
            items.append(item)
    return MissionFile(
        source=source,
        format="plan",
        home=home,
        items=tuple(items),
        firmware=firmware,
        notes=tuple(notes),
    )


def _refuse_too_many_plan_items(text: str, source: str) -> None:
    """Count ``mission.items`` with the C parser before the slower located parse.

    Anything malformed is left to :func:`_load_json`, which locates the error.
    """
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError):
        return
    mission = doc.get("mission") if isinstance(doc, dict) else None
    items = mission.get("items") if isinstance(mission, dict) else None
    if isinstance(items, list) and len(items) > MAX_ITEMS:
        key = re.search(r'"items"\s*:', text)
        raise InvalidScenarioError(
            f"mission has {len(items)} items, more than the {MAX_ITEMS} a MAVLink "
            "mission holds (MISSION_COUNT is a uint16); split the mission",
            source=source,
            line=text.count("\n", 0, key.start()) + 1 if key else 1,
        )


def _planned_home(p: _Plan, mission: _JsonObject, notes: list[str]) -> GeoPoint | None:
    raw = p.require(mission, "plannedHomePosition", "mission")
    if not isinstance(raw, list) or len(raw) != 3:
        raise p.error(
            mission,
            "plannedHomePosition",
            "plannedHomePosition must be [latitude, longitude, AMSL altitude]",
        )
    if any(v is not None and not _is_number(v) for v in raw):
        raise p.error(
            mission,
            "plannedHomePosition",
            "plannedHomePosition entries must be numbers or null",
        )
    if any(v is None for v in raw):
        notes.append("plannedHomePosition has null entries: no home position")
        return None
    if _is_number(raw[2]) and _over_float32(float(raw[2])):
        raise p.error(
            mission,
            "plannedHomePosition",
            f"plannedHomePosition: {_float32_message('altitude', float(raw[2]))}",
        )
    try:
        return GeoPoint(lat_deg=raw[0], lon_deg=raw[1], alt_m=raw[2])
    except InvalidScenarioError as err:
        raise p.error(
            mission, "plannedHomePosition", f"plannedHomePosition: {err.message}"
        ) from None


def _plan_item(
    p: _Plan, raw: _JsonObject, n: int, seq: int, notes: list[str]
) -> MissionItem | None:
    where = f"item {n}"
    kind = p.require(raw, "type", where)
    if kind == "ComplexItem":
        name = raw.get("complexItemType", "?")
        notes.append(
            f"line {p.line_of(raw.pos)}: {where} is a ComplexItem {name!r}; skipped "
            "(only SimpleItems are imported)"
        )
        return None
    if kind != "SimpleItem":
        raise p.error(
            raw,
            "type",
            f"{where}: type {_kind(kind)} is not 'SimpleItem' or 'ComplexItem'",
        )
    command = p.integer(raw, "command", where, 65535)
    frame = p.integer(raw, "frame", where, 255)
    auto = p.require(raw, "autoContinue", where)
    if not isinstance(auto, bool):
        raise p.error(
            raw,
            "autoContinue",
            f"{where}: autoContinue must be true or false, not {_kind(auto)}",
        )
    params = p.require(raw, "params", where)
    if not isinstance(params, list) or len(params) != 7:
        got = f"{len(params)} entries" if isinstance(params, list) else _kind(params)
        raise p.error(raw, "params", f"{where}: params must have 7 entries, got {got}")
    for k, v in enumerate(params, start=1):
        if v is not None and not _is_number(v):
            raise p.error(
                raw,
                "params",
                f"{where}: param{k} must be a number or null, not {_kind(v)}",
            )
    values = [math.nan if v is None else float(v) for v in params]
    for k in (0, 1, 2, 3, 6):
        if _over_float32(values[k]):
            raise p.error(
                raw,
                "params",
                f"{where}: {_float32_message(f'param{k + 1}', values[k])}",
            )
    if frame in GLOBAL_FRAMES:
        for k, name in ((4, "latitude"), (5, "longitude"), (6, "altitude")):
            if math.isfinite(values[k]):
                continue
            if k == 6 and params[6] is None and raw.get("AltitudeMode") == 3:
                # QGC writes null here until it has looked up the terrain height.
                notes.append(
                    f"line {p.line_of(raw.pos)}: {where} has AltitudeMode 3 (calc "
                    "above terrain) and no AMSL altitude yet (params[6] null); "
                    "imported with altitude NaN: open it in QGroundControl to "
                    "compute it"
                )
                continue
            raise p.error(
                raw,
                "params",
                f"{where}: {name} (param{k + 1}) is "
                f"{_non_finite(params[k])}; every item "
                f"in a global frame (frame {frame}) needs a finite {name}",
            )
    try:
        x_e7, y_e7 = _xy_e7(
            frame, values[4], values[5], notes, lambda: p.line_of(raw.pos)
        )
        return MissionItem(
            seq=seq,
            frame=frame,
            command=command,
            current=0,
            autocontinue=int(auto),
            param1=values[0],
            param2=values[1],
            param3=values[2],
            param4=values[3],
            x_e7=x_e7,
            y_e7=y_e7,
            z_m=values[6],
        )
    except InvalidScenarioError as err:
        raise p.error(raw, "params", f"{where}: {err.message}") from None


def _xy_e7(
    frame: int, x: float, y: float, notes: list[str], line: int | Callable[[], int]
) -> tuple[int, int]:
    """File x/y -> MISSION_ITEM_INT x/y: degrees x 1e7 for global frames.

    The callers have refused a non-finite latitude/longitude in a global frame.
    ``line`` is the item's line, or gives it (called only when a note is made).
    """
    if frame in GLOBAL_FRAMES:
        lat, lon = x, y
        if not -90.0 <= lat <= 90.0:
            raise InvalidScenarioError(f"latitude {lat!r} is outside -90..90 degrees")
        if not -180.0 <= lon <= 180.0:
            raise InvalidScenarioError(
                f"longitude {lon!r} is outside -180..180 degrees"
            )
        return deg_to_e7(lat), deg_to_e7(lon)
    out = []
    for name, v in (("param5", x), ("param6", y)):
        if math.isnan(v):
            out.append(0)
            continue
        if not math.isfinite(v) or not -(2**31) <= v < 2**31:
            raise InvalidScenarioError(f"{name} {v:g} does not fit an int32")
        if not v.is_integer():
            notes.append(
                f"line {line if isinstance(line, int) else line()}: {name} {v:g} "
                f"of frame {frame} rounded to an integer "
                "(MISSION_ITEM_INT carries x/y as integers)"
            )
        out.append(round(v))
    return out[0], out[1]


# ---- QGC WPL


def parse_wpl(text: str, *, source: str) -> MissionFile:
    """Parse QGC WPL 110/120 text (see the module docstring)."""
    lines = [
        line.removesuffix("\r") for line in text.removeprefix("\ufeff").split("\n")
    ]
    numbered = [
        (n, line.strip())
        for n, line in enumerate(lines, start=1)
        if line.strip() and not line.strip().startswith("#")
    ]
    if not numbered:
        raise InvalidScenarioError(
            "empty file; expected a 'QGC WPL 110' header", source=source, line=1
        )
    header_line, header = numbered[0]
    tokens = header.split()
    if tokens[:2] != ["QGC", "WPL"]:
        raise InvalidScenarioError(
            f"not a mission file: expected a 'QGC WPL 110' header or a .plan JSON "
            f"object, found {header[:40]!r}",
            source=source,
            line=header_line,
        )
    if len(tokens) != 3 or tokens[2] not in ("110", "120"):
        raise InvalidScenarioError(
            f"unknown version {header!r}; expected 'QGC WPL 110' or 'QGC WPL 120'",
            source=source,
            line=header_line,
        )
    fmt: FileFormat = "wpl110" if tokens[2] == "110" else "wpl120"
    if len(numbered) - 1 > MAX_ITEMS:  # every row is one seq, row 0 included
        raise InvalidScenarioError(
            f"{len(numbered) - 1} rows, more than the {MAX_ITEMS} items a MAVLink "
            "mission holds (MISSION_COUNT is a uint16); split the mission",
            source=source,
            line=numbered[MAX_ITEMS + 1][0],
        )
    rows = [(n, _wpl_fields(line, n, source)) for n, line in numbered[1:]]
    notes: list[str] = []
    home: GeoPoint | None = None
    if fmt == "wpl110" and rows:
        n, first = rows[0]
        command = int(first[3])
        if command in (0, MavCmd.NAV_WAYPOINT):
            rows = rows[1:]
            lat, lon, alt = first[8], first[9], first[10]
            if command == 0:
                notes.append(f"line {n}: row 0 holds no home position")
            else:
                try:
                    home = GeoPoint(lat_deg=lat, lon_deg=lon, alt_m=alt)
                except InvalidScenarioError as err:
                    raise InvalidScenarioError(
                        f"home row: {err.message}", source=source, line=n
                    ) from None
        else:
            notes.append(
                f"line {n}: row 0 is command {command}, not a home position; "
                "kept as the first item"
            )
    items = []
    for seq, (n, f) in enumerate(rows, start=1):
        if int(f[2]) in GLOBAL_FRAMES:
            for k in (8, 9, 10):
                if math.isnan(f[k]):
                    raise InvalidScenarioError(
                        f"item {seq}: field {k + 1} ({_WPL_FIELDS[k]}) is nan; every "
                        f"item in a global frame (frame {int(f[2])}) needs a finite "
                        f"{_WPL_FIELDS[k].lower()}",
                        source=source,
                        line=n,
                    )
        try:
            x_e7, y_e7 = _xy_e7(int(f[2]), f[8], f[9], notes, n)
            items.append(
                MissionItem(
                    seq=seq,
                    frame=int(f[2]),
                    command=int(f[3]),
                    current=int(f[1]),
                    autocontinue=int(f[11]),
                    param1=f[4],
                    param2=f[5],
                    param3=f[6],
                    param4=f[7],
                    x_e7=x_e7,
                    y_e7=y_e7,
                    z_m=f[10],
                )
            )
        except InvalidScenarioError as err:
            raise InvalidScenarioError(err.message, source=source, line=n) from None
    return MissionFile(
        source=source, format=fmt, home=home, items=tuple(items), notes=tuple(notes)
    )


_INT_LIMITS = {0: 65535, 1: 1, 2: 255, 3: 65535, 11: 1}


def _wpl_fields(line: str, n: int, source: str) -> list[float]:
    fields = line.split()
    if len(fields) != 12:
        raise InvalidScenarioError(
            f"row has {len(fields)} fields, expected 12 "
            f"({' '.join(_WPL_FIELDS)}, tab-separated)",
            source=source,
            line=n,
        )
    out: list[float] = []
    for k, text in enumerate(fields):
        name = f"field {k + 1} ({_WPL_FIELDS[k]})"
        try:
            value = float(text)
        except ValueError:
            raise InvalidScenarioError(
                f"{name} {text!r} is not a number", source=source, line=n
            ) from None
        if k in _INT_LIMITS:
            if not value.is_integer() or not 0 <= value <= _INT_LIMITS[k]:
                raise InvalidScenarioError(
                    f"{name} {text!r} is not an integer 0..{_INT_LIMITS[k]}",
                    source=source,
                    line=n,
                )
        elif math.isinf(value):
            raise InvalidScenarioError(
                f"{name} {text!r} is not finite", source=source, line=n
            )
        elif k not in (8, 9) and _over_float32(value):
            raise InvalidScenarioError(
                _float32_message(name, value), source=source, line=n
            )
        out.append(value)
    return out
