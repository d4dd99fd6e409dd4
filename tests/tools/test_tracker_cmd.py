"""``cooptrack tracker --gimbal-protocol`` reaches the tracker's setup (default: mount)."""

from __future__ import annotations

import pytest

import gcs.tracker
from gcs.gimbal_control import GimbalProtocol
from tests.support import cue_file
from tools.cli import main


class _Built(Exception):
    """Raised instead of building the node: the setup is all this test needs."""


@pytest.mark.parametrize(("flags", "expected"), [
    ((), GimbalProtocol.MOUNT),
    (("--gimbal-protocol", "mount"), GimbalProtocol.MOUNT),
    (("--gimbal-protocol", "v2"), GimbalProtocol.V2),
])
def test_the_gimbal_protocol_option_sets_the_tracker_setup(monkeypatch, flags, expected, tmp_path):
    built = []

    def node(setup):
        built.append(setup.gimbal_protocol)
        raise _Built

    monkeypatch.setattr(gcs.tracker, "TrackerNode", node)
    with pytest.raises(_Built):
        main(["tracker", "--sysid", "1", "--vehicle", "127.0.0.1:9", "--cue", str(cue_file(tmp_path)), *flags])
    assert built == [expected]
