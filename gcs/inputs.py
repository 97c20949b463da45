"""Reading a user's input file: one place for the errors every reader gives.

A missing, unreadable or non-UTF-8 file is bad input (exit 2): the message
names the file, what is wrong, and, for a missing file, what to run first.
"""

from __future__ import annotations

from pathlib import Path

from gcs.errors import UsageError

__all__ = ["read_input_bytes", "read_input_text"]


def read_input_bytes(path: Path, *, missing_hint: str = "") -> bytes:
    """The bytes of ``path``.

    Raises
    ------
    UsageError
        ``{path}: no such file{missing_hint}`` or ``{path}: cannot read (...)``.
    """
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise UsageError(f"{path}: no such file{missing_hint}") from None
    except OSError as err:
        raise UsageError(f"{path}: cannot read ({err.strerror})") from None


def read_input_text(path: Path, *, missing_hint: str = "") -> str:
    """The UTF-8 text of ``path``; otherwise as :func:`read_input_bytes`.

    Raises
    ------
    UsageError
        As :func:`read_input_bytes`, or ``{path}:{line}: not UTF-8 text``.
    """
    data = read_input_bytes(path, missing_hint=missing_hint)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise UsageError(f"{path}:{line}: not UTF-8 text") from None
