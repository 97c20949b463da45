"""The names of the RSSI convention (DESIGN.md "RSSI"; docs/sitl.md "RSSI delivery").

One place for what both the live collector (:mod:`gcs.collect`) and the log
reader (:mod:`gcs.tlog_samples`) parse: ``RSSI<beacon>`` sample names (beacon
numbers from 1), the ``RSSI_N`` count and the mission item a ``DEBUG_VECT``
replay carries in ``y``.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["COUNT_NAME", "beacon_of", "item_of", "text_of"]

COUNT_NAME = "RSSI_N"


def text_of(name: Any) -> str:
    """A MAVLink ``char[]`` field as text (bytes or str, NUL padding cut)."""
    text = name.decode("utf-8", "replace") if isinstance(name, bytes) else str(name)
    return text.rstrip("\x00")


def beacon_of(name: Any) -> int | None:
    """The beacon number of an ``RSSI<N>`` name, or None if it is not one."""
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
