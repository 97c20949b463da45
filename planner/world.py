"""The simulator's ground truth, ``world.json``, built from a scenario.

:func:`world_from_scenario` places each beacon at its target's CSV position,
optionally moved horizontally by a seeded displacement (the paper's targets
are only coarsely known: "the precise positions of these sensors are unknown",
Sec. III-A), and records the transmit parameters (eq. 1) and the noise the
simulator's payload adds. :func:`dump_world` writes the version-1 schema that
``sitl/world.py`` parses (documented in ``docs/sitl.md``); the planner does
not import the simulator, and a test round-trips the text through its parser.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from planner.crlb import RadioModel
from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.types import (
    NAME_RULE,
    RADIO_RANGE_M,
    Beacon,
    GeoPoint,
    LaunchPoint,
    PathLossModel,
    Scenario,
    World,
    name_problem,
)

__all__ = [
    "RADIO_PRESETS",
    "WORLD_FORMAT",
    "WORLD_VERSION",
    "RadioPreset",
    "dump_world",
    "load_world",
    "preset_model",
    "radio_preset",
    "with_radio",
    "world_from_scenario",
    "world_to_dict",
]

WORLD_FORMAT = "uav-trilat-world"
WORLD_VERSION = 1
# Separates the displacement stream from the simulator's noise streams, which
# are seeded (seed, sysid) with sysid in 1..255.
_DISPLACEMENT_STREAM = 1_000_003


@dataclass(frozen=True, slots=True, kw_only=True)
class RadioPreset:
    """The radio fields of a :class:`~planner.types.World` that ``--radio``
    sets (their meaning there)."""

    shadowing_sigma_db: float = 0.0
    shadowing_corr_m: float | None = None
    fading_sigma_db: float = 0.0
    quantization_db: float | None = None
    sensitivity_dbm: float | None = None
    p0_sigma_db: float = 0.0
    exponent_sigma: float = 0.0


RADIO_PRESETS: Mapping[str, RadioPreset] = MappingProxyType(
    {
        "exact": RadioPreset(),
        # Open-terrain air-to-ground line of sight at ~100 m (docs/sitl.md,
        # "Radio model"): shadowing of 1 dB decorrelating over 30 m, 2 dB of
        # per-sample fading, a 1 dB receiver step and the -115 dBm floor of a
        # sub-GHz beacon receiver, and
        # beacons whose P0 and exponent are known to 1 dB and 0.05.
        "realistic": RadioPreset(
            shadowing_sigma_db=1.0,
            shadowing_corr_m=30.0,
            fading_sigma_db=2.0,
            quantization_db=1.0,
            sensitivity_dbm=-115.0,
            p0_sigma_db=1.0,
            exponent_sigma=0.05,
        ),
    }
)
"""``--radio NAME``: ``exact`` is eq. 1 as is, ``realistic`` every effect."""

# The optional radio keys of world.json and their defaults: a key at its
# default is not written, so a world without them keeps its bytes.
_RADIO_OPTIONAL: Mapping[str, float | None] = MappingProxyType(
    {
        "shadowing_corr_m": None,
        "fading_sigma_db": 0.0,
        "sensitivity_dbm": None,
        "p0_sigma_db": 0.0,
        "exponent_sigma": 0.0,
    }
)


def radio_preset(name: str) -> RadioPreset:
    """The preset ``name`` of :data:`RADIO_PRESETS`.

    Raises
    ------
    InvalidScenarioError
        An unknown preset (the message lists the known ones).
    """
    if name not in RADIO_PRESETS:
        raise InvalidScenarioError(
            f"unknown radio preset {name!r}; known: {', '.join(RADIO_PRESETS)}"
        )
    return RADIO_PRESETS[name]


def preset_model(
    name: str,
    path_loss: PathLossModel = PathLossModel(),  # noqa: B008 - frozen, harmless
) -> RadioModel:
    """The estimator's :class:`~planner.crlb.RadioModel` of preset ``name``
    around the nominal ``path_loss`` (what ``gcs plan`` predicts with)."""
    p = radio_preset(name)
    return RadioModel(
        path_loss=path_loss,
        shadowing_db=p.shadowing_sigma_db,
        shadowing_corr_m=p.shadowing_corr_m,
        fading_db=p.fading_sigma_db,
        quantization_db=p.quantization_db,
        p0_sigma_db=p.p0_sigma_db,
        exponent_sigma=p.exponent_sigma,
        sensitivity_dbm=p.sensitivity_dbm,
    )


def with_radio(
    world: World, preset: str, *, shadowing_sigma_db: float | None = None
) -> World:
    """``world`` with the radio fields of ``preset`` (:func:`radio_preset`);
    ``shadowing_sigma_db``, when given, replaces the preset's shadowing sigma.

    Raises
    ------
    InvalidScenarioError
        An unknown preset or an invalid value.
    """
    p = radio_preset(preset)
    return replace(
        world,
        shadowing_sigma_db=p.shadowing_sigma_db
        if shadowing_sigma_db is None
        else shadowing_sigma_db,
        shadowing_corr_m=p.shadowing_corr_m,
        fading_sigma_db=p.fading_sigma_db,
        quantization_db=p.quantization_db,
        sensitivity_dbm=p.sensitivity_dbm,
        p0_sigma_db=p.p0_sigma_db,
        exponent_sigma=p.exponent_sigma,
    )


def world_from_scenario(
    scenario: Scenario,
    *,
    displacement_m: float = 0.0,
    seed: int = 0,
    radio: PathLossModel = PathLossModel(),  # noqa: B008 - frozen, harmless
    shadowing_sigma_db: float = 0.0,
    quantization_db: float | None = None,
    range_m: float = RADIO_RANGE_M,
    launch_points: Mapping[int, GeoPoint] | None = None,
    shadowing_corr_m: float | None = None,
    fading_sigma_db: float = 0.0,
    sensitivity_dbm: float | None = None,
    p0_sigma_db: float = 0.0,
    exponent_sigma: float = 0.0,
) -> World:
    """True beacon positions = CSV positions, each moved ``displacement_m`` metres.

    Parameters
    ----------
    scenario
        Home and targets; beacon ``number`` = the target's 1-based CSV order
        (:attr:`planner.types.Target.beacon`), its height the CSV ``alt``.
    displacement_m
        Horizontal distance between each CSV position and the true one, in a
        direction drawn uniformly at random for each target (exactly this
        distance, so the truth-comparison numbers are interpretable). 0 puts
        the beacons at the CSV positions.
    seed
        Seeds the directions (stream ``(seed, 1000003)``) and is written to the
        world as the simulator's noise seed (its streams are ``(seed, sysid)``).
    radio, shadowing_sigma_db, quantization_db, range_m
        Eq. 1 parameters, log-normal shadowing sigma dB per sample, rounding step
        (dB) and hearing range (m, 3-D) of the payload.
    shadowing_corr_m, fading_sigma_db, sensitivity_dbm, p0_sigma_db, exponent_sigma
        The realistic radio (:class:`~planner.types.World`; a preset's values
        from :func:`radio_preset`).

    Raises
    ------
    InvalidScenarioError
        A negative or non-finite displacement, or invalid noise parameters.
    """
    if not math.isfinite(displacement_m) or displacement_m < 0:
        raise InvalidScenarioError(
            f"--truth-offset-m must be >= 0 metres, got {displacement_m!r}"
        )
    rng = np.random.default_rng([seed, _DISPLACEMENT_STREAM])
    beacons = []
    for t in scenario.targets:
        # Always draw, so a target's direction does not depend on the offset.
        angle = float(rng.uniform(0.0, 2.0 * math.pi))
        pos = t.position
        if displacement_m > 0:
            # Move in the target's own tangent plane at its own height.
            local = LocalFrame(
                GeoPoint(
                    lat_deg=pos.lat_deg,
                    lon_deg=pos.lon_deg,
                    alt_m=scenario.home.alt_m + pos.alt_m,
                )
            )
            moved = local.to_geodetic(
                [displacement_m * math.sin(angle), displacement_m * math.cos(angle), 0]
            )
            pos = GeoPoint(
                lat_deg=float(moved[0]),
                lon_deg=float(moved[1]),
                alt_m=pos.alt_m,
            )
        beacons.append(Beacon(number=t.beacon, name=t.name, position=pos))
    return World(
        home=scenario.home,
        beacons=tuple(beacons),
        radio=radio,
        shadowing_sigma_db=shadowing_sigma_db,
        quantization_db=quantization_db,
        range_m=range_m,
        seed=seed,
        launch=tuple(
            LaunchPoint(sysid=k, position=v)
            for k, v in sorted((launch_points or {}).items())
        ),
        shadowing_corr_m=shadowing_corr_m,
        fading_sigma_db=fading_sigma_db,
        sensitivity_dbm=sensitivity_dbm,
        p0_sigma_db=p0_sigma_db,
        exponent_sigma=exponent_sigma,
    )


def _point(p: GeoPoint) -> dict[str, float]:
    return {"lat_deg": p.lat_deg, "lon_deg": p.lon_deg, "alt_m": p.alt_m}


def world_to_dict(world: World) -> dict[str, Any]:
    """The JSON-ready structure of ``world.json`` (schema in ``docs/sitl.md``)."""
    return {
        "format": WORLD_FORMAT,
        "version": WORLD_VERSION,
        "home": _point(world.home),
        "beacons": [
            {"number": b.number, "name": b.name, **_point(b.position)}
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
            {"launch": [{"sysid": p.sysid, **_point(p.position)} for p in world.launch]}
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


def _sortie(doc: Mapping[str, Any]) -> int:
    """``sortie`` of a world document (0 when absent)."""
    raw = doc.get("sortie", 0)
    if isinstance(raw, bool) or not isinstance(raw, int):
        raise InvalidScenarioError(f"sortie: must be an integer, got {raw!r}")
    return raw


def dump_world(world: World) -> str:
    """``world.json`` text: version 1, full float precision, 2-space indent, LF."""
    return (
        json.dumps(world_to_dict(world), indent=2, ensure_ascii=False, allow_nan=False)
        + "\n"
    )


def load_world(text: str, *, source: str = "world.json") -> World:
    """Read ``world.json`` text (for ``gcs locate``'s truth table).

    The simulator has its own, stricter reader (``sitl.world``); this one
    checks what the truth comparison needs and names the file and field.

    Raises
    ------
    InvalidScenarioError
        Not JSON, another format or version, or a missing or bad field.
    """
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise InvalidScenarioError(
            f"not valid JSON ({err.msg})", source=source, line=err.lineno, col=err.colno
        ) from None

    def fail(where: str, what: str) -> InvalidScenarioError:
        return InvalidScenarioError(f"{where}: {what}", source=source)

    def num(obj: Any, key: str, where: str) -> float:
        if not isinstance(obj, dict) or key not in obj:
            raise fail(f"{where}.{key}", "missing")
        v = obj[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise fail(f"{where}.{key}", f"must be a number, got {v!r}")
        return float(v)

    def point(obj: Any, where: str) -> GeoPoint:
        try:
            return GeoPoint(
                lat_deg=num(obj, "lat_deg", where),
                lon_deg=num(obj, "lon_deg", where),
                alt_m=num(obj, "alt_m", where),
            )
        except InvalidScenarioError as err:
            if err.source is not None:
                raise
            raise fail(where, str(err)) from None

    if not isinstance(doc, dict) or doc.get("format") != WORLD_FORMAT:
        raise fail("format", f"not a {WORLD_FORMAT!r} file")
    if doc.get("version") != WORLD_VERSION:
        raise fail("version", f"{doc.get('version')!r}; this gcs reads 1")
    raw_beacons = doc.get("beacons")
    if not isinstance(raw_beacons, list):
        raise fail("beacons", "must be a list")
    beacons = []
    for i, b in enumerate(raw_beacons):
        where = f"beacons[{i}]"
        number = num(b, "number", where)
        name = b.get("name")
        if not isinstance(name, str) or not name or number != int(number):
            raise fail(where, "needs an integer number and a non-empty name")
        problem = name_problem(name)
        if problem is not None:
            raise fail(f"{where}.name", f"{name!r} holds {problem[1]}; {NAME_RULE}")
        beacons.append(Beacon(number=int(number), name=name, position=point(b, where)))
    raw_launch = doc.get("launch", [])
    if not isinstance(raw_launch, list):
        raise fail("launch", "must be a list")
    launch = []
    for i, lp in enumerate(raw_launch):
        where = f"launch[{i}]"
        sysid = num(lp, "sysid", where)
        if sysid != int(sysid):
            raise fail(f"{where}.sysid", "must be an integer")
        launch.append(LaunchPoint(sysid=int(sysid), position=point(lp, where)))
    radio_doc = doc.get("radio")
    q = doc.get("quantization_db")

    def opt(key: str) -> float | None:
        return None if doc.get(key) is None else num(doc, key, "$")

    try:
        return World(
            home=point(doc.get("home"), "home"),
            beacons=tuple(beacons),
            radio=PathLossModel(
                p0_dbm=num(radio_doc, "p0_dbm", "radio"),
                d0_m=num(radio_doc, "d0_m", "radio"),
                exponent=num(radio_doc, "exponent", "radio"),
            ),
            shadowing_sigma_db=num(doc, "shadowing_sigma_db", "$"),
            quantization_db=None if q is None else num(doc, "quantization_db", "$"),
            range_m=num(doc, "range_m", "$"),
            seed=int(num(doc, "seed", "$")),
            launch=tuple(launch),
            shadowing_corr_m=opt("shadowing_corr_m"),
            fading_sigma_db=opt("fading_sigma_db") or 0.0,
            sensitivity_dbm=opt("sensitivity_dbm"),
            p0_sigma_db=opt("p0_sigma_db") or 0.0,
            exponent_sigma=opt("exponent_sigma") or 0.0,
            sortie=_sortie(doc),
        )
    except InvalidScenarioError as err:
        if err.source is not None:
            raise
        raise fail("$", str(err)) from None
