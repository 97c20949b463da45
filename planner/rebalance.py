"""``fair``'s finishing phase: local search on the allocated UAV energies.

The routing search (:mod:`planner.fair`) balances the groups on the triple
transport metric, a lower bound of each group's mean UAV length; after the
slot allocation the costliest UAV sits above its group's metric. This phase
works on the real objective: the largest energy of any UAV, then the sum of
the groups' largest energies, then the sum of all lengths (so every
accepted move strictly lowers one of them and the search ends).

Each step takes the group holding the maximum and applies the best
improving move among

- re-allocation inside the group: one target takes another of its six slot
  bijections while the UAVs exchange the rest of their routes after it, or
  a run of consecutive targets is relabelled (a group's three vehicles are
  interchangeable, so over the run vehicle ``k`` may fly what vehicle
  ``sigma(k)`` flew);
- relocating one of its targets into another group, at the best place,
  slot bijection and tail relabel there (places whose mean length already
  exceeds the maximum are not scored in full).

Every candidate is scored exactly and incrementally on a valid allocation
(legs change only at the joints a move creates). The phase ends at a local
optimum, after ``max_evaluations`` neighbourhoods, or when ``stop`` (polled
before each neighbourhood) says so.

On paper-style scenarios (10 seeds, 4 groups) the re-allocation moves carry
nearly all of the gain: the capped exact programme of
:mod:`planner.exact_allocation` leaves on average about 15 m per group at
60 targets and 40 m at 120, and the phase lowers the plan's maximum by
0.17 kJ and 0.6 kJ in about 6 ms and 20 ms; relocations fired in 1 of 30
plans (those two, and 60 targets with circle anchors). A larger ``max_front`` on the costliest group afterwards gained
0.002 kJ for 20 ms, so it is not done.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from planner.allocate import PERMUTATIONS
from planner.types import EnergyModel, FloatArray

__all__ = ["Rebalanced", "rebalance"]

IntArray = npt.NDArray[np.int64]

_EPS = 1e-7
# Pair s in 0..35 = (pi, sigma): the inserted target's slot -> anchor map pi
# and the tail relabel sigma (slot k carries on with slot sigma(k)'s route).
_PI_K = PERMUTATIONS[np.repeat(np.arange(6), 6)]  # (36, 3)
_SIGMA_K = PERMUTATIONS[np.tile(np.arange(6), 6)]  # (36, 3)
_K = np.broadcast_to(np.arange(3), (36, 3))


@dataclass(frozen=True, slots=True)
class Rebalanced:
    """Per group: target order, slot allocation ``(n, 3)``, the three lengths.

    ``evaluations`` counts the neighbourhoods scored, ``moves`` the moves
    applied; ``stopped`` says ``stop`` cut the phase short.
    """

    orders: tuple[tuple[int, ...], ...]
    allocs: tuple[IntArray, ...]
    lengths_m: tuple[FloatArray, ...]
    evaluations: int
    moves: int
    stopped: bool


@dataclass(frozen=True, slots=True)
class _Move:
    """A scored move; ``key`` is the objective after it.

    ``"row"``: row ``i`` of group ``a`` takes pair ``s``'s pi and the rows
    after it its sigma. ``"run"``: rows ``i..j`` take ``alloc[:, sigma]``
    with ``sigma = PERMUTATIONS[s]``. ``"relocate"``: target ``i`` of ``a``
    leaves (the rows after it relabelled by ``PERMUTATIONS[i_s]``) and goes
    after augmented index ``j`` of ``b`` with pair ``s``.
    """

    kind: str
    a: int
    b: int
    i: int
    j: int
    s: int
    i_s: int
    key: tuple[float, float, float]


class _Group:
    """One group's route per slot: waypoints with home at both ends, prefixes."""

    def __init__(self, anchors: FloatArray, order: list[int], alloc: IntArray) -> None:
        self.anchors = anchors  # (M, 3, 2): every target's anchors in this group
        self.order = order
        self.alloc = alloc
        self.refresh()

    def refresh(self) -> None:
        n = len(self.order)
        idx = np.array(self.order, dtype=np.int64)[:, None]
        q = np.zeros((n + 2, 3, 2))
        q[1 : n + 1] = self.anchors[idx, self.alloc.reshape(n, 3)]
        self.q = q  # (n + 2, 3, 2): augmented index 0 and n + 1 are home
        legs = np.linalg.norm(np.diff(q, axis=0), axis=2)  # (n + 1, 3)
        self.pre = np.concatenate([np.zeros((1, 3)), np.cumsum(legs, axis=0)])
        self.lengths = self.pre[-1].copy()

    @property
    def n(self) -> int:
        return len(self.order)

    def through(self, p: IntArray, q: IntArray, ys: FloatArray) -> FloatArray:
        """Lengths ``(c, 36, 3)`` when the route runs Q[p] -> y -> Q[q] ...

        Slot ``k`` keeps its route up to augmented index ``p``, flies to
        anchor ``pi(k)`` of ``ys`` (``(c, 3, 2)``) and carries on with slot
        ``sigma(k)``'s route from augmented index ``q``.
        """
        y = ys[:, :, None, :]  # (c, anchor, 1, 2)
        into = np.linalg.norm(y - self.q[p][:, None], axis=3)  # (c, anchor, slot)
        onto = np.linalg.norm(y - self.q[q][:, None], axis=3)
        tail = self.lengths[None] - self.pre[q]  # (c, slot)
        out: FloatArray = (
            self.pre[p][:, None, :]
            + into[:, _PI_K, _K]
            + onto[:, _PI_K, _SIGMA_K]
            + tail[:, _SIGMA_K]
        )
        return out

    def mean_bound(self, p: IntArray, q: IntArray, ys: FloatArray) -> FloatArray:
        """``(c,)`` lower bound of the mean of the three lengths of :meth:`through`.

        Over the 36 pairs the legs into ``y`` are at least the cheapest
        bijection's, the legs out of it at least the cheapest matching's.
        """
        y = ys[:, :, None, :]
        into = np.linalg.norm(y - self.q[p][:, None], axis=3)  # (c, anchor, slot)
        onto = np.linalg.norm(y - self.q[q][:, None], axis=3)
        k = np.arange(3)
        legs_in = into[:, PERMUTATIONS, k].sum(axis=2).min(axis=1)
        legs_out = onto[:, PERMUTATIONS, k].sum(axis=2).min(axis=1)
        legs = legs_in + legs_out
        rest = self.pre[p].sum(axis=1) + (self.lengths[None] - self.pre[q]).sum(axis=1)
        out: FloatArray = (legs + rest) / 3.0
        return out

    def skip(self, p: IntArray, q: IntArray) -> FloatArray:
        """Lengths ``(c, 6, 3)`` when the route jumps Q[p] -> Q[q], tail relabelled."""
        nxt = self.q[q][:, PERMUTATIONS]  # (c, 6, 3, 2)
        tail = self.lengths[PERMUTATIONS][None] - self.pre[q][:, PERMUTATIONS]
        out: FloatArray = (
            self.pre[p][:, None, :]
            + np.linalg.norm(nxt - self.q[p][:, None], axis=3)
            + tail
        )
        return out

    def runs(self) -> tuple[FloatArray, FloatArray]:
        """Lengths after relabelling rows ``i..j`` by sigma: ``head[i] + tail[j]``.

        ``head`` and ``tail`` are ``(n, 6, 3)``; the sum is valid for ``i <= j``.
        """
        n, pre, q, perm = self.n, self.pre, self.q, PERMUTATIONS
        r = np.arange(n)
        # slot k enters the run (augmented i + 1) where slot sigma(k) was ...
        head = (
            pre[r][:, None, :]
            + np.linalg.norm(q[r + 1][:, perm] - q[r][:, None], axis=3)
            - pre[r + 1][:, perm]
        )
        # ... and leaves it (augmented j + 1) for its own route again
        tail = (
            pre[r + 1][:, perm]
            + np.linalg.norm(q[r + 2][:, None] - q[r + 1][:, perm], axis=3)
            + (self.lengths[None] - pre[r + 2])[:, None, :]
        )
        return head, tail


