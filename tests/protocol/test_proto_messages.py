"""Typed messages: validation, round trips through real bytes, covariance packing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol import messages as M
from protocol.codec import Codec
from protocol.dialect import mavlink_module

MOD = mavlink_module()


def _cov(rng) -> np.ndarray:
    a = rng.normal(size=(4, 4))
    return a @ a.T + 0.1 * np.eye(4)


def _through_wire(typed, origin):
    """typed -> pymavlink message -> bytes -> pymavlink message -> typed."""
    frame = Codec(1, 1).encode(typed.to_mavlink(origin))
    (msg,) = Codec(2, 1).feed(frame)
    back = M.from_mavlink(msg, origin)
    assert type(back) is type(typed)
    return back


def test_msg_ids_match_generated_module():
    for msg_id, cls in M.TYPED_MESSAGES.items():
        assert MOD.mavlink_map[msg_id].msgname == {
            M.TargetDetection: "TARGET_DETECTION", M.TargetEstimate: "TARGET_ESTIMATE",
            M.PathClaim: "PATH_CLAIM", M.PathOptions: "PATH_OPTIONS", M.GimbalClaim: "GIMBAL_CLAIM",
            M.TrackerStatus: "TRACKER_STATUS", M.TargetTruth: "TARGET_TRUTH",
            M.CustodyBid: "CUSTODY_BID"}[cls]
    assert int(M.CooptrackMode.COOPERATIVE) == MOD.COOPTRACK_MODE_COOPERATIVE
    assert int(M.CooptrackMode.CUSTODY) == MOD.COOPTRACK_MODE_CUSTODY
    assert int(M.EstimateFlags.FUSED) == MOD.COOPTRACK_ESTIMATE_FLAGS_FUSED


def test_covariance_upper_triangle_layout():
    cov = np.arange(16, dtype=float).reshape(4, 4)
    cov = np.triu(cov) + np.triu(cov, 1).T
    assert M.cov_to_upper(cov) == [0, 1, 2, 3, 5, 6, 7, 10, 11, 15]
    np.testing.assert_array_equal(M.upper_to_cov(M.cov_to_upper(cov)), cov)


def test_upper_triangle_is_numpys_triu_in_row_major_order(rng):
    for _ in range(200):
        cov = rng.normal(size=(4, 4))  # not symmetric: only the upper triangle may be read
        cov[0, 1] = -0.0
        upper = M.cov_to_upper(cov)
        assert [repr(v) for v in upper] == [repr(v) for v in cov[np.triu_indices(4)].tolist()]


F32_MAX = float(np.finfo(np.float32).max)


@pytest.mark.parametrize("values", [
    [], [0.0], [1.0, -2.0], [F32_MAX, -F32_MAX], [math.nextafter(F32_MAX, math.inf)], [1.0, math.nan],
    [math.nan, 1.0], [math.inf, 0.0], [0.0, -math.inf], [1e-45, -0.0] * 8, [2.0] * 15 + [math.nan],
])
def test_all_within_float32_is_finite_and_in_range(values):
    from protocol.validation import all_within_float32

    expected = all(math.isfinite(v) and abs(v) <= F32_MAX for v in values)
    assert all_within_float32(values) is expected


def test_target_estimate_round_trip(origin, rng):
    cov = _cov(rng)
    est = M.TargetEstimate(12.345678, 65534, [1500.25, -820.5], [3.5, -1.25], cov,
                           last_observed_s=12.0, flags=M.EstimateFlags.OWN_OBSERVATION | M.EstimateFlags.FUSED)
    back = _through_wire(est, origin)
    assert back.time_s == est.time_s and back.target_id == 65534
    np.testing.assert_allclose(back.p_ne_m, est.p_ne_m, atol=0.01)  # degE7 ~ 1 cm
    np.testing.assert_allclose(back.v_ne_mps, est.v_ne_mps, rtol=1e-7)
    np.testing.assert_allclose(back.cov, cov, rtol=1e-6)
    assert back.last_observed_s == 12.0 and back.flags == est.flags
    assert np.array_equal(back.cov, back.cov.T)


def test_never_observed_and_observed_at_zero(origin):
    est = M.TargetEstimate(1.0, 0, [0, 0], [0, 0], np.eye(4))
    assert _through_wire(est, origin).last_observed_s is None
    at_zero = M.TargetEstimate(1.0, 0, [0, 0], [0, 0], np.eye(4), last_observed_s=0.0)
    assert _through_wire(at_zero, origin).last_observed_s == pytest.approx(0.0, abs=1e-6)


def test_detection_round_trip(origin):
    det = M.TargetDetection(3.25, 2**32 - 1, 7, -319.5, 239.5, camera_id=2)
    back = _through_wire(det, origin)
    assert (back.time_s, back.frame_number, back.target_id, back.x_px, back.y_px, back.camera_id) == (
        3.25, 2**32 - 1, 7, -319.5, 239.5, 2)


def test_a_detection_may_name_no_target_and_an_estimate_may_not(origin):
    """TARGET_DETECTION's 65535 is a detector that does not know the target; a track always has an id."""
    det = M.TargetDetection(1.0, 10, M.NO_TARGET, 0.5, -0.5)
    assert _through_wire(det, origin).target_id == M.NO_TARGET
    with pytest.raises(M.MessageError, match="target_id"):
        M.TargetDetection(1.0, 10, M.NO_TARGET + 1, 0.5, -0.5)
    with pytest.raises(M.MessageError, match="target_id"):
        M.TargetEstimate(1.0, M.NO_TARGET, [0, 0], [0, 0], np.eye(4))


