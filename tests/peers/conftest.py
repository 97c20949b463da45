"""One `gcs sitl --vehicles 12` shared by the MAVSDK, MAVProxy and mavutil tests.

MAVSDK listens on ``mavsdk_port`` (the simulator pushes there, QGC style);
MAVProxy and mavutil talk to their own vehicle's port, which then answers them
(the last sender). Each peer test uses a different sysid.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Iterator

import pytest

from sitl.autopilot import DEFAULT_BOOT_S
from tests.peers.peer_support import Fleet, free_udp_port
from tests.sitl_harness import SimProcess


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
        # `gcs sitl` keeps the default boot window: like a freshly powered
        # ArduPilot the vehicles refuse missions (NO_SPACE) and arming until
        # it is over, so wait it out as an operator would.
        time.sleep(DEFAULT_BOOT_S + 0.5)
        yield Fleet(sim=sim, mavsdk_port=port)
        assert sim.stop(sig=signal.SIGINT) == 0  # gcs forwards Ctrl-C to its child
    finally:
        sim.close()
