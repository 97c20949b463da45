"""What the real-autopilot tests need, and whether a missing piece skips or fails.

They need root (a private network namespace: ArduPilot SITL binds ports on all
interfaces) and the ArduCopter SITL binary (``GCS_ARDUPILOT_BIN``, default
``../shared/autopilots/ardupilot/arducopter`` beside the repository). Without
them the tests skip with the reason, except where ``GCS_REQUIRE_AUTOPILOT=1``
(set by ``.ci/run``): there a missing piece is a failure, never a skip.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from gcs.netns import netns_unavailable_reason

ROOT = Path(__file__).resolve().parents[2]
BINARY = Path(
    os.environ.get(
        "GCS_ARDUPILOT_BIN", ROOT.parent / "shared/autopilots/ardupilot/arducopter"
    )
)


def missing_reason() -> str | None:
    reason = netns_unavailable_reason()
    if reason is not None:
        return reason
    if not (BINARY.is_file() and os.access(BINARY, os.X_OK)):
        return f"no ArduPilot SITL binary at {BINARY} (set GCS_ARDUPILOT_BIN)"
    return None


def _skip_or_fail(reason: str) -> None:
    if os.environ.get("GCS_REQUIRE_AUTOPILOT") == "1":
        pytest.fail(f"GCS_REQUIRE_AUTOPILOT=1 but {reason}")
    pytest.skip(reason)


def require_netns() -> None:
    """Skip (or, under GCS_REQUIRE_AUTOPILOT=1, fail) without a private netns."""
    reason = netns_unavailable_reason()
    if reason is not None:
        _skip_or_fail(reason)


def require_autopilot() -> Path:
    """The binary, once root and the binary are known to be here."""
    reason = missing_reason()
    if reason is not None:
        _skip_or_fail(reason)
    return BINARY


@pytest.fixture
def ardupilot_binary() -> Path:
    """The binary, after checking everything the test needs is here."""
    return require_autopilot()