def test_path_claim_round_trip(origin):
    claim = M.PathClaim(4.0, 17, M.NO_TARGET, -12.5, 1, 3, [250.0, -400.0])
    back = _through_wire(claim, origin)
    assert (back.epoch, back.target_id, back.cost, back.rank, back.second_target_id) == (17, 65535, -12.5, 1, 3)
    np.testing.assert_allclose(back.waypoint_ne_m, [250.0, -400.0], atol=0.01)


def test_path_options_round_trip(origin):
    options = M.PathOptions(4.0, 17, (3, 1, 4), (125.5, -2.0, 0.25), 9, [250.0, -400.0])
    back = _through_wire(options, origin)
    assert (back.time_s, back.epoch, back.target_ids, back.values, back.second_target_id) == (
        4.0, 17, (3, 1, 4), (125.5, -2.0, 0.25), 9)
    np.testing.assert_allclose(back.waypoint_ne_m, [250.0, -400.0], atol=0.01)
    full = M.PathOptions(1.0, 1, tuple(range(8)), tuple(float(i) for i in range(8)), M.NO_TARGET, [0, 0])
    assert _through_wire(full, origin).target_ids == tuple(range(8))


def test_path_options_with_a_count_over_eight_is_refused_on_receipt(origin):
    wire = MOD.MAVLink_path_options_message(1_000_000, 1, 9, [1] * 8, [1.0] * 8, M.NO_TARGET, 0, 0)
    (msg,) = Codec(2, 1).feed(Codec(1, 1).encode(wire))
    with pytest.raises(M.RemoteMessageError, match="option_count 9"):
        M.from_mavlink(msg, origin)


def test_gimbal_claim_round_trip(origin):
    ids = tuple(range(16))
    dists = tuple(100.0 + i for i in range(16))
    claim = M.GimbalClaim(5.0, 18, 0.5, 4, -89.5, 359.0, ids, dists)
    back = _through_wire(claim, origin)
    assert back.target_ids == ids and back.distances_m == dists
    empty = _through_wire(M.GimbalClaim(5.0, 18, 0.5, M.NO_TARGET, 0.0, 0.0), origin)
    assert empty.target_ids == () and empty.distances_m == ()


def test_status_round_trip_and_counter_saturation(origin):
    status = M.TrackerStatus(6.0, M.CooptrackMode.COOPERATIVE, packets_received=2**40, rejected_signature=3,
                             targets_tracked=5, path_target_id=2, vehicle_ok=True)
    assert status.packets_received == 2**32 - 1
    back = _through_wire(status, origin)
    assert back.mode is M.CooptrackMode.COOPERATIVE and back.vehicle_ok is True
    assert (back.packets_received, back.rejected_signature, back.targets_tracked, back.path_target_id) == (
        2**32 - 1, 3, 5, 2)


