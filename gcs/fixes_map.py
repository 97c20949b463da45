"""``fixes.png``: the plan map with the located targets on it.

The plan's map (:func:`gcs.export.map_figure`: routes, measurement
positions, the coarse target positions as ``x``) with each fix as a filled
dot, and, when the true positions are known (``world.json``), each true
position as ``+`` and an inset of the error per target against its reported
1-sigma radius. On a map kilometres wide a fix metres from its target sits on
top of it; the inset is where the metres show.
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

from gcs.export import map_figure, map_legend
from planner.geo import LocalFrame
from planner.types import GeoPoint, Plan

__all__ = ["fixes_figure", "render_fixes_png"]

FixRow = tuple[str, GeoPoint | None, float]
"""``(target name, fix or None, 1-sigma radius in metres or NaN)``."""


def render_fixes_png(
    plan: Plan, fixes: Sequence[FixRow], *, truth: Mapping[str, GeoPoint] | None = None
) -> bytes:
    """``fixes.png`` bytes (no timestamp metadata)."""
    fig = fixes_figure(plan, fixes, truth=truth)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


def fixes_figure(
    plan: Plan, fixes: Sequence[FixRow], *, truth: Mapping[str, GeoPoint] | None = None
) -> Any:
    """The map as a matplotlib ``Figure``; the fixes are the collection with
    ``gid`` ``"fixes"``. ``truth``: true position by target name."""
    fig = map_figure(plan)
    ax = fig.axes[0]
    frame = LocalFrame(plan.scenario.home)
    located = [(n, frame.point_to_enu(p), e) for n, p, e in fixes if p is not None]
    ax.scatter(
        [float(p[0]) for _, p, _ in located],
        [float(p[1]) for _, p, _ in located],
        s=22,
        color="#2ca02c",
        edgecolors="black",
        linewidths=0.4,
        label=f"fixes ({len(located)}/{len(fixes)} located)",
        zorder=6,
        gid="fixes",
    )
    title = ax.get_title()
    if truth:
        true = {n: frame.point_to_enu(p) for n, p in truth.items()}
        ax.scatter(
            [float(p[0]) for p in true.values()],
            [float(p[1]) for p in true.values()],
            marker="+",
            s=40,
            color="#9467bd",
            label="true positions",
            zorder=7,
        )
        errors = [
            (n, math.hypot(float(p[0] - true[n][0]), float(p[1] - true[n][1])), e)
            for n, p, e in located
            if n in true
        ]
        if errors:
            worst = max(errors, key=lambda x: x[1])
            title += (
                f"\nlocated {len(located)}/{len(fixes)}: error to truth mean "
                f"{sum(x[1] for x in errors) / len(errors):.2f} m, max "
                f"{worst[1]:.2f} m ({worst[0]})"
            )
            inset = fig.add_axes((0.745, 0.08, 0.235, 0.26))
            xs = range(len(errors))
            inset.bar(xs, [x[1] for x in errors], color="#2ca02c", label="error")
            sigma = [x[2] for x in errors]
            if any(math.isfinite(s) and s > 0 for s in sigma):
                inset.plot(
                    xs, sigma, color="black", linewidth=0.8, label="1-sigma estimate"
                )
            inset.set_xlabel("target", fontsize=7)
            inset.set_ylabel("horizontal error (m)", fontsize=7)
            inset.tick_params(labelsize=6)
            inset.legend(fontsize=6, frameon=False)
    ax.set_title(title, fontsize=10)
    map_legend(ax)
    return fig
