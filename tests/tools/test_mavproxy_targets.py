"""The ``cooptrack_targets`` MAVProxy module without a display: the ellipse, the camera footprint,
the picture built from frames (good and bad), and the shim with a fake MAVProxy state and map."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from protocol import messages
from protocol.codec import Codec
from protocol.dialect import mavlink_module
from protocol.units import GeoOrigin
from tools.mavproxy_targets import (
    CameraView, Label, Polygon, TargetPicture, camera_footprint_ne_m, ellipse_ne_m, removed_keys,
)
from mission.frames import euler_to_quaternion, rot_ned_from_camera


def _level_camera(yaw_rad: float, mount_pitch_rad: float, mount_yaw_rad: float) -> np.ndarray:
    """The camera of a level UAV: pitch about the horizon, yaw from the heading."""
    return rot_ned_from_camera(0.0, 0.0, yaw_rad, mount_yaw_rad, mount_pitch_rad)

MAV = mavlink_module()
CAMERA = CameraView(math.radians(40.0), 640, 480, 400.0)
F_PX = 320.0 / math.tan(math.radians(20.0))  # (W/2) / tan(FOV/2)
ORIGIN = GeoOrigin(47.3977, 8.5456, 488.0)


# ---------------------------------------------------------------- geometry
@pytest.mark.parametrize("cov", [np.diag([400.0, 25.0]), np.array([[90.0, 40.0], [40.0, 30.0]])])
def test_the_ellipse_is_the_95_percent_contour(cov):
    points = ellipse_ne_m(cov)
    assert points.shape == (37, 2)
    np.testing.assert_allclose(points[0], points[-1], atol=1e-9)  # closed
    squared = np.einsum("ki,ij,kj->k", points, np.linalg.inv(cov), points)
    np.testing.assert_allclose(squared, chi2.ppf(0.95, 2), rtol=1e-9)  # 5.99: 2.45 sigma


def test_a_degenerate_covariance_is_a_line_not_an_error():
    points = ellipse_ne_m(np.diag([100.0, -1e-12]))
    assert np.all(np.isfinite(points)) and np.max(np.abs(points[:, 1])) < 1e-6


def test_looking_straight_down_the_footprint_is_the_image_scaled_by_height():
    corners = camera_footprint_ne_m(100.0, _level_camera(0.0, math.radians(-90.0), 0.0), CAMERA)
    assert corners.shape == (5, 2)
    np.testing.assert_allclose(corners[0], corners[-1])
    # pinhole: a ground point at (n, e) below a camera at height h is at h * pixel / f
    np.testing.assert_allclose(np.sort(np.abs(corners[:4, 0])), [100.0 * 240.0 / F_PX] * 4, rtol=1e-9)
    np.testing.assert_allclose(np.abs(corners[:4, 1]), [100.0 * 320.0 / F_PX] * 4, rtol=1e-9)


def test_the_footprint_turns_with_the_heading_and_the_mount_yaw():
    north = camera_footprint_ne_m(100.0, _level_camera(0.0, math.radians(-45.0), 0.0), CAMERA)
    east = camera_footprint_ne_m(100.0, _level_camera(math.radians(60.0), math.radians(-45.0), math.radians(30.0)),
                                 CAMERA)
    # the centre of view is 100 m ahead at 45 degrees down: north, then turned 90 degrees east
    assert north[:4, 0].mean() > 60.0 and abs(north[:4, 1].mean()) < 1e-6
    np.testing.assert_allclose(east[:4], north[:4] @ np.array([[0.0, 1.0], [-1.0, 0.0]]), atol=1e-6)


def test_corners_above_the_horizon_end_at_the_camera_range():
    corners = camera_footprint_ne_m(100.0, _level_camera(0.0, 0.0, 0.0), CAMERA)  # looking at the horizon
    far = np.hypot(corners[:4, 0], corners[:4, 1])
    # the upper corners never meet the ground: they end at 400 m, projected to the ground
    top_down = (240.0 / F_PX) / math.sqrt(1.0 + (240.0 / F_PX) ** 2 + (320.0 / F_PX) ** 2)
    np.testing.assert_allclose(sorted(far)[2:], [400.0 * math.sqrt(1.0 - top_down**2)] * 2, rtol=1e-9)


# ---------------------------------------------------------------- frames into the picture
def _frame(msg, sysid=1, compid=1) -> bytes:
    return Codec(sysid, compid).encode(msg)


def _pose_frames(sysid=1, p_ne=(0.0, 0.0), height_m=100.0, yaw=0.0, mount_pitch=-90.0):
    lat, lon, _ = ORIGIN.to_geodetic(np.array([*p_ne, 0.0]))
    alt_mm = round((ORIGIN.alt_m + height_m) * 1000)
    return [
        _frame(MAV.MAVLink_global_position_int_message(1000, round(lat * 1e7), round(lon * 1e7), alt_mm,
                                                       round(height_m * 1000), 0, 0, 0, 0), sysid),
        _frame(MAV.MAVLink_attitude_message(1000, 0.0, 0.0, yaw, 0.0, 0.0, 0.0), sysid),
        _frame(MAV.MAVLink_gimbal_device_attitude_status_message(
            0, 0, 1000, MAV.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME,
            list(euler_to_quaternion(0.0, math.radians(mount_pitch), 0.0)), 0.0, 0.0, 0.0, 0, 0.0, 0.0, 0), sysid),
    ]


def _estimate_frame(sysid, target_id, p_ne, cov2):
    cov = np.zeros((4, 4))
    cov[:2, :2], cov[2:, 2:] = cov2, np.eye(2)
    est = messages.TargetEstimate(1.0, target_id, np.array(p_ne), np.zeros(2), cov, 1.0)
    return _frame(est.to_mavlink(ORIGIN), sysid, 191)


def _truth_frame(target_id, p_ne):
    return _frame(messages.TargetTruth(1.0, target_id, np.array(p_ne), np.zeros(2)).to_mavlink(ORIGIN))


def _ne(points, origin=ORIGIN) -> np.ndarray:
    return np.array([origin.to_ned(lat, lon)[:2] for lat, lon in points])


def _picture(frames, now_s=10.0) -> TargetPicture:
    picture = TargetPicture(CAMERA)
    for frame in frames:
        picture.on_frame(frame, now_s)
    return picture


def test_estimates_truth_and_footprints_become_shapes():
    cov_a, cov_b = np.diag([100.0, 36.0]), np.diag([25.0, 25.0])
    picture = _picture([*_pose_frames(1, (50.0, -20.0)), *_pose_frames(2, (-300.0, 0.0)),
                        _estimate_frame(1, 3, (120.0, 80.0), cov_a), _estimate_frame(2, 3, (125.0, 78.0), cov_b),
                        _truth_frame(3, (118.0, 81.0))])
    assert picture.dropped == 0
    shapes = {s.key: s for s in picture.shapes(10.0)}
    assert set(shapes) == {"cooptrack:footprint:1", "cooptrack:footprint:2", "cooptrack:ellipse:1:3",
                           "cooptrack:ellipse:2:3", "cooptrack:label:3", "cooptrack:truth:3"}
    ellipse = _ne(shapes["cooptrack:ellipse:1:3"].points) - [120.0, 80.0]
    np.testing.assert_allclose(np.einsum("ki,ij,kj->k", ellipse, np.linalg.inv(cov_a), ellipse),
                               chi2.ppf(0.95, 2), rtol=1e-3)  # the geodetic round trip costs a little
    footprint = _ne(shapes["cooptrack:footprint:1"].points) - [50.0, -20.0]
    np.testing.assert_allclose(np.abs(footprint[:4, 1]), 100.0 * 320.0 / F_PX, rtol=1e-4)
    label = shapes["cooptrack:label:3"]
    assert isinstance(label, Label) and label.text == "TGT3"
    np.testing.assert_allclose(_ne([label.point])[0], [125.0, 78.0], atol=0.05)  # the smaller |P|: UAV 2's
    np.testing.assert_allclose(_ne(shapes["cooptrack:truth:3"].points[:4]).mean(axis=0), [118.0, 81.0], atol=0.05)
    assert shapes["cooptrack:ellipse:1:3"].colour != shapes["cooptrack:ellipse:2:3"].colour


def test_a_footprint_needs_the_whole_pose():
    position, attitude, _gimbal = _pose_frames()
    assert _picture([position, attitude]).shapes(10.0) == []


def test_stale_shapes_leave_the_map():
    picture = _picture([*_pose_frames(), _estimate_frame(1, 1, (0.0, 0.0), np.eye(2))], now_s=10.0)
    assert len(picture.shapes(14.9)) == 3
    assert picture.shapes(15.1) == []
    assert removed_keys({"cooptrack:ellipse:1:1", "cooptrack:label:1"}, []) == {"cooptrack:ellipse:1:1",
                                                                                "cooptrack:label:1"}


def _nan_covariance_estimate() -> bytes:
    msg = messages.TargetEstimate(1.0, 1, np.zeros(2), np.zeros(2), np.eye(4)).to_mavlink(ORIGIN)
    msg.covariance = [math.nan] * 10
    return _frame(msg, 1, 191)


def _frame_with_bad_crc() -> bytes:
    frame = bytearray(_estimate_frame(1, 1, (0.0, 0.0), np.eye(2)))
    frame[-1] ^= 0xFF
    return bytes(frame)


@pytest.mark.parametrize("bad", [
    b"", b"\xfd\x01garbage", _frame_with_bad_crc(), _nan_covariance_estimate(),
    _frame(MAV.MAVLink_attitude_message(0, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0)),
    _frame(MAV.MAVLink_gimbal_device_attitude_status_message(0, 0, 0, 0, [0.0] * 4, 0, 0, 0, 0, 0, 0, 0)),
    _frame(MAV.MAVLink_global_position_int_message(0, 95 * 10**7, 0, 0, 0, 0, 0, 0, 0)),
])
def test_bad_frames_are_counted_and_dropped(bad):
    picture = _picture([bad])
    assert picture.dropped == 1
    assert picture.shapes(10.0) == []


def test_signed_frames_are_taken_without_the_key():
    from protocol.signing import SigningConfig

    codec = Codec(1, 191, SigningConfig(key=bytes(range(32)), link_id=0, timestamp_source=lambda: 1))
    est = messages.TargetEstimate(1.0, 1, np.zeros(2), np.zeros(2), np.eye(4)).to_mavlink(ORIGIN)
    picture = _picture([codec.encode(est)])
    assert picture.dropped == 0 and (1, 1) in picture.estimates


# ---------------------------------------------------------------- the MAVProxy shim
class _FakeSlipMap:
    def __init__(self) -> None:
        self.objects: dict[str, object] = {}
        self.cleared: list[str] = []

    def add_object(self, obj) -> None:
        if type(obj).__name__ == "SlipClearLayer":
            self.cleared.append(obj.layer)
        else:
            self.objects[obj.key] = obj

    def remove_object(self, key: str) -> None:
        self.objects.pop(key)


class _FakeMapModule:
    def __init__(self) -> None:
        self.map = _FakeSlipMap()


class _FakeMpState:
    """What MPModule reads of MAVProxy's state, with a map module loaded."""

    def __init__(self) -> None:
        self.public_modules = {"map": _FakeMapModule()}
        self.command_map: dict = {}
        self.completions: dict = {}
        self.multi_instance: dict = {}
        self.instance_count: dict = {}


