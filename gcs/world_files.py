"""``gcs plan --world``: the simulator's ground truth (``world.json``).

The schema is the one ``sitl --world`` reads (docs/sitl.md), produced by
:func:`planner.worldfile.dump_world`; the flags are in
:mod:`gcs.commands.options`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from gcs.errors import UsageError
from planner.errors import InvalidScenarioError
from planner.types import GeoPoint, Plan
from planner.world import with_radio, world_from_scenario
from planner.worldfile import dump_world

__all__ = ["world_files"]


def world_files(
    plan: Plan,
    *,
    world: bool,
    truth_offset_m: float = 0.0,
    shadowing_db: float = 0.0,
    world_seed: int = 0,
    launch_points: Mapping[int, GeoPoint] | None = None,
    radio: str = "exact",
) -> dict[str, bytes]:
    """``{"world.json": ...}`` when ``world``, else ``{}``.

    The true beacons are the scenario's targets, each moved
    ``truth_offset_m`` in a direction seeded by ``world_seed`` (also the
    simulator's noise seed), with log-normal shadowing of ``shadowing_db``;
    ``launch_points`` (sysid -> point, alt above home: the record's) are where
    the simulator boots each vehicle. ``radio`` names a preset
    (:data:`planner.world.RADIO_PRESETS`); a ``shadowing_db`` given with it
    replaces the preset's shadowing sigma.

    Raises
    ------
    UsageError
        An offset or shadowing without ``world``; a negative or non-finite
        shadowing (the messages name the ``gcs plan`` flags).
    """
    if not world:
        if truth_offset_m or shadowing_db or radio != "exact":
            raise UsageError(
                "--truth-offset-m, --shadowing-db and --radio describe world.json; "
                "add --world"
            )
        return {}
    if not math.isfinite(shadowing_db) or shadowing_db < 0:
        raise UsageError(f"--shadowing-db must be >= 0 dB, got {shadowing_db}")
    truth = world_from_scenario(
        plan.scenario,
        displacement_m=truth_offset_m,
        seed=world_seed,
        shadowing_sigma_db=shadowing_db,
        launch_points=launch_points,
    )
    try:
        truth = with_radio(truth, radio, shadowing_sigma_db=shadowing_db or None)
    except InvalidScenarioError as err:
        raise UsageError(f"--radio: {err}") from None
    return {"world.json": dump_world(truth).encode("utf-8")}
