"""``gcs plan --accuracy-m A``: choose the measurement geometry for an accuracy.

The steps (the search itself is :func:`planner.accuracy.choose_geometry`):

1. **What may change** (:func:`given_geometry`): ``--anchor-radius``,
   ``--altitude`` and ``--hover-s`` given on the command line or in
   ``--config`` stay as given; the others are searched
   (:meth:`planner.accuracy.GeometryGrid.around`), the altitude between
   ``--min-altitude-m`` and the highest the cruise layers allow under
   ``--ceiling-m`` (:attr:`planner.accuracy.Layers.max_altitude_m`).
2. **Energy** (:class:`planner.accuracy.EnergyProxy`): one fast plan
   (``tdca``) of the targets gives the allocation each candidate is priced on.
3. **Choice** (:func:`choose_params`): the candidate of least max energy
   whose every target's predicted 1-sigma error (the radio model ``gcs plan``
   predicts with, :data:`gcs.report.ACCURACY_RADIO`) is <= ``A``, as plan
   parameters (e_p scaled with the hover, as ``gcs refine`` does); or
   :class:`AccuracyUnmetError` naming the targets, what each could reach and
   the geometry that gives it.
4. **Check** (:func:`accuracy_lines`): the final plan, made with the user's
   method, is predicted again (every hover in hearing range, each at its
   vehicle's cruise layer) and refused if a target exceeds ``A``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gcs.errors import GcsError, UsageError
from gcs.params import read_config
from gcs.report import ACCURACY_RADIO
from planner.accuracy import (
    DEFAULT_MIN_ALTITUDE_M,
    AccuracyChoice,
    AccuracyShortfall,
    AccuracyTarget,
    EnergyProxy,
    Geometry,
    GeometryGrid,
    Layers,
    choose_geometry,
)
from planner.crlb import Crlb, hover_samples
from planner.geo import LocalFrame
from planner.types import RADIO_RANGE_M, PlanParams, Scenario
from planner.world import preset_model

if TYPE_CHECKING:
    from planner.planfile import PlanRecord
    from planner.separation import SafetyParams

__all__ = [
    "AccuracyUnmetError",
    "accuracy_lines",
    "accuracy_targets",
    "choose_params",
    "given_geometry",
]


class AccuracyUnmetError(GcsError):
    """No geometry meets ``--accuracy-m`` for every target (exit 1)."""

    exit_code = 1


def given_geometry(
    *,
    anchor_radius: float | None,
    altitude: float | None,
    hover_s: float | None,
    config: Path | None,
) -> tuple[bool, bool, bool]:
    """Whether ``--anchor-radius``, ``--altitude``, ``--hover-s`` were given
    (not None here, or a key of the ``config`` file)."""
    keys = read_config(config) if config is not None else {}
    return (
        anchor_radius is not None or "anchor-radius" in keys,
        altitude is not None or "altitude" in keys,
        hover_s is not None or "hover-s" in keys,
    )


def accuracy_targets(scenario: Scenario) -> tuple[AccuracyTarget, ...]:
    """The scenario's targets in ENU about home (as :mod:`planner.solve` projects them)."""
    frame = LocalFrame(scenario.home)
    h0 = scenario.home.alt_m
    out = []
    for t in scenario.targets:
        x = frame.to_enu(
            [t.position.lat_deg, t.position.lon_deg, h0 + t.position.alt_m]
        )
        given = None
        if t.anchors:
            pts = np.array([[a.lat_deg, a.lon_deg, h0 + a.alt_m] for a in t.anchors])
            given = frame.to_enu(pts)[:, :2]
        out.append(
            AccuracyTarget(name=t.name, position_enu=np.asarray(x), anchors_xy=given)
        )
    return tuple(out)


def _layers(scenario: Scenario, params: PlanParams, safety: SafetyParams) -> Layers:
    return Layers(
        n_uavs=params.n_uavs,
        min_separation_m=safety.min_separation_m,
        ceiling_m=safety.ceiling_m,
        launch_heights_m={lp.sysid: lp.position.alt_m for lp in scenario.launch},
    )


