"""The camera from CAMERA_INFORMATION: intrinsics, when to ask, and the tracker adopting it."""

import math

import pytest

from gcs.camera_info import CameraIntrinsics, CameraQuery
from gcs.tracker import Link
from protocol.dialect import mavlink_module
from mission.scenario import load_scenario
from tools.lockstep import LockstepRun

MAV = mavlink_module()


def _info(focal_mm=6.6, sensor_mm=4.8, width=640, height=480):
    return MAV.MAVLink_camera_information_message(0, [0] * 32, [0] * 32, 0, focal_mm, sensor_mm, 3.6, width, height,
                                                  0, 0, 0, b"")


def test_intrinsics_by_hand():
    camera = CameraIntrinsics.from_mavlink(_info(focal_mm=8.0, sensor_mm=6.4, width=800, height=600))
    assert camera.f_px == pytest.approx(1000.0)  # 8 mm x 800 px / 6.4 mm
    assert math.degrees(camera.fov_horizontal_rad) == pytest.approx(2 * math.degrees(math.atan(0.4)))


@pytest.mark.parametrize("fields", [dict(width=0), dict(height=0), dict(focal_mm=0.0), dict(focal_mm=math.nan),
                                    dict(sensor_mm=-1.0), dict(focal_mm=1000.0), dict(focal_mm=0.1)])
def test_values_no_camera_has_are_refused(fields):
    with pytest.raises(ValueError):
        CameraIntrinsics.from_mavlink(_info(**fields))


def test_the_query_asks_at_once_then_every_period_and_gives_up_once():
    query = CameraQuery(period_s=2.0, max_requests=3)
    asked = [t for t in (0.0, 0.5, 2.0, 3.9, 4.0, 6.0, 8.0) if query.due(t)]
    assert asked == [0.0, 2.0, 4.0]
    assert not query.given_up(5.9) and query.given_up(6.0) and not query.given_up(9.0)
    answered = CameraQuery()
    assert answered.due(0.0)
    answered.camera = CameraIntrinsics(640, 480, 879.0)
    assert not answered.due(10.0) and not answered.given_up(100.0)


@pytest.fixture(scope="module")
def run():
    run = LockstepRun(load_scenario(), 3, "cooperative")
    for i in range(6):
        run.step(i * 0.1)
    yield run
    run.close()


def test_in_lockstep_each_tracker_takes_its_vehicle_s_camera(run):
    scenario = load_scenario()
    configured = (scenario.camera.image_width_px / 2) / math.tan(math.radians(scenario.camera.fov_deg) / 2)
    for uav in run.uavs:
        tracker = uav.tracker
        assert tracker.camera_query.camera is not None and tracker.camera_query.requests == 1
        assert tracker.setup.f_px == pytest.approx(configured, rel=1e-6)  # float32 on the wire
        assert tracker.tracks._f_px == tracker.setup.f_px and tracker.search.camera is tracker.setup.camera


def test_a_malformed_camera_information_is_counted_and_dropped(run):
    tracker = run.uavs[0].tracker
    before, rejected = tracker.setup, tracker.counters.rejected_implausible
    msg = _info(focal_mm=-3.0)
    msg._header.srcSystem, msg._header.srcComponent = 1, 1
    tracker.handle(msg, Link.VEHICLE, 0.6)
    assert tracker.setup is before and tracker.counters.rejected_implausible == rejected + 1
