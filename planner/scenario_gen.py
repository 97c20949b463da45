"""Paper-style random scenarios (Sec. VII-A), seeded.

Targets uniform in a ``side_m`` square (5 km) whose south-west corner is home;
three coarse positions per target uniform in a ``disk_m`` (100 m) disk around
it. Written as CSV with explicit ``anchor`` rows, so a plan of it uses the
paper's "three known coarse-grained positions".

With ``locatable`` (``gcs scenario``), a draw that could not locate its
target (three positions on one line, or the target far outside a thin
triangle: :func:`planner.localize.geometry_problem` at the default flight
altitude) is drawn again from that target's own stream, so ``gcs plan``
accepts every generated scenario and the other targets keep their positions
(seed 0 of 60 targets has one: two positions 0.6 m apart). Without it (the
default, the benchmarks) the paper's draws come as they are: the energy
benchmarks fly no localization, and their published numbers stay the same.
"""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.localize import geometry_problem
from planner.types import FloatArray, GeoPoint, PlanParams, Scenario, Target

__all__ = ["DEFAULT_HOME", "paper_scenario"]

DEFAULT_HOME = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
_REDRAW_STREAM = 1
_MAX_REDRAWS = 100


def _disk_points(
    rng: np.random.Generator, centres: FloatArray, disk_m: float
) -> FloatArray:
    """Three points uniform in the ``disk_m`` disk around each of ``centres`` (N, 2)."""
    n = len(centres)
    r = disk_m * np.sqrt(rng.random((n, 3)))
    a = rng.random((n, 3)) * 2.0 * np.pi
    points: FloatArray = centres[:, None, :] + np.stack(
        [r * np.cos(a), r * np.sin(a)], axis=-1
    )
    return points


def _degenerate(anchors_xy: FloatArray, centre_xy: FloatArray) -> bool:
    """Whether hovering at ``anchors_xy`` (3, 2) cannot locate the target."""
    alt_m = PlanParams().altitude_m
    receivers = np.column_stack([anchors_xy, np.full(3, alt_m)])
    target = np.array([centre_xy[0], centre_xy[1], 0.0])
    return geometry_problem(receivers, target, height_known=True) is not None


def paper_scenario(
    n_targets: int,
    *,
    seed: int = 0,
    side_m: float = 5000.0,
    disk_m: float = 100.0,
    home: GeoPoint = DEFAULT_HOME,
    with_anchors: bool = True,
    locatable: bool = False,
) -> Scenario:
    """A seeded scenario like the paper's simulations (``locatable``: thin
    triangles drawn again, see the module docstring)."""
    if n_targets < 1:
        raise InvalidScenarioError(f"--targets {n_targets} must be >= 1")
    if seed < 0:
        raise InvalidScenarioError(f"--seed {seed} must be >= 0")
    if side_m <= 0 or disk_m <= 0:
        raise InvalidScenarioError("side and disk sizes must be > 0")
    rng = np.random.default_rng(seed)
    xy = rng.random((n_targets, 2)) * side_m
    anchors = _disk_points(rng, xy, disk_m)
    for i in range(n_targets if locatable else 0):
        redraw = np.random.default_rng([seed, _REDRAW_STREAM, i])
        for _ in range(_MAX_REDRAWS):
            if not _degenerate(anchors[i], xy[i]):
                break
            anchors[i] = _disk_points(redraw, xy[i : i + 1], disk_m)[0]
    frame = LocalFrame(home)
    # Ground points: the tangent plane's height offset is irrelevant to lat/lon
    # at these distances (well under a millimetre).
    centre_geo = frame.to_geodetic(np.column_stack([xy, np.zeros(n_targets)]))
    anchor_geo = frame.to_geodetic(
        np.column_stack([anchors.reshape(-1, 2), np.zeros(3 * n_targets)])
    ).reshape(n_targets, 3, 3)
    width = len(str(n_targets))
    targets = []
    for i in range(n_targets):
        targets.append(
            Target(
                name=f"T{i + 1:0{max(width, 2)}d}",
                beacon=i + 1,
                position=GeoPoint(
                    lat_deg=round(float(centre_geo[i, 0]), 8),
                    lon_deg=round(float(centre_geo[i, 1]), 8),
                ),
                anchors=tuple(
                    GeoPoint(
                        lat_deg=round(float(p[0]), 8), lon_deg=round(float(p[1]), 8)
                    )
                    for p in anchor_geo[i]
                )
                if with_anchors
                else (),
            )
        )
    return Scenario(home=home, targets=tuple(targets))