def _lex_min(first: FloatArray, second: FloatArray) -> int:
    """Flat index of the smallest ``first``, ties (within tolerance) by ``second``."""
    f, g = first.reshape(-1), second.reshape(-1)
    ties = f <= f.min() + _EPS
    return int(np.flatnonzero(ties)[np.argmin(g[ties])])


def _relabelled(alloc: IntArray, lo: int, hi: int, sigma: IntArray) -> IntArray:
    """Rows ``lo..hi - 1``: slot ``k`` takes what slot ``sigma[k]`` had."""
    out = alloc.copy()
    out[lo:hi] = alloc[lo:hi][:, sigma]
    return out


class _Phase:
    def __init__(
        self,
        anchors_by_group: FloatArray,
        orders: Sequence[Sequence[int]],
        allocs: Sequence[IntArray],
        energy: EnergyModel,
    ) -> None:
        self.e_mo, self.e_p = energy.move_j_per_m, energy.measure_j
        self.groups = [
            _Group(
                anchors_by_group[g],
                list(o),
                np.array(a, dtype=np.int64).reshape(len(o), 3),
            )
            for g, (o, a) in enumerate(zip(orders, allocs, strict=True))
        ]
        self.costs = [self.cost(g.lengths, g.n) for g in self.groups]

    def cost(self, lengths: FloatArray, n: int) -> float:
        return self.e_mo * float(lengths.max()) + self.e_p * n if n else 0.0

    def costs_of(self, lengths: FloatArray, n: int) -> FloatArray:
        """Group cost for candidate lengths ``(..., 3)`` of a group of ``n``."""
        if n == 0:
            return np.zeros(lengths.shape[:-1])
        out: FloatArray = self.e_mo * lengths.max(axis=-1) + self.e_p * n
        return out

    def objective(self) -> tuple[float, float, float]:
        total = sum(float(g.lengths.sum()) for g in self.groups)
        return (max(self.costs), sum(self.costs), total)

    def better(self, key: tuple[float, float, float]) -> bool:
        old = self.objective()
        for new_v, old_v in zip(key, old, strict=True):
            if new_v < old_v - _EPS:
                return True
            if new_v > old_v + _EPS:
                return False
        return False

    def _rest(self, groups: set[int]) -> tuple[float, float, float]:
        others = [g for g in range(len(self.groups)) if g not in groups]
        return (
            max((self.costs[g] for g in others), default=0.0),
            sum(self.costs[g] for g in others),
            sum(float(self.groups[g].lengths.sum()) for g in others),
        )

    # -- moves -------------------------------------------------------------
    def slots(self, a: int) -> _Move | None:
        """Best re-allocation of group ``a`` (one row, or a relabelled run)."""
        g = self.groups[a]
        n = g.n
        if n == 0:
            return None
        r = np.arange(n)
        # one row: new bijection pi for row i, the rows after it relabelled
        row = g.through(r, r + 2, g.anchors[np.array(g.order)])  # (n, 36, 3)
        head, tail = g.runs()
        # rows i..j relabelled by sigma: lengths head[i] + tail[j], i <= j
        run_max = np.maximum.reduce(
            [head[:, None, :, k] + tail[None, :, :, k] for k in range(3)]
        )  # (n, n, 6)
        run_max[np.tril_indices(n, -1)] = np.inf
        run_sum = head.sum(axis=2)[:, None] + tail.sum(axis=2)[None]
        k_row = _lex_min(row.max(axis=2), row.sum(axis=2))
        k_run = _lex_min(run_max, run_sum)
        lengths_row = row.reshape(-1, 3)[k_row]
        i_run, j_run, s_run = np.unravel_index(k_run, run_max.shape)
        lengths_run = head[i_run, s_run] + tail[j_run, s_run]
        rest_max, rest_cost, rest_len = self._rest({a})
        moves = []
        for kind, k, lengths in (
            ("row", k_row, lengths_row),
            ("run", k_run, lengths_run),
        ):
            cost = self.cost(lengths, n)
            key = (
                max(rest_max, cost),
                rest_cost + cost,
                rest_len + float(lengths.sum()),
            )
            if kind == "row":
                i_k, s = divmod(k, 36)
                moves.append(_Move(kind, a, a, i_k, i_k, s, 0, key))
            else:
                moves.append(
                    _Move(kind, a, a, int(i_run), int(j_run), int(s_run), 0, key)
                )
        return min(moves, key=lambda m: m.key)

    def relocate(self, a: int, b: int) -> _Move | None:
        """Move one target of ``a`` into ``b``, at its best place and slots.

        Only places where ``b``'s mean length (a lower bound of its longest)
        keeps it below the current maximum are scored in full.
        """
        ga, gb = self.groups[a], self.groups[b]
        if ga.n == 0:
            return None
        r = np.arange(ga.n)
        out = ga.skip(r, r + 2)  # (na, 6, 3): a without target i
        c_out = self.costs_of(out, ga.n - 1)
        s_out = np.argmin(c_out, axis=1)
        ca, len_a = c_out[r, s_out], out[r, s_out].sum(axis=1)
        nq = gb.n + 1
        ys = gb.anchors[np.array(ga.order)]  # (na, 3, 2) as they lie in b
        x, p = np.divmod(np.arange(ga.n * nq), nq)  # x after augmented p of b
        mean = gb.mean_bound(p, p + 1, ys[x])
        keep = self.e_mo * mean + self.e_p * nq <= max(self.costs) + _EPS
        if not keep.any():
            return None
        x, p = x[keep], p[keep]
        into = gb.through(p, p + 1, ys[x])  # (c, 36, 3)
        c_in = self.costs_of(into, nq)
        k = np.argmin(c_in, axis=1)
        c = np.arange(len(x))
        cb, len_b = c_in[c, k], into[c, k].sum(axis=1)
        rest_max, rest_cost, rest_len = self._rest({a, b})
        new_max = np.maximum(np.maximum(ca[x], cb), rest_max)
        new_cost = ca[x] + cb + rest_cost
        new_len = len_a[x] + len_b + rest_len
        i = int(np.lexsort((new_len, new_cost, new_max))[0])
        key = (float(new_max[i]), float(new_cost[i]), float(new_len[i]))
        xi = int(x[i])
        return _Move("relocate", a, b, xi, int(p[i]), int(k[i]), int(s_out[xi]), key)

    # -- applying ----------------------------------------------------------
    def apply(self, m: _Move) -> None:
        ga, gb = self.groups[m.a], self.groups[m.b]
        pi, sigma = _PI_K[m.s], _SIGMA_K[m.s]
        if m.kind == "row":
            alloc = _relabelled(ga.alloc, m.i + 1, ga.n, sigma)
            alloc[m.i] = pi
            ga.alloc = alloc
        elif m.kind == "run":
            ga.alloc = _relabelled(ga.alloc, m.i, m.j + 1, PERMUTATIONS[m.s])
        else:
            x = ga.order.pop(m.i)
            rest = np.delete(ga.alloc, m.i, axis=0)
            ga.alloc = _relabelled(rest, m.i, len(rest), PERMUTATIONS[m.i_s])
            alloc = _relabelled(gb.alloc, m.j, gb.n, sigma)
            gb.alloc = np.insert(alloc, m.j, pi, axis=0)
            gb.order.insert(m.j, x)
        for g in {m.a, m.b}:
            self.groups[g].refresh()
            self.costs[g] = self.cost(self.groups[g].lengths, self.groups[g].n)


