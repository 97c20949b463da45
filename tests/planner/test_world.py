"""planner.world: ground truth from a scenario; planner.worldfile: world.json,
read by the gcs and (through sitl.world) the simulator alike."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.types import GeoPoint, PathLossModel, Scenario
from planner.world import world_from_scenario
from planner.worldfile import dump_world, load_world
from sitl.world import parse_world


def test_default_world_puts_beacons_at_the_csv_positions(small: Scenario) -> None:
    world = world_from_scenario(small)
    assert world.home == small.home
    assert [b.number for b in world.beacons] == [t.beacon for t in small.targets]
    assert [b.name for b in world.beacons] == [t.name for t in small.targets]
    assert [b.position for b in world.beacons] == [t.position for t in small.targets]
    assert world.shadowing_sigma_db == 0.0


def test_displacement_is_horizontal_exact_and_seeded(small: Scenario) -> None:
    a = world_from_scenario(small, displacement_m=25.0, seed=4)
    b = world_from_scenario(small, displacement_m=25.0, seed=4)
    c = world_from_scenario(small, displacement_m=25.0, seed=5)
    assert a == b
    assert a != c
    frame = LocalFrame(small.home)
    directions = []
    for t, beacon in zip(small.targets, a.beacons, strict=True):
        assert beacon.position.alt_m == t.position.alt_m
        here = GeoPoint(
            lat_deg=t.position.lat_deg,
            lon_deg=t.position.lon_deg,
            alt_m=small.home.alt_m + t.position.alt_m,
        )
        there = GeoPoint(
            lat_deg=beacon.position.lat_deg,
            lon_deg=beacon.position.lon_deg,
            alt_m=small.home.alt_m + beacon.position.alt_m,
        )
        d = frame.point_to_enu(there) - frame.point_to_enu(here)
        assert np.hypot(d[0], d[1]) == pytest.approx(25.0, abs=0.01)
        directions.append(np.arctan2(d[1], d[0]))
    assert np.std(directions) > 0.3  # not all the same way


def test_dump_world_round_trips_through_the_simulators_parser(
    small: Scenario,
) -> None:
    world = world_from_scenario(
        small,
        displacement_m=12.5,
        seed=7,
        radio=PathLossModel(p0_dbm=-35.5, d0_m=2.0, exponent=2.7),
        shadowing_sigma_db=3.0,
        quantization_db=0.5,
        range_m=800.0,
    )
    text = dump_world(world)
    assert text.endswith("}\n")
    assert parse_world(json.loads(text), source="world.json") == world
    assert load_world(text) == world
    # the defaults too (quantization null)
    plain = world_from_scenario(small)
    assert parse_world(json.loads(dump_world(plain))) == plain


def test_bad_inputs_are_refused(small: Scenario) -> None:
    with pytest.raises(InvalidScenarioError, match="truth-offset"):
        world_from_scenario(small, displacement_m=-1.0)
    with pytest.raises(InvalidScenarioError, match="shadowing"):
        world_from_scenario(small, shadowing_sigma_db=-1.0)
    with pytest.raises(InvalidScenarioError, match=r"w\.json: version"):
        load_world(dump_world(world_from_scenario(small)).replace(
            '"version": 1', '"version": 2'), source="w.json")  # fmt: skip
    with pytest.raises(InvalidScenarioError, match=r"w\.json:1:1"):
        load_world("nope", source="w.json")
    with pytest.raises(InvalidScenarioError, match=r"beacons\[0\]\.lat_deg"):
        load_world(
            dump_world(world_from_scenario(small)).replace(
                '"lat_deg": 47.40673557', '"lat_deg": "x"', 1
            ),
            source="w.json",
        )


def test_the_gcs_and_the_simulator_refuse_the_same_world_naming_the_field(
    small: Scenario,
) -> None:
    from sitl.errors import WorldFileError

    good = dump_world(world_from_scenario(small))
    typo = json.loads(good)
    typo["beacons"][1]["lat_dge"] = typo["beacons"][1].pop("lat_deg")
    bad_name = good.replace('"S1"', '"S\\u202e1"', 1)
    assert "\\u202e" in bad_name
    for text, field, what in (
        (bad_name, "beacons[0].name", "U+202E"),
        (json.dumps(typo), "beacons[1]", "lat_deg"),
        (good.replace('"seed": 0', '"seed": 0.5'), "seed", "must be an integer"),
    ):
        with pytest.raises(InvalidScenarioError) as gcs_err:
            load_world(text, source="w.json")
        assert gcs_err.value.field == field
        assert what in gcs_err.value.message
        assert str(gcs_err.value).startswith(f"w.json: {field}: ")
        with pytest.raises(WorldFileError) as sim_err:
            parse_world(json.loads(text), source="w.json")
        assert (sim_err.value.field, sim_err.value.message) == (
            field,
            gcs_err.value.message,
        )
