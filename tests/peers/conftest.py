"""One `gcs sitl --vehicles 12` shared by the MAVSDK, MAVProxy and mavutil tests.

MAVSDK listens on ``mavsdk_port`` (the simulator pushes there, QGC style);
MAVProxy and mavutil talk to their own vehicle's port, which then answers them
(the last sender). Each peer test uses a different sysid.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator

import pytest

from sitl.harness import SimProcess
from tests.peers.peer_support import Fleet, free_udp_port


@pytest.fixture(scope="session")
def fleet() -> Iterator[Fleet]:
    port = free_udp_port()
    args = [
        "--vehicles",
        "12",
        "--base-port",
        "0",
        "--gcs",
        f"udp:127.0.0.1:{port}",
        "--speedup",
        "100",
    ]
    sim = SimProcess(args, launcher=("-m", "gcs", "sitl"))
    try:
        assert len(sim.ports) == 12
        yield Fleet(sim=sim, mavsdk_port=port)
        assert sim.stop(sig=signal.SIGINT) == 0  # gcs forwards Ctrl-C to its child
    finally:
        sim.close()
