"""One flight per plan folder: an exclusive lock on ``OUT/``.

Two ground stations flying from one folder would both write its journal and
tlog, and a second ``gcs run`` would replace the plan under a flight in
progress. :func:`hold_folder` takes ``OUT/.gcs.lock`` with ``flock`` (held by
the open file, so it goes away with a process however it ends; the file
itself stays and means nothing on its own) and records who holds it, so the
refusal can name that process. Within one process the lock is re-entrant:
``gcs run`` holds it for the whole job and the flight it starts takes it
again.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import sys
from pathlib import Path
from types import TracebackType

from gcs.atomic import check_folder
from gcs.errors import UsageError

__all__ = ["LOCK_FILE", "FolderLock", "hold_folder"]

LOCK_FILE = ".gcs.lock"

_HELD: dict[Path, FolderLock] = {}


class FolderLock:
    """The held lock of one folder; :meth:`release` (or ``with``) ends it."""

    def __init__(self, folder: Path, fd: int, *, created: Path | None = None) -> None:
        self.folder = folder
        self._fd = fd
        self._depth = 1
        self._created = created  # the outermost folder the lock created

    def release(self) -> None:
        """Unlock (the last holder in this process). A folder this lock
        created and nothing else wrote to (a run refused before it wrote a
        file) is removed with its lock file: no output is left behind."""
        self._depth -= 1
        if self._depth > 0:
            return
        _HELD.pop(self.folder, None)
        if self._created is not None:
            with contextlib.suppress(OSError):
                if [p.name for p in self.folder.iterdir()] == [LOCK_FILE]:
                    (self.folder / LOCK_FILE).unlink()
                    self.folder.rmdir()
                    for parent in self.folder.parents:
                        if not parent.is_relative_to(self._created):
                            break
                        parent.rmdir()  # fails (and stops) unless empty
        fcntl.flock(self._fd, fcntl.LOCK_UN)
        os.close(self._fd)

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        err: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()


def hold_folder(folder: Path, *, flag: str | None = "--out") -> FolderLock:
    """Lock ``folder`` (created if missing) for this process.

    ``flag`` names the option the folder came from in the error when it
    cannot be a folder.

    Raises
    ------
    UsageError
        It cannot be a folder, or another process holds it (the message names
        its pid and command).
    """
    check_folder(folder, flag=flag)
    missing = [p for p in (folder, *folder.parents) if not p.exists()]
    folder.mkdir(parents=True, exist_ok=True)
    key = folder.resolve()
    created = missing[-1].resolve() if missing else None
    held = _HELD.get(key)
    if held is not None:
        held._depth += 1
        return held
    path = key / LOCK_FILE
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
        os.close(fd)
        raise UsageError(
            f"{folder} is in use by another gcs ({holder or 'pid unknown'}); "
            "wait for it to finish, or plan into another folder"
        ) from None
    except BaseException:
        os.close(fd)
        raise
    os.ftruncate(fd, 0)
    command = " ".join(["gcs", *sys.argv[1:3]]) if sys.argv else "gcs"
    os.pwrite(fd, f"pid {os.getpid()}: {command}\n".encode(), 0)
    lock = _HELD[key] = FolderLock(key, fd, created=created)
    return lock
