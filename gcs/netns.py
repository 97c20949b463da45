"""A private network namespace, so a real autopilot's open ports stay private.

ArduPilot SITL binds some ports on every interface (SERIAL1/2 TCP, simulator
inputs). Inside a fresh network namespace the only interface is a loopback
that nothing outside can reach, so the autopilot and the gcs talk over
127.0.0.1 and no one else can talk to either of them.

Two ways in (Linux, root or CAP_SYS_ADMIN):

- :func:`enter_private_netns` moves *this* process. ``unshare(2)`` with
  ``CLONE_NEWNET`` applies to the calling thread only, so it must run while the
  process is single-threaded (before any thread, asyncio executor or logging
  thread starts); it checks ``threading.active_count() == 1``.
- :func:`preexec_private_netns` is a ``preexec_fn`` for
  :class:`subprocess.Popen`: the child, single-threaded between fork and exec,
  enters its own namespace. That is how a threaded parent (pytest) starts a
  driver that runs in private. :func:`popen_in_private_netns` wraps it.

No external binary (``unshare``, ``ip``) is used: libc's ``unshare`` through
ctypes, and ``lo`` is brought up with the SIOCGIFFLAGS/SIOCSIFFLAGS ioctls.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import fcntl
import os
import socket
import struct
import subprocess
import sys
import threading
from collections.abc import Sequence
from typing import Any

from gcs.errors import UsageError

__all__ = [
    "enter_private_netns",
    "netns_unavailable_reason",
    "popen_in_private_netns",
    "preexec_private_netns",
    "private_netns_possible",
]

# <sched.h>, <linux/sockios.h>, <net/if.h>; stable Linux ABI values.
_CLONE_NEWNET = 0x40000000
_SIOCGIFFLAGS = 0x8913
_SIOCSIFFLAGS = 0x8914
_IFF_UP = 0x1
_CAP_SYS_ADMIN = 21
# struct ifreq: char ifr_name[16], then a 24-byte union whose first member
# here is short ifr_flags (40 bytes on 64-bit Linux).
_IFREQ = struct.Struct("16sh22x")

_NEEDS = (
    "needs root for a private network namespace; run as root (or with "
    "CAP_SYS_ADMIN, e.g. `sudo` or `unshare -rn`), or skip the real-autopilot step"
)


def _has_cap_sys_admin() -> bool:
    """CAP_SYS_ADMIN in this process's effective set (from /proc/self/status)."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("CapEff:"):
                    return bool(int(line.split()[1], 16) >> _CAP_SYS_ADMIN & 1)
    except (OSError, ValueError):
        return False
    return False


def netns_unavailable_reason() -> str | None:
    """Why a private network namespace cannot be made here, or None if it can.

    Checks the platform and the privilege only: a container's seccomp policy
    may still refuse ``unshare``, which :func:`enter_private_netns` reports.
    """
    if not sys.platform.startswith("linux"):
        return f"private network namespaces are Linux only (this is {sys.platform})"
    if os.geteuid() != 0 and not _has_cap_sys_admin():
        return _NEEDS
    return None


def private_netns_possible() -> bool:
    """True on Linux as root or with CAP_SYS_ADMIN."""
    return netns_unavailable_reason() is None


def _unshare_net_and_lo_up() -> None:
    """unshare(CLONE_NEWNET) for the calling thread, then bring ``lo`` up.

    Raises OSError; safe between fork and exec (no locks, no threads).
    """
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    if libc.unshare(ctypes.c_int(_CLONE_NEWNET)) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"unshare(CLONE_NEWNET): {os.strerror(err)}")
    # A new namespace has lo with 127.0.0.1/8 and ::1 configured but down.
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        request = _IFREQ.pack(b"lo", 0)
        flags = _IFREQ.unpack(fcntl.ioctl(sock.fileno(), _SIOCGIFFLAGS, request))[1]
        fcntl.ioctl(sock.fileno(), _SIOCSIFFLAGS, _IFREQ.pack(b"lo", flags | _IFF_UP))


def enter_private_netns() -> None:
    """Move this process into a fresh network namespace with only ``lo`` (up).

    Call it first thing, while the process is single-threaded: the namespace
    is per thread, and threads started earlier would stay outside.

    Raises
    ------
    UsageError
        Not Linux, not privileged, other threads running, or the kernel refused.
    """
    reason = netns_unavailable_reason()
    if reason is not None:
        raise UsageError(reason)
    if threading.active_count() != 1:
        raise UsageError(
            "enter_private_netns() must run while the process is single-threaded "
            f"({threading.active_count()} threads are running); call it before "
            "starting threads, or start a child with preexec_private_netns"
        )
    try:
        _unshare_net_and_lo_up()
    except OSError as err:
        raise UsageError(f"{_NEEDS} (the kernel said: {err})") from None


def preexec_private_netns() -> None:
    """``preexec_fn`` for :class:`subprocess.Popen`: the child gets its own namespace.

    Runs in the forked child before exec; an OSError there makes Popen raise
    ``subprocess.SubprocessError`` in the parent. Check
    :func:`private_netns_possible` first for a clear message.
    """
    _unshare_net_and_lo_up()


def popen_in_private_netns(
    args: Sequence[str | os.PathLike[str]], **popen_kwargs: Any
) -> subprocess.Popen[Any]:
    """Start ``args`` in a fresh network namespace (loopback only).

    The parent may have threads. ``popen_kwargs`` go to :class:`subprocess.Popen`
    (but not ``preexec_fn``, which this sets).

    Raises
    ------
    UsageError
        Not possible here (not Linux or not privileged), or the kernel refused.
    """
    reason = netns_unavailable_reason()
    if reason is not None:
        raise UsageError(reason)
    if "preexec_fn" in popen_kwargs:
        raise TypeError("popen_in_private_netns sets preexec_fn itself")
    try:
        # preexec_fn, though threads may run: the child must unshare before exec.
        return subprocess.Popen(args, preexec_fn=preexec_private_netns, **popen_kwargs)
    except subprocess.SubprocessError as err:
        raise UsageError(f"{_NEEDS} (starting the child failed: {err})") from None