class _Received:
    """A message as MAVProxy hands it to a module: its type and its raw frame."""

    def __init__(self, kind: str, frame: bytes) -> None:
        self.kind, self.frame = kind, bytearray(frame)

    def get_type(self) -> str:
        return self.kind

    def get_msgbuf(self) -> bytearray:
        return self.frame


@pytest.fixture
def shim(monkeypatch):
    monkeypatch.setenv("MAVLINK20", "1")  # for the pymavlink.mavutil MAVProxy imports
    pytest.importorskip("MAVProxy.modules.lib.mp_module")
    import cooptrack_targets

    clock = [100.0]
    mpstate = _FakeMpState()
    module = cooptrack_targets.CooptrackTargetsModule(mpstate, clock=lambda: clock[0])
    return module, mpstate, clock


def test_the_module_draws_on_the_map_and_removes_what_went_stale(shim, capsys):
    module, mpstate, clock = shim
    assert "cooptrack_targets" in mpstate.command_map and module.multi_vehicle
    # without the cooptrack dialect MAVProxy names our messages UNKNOWN_<id>; with it, by name
    types = ["GLOBAL_POSITION_INT", "ATTITUDE", "GIMBAL_DEVICE_ATTITUDE_STATUS"]
    for kind, frame in zip(types, _pose_frames()):
        module.mavlink_packet(_Received(kind, frame))
    module.mavlink_packet(_Received("UNKNOWN_61001", _estimate_frame(1, 2, (10.0, 10.0), np.eye(2))))
    module.mavlink_packet(_Received("TARGET_TRUTH", _truth_frame(2, (11.0, 9.0))))
    module.mavlink_packet(_Received("HEARTBEAT", b"not even looked at"))
    module.idle_task()
    drawn = mpstate.public_modules["map"].map.objects
    assert set(drawn) == {"cooptrack:footprint:1", "cooptrack:ellipse:1:2", "cooptrack:label:2",
                          "cooptrack:truth:2"}
    polygon = drawn["cooptrack:ellipse:1:2"]
    assert type(polygon).__name__ == "SlipPolygon" and polygon.layer == "CooptrackTargets"
    assert type(drawn["cooptrack:label:2"]).__name__ == "SlipLabel"
    module.cmd_targets(["status"])
    assert "1 UAVs, 1 estimates (tracker, target), 1 true targets, 0 frames dropped" in capsys.readouterr().out
    clock[0] += 10.0  # nothing new for longer than the timeout
    module.idle_task()
    assert drawn == {}
    module.unload()
    assert mpstate.public_modules["map"].map.cleared == ["CooptrackTargets"]
    assert "cooptrack_targets" not in mpstate.command_map


def test_the_module_takes_the_camera_of_a_scenario_file(shim, tmp_path, capsys):
    from mission.scenario import default_scenario_path

    module, _, _ = shim
    text = default_scenario_path().read_text().replace("fov_deg = 40.0 ", "fov_deg = 60.0 ")
    assert "fov_deg = 60.0" in text
    (tmp_path / "wide.toml").write_text(text)
    module.cmd_targets(["scenario", str(tmp_path / "wide.toml")])
    assert module.picture.camera.fov_rad == pytest.approx(math.radians(60.0))
    module.cmd_targets(["scenario", str(tmp_path / "missing.toml")])
    assert "missing.toml" in capsys.readouterr().out
    assert module.picture.camera.fov_rad == pytest.approx(math.radians(60.0))
