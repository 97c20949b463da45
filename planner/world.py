"""The simulator's ground truth, ``world.json``, built from a scenario.

:func:`world_from_scenario` places each beacon at its target's CSV position,
optionally moved horizontally by a seeded displacement (the paper's targets
are only coarsely known: "the precise positions of these sensors are unknown",
Sec. III-A), and records the transmit parameters (eq. 1) and the noise the
simulator's payload adds. The file itself is written and read by
:mod:`planner.worldfile`, the one reader the gcs and the simulator share.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType

import numpy as np

from planner.crlb import RadioModel
from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.types import (
    RADIO_RANGE_M,
    Beacon,
    GeoPoint,
    LaunchPoint,
    PathLossModel,
    Scenario,
    World,
)

__all__ = [
    "RADIO_PRESETS",
    "RadioPreset",
    "preset_model",
    "radio_preset",
    "with_radio",
    "world_from_scenario",
]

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
