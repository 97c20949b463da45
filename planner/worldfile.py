"""``world.json``, the simulator's ground truth: its one reader and writer.

Schema (version 1; every key required unless marked optional)::

    {
      "format": "uav-trilat-world",
      "version": 1,
      "home": {"lat_deg": 47.397742, "lon_deg": 8.545594, "alt_m": 488.0},
      "beacons": [
        {"number": 1, "name": "T01", "lat_deg": 47.4012, "lon_deg": 8.5521, "alt_m": 0.0}
      ],
      "radio": {"p0_dbm": -40.0, "d0_m": 1.0, "exponent": 2.0},
      "shadowing_sigma_db": 0.0,
      "quantization_db": null,
      "range_m": 1000.0,
      "seed": 0,
      "launch": [{"sysid": 1, "lat_deg": 47.39776, "lon_deg": 8.54557, "alt_m": 0.0}],
      "shadowing_corr_m": 30.0,
      "fading_sigma_db": 2.0,
      "sensitivity_dbm": -115.0,
      "p0_sigma_db": 1.0,
      "exponent_sigma": 0.05,
      "sortie": 1
    }

``home.alt_m`` is AMSL metres; a beacon's ``alt_m`` is metres above home.
``launch`` (optional) places vehicle ``sysid`` there at boot, its
HOME_POSITION (``alt_m`` above home); a vehicle not listed boots at ``home``.
The last five keys (optional, each a number, or ``null`` for
``shadowing_corr_m`` and ``sensitivity_dbm``) are the realistic radio
(:class:`planner.types.World`, ``sitl.radio``); without them the radio is
eq. 1 with i.i.d. shadowing. ``sortie`` (optional integer >= 0, default 0)
counts earlier flights over the same world: a later sortie draws its
per-sample noise from its own streams (``gcs refine`` writes it).
Unknown keys are rejected so a typo never passes silently.

The gcs (``gcs plan --world``, ``gcs locate``, ``gcs refine``) and the
simulator (``sitl.world``, which only adds reading the file) both read it
here, into one :class:`planner.types.World`; this module imports only
:mod:`planner.types` and :mod:`planner.errors`, so the simulator may use it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any, TypeVar

from planner.errors import InvalidScenarioError
from planner.jsontext import decode_json
from planner.types import (
    NAME_RULE,
    Beacon,
    GeoPoint,
    LaunchPoint,
    PathLossModel,
    World,
    name_problem,
)

__all__ = [
    "WORLD_FORMAT",
    "WORLD_VERSION",
    "dump_world",
    "load_world",
    "parse_world",
    "world_to_dict",
]

_T = TypeVar("_T")

WORLD_FORMAT = "uav-trilat-world"
WORLD_VERSION = 1

# The optional radio keys and their defaults: a key at its default is not
# written, so a world without them keeps its bytes.
_RADIO_OPTIONAL: Mapping[str, float | None] = MappingProxyType(
    {
        "shadowing_corr_m": None,
        "fading_sigma_db": 0.0,
        "sensitivity_dbm": None,
        "p0_sigma_db": 0.0,
        "exponent_sigma": 0.0,
    }
)
_TOP_KEYS = {
    "format",
    "version",
    "home",
    "beacons",
    "radio",
    "shadowing_sigma_db",
    "quantization_db",
    "range_m",
    "seed",
}
_NULLABLE_KEYS = {k for k, v in _RADIO_OPTIONAL.items() if v is None}
_OPTIONAL_TOP_KEYS = {"launch", "sortie", *_RADIO_OPTIONAL}
_POINT_KEYS = {"lat_deg", "lon_deg", "alt_m"}
_BEACON_KEYS = {"number", "name", *_POINT_KEYS}
_RADIO_KEYS = {"p0_dbm", "d0_m", "exponent"}
_LAUNCH_KEYS = {"sysid", *_POINT_KEYS}


# -- writing -----------------------------------------------------------------------


def _point_dict(p: GeoPoint) -> dict[str, float]:
    return {"lat_deg": p.lat_deg, "lon_deg": p.lon_deg, "alt_m": p.alt_m}


def world_to_dict(world: World) -> dict[str, Any]:
    """The JSON-ready structure of ``world.json`` (the schema above)."""
    return {
        "format": WORLD_FORMAT,
        "version": WORLD_VERSION,
        "home": _point_dict(world.home),
        "beacons": [
            {"number": b.number, "name": b.name, **_point_dict(b.position)}
            for b in world.beacons
        ],
        "radio": {
            "p0_dbm": world.radio.p0_dbm,
            "d0_m": world.radio.d0_m,
            "exponent": world.radio.exponent,
        },
        "shadowing_sigma_db": world.shadowing_sigma_db,
        "quantization_db": world.quantization_db,
        "range_m": world.range_m,
        "seed": world.seed,
        # Written only when there are launch points, so older worlds keep
        # their bytes; alt_m above home, like a beacon's.
        **(
            {
                "launch": [
                    {"sysid": p.sysid, **_point_dict(p.position)} for p in world.launch
                ]
            }
            if world.launch
            else {}
        ),
        # A later sortie's noise streams (written only then: first-flight
        # worlds keep their bytes).
        **({"sortie": world.sortie} if world.sortie else {}),
        # The realistic radio's keys, each only when not at its default.
        **{
            key: getattr(world, key)
            for key, default in _RADIO_OPTIONAL.items()
            if getattr(world, key) != default
        },
    }


def dump_world(world: World) -> str:
    """``world.json`` text: version 1, full float precision, 2-space indent, LF."""
    return (
        json.dumps(world_to_dict(world), indent=2, ensure_ascii=False, allow_nan=False)
        + "\n"
    )


# -- reading -----------------------------------------------------------------------


def load_world(text: str, *, source: str = "world.json") -> World:
    """Read ``world.json`` text (:func:`parse_world` after decoding the JSON).

    Raises
    ------
    InvalidScenarioError
        Not JSON (names the line and column), or :func:`parse_world`'s.
    """
    try:
        data = decode_json(text)
    except json.JSONDecodeError as err:
        raise InvalidScenarioError(
            f"not valid JSON ({err.msg})", source=source, line=err.lineno, col=err.colno
        ) from None
    return parse_world(data, source=source)


def parse_world(data: Any, *, source: str = "world.json") -> World:
    """Validate decoded JSON ``data`` against the schema and build a
    :class:`planner.types.World`.

    Raises
    ------
    InvalidScenarioError
        Another format or version, a missing, unknown or bad key; ``source``
        is the file and ``field`` the key's path (``beacons[2].lat_deg``).
    """
    read = _Reader(source)
    optional = _OPTIONAL_TOP_KEYS & (data.keys() if isinstance(data, dict) else set())
    top = read.object(data, "(top level)", _TOP_KEYS | optional)
    if top["format"] != WORLD_FORMAT:
        raise read.fail("format", f"is {top['format']!r}, expected {WORLD_FORMAT!r}")
    version = read.integer(top["version"], "version")
    if version != WORLD_VERSION:
        raise read.fail(
            "version", f"is {version}; only version {WORLD_VERSION} is read"
        )
    home = read.point(top["home"], "home", _POINT_KEYS)
    beacons_raw = top["beacons"]
    if not isinstance(beacons_raw, list):
        raise read.fail("beacons", "must be a list")
    beacons = []
    for i, raw in enumerate(beacons_raw):
        where = f"beacons[{i}]"
        obj = read.object(raw, where, _BEACON_KEYS)
        number = read.integer(obj["number"], f"{where}.number")
        if number < 1:
            raise read.fail(f"{where}.number", f"{number} must be >= 1")
        name = obj["name"]
        if not isinstance(name, str) or not name:
            raise read.fail(f"{where}.name", "must be a non-empty string")
        problem = name_problem(name)
        if problem is not None:
            raise read.fail(
                f"{where}.name", f"{name!r} holds {problem[1]}; {NAME_RULE}"
            )
        beacons.append(
            Beacon(number=number, name=name, position=read.point(obj, where, None))
        )
    launch_raw = top.get("launch", [])
    if not isinstance(launch_raw, list):
        raise read.fail("launch", "must be a list")
    launch = []
    for i, raw in enumerate(launch_raw):
        where = f"launch[{i}]"
        obj = read.object(raw, where, _LAUNCH_KEYS)
        sysid = read.integer(obj["sysid"], f"{where}.sysid")
        position = read.point(obj, where, _LAUNCH_KEYS)
        launch.append(read.built(where, LaunchPoint, sysid=sysid, position=position))
    radio_obj = read.object(top["radio"], "radio", _RADIO_KEYS)
    radio = read.built(
        "radio",
        PathLossModel,
        p0_dbm=read.number(radio_obj["p0_dbm"], "radio.p0_dbm"),
        d0_m=read.number(radio_obj["d0_m"], "radio.d0_m"),
        exponent=read.number(radio_obj["exponent"], "radio.exponent"),
    )
    q_raw = top["quantization_db"]

    def opt(key: str) -> float | None:
        raw = top.get(key)
        return None if raw is None and key in _NULLABLE_KEYS else read.number(raw, key)

    def spread(key: str) -> float:
        return read.number(top[key], key) if key in top else 0.0

    return read.built(
        "(world)",
        World,
        home=home,
        beacons=tuple(beacons),
        radio=radio,
        shadowing_sigma_db=read.number(top["shadowing_sigma_db"], "shadowing_sigma_db"),
        quantization_db=None
        if q_raw is None
        else read.number(q_raw, "quantization_db"),
        range_m=read.number(top["range_m"], "range_m"),
        seed=read.integer(top["seed"], "seed"),
        launch=tuple(launch),
        shadowing_corr_m=opt("shadowing_corr_m"),
        fading_sigma_db=spread("fading_sigma_db"),
        sensitivity_dbm=opt("sensitivity_dbm"),
        p0_sigma_db=spread("p0_sigma_db"),
        exponent_sigma=spread("exponent_sigma"),
        sortie=read.integer(top["sortie"], "sortie") if "sortie" in top else 0,
    )


class _Reader:
    """Checks of one document's values; each error names ``source`` and the field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, field: str, what: str) -> InvalidScenarioError:
        return InvalidScenarioError(what, source=self.source, field=field)

    def built(self, field: str, kind: Callable[..., _T], **values: Any) -> _T:
        """``kind(**values)``, its own validation error named by ``field``."""
        try:
            return kind(**values)
        except InvalidScenarioError as err:
            raise self.fail(field, err.message) from None

    def object(self, raw: Any, where: str, keys: set[str] | None) -> Mapping[str, Any]:
        if not isinstance(raw, dict):
            raise self.fail(where, "must be a JSON object")
        if keys is not None:
            missing = sorted(keys - raw.keys())
            if missing:
                raise self.fail(where, f"missing key(s) {', '.join(missing)}")
            extra = sorted(raw.keys() - keys)
            if extra:
                raise self.fail(where, f"unknown key(s) {', '.join(extra)}")
        return raw

    def number(self, raw: Any, where: str) -> float:
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise self.fail(where, f"must be a number, got {raw!r}")
        value = float(raw)
        if not math.isfinite(value):
            raise self.fail(where, "must be finite")
        return value

    def integer(self, raw: Any, where: str) -> int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise self.fail(where, f"must be an integer, got {raw!r}")
        return raw

    def point(self, raw: Any, where: str, keys: set[str] | None) -> GeoPoint:
        obj = self.object(raw, where, keys)
        for k in sorted(_POINT_KEYS):
            if k not in obj:
                raise self.fail(where, f"missing key {k}")
        return self.built(
            where,
            GeoPoint,
            lat_deg=self.number(obj["lat_deg"], f"{where}.lat_deg"),
            lon_deg=self.number(obj["lon_deg"], f"{where}.lon_deg"),
            alt_m=self.number(obj["alt_m"], f"{where}.alt_m"),
        )
