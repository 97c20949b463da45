"""Measurement positions ("anchors", the paper's coarse-grained positions).

A target with three anchors in the CSV uses them as given (paper Sec. III-A).
For the others the planner places three:

- ``circle`` (default): an equilateral triangle of radius ``anchor_radius_m``
  around the target, 120 degrees apart, the geometry that conditions
  trilateration best. All targets of one group share one orientation, chosen
  to shorten the group's routes: for two consecutive targets with the same
  orientation, moving every UAV by the centroid step is a valid slot mapping
  whose three legs all equal the centroid distance, and no mapping can do
  better on the sum, because ``sum_k |dc + r (u_pi(k) - u_k)| >= |3 dc|`` when
  ``sum_k u_k = 0``. What is left to choose is the orientation, which only
  changes the legs from and back to home; :func:`best_orientation` picks it.
- ``random``: uniform in the disk of radius ``anchor_radius_m`` (the paper's
  Sec. VII-A set-up), seeded.
"""

from __future__ import annotations

import numpy as np

from planner.types import FloatArray

__all__ = ["best_orientation", "circle_anchors", "random_anchors"]

_UNIT_ANGLES = np.array([0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0])


def circle_anchors(
    centers_xy: FloatArray, radius_m: float, theta_rad: float
) -> FloatArray:
    """``(M, 2)`` centres -> ``(M, 3, 2)`` triangle vertices at angle ``theta_rad``."""
    ang = theta_rad + _UNIT_ANGLES
    offsets = radius_m * np.column_stack([np.cos(ang), np.sin(ang)])  # (3, 2)
    return np.asarray(centers_xy, dtype=np.float64)[:, None, :] + offsets[None, :, :]


def random_anchors(
    centers_xy: FloatArray, radius_m: float, rng: np.random.Generator
) -> FloatArray:
    """``(M, 2)`` centres -> ``(M, 3, 2)`` points uniform in each disk."""
    m = len(centers_xy)
    r = radius_m * np.sqrt(rng.random((m, 3)))
    a = rng.random((m, 3)) * 2.0 * np.pi
    offsets = np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)
    return np.asarray(centers_xy, dtype=np.float64)[:, None, :] + offsets


def best_orientation(
    first_xy: FloatArray, last_xy: FloatArray, radius_m: float, steps: int = 240
) -> float:
    """Orientation minimising the longest pair of home legs of a group.

    With one orientation per group and the translation slot mapping, vehicle
    ``k`` flies home -> ``first + r u_k`` ... ``last + r u_k`` -> home, so its
    tour differs from its group mates' only in those two legs. The function of
    the angle has period 120 degrees; a grid of ``steps`` angles over that
    period (0.5 degree by default) is refined by a local golden-section search.
    """
    first = np.asarray(first_xy, dtype=np.float64)
    last = np.asarray(last_xy, dtype=np.float64)

    def worst(theta: float) -> float:
        ang = theta + _UNIT_ANGLES
        u = radius_m * np.column_stack([np.cos(ang), np.sin(ang)])
        legs = np.linalg.norm(first + u, axis=1) + np.linalg.norm(last + u, axis=1)
        return float(legs.max())

    period = 2.0 * np.pi / 3.0
    grid = np.arange(steps) * (period / steps)
    # worst() on the whole grid at once: the same arithmetic element by element
    ang = grid[:, None] + _UNIT_ANGLES[None, :]
    u = radius_m * np.stack([np.cos(ang), np.sin(ang)], axis=-1)  # (steps, 3, 2)
    legs = np.linalg.norm(first + u, axis=-1) + np.linalg.norm(last + u, axis=-1)
    values = [float(v) for v in legs.max(axis=1)]
    best = int(np.argmin(values))
    lo, hi = grid[best] - period / steps, grid[best] + period / steps
    g = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(30):
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        if worst(a) < worst(b):
            hi = b
        else:
            lo = a
    theta = float((lo + hi) / 2.0)
    if worst(theta) > values[best]:
        theta = float(grid[best])
    return theta % period
