"""The ``--world`` file: ground truth for the RSSI payload.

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
(:class:`planner.types.World`, :mod:`sitl.radio`); without them the radio is
eq. 1 with i.i.d. shadowing. ``sortie`` (optional integer >= 0, default 0)
counts earlier flights over the same world: a later sortie draws its
per-sample noise from its own streams (``gcs refine`` writes it).
Unknown keys are rejected so a typo never passes silently.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from planner.errors import InvalidScenarioError
from planner.types import (
    NAME_RULE,
    Beacon,
    GeoPoint,
    LaunchPoint,
    PathLossModel,
    World,
    name_problem,
)
from sitl.errors import WorldFileError

__all__ = [
    "WORLD_FORMAT",
    "WORLD_VERSION",
    "load_world",
    "parse_world",
]

WORLD_FORMAT = "uav-trilat-world"
WORLD_VERSION = 1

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
_RADIO_OPTIONAL_KEYS = {
    "shadowing_corr_m",
    "fading_sigma_db",
    "sensitivity_dbm",
    "p0_sigma_db",
    "exponent_sigma",
}
_NULLABLE_KEYS = {"shadowing_corr_m", "sensitivity_dbm"}
_OPTIONAL_TOP_KEYS = {"launch", "sortie", *_RADIO_OPTIONAL_KEYS}
_POINT_KEYS = {"lat_deg", "lon_deg", "alt_m"}
_BEACON_KEYS = {"number", "name", *_POINT_KEYS}
_RADIO_KEYS = {"p0_dbm", "d0_m", "exponent"}
_LAUNCH_KEYS = {"sysid", *_POINT_KEYS}


def load_world(path: str | Path) -> World:
    """Read and validate a world file.

    Raises
    ------
    WorldFileError
        If the file cannot be read, is not JSON, or breaks the schema; the
        message names the file and the field.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise WorldFileError(source, "(file)", f"cannot read: {err.strerror}") from err
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise WorldFileError(
            source, "(json)", f"not JSON at line {err.lineno} column {err.colno}"
        ) from err
    return parse_world(data, source=source)


