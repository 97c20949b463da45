"""Paper-style random scenarios (Sec. VII-A), seeded.

Targets uniform in a ``side_m`` square (5 km) whose south-west corner is home;
three coarse positions per target uniform in a ``disk_m`` (100 m) disk around
it. Written as CSV with explicit ``anchor`` rows, so a plan of it uses the
paper's "three known coarse-grained positions".
"""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.types import GeoPoint, Scenario, Target

__all__ = ["DEFAULT_HOME", "paper_scenario"]

DEFAULT_HOME = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)


def paper_scenario(
    n_targets: int,
    *,
    seed: int = 0,
    side_m: float = 5000.0,
    disk_m: float = 100.0,
    home: GeoPoint = DEFAULT_HOME,
    with_anchors: bool = True,
) -> Scenario:
    """A seeded scenario like the paper's simulations."""
    if n_targets < 1:
        raise InvalidScenarioError(f"--targets {n_targets} must be >= 1")
    if seed < 0:
        raise InvalidScenarioError(f"--seed {seed} must be >= 0")
    if side_m <= 0 or disk_m <= 0:
        raise InvalidScenarioError("side and disk sizes must be > 0")
    rng = np.random.default_rng(seed)
    xy = rng.random((n_targets, 2)) * side_m
    r = disk_m * np.sqrt(rng.random((n_targets, 3)))
    a = rng.random((n_targets, 3)) * 2.0 * np.pi
    anchors = xy[:, None, :] + np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)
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
