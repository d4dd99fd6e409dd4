"""The gimbal manager's rules on their own: the configure codes of the MAVLink gimbal protocol v2
and who may point (the wire is in test_gimbal_manager_node.py)."""

from __future__ import annotations

import math

import pytest

from vehicle_sim.gimbal_manager import NOBODY, Controller, GimbalManager, GimbalRequestError

HOLDER, OTHER = Controller(255, 190), Controller(2, 191)


@pytest.mark.parametrize(("sender", "pair", "expected"), [
    (OTHER, (-1, -1), HOLDER),  # leave unchanged
    (OTHER, (-2, -2), OTHER),  # the sender itself
    (OTHER, (-3, -3), HOLDER),  # release: only by the one in control
    (HOLDER, (-3, -3), NOBODY),
    (OTHER, (0, 0), NOBODY),  # nobody
    (OTHER, (7, 8), Controller(7, 8)),  # an explicit component
])
def test_configure_codes_of_the_primary_pair(sender, pair, expected):
    manager = GimbalManager(1)
    manager.configure(HOLDER, (-2, -2, -1, -1), 0)
    assert manager.configure(sender, (*pair, -1, -1), 1) == (expected != HOLDER)
    assert manager.primary == expected and manager.secondary == NOBODY


def test_only_the_controllers_may_point_once_someone_holds_primary_control():
    manager = GimbalManager(1)
    assert manager.may_point(OTHER)  # nobody configured: anyone, as ArduPilot
    manager.configure(HOLDER, (-2, -2, 7, 8), 0)
    assert manager.may_point(HOLDER) and manager.may_point(Controller(7, 8))
    assert not manager.may_point(OTHER)
    manager.configure(HOLDER, (0, 0, -1, -1), 0)  # primary released, secondary kept
    assert manager.may_point(OTHER)


def test_earth_frame_yaw_is_relative_to_the_vehicle_yaw_given():
    manager = GimbalManager(1)
    target = manager.pitchyaw_target(-30.0, 170.0, math.nan, math.nan, 64, 0, math.radians(-30.0))
    assert target.pitch_rad == pytest.approx(math.radians(-30.0))
    assert target.yaw_rad == pytest.approx(math.radians(-160.0))  # 200 deg, wrapped


def test_a_device_that_is_not_ours_is_refused():
    with pytest.raises(GimbalRequestError, match="no gimbal device 2"):
        GimbalManager(1).configure(HOLDER, (-2, -2, -1, -1), 2)
