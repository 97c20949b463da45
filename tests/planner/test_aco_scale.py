"""ACO above :data:`planner.aco.DENSE_LIMIT`: candidate lists, no ``(M, M)`` array."""

from __future__ import annotations

import hashlib
import itertools
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner.aco as aco_module
from planner.aco import CANDIDATES, DENSE_LIMIT, ACOParams, aco
from planner.types import EnergyModel

E = EnergyModel()
FEW = ACOParams(n_ants=8, n_iterations=6)


def _cities(m: int, seed: int) -> np.ndarray:
    return np.random.default_rng([m, seed]).random((m, 2)) * 5000.0


def _digest(routes: tuple[tuple[int, ...], ...]) -> str:
    flat = [c for r in routes for c in (*r, -1)]
    return hashlib.sha256(np.asarray(flat, dtype=np.int64).tobytes()).hexdigest()[:16]


def _lean(
    xy: np.ndarray, groups: int, seed: int, prm: ACOParams
) -> aco_module.ACOResult:
    """The candidate-list colony on a small instance."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(aco_module, "DENSE_LIMIT", 0)
        return aco(xy, groups, E, np.random.default_rng(seed), prm)


# Colonies of the dense implementation before candidate lists existed: small
# scenarios must keep these exact routes.
PINNED = [
    (60, 4, 0, 246369.7098642582, "f8873674b86a6d4b"),
    (60, 4, 1, 258784.97738201948, "d8f1055809f16a73"),
    (120, 4, 2, 324877.51030768495, "e604af184b5478e2"),
    (120, 8, 3, 237846.8069695006, "ca99eb3a193c2c6d"),
]


@pytest.mark.parametrize(("m", "groups", "seed", "fitness", "routes"), PINNED)
def test_small_scenarios_keep_their_plans(
    m: int, groups: int, seed: int, fitness: float, routes: str
) -> None:
    found = aco(_cities(m, seed), groups, E, np.random.default_rng(seed), FEW)
    assert _digest(found.routes) == routes
    assert found.fitness_j == pytest.approx(fitness, rel=1e-12)


@settings(max_examples=20, deadline=None)
@given(
    st.integers(1, 40),
    st.integers(1, 6),
    st.integers(0, 2**16),
    st.booleans(),
)
def test_candidate_colony_routes_partition_the_cities(
    m: int, groups: int, seed: int, stacked: bool
) -> None:
    xy = _cities(m, seed)
    if stacked:  # coincident cities: a city need not be its own first neighbour
        xy[: m // 2] = xy[0]
    found = _lean(xy, groups, seed, ACOParams(n_ants=4, n_iterations=3))
    assert len(found.routes) == groups
    assert sorted(i for r in found.routes for i in r) == list(range(m))
    costs = []
    for r in found.routes:
        pts = np.array([(0.0, 0.0), *(xy[i] for i in r), (0.0, 0.0)])
        length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) if r else 0
        costs.append(E.move_j_per_m * length + E.measure_j * len(r))
    assert found.fitness_j == pytest.approx(max(costs), rel=1e-9, abs=1e-6)


def test_candidate_colony_is_seeded_and_improves() -> None:
    xy = _cities(80, 0)
    one = _lean(xy, 4, 1, ACOParams(n_ants=8, n_iterations=1))
    more = _lean(xy, 4, 1, ACOParams(n_ants=8, n_iterations=8))
    assert more.fitness_j <= one.fitness_j
    assert _lean(xy, 4, 1, ACOParams(n_ants=8, n_iterations=8)) == more


def test_candidate_lists_and_fallback() -> None:
    xy = _cities(300, 4)
    colony = aco_module._CandidateColony(xy, beta=3.0)
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    want = np.sort(d, axis=1)[:, :CANDIDATES]
    got = d[np.arange(len(xy))[:, None], colony.cand]
    assert np.allclose(got, want)  # the k nearest other cities, nearest first
    rng = np.random.default_rng(0)
    free = rng.random((50, len(xy))) < 0.02  # mostly visited: often off the lists
    free[np.arange(50), rng.integers(0, len(xy), 50)] = True
    here = rng.integers(0, len(xy), 50)
    free[np.arange(50), here] = False  # an ant stands on a visited city
    free[np.arange(50), (here + 1) % len(xy)] = True
    nxt = colony._nearest_free(here, free)
    assert free[np.arange(50), nxt].all()
    best = np.where(free, d[here], np.inf).min(axis=1)
    assert np.array_equal(d[here, nxt], best)


def test_deposits_stay_symmetric_on_the_lists() -> None:
    xy = _cities(100, 5)
    colony = aco_module._CandidateColony(xy, beta=3.0)
    colony.reset(1.0)
    # a walk that mostly follows the lists, with a few jumps off them
    route = tuple(dict.fromkeys(int(c) for c in colony.cand[:40:3].ravel()))
    colony.deposit((route, ()), 0.5)
    k = colony.cand.shape[1]
    trail = {
        (i, int(colony.cand[i, s])): colony.tau[i, s]
        for i in range(100)
        for s in range(k)
    }
    legs = set(itertools.pairwise(route))
    legs |= {(j, i) for i, j in legs}
    assert {e for e, t in trail.items() if t == 1.5} == legs & trail.keys()
    assert legs & trail.keys()  # some of the route's legs are on the lists
    for (i, j), t in trail.items():
        if (j, i) in trail:
            assert trail[(j, i)] == t
    assert colony.tau_home[route[0]] == colony.tau_home[route[-1]] == 1.5


def test_large_path_allocates_no_all_pairs_array() -> None:
    import scipy.spatial  # noqa: F401  (its import is not the colony's memory)

    m = 3000
    assert m > DENSE_LIMIT
    xy = _cities(m, 0)
    tracemalloc.start()
    try:
        found = aco(
            xy, 24, E, np.random.default_rng(0), ACOParams(n_ants=1, n_iterations=0)
        )
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert sorted(i for r in found.routes for i in r) == list(range(m))
    # one (M, M) float64 matrix is 72 MB; the colony holds O(M k)
    assert peak < m * m * 8 / 4
