"""Energy of a vehicle, paper eqs. 3-5, plus the climb and descent of a sortie.

``E(n) = sum_k [ e_mo * ||q(n,k) - q(n,k-1)|| + e_p ]`` over the vehicle's
measurements, with the closing leg back to home added (C9-3): the horizontal
length of its closed tour home -> anchors in order -> home, times e_mo, plus
e_p per measurement. Communication energy is neglected, as in the paper.

Every vehicle also pays :func:`sortie_j` once, ``vertical_j_per_m * 2 *
altitude_m`` (takeoff to the flight altitude and the descent back, which the
paper leaves out; 0 with the default model). This module is the one place
that adds the terms up: routes, feasibility, bounds and ``plan.json`` all use
:func:`route_energy_j` or :func:`sortie_j`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from planner.types import EnergyModel

__all__ = ["closed_tour_length_m", "route_energy_j", "sortie_j"]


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


def sortie_j(model: EnergyModel, altitude_m: float) -> float:
    """Climb to ``altitude_m`` above home and descend back: ``v * 2 * altitude_m``.

    ``v`` is ``model.vertical_j_per_m``. Exactly 0.0 for the paper's model, so
    adding it leaves every default energy bit for bit unchanged.
    """
    if model.vertical_j_per_m == 0.0:
        return 0.0
    return model.vertical_j_per_m * 2.0 * altitude_m


def route_energy_j(
    length_m: float, n_measurements: int, model: EnergyModel, *, altitude_m: float
) -> float:
    """Eq. 5 plus the sortie's vertical flight.

    ``e_mo * closed horizontal length + e_p * measurements + sortie_j``; the
    sortie term is charged to every vehicle, with or without measurements
    (each mission takes off and returns).
    """
    energy = model.move_j_per_m * length_m + model.measure_j * n_measurements
    vertical = sortie_j(model, altitude_m)
    # `x + 0.0` is x, but skip it anyway: the paper's model stays literally eq. 5.
    return energy + vertical if vertical else energy
