"""The RSSI forward model (paper eq. 1) and the world file."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from planner.types import Beacon, GeoPoint, PathLossModel, World
from planner.worldfile import dump_world as world_to_json  # the writer gcs uses
from sitl.errors import WorldFileError
from sitl.radio import RadioChannel, path_loss_dbm
from sitl.world import load_world, parse_world

MODEL = PathLossModel(p0_dbm=-40.0, d0_m=1.0, exponent=2.0)


@pytest.mark.parametrize(
    ("d", "expected"),
    [
        (1.0, -40.0),
        (10.0, -60.0),
        (100.0, -80.0),
        (250.0, -40.0 - 20 * math.log10(250)),
    ],
)
def test_eq1_by_hand(d: float, expected: float) -> None:
    assert path_loss_dbm(d, MODEL) == pytest.approx(expected)
    chan = RadioChannel.create(
        model=MODEL, shadowing_sigma_db=0.0, quantization_db=None, seed=1, sysid=1
    )
    assert chan.sample_dbm(d) == pytest.approx(expected)


def test_eq1_other_parameters_and_near_field_clamp() -> None:
    m = PathLossModel(p0_dbm=-30.0, d0_m=2.0, exponent=3.0)
    assert path_loss_dbm(20.0, m) == pytest.approx(-30.0 - 30.0)
    assert path_loss_dbm(0.0, m) == -30.0


def test_shadowing_is_seeded_per_vehicle_and_about_sigma() -> None:
    def samples(seed: int, sysid: int) -> list[float]:
        c = RadioChannel.create(
            model=MODEL,
            shadowing_sigma_db=4.0,
            quantization_db=None,
            seed=seed,
            sysid=sysid,
        )
        return [c.sample_dbm(100.0) for _ in range(2000)]

    a, b, c = samples(7, 1), samples(7, 1), samples(7, 2)
    assert a == b
    assert a != c
    mean = sum(a) / len(a)
    std = math.sqrt(sum((x - mean) ** 2 for x in a) / len(a))
    assert mean == pytest.approx(-80.0, abs=0.4)
    assert std == pytest.approx(4.0, rel=0.1)


def test_quantization() -> None:
    c = RadioChannel.create(
        model=MODEL, shadowing_sigma_db=0.0, quantization_db=0.5, seed=0, sysid=1
    )
    assert c.sample_dbm(13.0) == -62.5  # -62.28 -> nearest 0.5 dB


WORLD = World(
    home=GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0),
    beacons=(
        Beacon(
            number=1,
            name="T01",
            position=GeoPoint(lat_deg=47.4012, lon_deg=8.5521, alt_m=0.0),
        ),
        Beacon(
            number=7,
            name="T07",
            position=GeoPoint(lat_deg=47.40, lon_deg=8.55, alt_m=5.0),
        ),
    ),
    radio=PathLossModel(p0_dbm=-41.5, d0_m=1.0, exponent=2.2),
    shadowing_sigma_db=2.0,
    quantization_db=1.0,
    range_m=800.0,
    seed=3,
)


def test_world_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "world.json"
    path.write_text(world_to_json(WORLD))
    assert load_world(path) == WORLD


def doc() -> dict[str, Any]:
    d: dict[str, Any] = json.loads(world_to_json(WORLD))
    return d


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d.update(format="plan"), "format"),
        (lambda d: d.update(version=2), "version"),
        (lambda d: d.pop("seed"), "(top level)"),
        (lambda d: d.update(extra=1), "(top level)"),
        (lambda d: d["home"].update(lat_deg="x"), "home.lat_deg"),
        (lambda d: d["home"].update(lat_deg=91.0), "home"),
        (lambda d: d["beacons"][1].update(number=0), "beacons[1].number"),
        (lambda d: d["beacons"][0].update(name=""), "beacons[0].name"),
        (lambda d: d["beacons"][0].pop("alt_m"), "beacons[0]"),
        (lambda d: d.update(beacons={}), "beacons"),
        (lambda d: d["radio"].update(d0_m=0.0), "radio"),
        (lambda d: d["radio"].update(exponent=True), "radio.exponent"),
        (lambda d: d.update(shadowing_sigma_db=-1.0), "(world)"),
        (lambda d: d.update(quantization_db="1"), "quantization_db"),
        (lambda d: d.update(seed=1.5), "seed"),
        (lambda d: d["beacons"][1].update(number=1), "(world)"),
    ],
)
def test_world_errors_name_file_and_field(mutate: Any, field: str) -> None:
    d = doc()
    mutate(d)
    with pytest.raises(WorldFileError) as info:
        parse_world(d, source="w.json")
    assert info.value.field == field
    assert str(info.value).startswith(f"w.json: {field}: ")


def test_world_file_errors(tmp_path: Path) -> None:
    with pytest.raises(WorldFileError, match="cannot read"):
        load_world(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{\n  nope")
    with pytest.raises(
        WorldFileError, match=r"bad\.json: \(json\): not JSON at line 2"
    ):
        load_world(bad)