def parse_world(data: Any, *, source: str = "<world>") -> World:
    """Validate decoded JSON ``data`` and build a :class:`planner.types.World`."""
    optional = _OPTIONAL_TOP_KEYS & (data.keys() if isinstance(data, dict) else set())
    top = _object(data, source, "(top level)", _TOP_KEYS | optional)
    if top["format"] != WORLD_FORMAT:
        raise WorldFileError(
            source, "format", f"is {top['format']!r}, expected {WORLD_FORMAT!r}"
        )
    version = _int(top["version"], source, "version")
    if version != WORLD_VERSION:
        raise WorldFileError(
            source, "version", f"is {version}; this simulator reads version 1"
        )
    home = _point(top["home"], source, "home", _POINT_KEYS)
    beacons_raw = top["beacons"]
    if not isinstance(beacons_raw, list):
        raise WorldFileError(source, "beacons", "must be a list")
    beacons = []
    for i, raw in enumerate(beacons_raw):
        where = f"beacons[{i}]"
        obj = _object(raw, source, where, _BEACON_KEYS)
        number = _int(obj["number"], source, f"{where}.number")
        if number < 1:
            raise WorldFileError(source, f"{where}.number", f"{number} must be >= 1")
        name = obj["name"]
        if not isinstance(name, str) or not name:
            raise WorldFileError(source, f"{where}.name", "must be a non-empty string")
        problem = name_problem(name)
        if problem is not None:
            raise WorldFileError(
                source, f"{where}.name", f"{name!r} holds {problem[1]}; {NAME_RULE}"
            )
        beacons.append(
            Beacon(number=number, name=name, position=_point(obj, source, where, None))
        )
    launch_raw = top.get("launch", [])
    if not isinstance(launch_raw, list):
        raise WorldFileError(source, "launch", "must be a list")
    launch = []
    for i, raw in enumerate(launch_raw):
        where = f"launch[{i}]"
        obj = _object(raw, source, where, _LAUNCH_KEYS)
        sysid = _int(obj["sysid"], source, f"{where}.sysid")
        try:
            launch.append(
                LaunchPoint(
                    sysid=sysid, position=_point(obj, source, where, _LAUNCH_KEYS)
                )
            )
        except InvalidScenarioError as err:
            raise WorldFileError(source, where, str(err)) from err
    radio_obj = _object(top["radio"], source, "radio", _RADIO_KEYS)
    q_raw = top["quantization_db"]
    quant = None if q_raw is None else _num(q_raw, source, "quantization_db")
    try:
        radio = PathLossModel(
            p0_dbm=_num(radio_obj["p0_dbm"], source, "radio.p0_dbm"),
            d0_m=_num(radio_obj["d0_m"], source, "radio.d0_m"),
            exponent=_num(radio_obj["exponent"], source, "radio.exponent"),
        )
    except InvalidScenarioError as err:
        raise WorldFileError(source, "radio", str(err)) from err

    def opt(key: str) -> float | None:
        raw = top.get(key)
        return None if raw is None and key in _NULLABLE_KEYS else _num(raw, source, key)

    def spread(key: str) -> float:
        return _num(top[key], source, key) if key in top else 0.0

    try:
        return World(
            home=home,
            beacons=tuple(beacons),
            radio=radio,
            shadowing_sigma_db=_num(
                top["shadowing_sigma_db"], source, "shadowing_sigma_db"
            ),
            quantization_db=quant,
            range_m=_num(top["range_m"], source, "range_m"),
            seed=_int(top["seed"], source, "seed"),
            launch=tuple(launch),
            shadowing_corr_m=opt("shadowing_corr_m"),
            fading_sigma_db=spread("fading_sigma_db"),
            sensitivity_dbm=opt("sensitivity_dbm"),
            p0_sigma_db=spread("p0_sigma_db"),
            exponent_sigma=spread("exponent_sigma"),
            sortie=_int(top["sortie"], source, "sortie") if "sortie" in top else 0,
        )
    except InvalidScenarioError as err:
        raise WorldFileError(source, "(world)", str(err)) from err


def _object(
    raw: Any, source: str, where: str, keys: set[str] | None
) -> Mapping[str, Any]:
    if not isinstance(raw, dict):
        raise WorldFileError(source, where, "must be a JSON object")
    if keys is not None:
        missing = sorted(keys - raw.keys())
        if missing:
            raise WorldFileError(source, where, f"missing key(s) {', '.join(missing)}")
        extra = sorted(raw.keys() - keys)
        if extra:
            raise WorldFileError(source, where, f"unknown key(s) {', '.join(extra)}")
    return raw


def _num(raw: Any, source: str, where: str) -> float:
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise WorldFileError(source, where, f"must be a number, got {raw!r}")
    value = float(raw)
    if not math.isfinite(value):
        raise WorldFileError(source, where, "must be finite")
    return value


def _int(raw: Any, source: str, where: str) -> int:
    if isinstance(raw, bool) or not isinstance(raw, int):
        raise WorldFileError(source, where, f"must be an integer, got {raw!r}")
    return raw


def _point(raw: Any, source: str, where: str, keys: set[str] | None) -> GeoPoint:
    obj = _object(raw, source, where, keys)
    for k in _POINT_KEYS:
        if k not in obj:
            raise WorldFileError(source, where, f"missing key {k}")
    try:
        return GeoPoint(
            lat_deg=_num(obj["lat_deg"], source, f"{where}.lat_deg"),
            lon_deg=_num(obj["lon_deg"], source, f"{where}.lon_deg"),
            alt_m=_num(obj["alt_m"], source, f"{where}.alt_m"),
        )
    except InvalidScenarioError as err:
        raise WorldFileError(source, where, str(err)) from err
