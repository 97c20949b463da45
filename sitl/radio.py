"""The payload's forward radio model: what RSSI a receiver at a point measures.

Paper eq. 1, ``P_r(d) = P0 - 10·λ·log10(d / d0)``, and on top of it, each
switched on by the world file (docs/sitl.md, "Radio model"):

- **shadowing**, ``shadowing_sigma_db``: without ``shadowing_corr_m`` drawn
  independently for every sample (log-normal, the original model); with it a
  spatially correlated Gudmundson field per beacon, ``E[s(r) s(r')] =
  sigma² exp(-|r - r'| / d_corr)`` over the receiver's offset ``r`` from the
  beacon, so every sample of a hover, and two hovers close together, share
  (nearly) the same bias (:class:`ShadowingField`);
- **fast fading**, ``fading_sigma_db``: Gaussian in dB, independent per sample
  (a strong line-of-sight Rician channel, whose dB spread is close to
  Gaussian; Rayleigh's heavy low tail is not modelled);
- **per-beacon deviations**: each beacon's true ``P0`` and exponent are drawn
  once, ``N(P0, p0_sigma_db²)`` and ``N(λ, exponent_sigma²)``; the gcs knows
  only the nominal values;
- **the receiver**: rounding to ``quantization_db`` and a ``sensitivity_dbm``
  floor below which a sample is not reported at all.

Everything is seeded from the world's ``seed``: the fields and the beacon
deviations from ``(seed, stream, beacon)`` (the same for every vehicle: they
belong to the place and the emitter), the per-sample noise from
``(seed, sysid)``, or ``(seed, sysid, sortie)`` for a later sortie over the
same world (:func:`noise_stream`). This code is deliberately independent of
``planner.localize`` (which inverts eq. 1): a sign or unit error in one cannot
cancel out in the other during an end-to-end test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from planner.types import PathLossModel, World

__all__ = [
    "FIELD_FEATURES",
    "BeaconRadio",
    "RadioChannel",
    "ShadowingField",
    "beacon_radio",
    "noise_stream",
    "path_loss_dbm",
]

FIELD_FEATURES = 512
"""Random Fourier features per shadowing field (more: closer to Gaussian)."""

# Seed streams, apart from the per-vehicle noise streams (seed, sysid) with
# sysid in 1..255 and planner.world's displacement stream 1000003.
_FIELD_STREAM = 2_000_003
_BEACON_STREAM = 3_000_017
# A drawn exponent never goes below this (eq. 1 needs λ > 0).
_MIN_EXPONENT = 0.5


def noise_stream(world: World, sysid: int) -> list[int]:
    """The seed of vehicle ``sysid``'s per-sample noise in ``world``.

    The first sortie keeps the original ``(seed, sysid)``; a later one adds
    its number, so its fading is drawn afresh while the place stays the same.
    """
    return (
        [world.seed, sysid] if world.sortie == 0 else [world.seed, sysid, world.sortie]
    )


def path_loss_dbm(distance_m: float, model: PathLossModel) -> float:
    """Noise-free received power at ``distance_m`` (eq. 1).

    Distances below ``d0_m`` are clamped to ``d0_m`` (the model is not
    defined in the near field), so the result never exceeds ``p0_dbm``.
    """
    d = max(distance_m, model.d0_m)
    return model.p0_dbm - 10.0 * model.exponent * math.log10(d / model.d0_m)


@dataclass(frozen=True, slots=True, eq=False)
class ShadowingField:
    """A seeded Gudmundson shadowing field in dB over 3-D offsets (metres).

    Random Fourier features (Rahimi & Recht 2007):
    ``s(r) = sigma sqrt(2 / M) Σ_m cos(ω_m·r + φ_m)`` with ``φ_m ~ U(0, 2π)``
    and ``ω_m`` drawn from the spectral density of ``exp(-|r| / d_corr)`` in
    3-D, a multivariate Cauchy: ``ω = z / (d_corr |u|)``, ``z ~ N(0, I_3)``,
    ``u ~ N(0, 1)``. Over realisations ``E[s(r) s(r')] = sigma² exp(-|r - r'|
    / d_corr)`` exactly, and a sum of M cosines is close to Gaussian; a
    realisation is a smooth function of position, so it can be evaluated
    anywhere without a grid.
    """

    sigma_db: float
    corr_m: float
    omega: npt.NDArray[np.float64]
    phase: npt.NDArray[np.float64]

    @classmethod
    def create(
        cls,
        *,
        sigma_db: float,
        corr_m: float,
        seed: int,
        beacon: int,
        features: int = FIELD_FEATURES,
    ) -> ShadowingField:
        """The field of ``beacon`` for world ``seed`` (stream ``(seed, 2000003, beacon)``)."""
        rng = np.random.default_rng([seed, _FIELD_STREAM, beacon])
        z = rng.standard_normal((features, 3))
        u = np.abs(rng.standard_normal(features))
        u = np.maximum(u, 1e-12)
        omega = z / (corr_m * u[:, None])
        phase = rng.uniform(0.0, 2.0 * math.pi, features)
        return cls(sigma_db=sigma_db, corr_m=corr_m, omega=omega, phase=phase)

    def value_db(self, offset_enu: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """The field (dB) at offsets ``(..., 3)`` from the beacon."""
        r = np.asarray(offset_enu, dtype=np.float64)
        arg = r @ self.omega.T + self.phase
        scale = self.sigma_db * math.sqrt(2.0 / self.omega.shape[0])
        return np.asarray(scale * np.sum(np.cos(arg), axis=-1), dtype=np.float64)


@dataclass(frozen=True, slots=True)
class BeaconRadio:
    """One beacon's true emitter (its own P0 and exponent) and its field."""

    model: PathLossModel
    field: ShadowingField | None


def beacon_radio(world: World, beacon: int) -> BeaconRadio:
    """The true radio of ``beacon`` in ``world``: the drawn deviations of P0 and
    exponent (stream ``(seed, 3000017, beacon)``) and the shadowing field when
    the world's shadowing is correlated."""
    rng = np.random.default_rng([world.seed, _BEACON_STREAM, beacon])
    dp0, dexp = rng.standard_normal(2)
    nominal = world.radio
    model = PathLossModel(
        p0_dbm=nominal.p0_dbm + world.p0_sigma_db * float(dp0),
        d0_m=nominal.d0_m,
        exponent=max(
            nominal.exponent + world.exponent_sigma * float(dexp), _MIN_EXPONENT
        ),
    )
    shadow = None
    if world.shadowing_corr_m is not None and world.shadowing_sigma_db > 0:
        shadow = ShadowingField.create(
            sigma_db=world.shadowing_sigma_db,
            corr_m=world.shadowing_corr_m,
            seed=world.seed,
            beacon=beacon,
        )
    return BeaconRadio(model=model, field=shadow)


@dataclass(slots=True)
class RadioChannel:
    """One vehicle's receiver: eq. 1 + shadowing + fading + receiver, seeded.

    The per-sample noise stream is seeded with ``(seed, sysid)`` so every
    vehicle gets its own reproducible sequence regardless of how the vehicles
    interleave. ``shadowing_sigma_db`` is the i.i.d. per-sample shadowing
    (0 when the world's shadowing is a field: then it is in ``beacons``).
    """

    model: PathLossModel
    shadowing_sigma_db: float
    quantization_db: float | None
    rng: np.random.Generator
    fading_sigma_db: float = 0.0
    sensitivity_dbm: float | None = None
    beacons: dict[int, BeaconRadio] = field(default_factory=dict)

    @classmethod
    def create(
        cls,
        *,
        model: PathLossModel,
        shadowing_sigma_db: float,
        quantization_db: float | None,
        seed: int,
        sysid: int,
    ) -> RadioChannel:
        """The original channel: eq. 1, i.i.d. shadowing and quantization."""
        return cls(
            model=model,
            shadowing_sigma_db=shadowing_sigma_db,
            quantization_db=quantization_db,
            rng=np.random.default_rng([seed, sysid]),
        )

    @classmethod
    def from_world(cls, world: World, *, sysid: int) -> RadioChannel:
        """Vehicle ``sysid``'s receiver in ``world``, every effect it sets."""
        correlated = world.shadowing_corr_m is not None
        return cls(
            model=world.radio,
            shadowing_sigma_db=0.0 if correlated else world.shadowing_sigma_db,
            quantization_db=world.quantization_db,
            rng=np.random.default_rng(noise_stream(world, sysid)),
            fading_sigma_db=world.fading_sigma_db,
            sensitivity_dbm=world.sensitivity_dbm,
            beacons={b.number: beacon_radio(world, b.number) for b in world.beacons},
        )

    def sample_dbm(self, distance_m: float) -> float:
        """One RSSI sample in dBm for a receiver ``distance_m`` from the emitter
        (nominal eq. 1, i.i.d. shadowing, quantization: no beacon effects)."""
        value = path_loss_dbm(distance_m, self.model)
        if self.shadowing_sigma_db > 0:
            value += float(self.rng.normal(0.0, self.shadowing_sigma_db))
        return self._quantize(value)

    def measure_dbm(
        self, beacon: int, offset_enu: tuple[float, float, float]
    ) -> float | None:
        """One RSSI sample of ``beacon`` for a receiver at ``offset_enu``
        (metres, receiver minus beacon), or None below the sensitivity.

        Order: the beacon's own eq. 1, its shadowing field at the offset (or
        the i.i.d. shadowing), fading, rounding, then the sensitivity floor.
        """
        radio = self.beacons.get(beacon)
        model = self.model if radio is None else radio.model
        value = path_loss_dbm(math.hypot(*offset_enu), model)
        if radio is not None and radio.field is not None:
            value += float(radio.field.value_db(offset_enu))
        if self.shadowing_sigma_db > 0:
            value += float(self.rng.normal(0.0, self.shadowing_sigma_db))
        if self.fading_sigma_db > 0:
            value += float(self.rng.normal(0.0, self.fading_sigma_db))
        value = self._quantize(value)
        if self.sensitivity_dbm is not None and value < self.sensitivity_dbm:
            return None
        return value

    def _quantize(self, value: float) -> float:
        if self.quantization_db is not None:
            value = round(value / self.quantization_db) * self.quantization_db
        return value
