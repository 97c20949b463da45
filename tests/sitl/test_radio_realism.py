"""The realistic radio of the simulator: shadowing field, fading, receiver, beacons."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from planner.errors import InvalidScenarioError
from planner.types import Beacon, GeoPoint, PathLossModel, World
from planner.world import radio_preset, with_radio
from planner.worldfile import dump_world, load_world
from sitl.errors import WorldFileError
from sitl.radio import RadioChannel, ShadowingField, beacon_radio, path_loss_dbm
from sitl.world import load_world as sitl_load_world
from sitl.world import parse_world

HOME = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
BEACONS = tuple(
    Beacon(
        number=i,
        name=f"T{i:02d}",
        position=GeoPoint(lat_deg=47.40 + 1e-3 * i, lon_deg=8.55, alt_m=0.0),
    )
    for i in range(1, 4)
)


def world(**radio: float | None) -> World:
    return World(home=HOME, beacons=BEACONS, seed=7, **radio)  # type: ignore[arg-type]


REALISTIC = with_radio(World(home=HOME, beacons=BEACONS, seed=7), "realistic")


def test_field_is_seeded_and_per_beacon() -> None:
    a = ShadowingField.create(sigma_db=2.0, corr_m=30.0, seed=1, beacon=4)
    b = ShadowingField.create(sigma_db=2.0, corr_m=30.0, seed=1, beacon=4)
    c = ShadowingField.create(sigma_db=2.0, corr_m=30.0, seed=1, beacon=5)
    p = np.array([[10.0, -20.0, 100.0], [50.0, 60.0, 100.0]])
    assert np.array_equal(a.value_db(p), b.value_db(p))
    assert not np.allclose(a.value_db(p), c.value_db(p))


@pytest.mark.parametrize("corr_m", [20.0, 50.0])
def test_field_has_the_gudmundson_autocorrelation(corr_m: float) -> None:
    """Over 600 realisations, the sample variance is sigma² and the
    correlation at lag d is exp(-d / d_corr) (within sampling error:
    the standard error of a correlation from 600 pairs is at most 0.04)."""
    sigma = 3.0
    lags = np.array([0.0, 0.25, 0.5, 1.0, 2.0, 4.0]) * corr_m
    rng = np.random.default_rng(0)
    values = np.zeros((600, lags.size))
    for k in range(600):
        f = ShadowingField.create(sigma_db=sigma, corr_m=corr_m, seed=k, beacon=1)
        origin = rng.uniform(-500, 500, 3)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        values[k] = f.value_db(origin + lags[:, None] * direction)
    std = float(np.std(values[:, 0]))
    assert std == pytest.approx(sigma, rel=0.1)
    for j, lag in enumerate(lags):
        rho = float(np.corrcoef(values[:, 0], values[:, j])[0, 1])
        assert rho == pytest.approx(math.exp(-lag / corr_m), abs=0.12), lag


def test_field_samples_are_close_to_gaussian() -> None:
    values = np.concatenate(
        [
            ShadowingField.create(sigma_db=1.0, corr_m=30.0, seed=k, beacon=2).value_db(
                np.array([[0.0, 0.0, 100.0], [500.0, 0.0, 100.0]])
            )
            for k in range(1000)
        ]
    )
    # Gaussian: 68.3 % within 1 sigma, 95.4 % within 2.
    assert np.mean(np.abs(values) <= 1.0) == pytest.approx(0.683, abs=0.04)
    assert np.mean(np.abs(values) <= 2.0) == pytest.approx(0.954, abs=0.02)


def test_samples_of_one_hover_share_the_shadowing() -> None:
    w = world(shadowing_sigma_db=3.0, shadowing_corr_m=30.0)
    chan = RadioChannel.from_world(w, sysid=1)
    offset = (40.0, -30.0, 100.0)
    samples = {chan.measure_dbm(2, offset) for _ in range(20)}
    assert len(samples) == 1  # no fading: the field alone, the same each time
    (value,) = samples
    nominal = path_loss_dbm(math.hypot(*offset), w.radio)
    assert value != pytest.approx(nominal, abs=1e-6)
    # Another vehicle at the same place hears the same bias.
    other = RadioChannel.from_world(w, sysid=2)
    assert other.measure_dbm(2, offset) == value
    # 10 cm away nearly the same: E[(s1 - s2)²] = 2 sigma² (1 - exp(-0.1 / 30))
    # = (0.24 dB)²; the exponential kernel is rough, so not closer.
    near = chan.measure_dbm(2, (40.1, -30.0, 100.0))
    assert near is not None
    assert abs(near - value) < 1.0


def test_hover_means_do_not_average_the_shadowing_away() -> None:
    """Many beacons' hover means scatter by sigma_sh, not sigma_sh / sqrt(n)."""
    means = []
    for seed in range(300):
        w = World(
            home=HOME,
            beacons=BEACONS,
            seed=seed,
            shadowing_sigma_db=2.0,
            shadowing_corr_m=30.0,
            fading_sigma_db=2.0,
        )
        chan = RadioChannel.from_world(w, sysid=1)
        off = (60.0, 80.0, 100.0)
        nominal = path_loss_dbm(math.hypot(*off), w.radio)
        vals = [chan.measure_dbm(1, off) for _ in range(10)]
        means.append(np.mean([v for v in vals if v is not None]) - nominal)
    # sqrt(2² + 2²/10) = 2.10 dB; averaged-away i.i.d. would give 0.89.
    assert float(np.std(means)) == pytest.approx(2.10, rel=0.12)


