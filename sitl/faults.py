"""Link fault injection, per direction and per vehicle, seeded.

A :class:`FaultLine` takes datagrams and returns when (in wall seconds) and
what to deliver: nothing (lost), once, twice (duplicated), late (latency),
later than its successors (reordered), or with flipped bytes (corrupted).
It is pure apart from its own seeded random generator.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from sitl.errors import SitlUsageError

__all__ = ["REORDER_DELAY_S", "FaultLine", "FaultSpec", "Faults", "parse_split"]

REORDER_DELAY_S = 0.03
"""Extra hold-back of a reordered datagram, so that later ones overtake it."""


@dataclass(frozen=True, slots=True, kw_only=True)
class FaultSpec:
    """Faults of one direction. Percentages are 0..100."""

    loss_pct: float = 0.0
    duplicate_pct: float = 0.0
    reorder_pct: float = 0.0
    corrupt_pct: float = 0.0
    latency_ms: float = 0.0

    def __post_init__(self) -> None:
        for name in ("loss_pct", "duplicate_pct", "reorder_pct", "corrupt_pct"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 100.0):
                raise SitlUsageError(f"{name} must be within 0..100, got {value}")
        if not (math.isfinite(self.latency_ms) and self.latency_ms >= 0):
            raise SitlUsageError(f"latency_ms must be >= 0, got {self.latency_ms}")

    @property
    def active(self) -> bool:
        return any(
            (
                self.loss_pct,
                self.duplicate_pct,
                self.reorder_pct,
                self.corrupt_pct,
                self.latency_ms,
            )
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class Faults:
    """``inbound`` = GCS to vehicle, ``outbound`` = vehicle to GCS."""

    inbound: FaultSpec = FaultSpec()
    outbound: FaultSpec = FaultSpec()


def parse_split(text: str, *, flag: str) -> tuple[float, float]:
    """``"20"`` (both ways) or ``"in:20,out:5"`` -> (inbound, outbound)."""
    try:
        if ":" not in text:
            value = float(text)
            return value, value
        inbound = outbound = 0.0
        for part in text.split(","):
            side, _, num = part.partition(":")
            side = side.strip()
            if side == "in":
                inbound = float(num)
            elif side == "out":
                outbound = float(num)
            else:
                raise ValueError(side)
    except ValueError as err:
        raise SitlUsageError(
            f"{flag} {text!r}: give a number for both directions, or in:N,out:M"
        ) from err
    return inbound, outbound


class FaultLine:
    """One direction of one vehicle's link."""

    __slots__ = ("_rng", "counts", "spec")

    def __init__(self, spec: FaultSpec, *, seed: int) -> None:
        self.spec = spec
        self._rng = random.Random(seed)
        self.counts = {"lost": 0, "duplicated": 0, "reordered": 0, "corrupted": 0}

    def push(self, data: bytes, *, now_s: float) -> list[tuple[float, bytes]]:
        """Deliveries for one datagram: ``[(release_wall_s, bytes), ...]``."""
        spec = self.spec
        rng = self._rng
        if spec.loss_pct and rng.random() * 100.0 < spec.loss_pct:
            self.counts["lost"] += 1
            return []
        copies = 1
        if spec.duplicate_pct and rng.random() * 100.0 < spec.duplicate_pct:
            self.counts["duplicated"] += 1
            copies = 2
        out = []
        for _ in range(copies):
            payload = data
            if spec.corrupt_pct and rng.random() * 100.0 < spec.corrupt_pct:
                self.counts["corrupted"] += 1
                buf = bytearray(data)
                for _ in range(rng.randint(1, 3)):
                    if buf:
                        buf[rng.randrange(len(buf))] ^= 1 << rng.randrange(8)
                payload = bytes(buf)
            delay = spec.latency_ms / 1000.0
            if spec.reorder_pct and rng.random() * 100.0 < spec.reorder_pct:
                self.counts["reordered"] += 1
                delay += REORDER_DELAY_S
            out.append((now_s + delay, payload))
        return out
