"""Hypothesis strategies for hostile but valid MAVLink: any message of a
given set of classes of the common dialect, every field any value its type
holds (edges, NaN and infinities included)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["messages", "pack"]

_INT = {
    "uint8_t": (0, 2**8 - 1),
    "int8_t": (-(2**7), 2**7 - 1),
    "uint16_t": (0, 2**16 - 1),
    "int16_t": (-(2**15), 2**15 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}


def _value(kind: str, length: int) -> st.SearchStrategy[Any]:
    if kind == "char":
        return st.binary(max_size=length)
    if kind in ("float", "double"):
        one: st.SearchStrategy[Any] = st.floats(width=32 if kind == "float" else 64)
    else:
        lo, hi = _INT[kind]
        one = st.one_of(st.sampled_from([lo, hi, 0, 1]), st.integers(lo, hi))
    return st.lists(one, min_size=length, max_size=length) if length else one


@st.composite
def _message(draw: st.DrawFn, classes: Sequence[type[Any]]) -> Any:
    cls = draw(st.sampled_from(classes))
    # array_lengths follow the wire order; fieldtypes the constructor's
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    values = [
        draw(_value(kind, lengths[name]))
        for name, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True)
    ]
    return cls(*values)


def messages(classes: Sequence[type[Any]]) -> st.SearchStrategy[Any]:
    """One message of one of ``classes``, with arbitrary field values."""
    return _message(classes)


def pack(msg: Any, sysid: int = 1, compid: int = 1) -> bytes:
    """``msg`` as one MAVLink 2 frame from ``sysid``/``compid``."""
    return bytes(msg.pack(mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)))