def rebalance(
    anchors_by_group: FloatArray,
    orders: Sequence[Sequence[int]],
    allocs: Sequence[IntArray],
    energy: EnergyModel,
    *,
    max_evaluations: int,
    stop: Callable[[], bool] | None = None,
) -> Rebalanced:
    """Lower the largest allocated UAV energy by re-allocating and moving targets.

    ``anchors_by_group`` is ``(G, M, 3, 2)``: where each target's anchors lie
    if it flies in group ``g`` (the same for given anchors; circle anchors
    take the group's orientation). ``allocs`` are the groups' slot
    allocations for ``orders``. The result is never worse than the input.
    """
    phase = _Phase(anchors_by_group, orders, allocs, energy)
    evaluations = moves = 0
    stopped = False

    def more() -> bool:
        nonlocal stopped
        if evaluations >= max_evaluations:
            return False
        stopped = stop is not None and stop()
        return not stopped

    while more():
        a = int(np.argmax(phase.costs))
        evaluations += 1
        best = phase.slots(a)
        if best is None or not phase.better(best.key):
            best = None
            for b in range(len(phase.groups)):
                if b == a:
                    continue
                if not more():
                    break
                evaluations += 1
                found = phase.relocate(a, b)
                if found is not None and (best is None or found.key < best.key):
                    best = found
            if best is None or not phase.better(best.key):
                break
        phase.apply(best)
        moves += 1
    return Rebalanced(
        orders=tuple(tuple(g.order) for g in phase.groups),
        allocs=tuple(g.alloc for g in phase.groups),
        lengths_m=tuple(g.lengths.copy() for g in phase.groups),
        evaluations=evaluations,
        moves=moves,
        stopped=stopped,
    )
