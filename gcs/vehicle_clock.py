"""A vehicle's clock (``time_boot_ms``) on the gcs's clock.

A vehicle stamps its telemetry with its own time since boot; the gcs stamps
what it receives with its own clock. Arrival jitters by milliseconds, which a
simulator running faster than real time turns into much more vehicle time
(at 100 x, 5 ms is half a second of flight), so comparing two vehicles by
arrival time misplaces them. :class:`BootClock` fits the line between the two
clocks from the pairs seen and maps either way.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

__all__ = ["BootClock"]

_FIT_MIN_SPAN_S = 1.0
"""Vehicle seconds a clock must span before its fitted line is used."""
_FIT_MIN_GCS_SPAN_S = 0.1
"""... and gcs seconds: a backlog read in one go (many reports, one arrival
time) alone gives a slope near 0, a rate hundreds of times the vehicle's, and
a prediction minutes ahead (a takeoff anchored there waited that long)."""
_BATCH_S = 0.001
"""Pairs that arrive within this many gcs seconds of the one before came in
one read (a backlog): the fit keeps only the latest of them, the least
delayed, so a backlog weighs as one report, not as many reports all late by
up to its length."""
_ANCHOR_WINDOW_S = 1.0
"""gcs seconds of recent pairs :meth:`BootClock.boot_ms_now` anchors on."""


@dataclass(slots=True)
class BootClock:
    """One vehicle's ``time_boot_ms`` on the gcs's clock.

    A least-squares line ``received = a + b x boot`` through the pairs seen,
    the latest of each read (:data:`_BATCH_S`; running sums, centred on the
    first pair so they stay exact): ``b`` is the
    gcs seconds per vehicle second (1 for a real vehicle, 1 / speedup for a
    simulator) and the line averages the arrival jitter out. Until the pairs
    span :data:`_FIT_MIN_SPAN_S` of vehicle time and
    :data:`_FIT_MIN_GCS_SPAN_S` of gcs time, :meth:`at` is the arrival time
    itself and :meth:`boot_ms_now` the latest report. A clock that goes back
    (the vehicle rebooted) starts over.
    """

    _origin: tuple[float, float] | None = None
    _n: int = 0
    _sb: float = 0.0
    _sr: float = 0.0
    _sbb: float = 0.0
    _sbr: float = 0.0
    _srr: float = 0.0
    _last_boot_s: float = -math.inf
    _last_received_s: float = 0.0
    _last_pair: tuple[float, float] = (0.0, 0.0)  # in the sums, centred
    _recent: deque[tuple[float, float]] = field(default_factory=deque)
    """``(boot_s, received_s)`` of the pairs of the last :data:`_ANCHOR_WINDOW_S`."""
    _fed: int = 0  # pairs observed, ever (a cache key that never repeats)
    _offset_fed: int = -1  # ... when _offset_s was computed
    _offset_s: float = 0.0  # max of boot - received * rate over _recent

    def observe(self, boot_ms: int, received_s: float) -> None:
        boot_s = boot_ms / 1000.0
        if self._origin is None or boot_s < self._last_boot_s:
            self._origin = (boot_s, received_s)
            self._n = 0
            self._sb = self._sr = self._sbb = self._sbr = self._srr = 0.0
            self._recent.clear()
        elif 0.0 <= received_s - self._last_received_s < _BATCH_S:
            self._add(*self._last_pair, sign=-1.0)  # the same read: a later one
        self._fed += 1
        self._recent.append((boot_s, received_s))
        while received_s - self._recent[0][1] > _ANCHOR_WINDOW_S:
            self._recent.popleft()
        self._last_boot_s = boot_s
        self._last_received_s = received_s
        self._last_pair = (boot_s - self._origin[0], received_s - self._origin[1])
        self._add(*self._last_pair, sign=1.0)

    def _add(self, b: float, r: float, *, sign: float) -> None:
        """Add (``sign`` 1) or take back (-1) one centred pair in the sums."""
        self._n += round(sign)
        self._sb += sign * b
        self._sr += sign * r
        self._sbb += sign * b * b
        self._sbr += sign * b * r
        self._srr += sign * r * r

    def _line(self) -> tuple[float, float, float, float] | None:
        """``(boot origin, received at the mean boot, mean boot, slope)``, or
        None until the pairs span enough vehicle time."""
        if self._origin is None or self._n < 3:
            return None
        n, sb, sr = self._n, self._sb, self._sr
        var = self._sbb - sb * sb / n
        if var <= 0 or var / n < (_FIT_MIN_SPAN_S / 4) ** 2:
            return None
        if (self._srr - sr * sr / n) / n < (_FIT_MIN_GCS_SPAN_S / 4) ** 2:
            return None
        slope = (self._sbr - sb * sr / n) / var
        if not slope > 0:
            return None
        return self._origin[0], self._origin[1] + sr / n, sb / n, slope

    def at(self, boot_ms: int, received_s: float) -> float:
        """When the vehicle's ``boot_ms`` was on the gcs's clock (``received_s``
        until the line is fitted)."""
        line = self._line()
        if line is None:
            return received_s
        b0, r_mean, b_mean, slope = line
        return r_mean + slope * (boot_ms / 1000.0 - b0 - b_mean)

    def boot_ms_now(self, gcs_s: float) -> float | None:
        """The vehicle's ``time_boot_ms`` now (``gcs_s`` on the gcs's clock):
        from the recent pairs (a simulator's achieved speedup drifts under
        load, so they are a better anchor than the whole line), each plus the
        gcs time since at the fitted rate, the latest of them: a report can
        only arrive late, and a gcs that reads a backlog of reports in one go
        (a loaded machine; at 100 x, 100 ms behind is 10 s of flight) would
        otherwise see the vehicle's clock lag by the backlog. None before any
        pair; the latest one heard until the line is fitted."""
        if self._origin is None:
            return None
        line = self._line()
        if line is None:
            return 1000.0 * self._last_boot_s
        rate = 1.0 / line[3]
        if gcs_s >= self._last_received_s:  # after every pair: one offset
            if self._offset_fed != self._fed:  # polled far more often than fed
                self._offset_fed = self._fed
                self._offset_s = max(b - r * rate for b, r in self._recent)
            return 1000.0 * (self._offset_s + gcs_s * rate)
        return 1000.0 * max(
            boot_s + max(gcs_s - received_s, 0.0) * rate
            for boot_s, received_s in self._recent
        )
