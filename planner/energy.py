"""Energy of a vehicle, paper eqs. 3-5.

``E(n) = sum_k [ e_mo * ||q(n,k) - q(n,k-1)|| + e_p ]`` over the vehicle's
measurements, with the closing leg back to home added (C9-3): the horizontal
length of its closed tour home -> anchors in order -> home, times e_mo, plus
e_p per measurement. Communication energy is neglected, as in the paper.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from planner.types import EnergyModel

__all__ = ["closed_tour_length_m", "route_energy_j"]


def closed_tour_length_m(waypoints_xy: npt.ArrayLike) -> float:
    """Horizontal length of home (origin) -> waypoints -> home, metres.

    ``waypoints_xy`` is ``(K, 2)`` or ``(K, 3)``; only the first two columns count.
    """
    pts = np.asarray(waypoints_xy, dtype=np.float64)
    if pts.size == 0:
        return 0.0
    xy = pts.reshape(len(pts), -1)[:, :2]
    path = np.vstack([np.zeros(2), xy, np.zeros(2)])
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def route_energy_j(length_m: float, n_measurements: int, model: EnergyModel) -> float:
    """Eq. 5: e_mo * closed horizontal length + e_p * number of measurements."""
    return model.move_j_per_m * length_m + model.measure_j * n_measurements