def choose_params(
    scenario: Scenario,
    params: PlanParams,
    *,
    accuracy_m: float,
    seed: int,
    safety: SafetyParams,
    fixed: tuple[bool, bool, bool],
    min_altitude_m: float | None = None,
    max_range_m: float = RADIO_RANGE_M,
) -> tuple[PlanParams, AccuracyChoice]:
    """``params`` with the geometry :func:`planner.accuracy.choose_geometry`
    picks for ``accuracy_m``; ``fixed`` says which of radius, altitude and
    hover stay as ``params`` has them (:func:`given_geometry`).

    Raises
    ------
    UsageError
        A bad ``accuracy_m`` or ``min_altitude_m``, ``--anchors random``, or no
        altitude between ``min_altitude_m`` and the ceiling's limit (exit 2).
    AccuracyUnmetError
        No candidate meets ``accuracy_m`` for every target (exit 1): the
        message names them, their best predicted error and its geometry.
    """
    from planner.separation import climb_j_per_m
    from planner.solve import plan

    if not math.isfinite(accuracy_m) or accuracy_m <= 0:
        raise UsageError(f"--accuracy-m must be a number > 0 m, got {accuracy_m!r}")
    lowest = DEFAULT_MIN_ALTITUDE_M if min_altitude_m is None else min_altitude_m
    if not math.isfinite(lowest) or lowest <= 0:
        raise UsageError(f"--min-altitude-m must be > 0 m, got {lowest!r}")
    if params.anchor_mode != "circle" and any(not t.anchors for t in scenario.targets):
        raise UsageError(
            "--accuracy-m predicts the triangle on the circle (--anchors circle); "
            f"--anchors {params.anchor_mode} places the positions at random"
        )
    r_fixed, h_fixed, t_fixed = fixed
    if t_fixed and params.hover_s <= 0:
        raise UsageError("--accuracy-m needs a hover to measure in: --hover-s > 0")
    layers = _layers(scenario, params, safety)
    base = Geometry(
        anchor_radius_m=params.anchor_radius_m,
        altitude_m=params.altitude_m,
        hover_s=params.hover_s if params.hover_s > 0 else 1.0,
    )
    try:
        grid = GeometryGrid.around(
            radius_m=params.anchor_radius_m if r_fixed else None,
            altitude_m=params.altitude_m if h_fixed else None,
            hover_s=params.hover_s if t_fixed else None,
            min_altitude_m=lowest,
            max_altitude_m=layers.max_altitude_m,
            base=base,
        )
    except ValueError as err:  # InvalidScenarioError: no altitude fits
        raise UsageError(
            f"--accuracy-m: {err}; lower --min-altitude-m or raise --ceiling-m"
        ) from None
    reference = plan(scenario, replace(params, method="tdca"), seed=seed)
    proxy = EnergyProxy.from_plan(reference, climb_j_per_m=climb_j_per_m(reference))

    def energy_j(g: Geometry) -> float:
        return proxy.max_energy_j(g, layers.altitudes_m(g.altitude_m))

    result = choose_geometry(
        accuracy_targets(scenario),
        grid,
        accuracy_m,
        model=preset_model(ACCURACY_RADIO),
        energy_j=energy_j,
        layers=layers,
        range_m=max_range_m,
    )
    if isinstance(result, AccuracyShortfall):
        raise AccuracyUnmetError(
            result.message(
                f"CRLB, --radio {ACCURACY_RADIO}, each target's own three hovers "
                "at its group's cruise layers"
            )
        )
    g = result.geometry
    chosen = replace(
        params,
        anchor_radius_m=g.anchor_radius_m,
        altitude_m=g.altitude_m,
        hover_s=g.hover_s,
        energy=replace(params.energy, measure_j=proxy.measure_j_at(g.hover_s)),
    )
    return chosen, result


def accuracy_lines(
    record: PlanRecord, choice: AccuracyChoice, bounds: Sequence[Crlb]
) -> str:
    """What ``gcs plan --accuracy-m`` chose and the final plan's predicted
    1-sigma error: ``bounds``, the record's
    :func:`gcs.report.predicted_bounds` (every hover in hearing range, each
    at its vehicle's height).

    Raises
    ------
    AccuracyUnmetError
        A target of the final plan over the accuracy (the search guarantees
        it for each target's own hovers, so this is a safety net).
    """
    plan = record.plan
    names = [t.name for t in plan.scenario.targets]
    worst, name = max((b.error_m, n) for b, n in zip(bounds, names, strict=True))
    p = plan.params
    samples = hover_samples(p.hover_s)
    a = choice.accuracy_m
    text = (
        f"accuracy: --accuracy-m {a:g} chose {choice.geometry.flags} --e-p "
        f"{p.energy.measure_j:.2f} (e_p scaled with the hover; {choice.candidates} "
        f"geometr{'y' if choice.candidates == 1 else 'ies'} priced, max energy "
        f"proxy {choice.energy_j / 1000:.1f} kJ)\n"
        f"predicted 1-sigma error at the cruise layers (CRLB, --radio "
        f"{ACCURACY_RADIO}, {samples} samples per hover): worst {worst:.1f} m "
        f"({name}) <= {a:g} m; own three hovers alone: worst "
        f"{choice.worst_error_m:.1f} m ({choice.worst_target})"
    )
    if worst > a:
        raise AccuracyUnmetError(
            f"--accuracy-m {a:g}: the final plan's target {name} is predicted at "
            f"{worst:.1f} m; nothing written"
        )
    return text
