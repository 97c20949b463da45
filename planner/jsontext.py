"""JSON text as every reader of the project's files decodes it.

``json.loads`` raises :class:`json.JSONDecodeError` for bad text but
:class:`RecursionError` for a document nested deeper than the decoder's
stack (a hostile file of ``[[[[...``): :func:`decode_json` raises the first
for both, so every reader reports it as bad input (the file, line 1) instead
of crashing. It imports nothing of the planner, so the simulator may use it.
"""

from __future__ import annotations

import json
from typing import Any

__all__ = ["decode_json"]


def decode_json(text: str) -> Any:
    """``json.loads(text)``; too deep a document is a ``JSONDecodeError`` at 1:1."""
    try:
        return json.loads(text)
    except RecursionError:
        raise json.JSONDecodeError("nested too deeply", text, 0) from None