def test_status_gimbal_fields_round_trip_and_default_for_an_older_sender(origin):
    status = M.TrackerStatus(6.0, M.CooptrackMode.COOPERATIVE, gimbal_control=M.GimbalControl.REFUSED,
                             gimbal_commands_refused=2**40)
    back = _through_wire(status, origin)
    assert back.gimbal_control is M.GimbalControl.REFUSED and back.gimbal_commands_refused == 2**32 - 1
    older = MOD.MAVLink_tracker_status_message(1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1)  # no extensions
    (msg,) = Codec(2, 1).feed(Codec(1, 1).encode(older))
    typed = M.from_mavlink(msg, origin)
    assert typed.gimbal_control is M.GimbalControl.MOUNT and typed.gimbal_commands_refused == 0


def test_truth_round_trip(origin):
    truth = M.TargetTruth(7.0, 1, [123.25, -45.5], [1.0, 2.0])
    back = _through_wire(truth, origin)
    np.testing.assert_allclose(back.p_ne_m, truth.p_ne_m, rtol=1e-7)
    lat, lon = origin.ne_to_e7(truth.p_ne_m)
    assert (truth.to_mavlink(origin).lat, truth.to_mavlink(origin).lon) == (lat, lon)


@pytest.mark.parametrize("make", [
    lambda: M.TargetDetection(math.nan, 0, 0, 0.0, 0.0),
    lambda: M.TargetDetection(0.0, 0, 65536, 0.0, 0.0),  # 65535 is a detection without identity
    lambda: M.TargetDetection(0.0, 0, 0, math.inf, 0.0),
    lambda: M.TargetDetection(0.0, -1, 0, 0.0, 0.0),
    lambda: M.TargetDetection(0.0, 0, 1.5, 0.0, 0.0),
    lambda: M.TargetEstimate(0.0, 0, [0.0], [0, 0], np.eye(4)),
    lambda: M.TargetEstimate(0.0, 0, [0, 0], [0, math.nan], np.eye(4)),
    lambda: M.TargetEstimate(0.0, 0, [0, 0], [0, 0], np.eye(3)),
    lambda: M.TargetEstimate(0.0, 0, [0, 0], [0, 0], np.diag([1.0, 1.0, 1.0, -1.0])),
    lambda: M.TargetEstimate(0.0, 0, [0, 0], [0, 0], np.triu(np.ones((4, 4)))),
    lambda: M.TargetEstimate(0.0, 0, [0, 0], [0, 0], "not a matrix"),
    lambda: M.PathClaim(0.0, 0, 0, 1e39, 0, 0, [0, 0]),
    lambda: M.PathOptions(0.0, 0, (), (), 0, [0, 0]),  # a decision has at least one option
    lambda: M.PathOptions(0.0, 0, (1, 2), (1.0,), 0, [0, 0]),
    lambda: M.PathOptions(0.0, 0, tuple(range(9)), (1.0,) * 9, 0, [0, 0]),
    lambda: M.PathOptions(0.0, 0, (M.NO_TARGET,), (1.0,), 0, [0, 0]),
    lambda: M.PathOptions(0.0, 0, (1,), (1e39,), 0, [0, 0]),
    lambda: M.PathOptions(0.0, 0, (1,), (1.0,), 0, [0, math.nan]),
    lambda: M.GimbalClaim(0.0, 0, 0.0, 0, 91.0, 0.0),
    lambda: M.GimbalClaim(0.0, 0, 0.0, 0, 0.0, 0.0, (1, 2), (1.0,)),
    lambda: M.GimbalClaim(0.0, 0, 0.0, 0, 0.0, 0.0, tuple(range(17)), (1.0,) * 17),
    lambda: M.TrackerStatus(0.0, 7),
    lambda: M.CustodyBid(0.0, (1, 2), (1.0,)),
    lambda: M.CustodyBid(0.0, tuple(range(17)), (1.0,) * 17),
    lambda: M.CustodyBid(0.0, (3, 3), (1.0, 2.0)),
    lambda: M.CustodyBid(0.0, (3,), (math.nan,)),
    lambda: M.CustodyBid(0.0, (M.NO_TARGET,), (1.0,)),
    lambda: M.TargetTruth(-1.0, 0, [0, 0], [0, 0]),
])
def test_invalid_construction_raises_message_error(make):
    with pytest.raises(M.MessageError):
        make()