def test_fading_quantization_and_sensitivity() -> None:
    w = world(fading_sigma_db=2.0, quantization_db=1.0, sensitivity_dbm=-90.0)
    chan = RadioChannel.from_world(w, sysid=3)
    vals = [chan.measure_dbm(1, (60.0, 80.0, 0.0)) for _ in range(4000)]
    got = np.array([v for v in vals if v is not None])
    assert got.size == 4000
    assert np.all(got == np.round(got))  # 1 dB steps
    assert float(np.mean(got)) == pytest.approx(-80.0, abs=0.1)
    # 2 dB Gaussian fading plus the rounding's 1/12 dB².
    assert float(np.std(got)) == pytest.approx(math.sqrt(4 + 1 / 12), rel=0.05)
    # -40 - 20 log10(1000) = -100 dBm, below the -90 dBm floor: not reported.
    assert chan.measure_dbm(1, (1000.0, 0.0, 0.0)) is None


def test_beacon_deviations_are_seeded_and_about_their_sigma() -> None:
    devs = []
    for seed in range(400):
        w = World(
            home=HOME, beacons=BEACONS, seed=seed, p0_sigma_db=1.5, exponent_sigma=0.1
        )
        m = beacon_radio(w, 1).model
        devs.append((m.p0_dbm - w.radio.p0_dbm, m.exponent - w.radio.exponent))
    d = np.array(devs)
    assert np.std(d[:, 0]) == pytest.approx(1.5, rel=0.1)
    assert np.std(d[:, 1]) == pytest.approx(0.1, rel=0.1)
    a, b = beacon_radio(REALISTIC, 2), beacon_radio(REALISTIC, 2)
    assert a.model == b.model
    assert a.field is not None
    assert b.field is not None
    point = np.array([1.0, 2.0, 3.0])
    assert a.field.value_db(point) == b.field.value_db(point)
    assert a.model != beacon_radio(REALISTIC, 3).model


def test_noise_free_world_is_eq1_exactly() -> None:
    w = world()
    chan = RadioChannel.from_world(w, sysid=1)
    for off in [(3.0, 4.0, 0.0), (100.0, 0.0, 100.0), (0.0, 0.0, 0.5)]:
        assert chan.measure_dbm(2, off) == path_loss_dbm(math.hypot(*off), w.radio)
    assert beacon_radio(w, 2).model == PathLossModel()


def test_iid_world_draws_as_before() -> None:
    """Without a decorrelation distance the shadowing stays per sample and
    the stream is the original channel's."""
    w = world(shadowing_sigma_db=3.0)
    new = RadioChannel.from_world(w, sysid=4)
    old = RadioChannel.create(
        model=w.radio,
        shadowing_sigma_db=3.0,
        quantization_db=None,
        seed=w.seed,
        sysid=4,
    )
    off = (30.0, 40.0, 0.0)
    for _ in range(5):
        assert new.measure_dbm(1, off) == pytest.approx(old.sample_dbm(50.0))


def test_realistic_world_round_trips_through_both_readers(tmp_path: Path) -> None:
    text = dump_world(REALISTIC)
    doc = json.loads(text)
    p = radio_preset("realistic")
    assert doc["shadowing_corr_m"] == p.shadowing_corr_m
    assert doc["sensitivity_dbm"] == p.sensitivity_dbm
    assert parse_world(doc) == REALISTIC
    assert load_world(text) == REALISTIC
    path = tmp_path / "world.json"
    path.write_text(text)
    assert sitl_load_world(path) == REALISTIC


def test_exact_world_writes_no_radio_keys() -> None:
    doc = json.loads(dump_world(world()))
    assert not {"shadowing_corr_m", "fading_sigma_db", "p0_sigma_db"} & doc.keys()


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("shadowing_corr_m", 0.0),
        ("shadowing_corr_m", "30"),
        ("fading_sigma_db", -1.0),
        ("fading_sigma_db", None),
        ("p0_sigma_db", True),
        ("sensitivity_dbm", "x"),
    ],
)
def test_bad_radio_keys_are_refused(key: str, value: object) -> None:
    doc = json.loads(dump_world(REALISTIC))
    doc[key] = value
    with pytest.raises(WorldFileError):
        parse_world(doc)


def test_a_later_sortie_keeps_the_place_and_draws_fresh_noise() -> None:
    """Same field and beacon deviations (the place), other fading draws."""
    from dataclasses import replace

    second = replace(REALISTIC, sortie=1)
    assert beacon_radio(second, 1).model == beacon_radio(REALISTIC, 1).model
    off = (30.0, 40.0, 0.0)
    first_field = beacon_radio(REALISTIC, 1).field
    second_field = beacon_radio(second, 1).field
    assert first_field is not None
    assert second_field is not None
    assert second_field.value_db(off) == first_field.value_db(off)
    a = RadioChannel.from_world(REALISTIC, sysid=3)
    b = RadioChannel.from_world(second, sysid=3)
    draws_a = [a.measure_dbm(1, off) for _ in range(20)]
    draws_b = [b.measure_dbm(1, off) for _ in range(20)]
    assert draws_a != draws_b
    # the first sortie's stream is the original (seed, sysid) one
    again = RadioChannel.from_world(REALISTIC, sysid=3)
    assert [again.measure_dbm(1, off) for _ in range(20)] == draws_a


def test_sortie_round_trips_through_both_readers() -> None:
    from dataclasses import replace

    second = replace(REALISTIC, sortie=2)
    text = dump_world(second)
    assert json.loads(text)["sortie"] == 2
    assert "sortie" not in json.loads(dump_world(REALISTIC))
    assert load_world(text) == second
    assert parse_world(json.loads(text)) == second
    bad = json.loads(text)
    bad["sortie"] = 1.5
    with pytest.raises(WorldFileError, match="sortie"):
        parse_world(bad)
    with pytest.raises(InvalidScenarioError, match="sortie"):
        load_world(json.dumps(bad))
