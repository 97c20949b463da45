"""Shared helpers of the peer tests (imported by conftest.py and the tests)."""

from __future__ import annotations

import socket
from dataclasses import dataclass

from tests.sitl_harness import SimProcess


@dataclass(frozen=True)
class Fleet:
    """The shared `gcs sitl --vehicles 12` child and the port MAVSDK listens on."""

    sim: SimProcess
    mavsdk_port: int

    def port(self, sysid: int) -> int:
        return self.sim.ports[sysid]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
