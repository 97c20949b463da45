"""Lower bounds on the maximum vehicle energy of any feasible plan.

Both hold for every plan that measures each anchor of the given anchor set
once (the anchors are fixed input, or placed by the planner before routing),
with closed tours from home, and for any allocation of targets to groups:

- ``farthest-anchor``: the vehicle that measures at anchor ``a`` flies from
  home to ``a`` and back, so its tour is at least ``2 |a|`` long (triangle
  inequality), and it measures at least once: ``2 e_mo |a| + e_p``.
- ``spanning-tree average``: the N closed tours all pass through home, so
  their union is a connected graph on home and every anchor and its total
  length is at least that of the Euclidean MST on those points; there are
  exactly 3M measurements; the maximum is at least the mean:
  ``(e_mo W(MST(home + anchors)) + 3 M e_p) / N``. (This is the paper's
  Lemma 3 with the vehicles' real points instead of the group centroids.)
"""

from __future__ import annotations

import numpy as np

from planner.tdca import minimum_spanning_tree
from planner.types import EnergyModel, FloatArray, LowerBound

__all__ = ["lower_bounds"]


def lower_bounds(
    anchors_xy: FloatArray, n_uavs: int, energy: EnergyModel
) -> tuple[LowerBound, ...]:
    """Both bounds for ``(M, 3, 2)`` anchors (home at the origin)."""
    pts = np.asarray(anchors_xy, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return (LowerBound(name="empty", energy_j=0.0, why="no targets"),)
    far = float(np.linalg.norm(pts, axis=1).max())
    farthest = LowerBound(
        name="farthest-anchor",
        energy_j=2.0 * energy.move_j_per_m * far + energy.measure_j,
        why="the vehicle measuring at the farthest anchor flies there and back "
        "and measures at least once",
    )
    mst = minimum_spanning_tree(np.vstack([np.zeros(2), pts]))
    w = sum(e[2] for e in mst)
    average = LowerBound(
        name="spanning-tree average",
        energy_j=(energy.move_j_per_m * w + energy.measure_j * len(pts)) / n_uavs,
        why="all tours meet at home, so together they are at least as long as "
        "the MST of home and all anchors; the maximum is at least the mean",
    )
    return (farthest, average)
