"""AGA above :data:`planner.aga.DENSE_LIMIT`: no ``(M, M)`` array, the same search."""

from __future__ import annotations

import hashlib
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner.aga as aga_module
from planner.aga import DENSE_LIMIT, AGAParams, aga
from planner.types import EnergyModel

E = EnergyModel()


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.asarray(a, dtype=np.int64).tobytes()).hexdigest()[:16]


def _cities(m: int, seed: int) -> np.ndarray:
    return np.random.default_rng([m, seed]).random((m, 2)) * 5000.0


# Chromosomes of the dense implementation before the on-demand path existed
# (100 generations): small scenarios must keep these exact plans.
PINNED = [
    (60, 4, 0, 392762.8076166188, "134ce65b9035be86", "1ecbcc731f5380c9"),
    (60, 4, 1, 414890.14634764625, "a743d198db06ab14", "f8e20e00ccf64a4a"),
    (120, 4, 2, 742430.8436946985, "7ebfe31389a43f97", "de06f6dea0d0189f"),
    (120, 8, 3, 544945.5326832393, "1bdcd94f1230bdba", "ca77787969d8bb84"),
]


@pytest.mark.parametrize(("m", "groups", "seed", "fitness", "route", "breaks"), PINNED)
def test_small_scenarios_keep_their_plans(
    m: int, groups: int, seed: int, fitness: float, route: str, breaks: str
) -> None:
    found = aga(
        _cities(m, seed),
        groups,
        E,
        np.random.default_rng(seed),
        AGAParams(max_generations=100),
    )
    assert (_digest(found.route), _digest(found.breaks)) == (route, breaks)
    assert found.fitness_j == pytest.approx(fitness, rel=1e-12)


@pytest.mark.parametrize(("m", "groups", "seed"), [(60, 4, 0), (120, 8, 1), (37, 5, 2)])
def test_on_demand_path_is_the_dense_search(m: int, groups: int, seed: int) -> None:
    """Legs, mutation and break draws of the large path give the same chromosomes."""
    xy = _cities(m, seed)
    prm = AGAParams(max_generations=60)
    dense = aga(xy, groups, E, np.random.default_rng(seed), prm)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(aga_module, "DENSE_LIMIT", 0)
        lean = aga(xy, groups, E, np.random.default_rng(seed), prm)
    assert np.array_equal(lean.route, dense.route)
    assert np.array_equal(lean.breaks, dense.breaks)
    assert lean.history_j == dense.history_j
    assert (lean.generations, lean.stopped_by) == (dense.generations, dense.stopped_by)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 40), st.integers(1, 24), st.integers(0, 2**32 - 1))
def test_segment_mutation_equals_the_vectorised_one(
    m: int, rows: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    routes = np.argsort(rng.random((rows, m)), axis=1).astype(np.int64)
    kind = rng.integers(0, 4, rows).astype(np.int64)
    draw = int(rng.integers(2**32))
    want = aga_module._mutate_routes(routes, kind, np.random.default_rng(draw))
    ij = np.sort(np.random.default_rng(draw).integers(0, m, size=(rows, 2)), axis=1)
    got = aga_module._mutate_segments(routes, kind, ij)
    assert np.array_equal(got, want)


def test_large_path_allocates_no_all_pairs_array() -> None:
    m = 3000
    assert m > DENSE_LIMIT
    xy = _cities(m, 0)
    prm = AGAParams(max_generations=5)
    tracemalloc.start()
    try:
        found = aga(xy, 24, E, np.random.default_rng(0), prm)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert sorted(found.route.tolist()) == list(range(m))
    # one (M, M) float64 matrix is 72 MB; the population is 80 x M integers
    assert peak < m * m * 8 / 4
