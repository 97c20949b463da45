"""The geofence over loopback UDP against a sitl child: ``gcs upload`` puts
each vehicle's fence on board with its mission, and an independent pymavlink
client (tests/sitl_harness.py) reads the fence plan and parameters back."""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.fence import FENCE_MISSION_TYPE, compare_fences
from gcs.flight import load_flight_plan
from gcs.session import fences_of
from tests.integration.test_gcs_flight import gcs_here, small_plan  # noqa: F401
from tests.sitl_harness import MavClient, SimProcess

pytestmark = [pytest.mark.integration]


@pytest.mark.timeout(90)
def test_gcs_upload_puts_the_fence_on_board_over_udp(
    small_plan: Path,  # noqa: F811
    capsys: pytest.CaptureFixture[str],
) -> None:
    fp = load_flight_plan(small_plan)
    with SimProcess(["--vehicles", "6", "--base-port", "0", "--speedup", "100"]) as sim:
        ports = sim.ports
        spec = ",".join(f"udp:127.0.0.1:{p}" for _, p in sorted(ports.items()))
        code, _, err = gcs_here(capsys, "upload", str(small_plan), "--vehicles", spec)
        assert code == 0, err
        assert "fence: 6 vehicles" in err
        fences = fences_of(fp)
        for sysid in fp.sysids:
            with MavClient(remote=("127.0.0.1", ports[sysid])) as client:
                items = client.download(sysid, mission_type=FENCE_MISSION_TYPE)
                assert items is not None
                assert compare_fences(fences[sysid].items, items) == []
                client.send(
                    mavlink2.MAVLink_param_request_read_message(
                        target_system=sysid,
                        target_component=1,
                        param_id=b"FENCE_ENABLE",
                        param_index=-1,
                    ),
                    to=sysid,
                )
                value = client.wait_for(
                    "PARAM_VALUE",
                    sysid=sysid,
                    timeout_s=5.0,
                    where=lambda m: m.param_id == "FENCE_ENABLE",
                )
                assert value is not None
                assert value.param_value == 1.0
