"""The names of the RSSI convention (DESIGN.md "RSSI"; docs/sitl.md "RSSI delivery").

What the collector (:mod:`gcs.collect`; live, and replaying a tlog for
:mod:`gcs.tlog_samples`) parses: ``RSSI<beacon>`` sample names (beacon
numbers from 1), the ``RSSI_N`` count and the mission item a ``DEBUG_VECT``
replay carries in ``y``.
"""

from __future__ import annotations

import math

from gcs.mavlink import text_of

__all__ = ["COUNT_NAME", "beacon_of", "item_of"]

COUNT_NAME = "RSSI_N"


def beacon_of(name: str | bytes) -> int | None:
    """The beacon number of an ``RSSI<N>`` name (a ``char[]`` field, as
    :func:`gcs.mavlink.text_of` reads it), or None if it is not one."""
    text = text_of(name)
    if not text.startswith("RSSI") or not text[4:].isdigit():
        return None
    number = int(text[4:])
    return number if number >= 1 else None


def item_of(value: float) -> int | None:
    """A replay's mission item (``DEBUG_VECT.y``), or None if it is not one."""
    if not math.isfinite(value) or value < 0 or value != int(value):
        return None
    return int(value)
