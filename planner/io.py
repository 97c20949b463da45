"""Targets CSV -> :class:`Scenario` (DESIGN.md "Inputs"), and back.

The reader is pure: it takes the file's bytes and its name (for messages) and
returns a Scenario or raises :class:`InvalidScenarioError` whose text is the
one line ``FILE:LINE:COL: what is wrong; what to do``.

Format: UTF-8 (a BOM is allowed), a required header ``kind,name,lat,lon,alt``,
one record per line, plain comma separation (no quoting, so names cannot hold
commas or ``#``). Everything from ``#`` to the end of a line is a comment;
blank lines are skipped. ``alt`` may be empty or left off (default 0).
Every number must be finite: ``lat`` in -90..90, ``lon`` in -180..180 and
``alt`` in ``ALT_MIN_M``..``ALT_MAX_M`` (-1 000..10 000 m).

- ``home,NAME,LAT,LON,ALT``: exactly one (unless ``home`` is given by the
  caller); ALT is metres AMSL.
- ``target,NAME,LAT,LON,ALT``: ALT is metres above home. Beacon numbers are
  the 1-based order of the target rows.
- ``anchor,TARGET,LAT,LON,ALT``: exactly three per target, or none.
- ``launch,SYSID,LAT,LON,ALT``: where vehicle SYSID (1..255) takes off and
  lands, ALT metres above home; one row per sysid, at least
  ``MIN_LAUNCH_GAP_M`` apart; none means a grid around home
  (``--launch-spacing-m``). Whether they match the fleet is checked when
  planning (:func:`planner.separation.launch_points`).

Lines end at LF, CRLF or CR (universal newlines); every other character
stays in its row. A name (the second column of every row) may not hold what
:data:`planner.types.NAME_RULE` refuses (control characters, line
separators, bidirectional-text controls); the error names the line and the
column of the character. Whether the anchors can be flown and trilaterated
is checked before planning (:func:`planner.solve.check_geometry`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from planner.errors import InvalidScenarioError
from planner.types import (
    NAME_RULE,
    GeoPoint,
    LaunchPoint,
    Scenario,
    Target,
    name_problem,
)

__all__ = [
    "ALT_MAX_M",
    "ALT_MIN_M",
    "HEADER",
    "MIN_LAUNCH_GAP_M",
    "read_scenario",
    "write_scenario",
]

HEADER = ("kind", "name", "lat", "lon", "alt")
ALT_MIN_M = -1_000.0
"""Lowest ``alt`` accepted (missions/README.md): below any land AMSL, 1 km below home."""
ALT_MAX_M = 10_000.0
"""Highest ``alt`` accepted (missions/README.md): above Everest, far above any UAV."""
KINDS = ("home", "target", "anchor", "launch")
MIN_LAUNCH_GAP_M = 1.0
"""Closest two launch rows may be (m): two vehicles cannot stand on one spot."""
# Universal newlines, as open() and the csv module read them. str.splitlines
# would also break at VT, FF, FS, GS, RS, NEL, U+2028 and U+2029, cutting a
# row in two where a name holds one: those stay in the row and are refused
# by the name rule, with their column.
_LINE_BREAK = re.compile("\r\n|\r|\n")
_NOT_LINE_ENDS = frozenset("\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029")


@dataclass(frozen=True, slots=True)
class _Field:
    text: str
    col: int  # 1-based character column of the field's first character
    raw: str = ""  # the field as written, padding included
    raw_col: int = 0  # 1-based column of raw's first character


@dataclass(frozen=True, slots=True)
class _Row:
    line: int
    kind: str
    fields: tuple[_Field, ...]


def _decode(data: bytes, source: str) -> str:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        before = data[: err.start]
        line = before.count(b"\n") + 1
        col = err.start - (before.rfind(b"\n") + 1) + 1
        raise InvalidScenarioError(
            f"byte 0x{data[err.start]:02x} is not valid UTF-8; "
            "save the file as UTF-8 (Excel: 'CSV UTF-8')",
            source=source,
            line=line,
            col=col,
        ) from None
    return text.removeprefix("\ufeff")


def _split(raw: str) -> tuple[_Field, ...]:
    body = raw.split("#", 1)[0]
    fields: list[_Field] = []
    start = 0
    for part in body.split(","):
        lead = len(part) - len(part.lstrip())
        fields.append(_Field(part.strip(), start + lead + 1, part, start + 1))
        start += len(part) + 1
    return tuple(fields)


def _check_name(f: _Field, source: str, line: int) -> None:
    """Refuse a name that breaks :data:`planner.types.NAME_RULE`, at its column.

    The raw field is checked (only spaces and tabs around it are padding), so
    a control character that ``str.strip`` would drop is refused too.
    """
    body = f.raw.strip(" \t")
    problem = name_problem(body)
    if problem is None:
        return
    index, what = problem
    lead = len(f.raw) - len(f.raw.lstrip(" \t"))
    raise InvalidScenarioError(
        f"name {body!r} holds {what}; {NAME_RULE}: retype the name",
        source=source,
        line=line,
        col=f.raw_col + lead + index,
    )


def _number(
    f: _Field, what: str, source: str, line: int, *, default: float | None = None
) -> float:
    if not f.text and default is not None:
        return default
    try:
        value = float(f.text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise InvalidScenarioError(
            f"{what} {f.text!r} is not a number; write decimal degrees or metres "
            "such as 47.3977",
            source=source,
            line=line,
            col=f.col,
        )
    return value


def _point(row: _Row, source: str) -> GeoPoint:
    lat_f, lon_f = row.fields[2], row.fields[3]
    lat = _number(lat_f, "latitude", source, row.line)
    lon = _number(lon_f, "longitude", source, row.line)
    alt_f = row.fields[4] if len(row.fields) > 4 else _Field("", 0)
    alt = _number(alt_f, "altitude", source, row.line, default=0.0)
    if not -90.0 <= lat <= 90.0:
        raise InvalidScenarioError(
            f"latitude {lat_f.text} is outside -90..90; check that lat and lon "
            "are not swapped",
            source=source,
            line=row.line,
            col=lat_f.col,
        )
    if not -180.0 <= lon <= 180.0:
        raise InvalidScenarioError(
            f"longitude {lon_f.text} is outside -180..180; use decimal degrees",
            source=source,
            line=row.line,
            col=lon_f.col,
        )
    if not ALT_MIN_M <= alt <= ALT_MAX_M:
        raise InvalidScenarioError(
            f"altitude {alt_f.text} is outside {ALT_MIN_M:g}..{ALT_MAX_M:g} m; "
            "write metres (AMSL for home, above home otherwise)",
            source=source,
            line=row.line,
            col=alt_f.col,
        )
    return GeoPoint(lat_deg=lat, lon_deg=lon, alt_m=alt)


def _rows(text: str, source: str) -> list[_Row]:
    header_seen = False
    rows: list[_Row] = []
    for number, raw in enumerate(_LINE_BREAK.split(text), start=1):
        fields = _split(raw)
        if len(fields) == 1 and not fields[0].text:
            continue  # blank or comment-only line
        if not header_seen:
            names = tuple(f.text.lower() for f in fields)
            if names != HEADER:
                shown = ",".join(f.text for f in fields)
                if len(shown) > 60:  # one line: not a whole file without line ends
                    shown = shown[:60] + "..."
                odd = next((c for c in raw if c in _NOT_LINE_ENDS), None)
                hint = (
                    f" (U+{ord(odd):04X} does not end a line: use LF, CRLF or CR)"
                    if odd is not None
                    else ""
                )
                raise InvalidScenarioError(
                    f"header is {shown!r}; the first line must be "
                    f"'{','.join(HEADER)}'{hint}",
                    source=source,
                    line=number,
                    col=1,
                )
            header_seen = True
            continue
        if len(fields) < 4:
            raise InvalidScenarioError(
                f"{len(fields)} columns, expected 5 ({','.join(HEADER)}); "
                "add the missing values",
                source=source,
                line=number,
                col=len(raw.split("#", 1)[0].rstrip()) + 1,
            )
        if len(fields) > 5:
            raise InvalidScenarioError(
                f"{len(fields)} columns, expected 5 ({','.join(HEADER)}); "
                "remove the extra values",
                source=source,
                line=number,
                col=fields[5].col,
            )
        kind = fields[0].text.lower()
        if kind not in KINDS:
            raise InvalidScenarioError(
                f"unknown kind {fields[0].text!r}; use one of {', '.join(KINDS)}",
                source=source,
                line=number,
                col=fields[0].col,
            )
        _check_name(fields[1], source, number)
        if not fields[1].text:
            raise InvalidScenarioError(
                "empty name; give every row a name",
                source=source,
                line=number,
                col=fields[1].col,
            )
        rows.append(_Row(number, kind, fields))
    if not header_seen:
        raise InvalidScenarioError(
            f"the file is empty; it needs the header '{','.join(HEADER)}', "
            "a home row and target rows",
            source=source,
            line=1,
            col=1,
        )
    return rows


def read_scenario(
    data: bytes, *, source: str = "<csv>", home: GeoPoint | None = None
) -> Scenario:
    """Parse a targets CSV.

    Parameters
    ----------
    data
        The file's bytes (decoded here so encoding errors carry a position).
    source
        The file name used in error messages.
    home
        Overrides (and makes optional) the CSV's ``home`` row (``--home``).

    Raises
    ------
    InvalidScenarioError
        With ``source``, ``line`` and ``col`` set, for any malformed input.
    """
    text = _decode(data, source)
    rows = _rows(text, source)
    csv_home: GeoPoint | None = None
    home_line = 0
    targets: dict[str, tuple[_Row, GeoPoint]] = {}
    anchors: dict[str, list[tuple[_Row, GeoPoint]]] = {}
    launches: list[LaunchPoint] = []
    for row in rows:
        point = _point(row, source)
        name = row.fields[1].text
        if row.kind == "home":
            if home_line:
                raise InvalidScenarioError(
                    f"a second home row (the first is on line {home_line}); "
                    "keep exactly one",
                    source=source,
                    line=row.line,
                    col=row.fields[0].col,
                )
            csv_home, home_line = point, row.line
        elif row.kind == "target":
            if name in targets:
                raise InvalidScenarioError(
                    f"target name {name!r} is already used on line "
                    f"{targets[name][0].line}; names must be unique",
                    source=source,
                    line=row.line,
                    col=row.fields[1].col,
                )
            targets[name] = (row, point)
        elif row.kind == "launch":
            _launch_row(row, point, launches, source)
        else:
            anchors.setdefault(name, []).append((row, point))
    if home is None:
        if csv_home is None:
            raise InvalidScenarioError(
                "no home row; add 'home,NAME,LAT,LON,ALT' or pass --home LAT,LON[,ALT]",
                source=source,
                line=1,
                col=1,
            )
        home = csv_home
    for name, given in anchors.items():
        if name not in targets:
            row = given[0][0]
            raise InvalidScenarioError(
                f"anchor row names target {name!r}, which has no target row; "
                "add the target or fix the name",
                source=source,
                line=row.line,
                col=row.fields[1].col,
            )
        if len(given) != 3:
            row = given[3][0] if len(given) > 3 else targets[name][0]
            lines = ", ".join(str(r.line) for r, _ in given)
            rows_word = "row (line" if len(given) == 1 else "rows (lines"
            raise InvalidScenarioError(
                f"target {name!r} has {len(given)} anchor {rows_word} {lines}); "
                "give exactly 3 or none",
                source=source,
                line=row.line,
                col=row.fields[0].col,
            )
    if not targets:
        raise InvalidScenarioError(
            "no target rows; add at least one 'target,NAME,LAT,LON,ALT'",
            source=source,
            line=rows[-1].line if rows else 1,
            col=1,
        )
    built = tuple(
        Target(
            name=name,
            beacon=beacon,
            position=point,
            anchors=tuple(p for _, p in anchors.get(name, ())),
            line=row.line,
            anchor_lines=tuple(r.line for r, _ in anchors.get(name, ())),
        )
        for beacon, (name, (row, point)) in enumerate(targets.items(), start=1)
    )
    return Scenario(home=home, targets=built, launch=tuple(launches))


def _launch_row(
    row: _Row, point: GeoPoint, launches: list[LaunchPoint], source: str
) -> None:
    """A ``launch,SYSID,LAT,LON,ALT`` row: a sysid 1..255, once, and apart from
    every earlier launch row by at least :data:`MIN_LAUNCH_GAP_M`."""
    f = row.fields[1]
    if not f.text.isdigit() or not 1 <= int(f.text) <= 255:
        raise InvalidScenarioError(
            f"launch name {f.text!r} is not a sysid 1..255; name the vehicle "
            "by its MAVLink system id",
            source=source,
            line=row.line,
            col=f.col,
        )
    sysid = int(f.text)
    for p in launches:
        if p.sysid == sysid:
            raise InvalidScenarioError(
                f"sysid {sysid} already has a launch row on line {p.line}; "
                "give each vehicle one",
                source=source,
                line=row.line,
                col=f.col,
            )
        gap = _ground_distance_m(p.position, point)
        if gap < MIN_LAUNCH_GAP_M:
            raise InvalidScenarioError(
                f"launch point of sysid {sysid} is {gap:.2f} m from sysid "
                f"{p.sysid}'s (line {p.line}); keep them at least "
                f"{MIN_LAUNCH_GAP_M:g} m apart",
                source=source,
                line=row.line,
                col=row.fields[2].col,
            )
    launches.append(LaunchPoint(sysid=sysid, position=point, line=row.line))


def _ground_distance_m(a: GeoPoint, b: GeoPoint) -> float:
    """Equirectangular distance (m): exact enough at launch-grid scale (metres)."""
    r = 6_371_008.8
    lat = math.radians((a.lat_deg + b.lat_deg) / 2)
    dn = math.radians(b.lat_deg - a.lat_deg) * r
    de = math.radians(b.lon_deg - a.lon_deg) * r * math.cos(lat)
    return math.hypot(dn, de)


def _fmt(value: float) -> str:
    return f"{value:.8f}".rstrip("0").rstrip(".") if value else "0"


def write_scenario(scenario: Scenario, *, comment: str = "") -> str:
    """The CSV text of a scenario (what :func:`read_scenario` reads back)."""
    lines = [f"# {c}" for c in comment.splitlines()] if comment else []
    lines.append(",".join(HEADER))
    h = scenario.home
    lines.append(f"home,home,{_fmt(h.lat_deg)},{_fmt(h.lon_deg)},{_fmt(h.alt_m)}")
    for t in scenario.targets:
        p = t.position
        lines.append(
            f"target,{t.name},{_fmt(p.lat_deg)},{_fmt(p.lon_deg)},{_fmt(p.alt_m)}"
        )
    for t in scenario.targets:
        for a in t.anchors:
            lines.append(
                f"anchor,{t.name},{_fmt(a.lat_deg)},{_fmt(a.lon_deg)},{_fmt(a.alt_m)}"
            )
    for lp in scenario.launch:
        q = lp.position
        lines.append(
            f"launch,{lp.sysid},{_fmt(q.lat_deg)},{_fmt(q.lon_deg)},{_fmt(q.alt_m)}"
        )
    return "\n".join(lines) + "\n"
