"""The payload's forward radio model: what RSSI a receiver at a point measures.

Paper eq. 1, ``P_r(d) = P0 - 10·λ·log10(d / d0)``, plus seeded log-normal
shadowing (sigma dB) and optional quantization. This code is deliberately
independent of ``planner.localize`` (which inverts eq. 1): a sign or unit error
in one cannot cancel out in the other during an end-to-end test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.types import PathLossModel

__all__ = ["RadioChannel", "path_loss_dbm"]


def path_loss_dbm(distance_m: float, model: PathLossModel) -> float:
    """Noise-free received power at ``distance_m`` (eq. 1).

    Distances below ``d0_m`` are clamped to ``d0_m`` (the model is not
    defined in the near field), so the result never exceeds ``p0_dbm``.
    """
    d = max(distance_m, model.d0_m)
    return model.p0_dbm - 10.0 * model.exponent * math.log10(d / model.d0_m)


@dataclass(slots=True)
class RadioChannel:
    """One vehicle's receiver: eq. 1 + shadowing + quantization, seeded.

    The noise stream is seeded with ``(seed, sysid)`` so every vehicle gets its
    own reproducible sequence regardless of how the vehicles interleave.
    """

    model: PathLossModel
    shadowing_sigma_db: float
    quantization_db: float | None
    rng: np.random.Generator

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
        return cls(
            model=model,
            shadowing_sigma_db=shadowing_sigma_db,
            quantization_db=quantization_db,
            rng=np.random.default_rng([seed, sysid]),
        )

    def sample_dbm(self, distance_m: float) -> float:
        """One RSSI sample in dBm for a receiver ``distance_m`` from the emitter."""
        value = path_loss_dbm(distance_m, self.model)
        if self.shadowing_sigma_db > 0:
            value += float(self.rng.normal(0.0, self.shadowing_sigma_db))
        if self.quantization_db is not None:
            value = round(value / self.quantization_db) * self.quantization_db
        return value