def test_custody_bid_round_trip(origin):
    bid = M.CustodyBid(7.5, (3, 1, 2), (12.25, -2.0, 0.0))
    back = _through_wire(bid, origin)
    assert (back.time_s, back.target_ids, back.bids_s) == (7.5, (3, 1, 2), (12.25, -2.0, 0.0))
    full = M.CustodyBid(1.0, tuple(range(16)), tuple(float(i) for i in range(16)))
    assert _through_wire(full, origin).target_ids == tuple(range(16))
    assert _through_wire(M.CustodyBid(1.0), origin).target_ids == ()


def test_arrays_are_read_only(rng):
    est = M.TargetEstimate(0.0, 0, [1, 2], [3, 4], _cov(rng))
    with pytest.raises(ValueError):
        est.p_ne_m[0] = 5.0
    with pytest.raises(ValueError):
        est.cov[0, 0] = 5.0


@pytest.mark.parametrize("raw", [
    MOD.MAVLink_target_estimate_message(1, 0, 1, 0, 0, math.nan, 0.0, [1.0, 0, 0, 0, 1.0, 0, 0, 1.0, 0, 1.0], 0),
    MOD.MAVLink_target_estimate_message(1, 0, 1, 0, 0, 0.0, 0.0, [-1.0, 0, 0, 0, 1.0, 0, 0, 1.0, 0, 1.0], 0),
    MOD.MAVLink_target_estimate_message(1, 0, 65535, 0, 0, 0.0, 0.0, [0.0] * 10, 0),
    MOD.MAVLink_target_estimate_message(1, 0, 1, 2**31 - 1, 0, 0.0, 0.0, [0.0] * 10, 0),
    MOD.MAVLink_gimbal_claim_message(1, 1, 0.0, 0, 0.0, 0.0, 17, [0] * 16, [0.0] * 16),
    MOD.MAVLink_tracker_status_message(1, 9, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
    MOD.MAVLink_custody_bid_message(1, 17, [1] * 16, [0.0] * 16),
    MOD.MAVLink_custody_bid_message(1, 2, [4, 4] + [65535] * 14, [1.0, 2.0] + [0.0] * 14),
    MOD.MAVLink_custody_bid_message(1, 1, [4] + [65535] * 15, [math.inf] + [0.0] * 15),
    MOD.MAVLink_tracker_status_message(1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2),
    MOD.MAVLink_tracker_status_message(1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 4, 0),  # no such gimbal control
])
def test_implausible_received_content_raises_remote_message_error(raw, origin):
    (msg,) = Codec(2, 1).feed(Codec(1, 1).encode(raw))
    with pytest.raises(M.RemoteMessageError):
        M.from_mavlink(msg, origin)


def test_positions_need_an_origin():
    est = M.TargetEstimate(0.0, 0, [0, 0], [0, 0], np.eye(4))
    with pytest.raises(M.MessageError, match="GeoOrigin"):
        est.to_mavlink()


def test_from_mavlink_ignores_standard_messages_and_checks_type(origin):
    codec = Codec(1, 1)
    (hb,) = Codec(2, 1).feed(codec.encode(codec.mav.heartbeat_encode(1, 3, 0, 0, 0)))
    assert M.from_mavlink(hb, origin) is None
    with pytest.raises(M.RemoteMessageError):
        M.TargetEstimate.from_mavlink(hb, origin)


def test_a_detection_may_carry_no_identity():
    det = M.TargetDetection(1.0, 3, M.NO_TARGET, 10.0, -4.0)
    assert M.TargetDetection.from_mavlink(det.to_mavlink()).target_id == 65535
