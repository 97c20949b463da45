"""Distances between anchor triples: what a group's three UAVs really fly.

A target is a triple ``A = (a_0, a_1, a_2)`` of anchors (horizontal metres
around home). When a group moves from target ``A`` to target ``B`` each UAV
flies from its anchor of ``A`` to its anchor of ``B`` under one of the six
slot bijections ``s`` (Fig. 5). Two distances of triples follow:

- ``bottleneck(A, B) = min_s max_k |a_k - b_s(k)|``, the longest single leg
  under the best bijection (the discrete W-infinity distance, a metric). Per
  segment, Alg. 3 picks exactly this bijection, so along a tour every UAV's
  length is at most the sum of the bottlenecks plus the longest home legs:
  routing on it minimises an *upper* bound of the longest UAV route.
- ``transport(A, B) = min_s sum_k |a_k - b_s(k)| / 3``, the mean leg under the
  best bijection (the W-1 distance of the uniform 3-point measures, a metric).
  Along a tour, the three routes' mean length is at least the sum of these, so
  it gives *lower* bounds.

Home is the triple ``(0, 0, 0)``: its bottleneck to ``A`` is ``max_k |a_k|``
and its transport distance ``mean_k |a_k|``.
"""

from __future__ import annotations

import numpy as np

from planner.allocate import PERMUTATIONS
from planner.types import FloatArray

__all__ = ["bottleneck", "home_bottleneck", "home_transport", "transport"]


def _legs(a: FloatArray, b: FloatArray) -> FloatArray:
    """``(3, 2)`` vs ``(n, 3, 2)`` -> ``(n, 6, 3)`` leg lengths per bijection."""
    moved = b[:, PERMUTATIONS, :]  # (n, 6, 3, 2): b_s(k)
    legs: FloatArray = np.linalg.norm(moved - a[None, None, :, :], axis=-1)
    return legs


def bottleneck(a: FloatArray, b: FloatArray) -> FloatArray:
    """Bottleneck distance from triple ``a`` (3, 2) to each of ``b`` (n, 3, 2)."""
    out: FloatArray = _legs(a, b).max(axis=2).min(axis=1)
    return out


def transport(a: FloatArray, b: FloatArray) -> FloatArray:
    """Mean-leg transport distance from ``a`` (3, 2) to each of ``b`` (n, 3, 2)."""
    out: FloatArray = _legs(a, b).sum(axis=2).min(axis=1) / 3.0
    return out


def home_bottleneck(b: FloatArray) -> FloatArray:
    """``max_k |b_k|`` for each triple of ``b`` (n, 3, 2)."""
    out: FloatArray = np.linalg.norm(b, axis=-1).max(axis=1)
    return out


def home_transport(b: FloatArray) -> FloatArray:
    """``mean_k |b_k|`` for each triple of ``b`` (n, 3, 2)."""
    out: FloatArray = np.linalg.norm(b, axis=-1).mean(axis=1)
    return out
