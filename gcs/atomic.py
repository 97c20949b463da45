"""Atomic file writes: a temp file in the same folder, fsync, then rename.

A reader never sees a half-written file, and a failed run leaves the old file
(or none) in place. A destination folder that cannot exist because part of its
path is a regular file is a :class:`~gcs.errors.UsageError` (exit 2) naming
that part, raised before anything is written.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

from gcs.errors import UsageError

__all__ = [
    "atomic_write_bytes",
    "atomic_write_files",
    "atomic_write_text",
    "check_folder",
]


def check_folder(folder: Path, *, flag: str | None = None) -> None:
    """Raise :class:`UsageError` if ``folder`` cannot be a folder.

    That is when ``folder`` itself, or the nearest of its parents that exists,
    is not a folder (a regular file, say). The message names ``flag`` (when
    given), ``folder`` and the offending part: ``--out a/b: a is a file, not a
    folder``. Nothing is created.
    """
    for part in (folder, *folder.parents):
        if part.is_dir():
            return
        if part.exists() or part.is_symlink():
            where = f"{flag} {folder}" if flag else str(folder)
            what = "a file, not a folder" if part.is_file() else "not a folder"
            raise UsageError(f"{where}: {part} is {what}; choose another folder")


def _make_folder(folder: Path) -> None:
    check_folder(folder)
    folder.mkdir(parents=True, exist_ok=True)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically, creating its folder."""
    _make_folder(path.parent)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp creates 0600; outputs are meant to be read by other tools
        # (QGC, Mission Planner), possibly as another user.
        os.chmod(tmp, 0o644)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write UTF-8 ``text`` with the given newlines untouched (LF stays LF)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_files(files: Mapping[Path, bytes]) -> None:
    """Write several files; all contents exist in memory before the first rename.

    Rendering everything first means an error while producing any output
    leaves no file written at all; so does a folder that cannot be created
    (:func:`check_folder`), checked for every file before the first write.
    """
    for folder in dict.fromkeys(path.parent for path in files):
        check_folder(folder)
    for path, data in files.items():
        atomic_write_bytes(path, data)
