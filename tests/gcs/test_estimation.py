"""The per-target geolocation EKF: geometry, convergence and NEES, gating, adoption.

NEES tuning (what was tuned and why). The simulated telemetry has the default scenario's error
levels (mission/scenarios/default.toml [navigation]): GPS bias 2.1 m N/E and 4 m D, attitude
bias 0.7/0.7/1.5 deg roll/pitch/yaw, gimbal bias 0.3 deg, all constant over a run, plus small
white noise and 1 px pixel noise. With the physical R (bias variances as if white) the filter
averages the biases "away" and its position NEES is about 21 (95 % band for 50 runs:
[1.48, 2.59]). Tuned: the bias variances in R are inflated by k = 2 tau / dt
(:meth:`AngleNoise.for_correlation_time`), tau = TUNED_BIAS_TAU_S = 2.5 s, found by a sweep of
tau in {1, 1.5, 2, 2.5} s at 5 and 10 Hz with sigma_accel = 0.5 m/s^2 (the target's white-noise
acceleration, Q): mean NEES about 3.3, 2.6, 2.1-2.4 and 1.7-2.1 (over seeds), the same at both
rates, so the inflation is rate invariant when expressed as a correlation time.
"""

import math

from dataclasses import dataclass

import numpy as np
import pytest

from scipy.stats import chi2

from gcs.estimation import FilterConfig, TargetFilter, UpdateOutcome
from gcs.measurement import (
    TUNED_BIAS_TAU_S,
    AngleNoise,
    LosMeasurement,
    los_measurement,
    measurement_covariance,
)
from gcs.pose_history import ReportedPose
from gcs.target_model import measurement_function
from mission import frames

F_PX = frames.focal_length_px(640, math.radians(40.0))
RATE_HZ = 5.0
R_MODEL = AngleNoise.for_correlation_time(TUNED_BIAS_TAU_S, 1.0 / RATE_HZ)
N_RUNS = 50


# ---------------------------------------------------------------------------------------------
# Independent truth + noisy-telemetry simulation of one UAV loitering over one ground target. The
# truth is built with mission.frames only (gimbal pointing, pinhole projection); the noise goes
# into the *reported* pose, never into the truth (docs/architecture.md#measurement-noise).

GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class TelemetryNoise:
    """1-sigma errors of the simulated telemetry: biases are drawn once per run."""

    pixel_px: float = 1.0
    attitude_bias_deg: tuple[float, float, float] = (0.7, 0.7, 1.5)  # roll, pitch, yaw
    attitude_white_deg: tuple[float, float, float] = (0.2, 0.2, 0.3)
    gimbal_bias_deg: float = 0.3
    gimbal_white_deg: float = 0.1
    gps_bias_m: tuple[float, float, float] = (2.1, 2.1, 4.0)
    gps_white_m: tuple[float, float, float] = (0.21, 0.21, 0.4)
    velocity_white_mps: float = 0.1


@dataclass(frozen=True)
class Geometry:
    """Target motion and the loiter: the UAV circles a fixed point that the target crosses.

    The loiter centre is the target's position at mid-run: a moving target drives straight
    through the orbit, so range and depression angle vary (50-250 m horizontal for +/-100 m).
    """

    target_speed_mps: float = 5.0
    loiter_radius_m: float = 150.0
    airspeed_mps: float = 13.0
    altitude_m: float = 100.0
    frame_rate_hz: float = 10.0
    duration_s: float = 60.0
    pointing_error_m: float = 5.0  # the gimbal points near (not at) the target


@dataclass
class RunResult:
    times_s: np.ndarray  # (K,)
    err_ne_m: np.ndarray  # (K, 2) estimate - truth
    err_v_ne_mps: np.ndarray  # (K, 2) velocity estimate - truth
    nees_pos: np.ndarray  # (K,)
    nees_pos_vel: np.ndarray  # (K,)
    filter: TargetFilter


def truth(t_s: float, geo: Geometry, p0_ne: np.ndarray, heading: float, phase0: float):
    """Target (p (3,), v (3,)) and UAV (p, v, roll, pitch, yaw) at ``t_s``."""
    v_t = geo.target_speed_mps * np.array([math.cos(heading), math.sin(heading), 0.0])
    p_t = np.array([p0_ne[0], p0_ne[1], 0.0]) + v_t * t_s
    centre = np.array([p0_ne[0], p0_ne[1], -geo.altitude_m]) + v_t * (0.5 * geo.duration_s)
    omega = geo.airspeed_mps / geo.loiter_radius_m
    phase = phase0 + omega * t_s
    radial = np.array([math.cos(phase), math.sin(phase), 0.0])
    tangent = np.array([-math.sin(phase), math.cos(phase), 0.0])
    p_u = centre + geo.loiter_radius_m * radial
    v_u = geo.airspeed_mps * tangent
    yaw = math.atan2(tangent[1], tangent[0])
    roll = math.atan(geo.airspeed_mps * omega / GRAVITY_MPS2)  # coordinated right turn
    return p_t, v_t, p_u, v_u, roll, 0.0, yaw


def simulate(
    rng: np.random.Generator,
    geo: Geometry = Geometry(),
    noise: TelemetryNoise = TelemetryNoise(),
    r_model: AngleNoise = AngleNoise(),
    config: FilterConfig = FilterConfig(),
) -> RunResult:
    """One run: first detection initialises the filter, then predict + update every frame."""
    deg = math.radians
    att_bias = rng.normal(0.0, [deg(s) for s in noise.attitude_bias_deg])
    gim_bias = rng.normal(0.0, deg(noise.gimbal_bias_deg), 2)
    gps_bias = rng.normal(0.0, noise.gps_bias_m)
    p0 = rng.uniform(-200.0, 200.0, 2)
    heading = rng.uniform(-math.pi, math.pi)
    phase0 = rng.uniform(-math.pi, math.pi)
    n = int(round(geo.duration_s * geo.frame_rate_hz))
    times = np.arange(n) / geo.frame_rate_hz
    err = np.zeros((n, 2))
    err_v = np.zeros((n, 2))
    nees = np.zeros(n)
    nees4 = np.zeros(n)
    filt = None
    for k, t in enumerate(times):
        p_t, v_t, p_u, v_u, roll, pitch, yaw = truth(t, geo, p0, heading, phase0)
        aim = p_t + np.append(rng.normal(0.0, geo.pointing_error_m, 2), 0.0)
        az, el = frames.gimbal_angles_for_target(aim, p_u, roll, pitch, yaw)
        pix = frames.project_to_pixel(p_t, p_u, F_PX, roll, pitch, yaw, az, el)
        assert pix is not None
        x_px = pix[0] + rng.normal(0.0, noise.pixel_px)
        y_px = pix[1] + rng.normal(0.0, noise.pixel_px)
        att = np.array([roll, pitch, yaw]) + att_bias
        att = att + rng.normal(0.0, [deg(s) for s in noise.attitude_white_deg])
        gim = np.array([az, el]) + gim_bias + rng.normal(0.0, deg(noise.gimbal_white_deg), 2)
        reported = ReportedPose.from_gimbal_angles(
            time_s=t,
            p_ned_m=p_u + gps_bias + rng.normal(0.0, noise.gps_white_m),
            v_ned_mps=v_u + rng.normal(0.0, noise.velocity_white_mps, 3),
            roll_rad=att[0],
            pitch_rad=att[1],
            yaw_rad=att[2],
            az_rad=gim[0],
            el_rad=gim[1],
        )
        m = los_measurement(t, x_px, y_px, F_PX, reported, r_model)
        if filt is None:
            filt = TargetFilter.from_measurement(1, m, config)
        else:
            filt.update(m)
        err[k] = filt.position_ne - p_t[:2]
        err_v[k] = filt.velocity_ne - v_t[:2]
        nees[k] = filt.nees(p_t[:2])
        nees4[k] = filt.nees_pos_vel(p_t[:2], v_t[:2])
    return RunResult(times, err, err_v, nees, nees4, filt)


# ---------------------------------------------------------------------------------------------


def _exact_measurement(t, p_target, p_uav, v_uav=(13.0, 0.0, 0.0), roll=0.1, pitch=0.03, yaw=0.4,
                       offset=(6.0, -4.0, 0.0), sigma=(0.01, 2.0)):
    """A noise-free detection built with mission.frames (gimbal near, not at, the target)."""
    p_target, p_uav = np.asarray(p_target, float), np.asarray(p_uav, float)
    az, el = frames.gimbal_angles_for_target(p_target + np.asarray(offset), p_uav, roll, pitch, yaw)
    x_px, y_px, _ = frames.project_to_pixel(p_target, p_uav, F_PX, roll, pitch, yaw, az, el)
    pose = ReportedPose.from_gimbal_angles(t, p_uav, np.asarray(v_uav, float), roll, pitch, yaw, az, el)
    m = los_measurement(t, x_px, y_px, F_PX, pose, AngleNoise())
    L = float(np.linalg.norm(p_target - p_uav))
    R = measurement_covariance(m.los_ned, L, *sigma)
    return LosMeasurement(t, m.los_ned, m.p_uav_ned_m, m.v_uav_ned_mps, R)


def test_h_at_true_state_equals_uav_position():
    p_target = np.array([80.0, -30.0, 0.0])
    p_uav = np.array([-60.0, 45.0, -100.0])
    m = _exact_measurement(0.0, p_target, p_uav)
    x_true = np.array([80.0, -30.0, 4.0, -3.0, np.linalg.norm(p_target - p_uav)])
    np.testing.assert_allclose(measurement_function(x_true, m.los_ned), p_uav, atol=1e-9)


def _nees_band(n_runs, dof=2):
    return chi2.ppf([0.025, 0.975], dof * n_runs) / n_runs


@pytest.mark.parametrize("speed_mps", [0.0, 5.0])
def test_converges_and_is_consistent_monte_carlo(speed_mps):
    geo = Geometry(target_speed_mps=speed_mps, frame_rate_hz=RATE_HZ, duration_s=40.0)
    rng = np.random.default_rng(20260 + int(speed_mps))
    runs = [simulate(rng, geo, r_model=R_MODEL) for _ in range(N_RUNS)]
    k0 = int(20.0 * RATE_HZ)  # steady state: the last 20 s
    nees = np.mean([r.nees_pos[k0:] for r in runs], axis=0)  # (K,) average over runs
    err = np.concatenate([r.err_ne_m[k0:] for r in runs])
    lo, hi = _nees_band(N_RUNS)
    rms = float(np.sqrt(np.mean(err**2)))
    # Figures for the report: print with pytest -s.
    print(f"speed {speed_mps}: NEES mean {nees.mean():.2f} band [{lo:.2f}, {hi:.2f}] "
          f"in band {np.mean((nees > lo) & (nees < hi)):.2f}; rms error/axis {rms:.2f} m, "
          f"mean |error| {np.mean(np.abs(err)):.2f} m")
    assert lo < nees.mean() < hi
    assert np.mean((nees > lo) & (nees < hi)) >= 0.8
    assert rms < 10.0  # biases of ~1 deg at ~200 m and 2-4 m GPS: a few metres per axis
    assert all(r.filter.n_rejected == 0 for r in runs)
    v_rms = float(np.sqrt(np.mean(np.concatenate([r.err_v_ne_mps[k0:] for r in runs]) ** 2)))
    print(f"  velocity rms error/axis {v_rms:.2f} m/s")
    assert v_rms < 1.0


def test_white_noise_only_filter_is_accurate():
    # Without biases (pixel + white attitude noise only) the estimate reaches about a metre.
    noise = TelemetryNoise(attitude_bias_deg=(0.0, 0.0, 0.0), gimbal_bias_deg=0.0,
                           gps_bias_m=(0.0, 0.0, 0.0))
    r_model = AngleNoise(sigma_attitude_bias_rad=0.0, sigma_gimbal_bias_rad=0.0,
                         sigma_gps_bias_ne_m=0.0, sigma_gps_bias_d_m=0.0)
    geo = Geometry(frame_rate_hz=RATE_HZ, duration_s=30.0)
    rng = np.random.default_rng(5)
    runs = [simulate(rng, geo, noise, r_model) for _ in range(10)]
    err = np.concatenate([r.err_ne_m[-50:] for r in runs])
    assert np.sqrt(np.mean(err**2)) < 1.5


def _tracking_filter(t_s=0.0):
    """A filter on a static target at (100, 50) seen from the UAV at (-50, 0, -100)."""
    p_uav = np.array([-50.0, 0.0, -100.0])
    f = TargetFilter.from_cue(3, t_s, np.array([110.0, 40.0]), 20.0, p_uav, np.zeros(3))
    return f, p_uav


def test_from_cue_then_exact_updates_converge():
    f, _ = _tracking_filter()
    p_target = np.array([100.0, 50.0, 0.0])
    for k in range(1, 80):
        t = 0.2 * k
        a = 13.0 * t / 150.0
        p_uav = np.array([100 + 150 * math.cos(a), 50 + 150 * math.sin(a), -100.0])
        v_uav = 13.0 * np.array([-math.sin(a), math.cos(a), 0.0])
        assert f.update(_exact_measurement(t, p_target, p_uav, v_uav)) is UpdateOutcome.ACCEPTED
    np.testing.assert_allclose(f.position_ne, p_target[:2], atol=0.5)
    assert f.last_observed_s == pytest.approx(0.2 * 79)
    assert f.t_s == pytest.approx(0.2 * 79)
    assert f.cov_pos_vel.shape == (4, 4)


def test_predict_is_noop_backwards_and_grows_covariance_forwards():
    f, p_uav = _tracking_filter(t_s=10.0)
    x, P = f.x, f.P
    f.predict(9.0, p_uav, np.zeros(3))
    np.testing.assert_array_equal(f.x, x)
    f.predict(12.0, p_uav, np.zeros(3))
    assert f.t_s == 12.0 and np.trace(f.cov_pos_vel) > np.trace(P[:4, :4])
    p_pred, cov = f.predicted_pos_vel(20.0, p_uav, np.zeros(3))
    assert f.t_s == 12.0 and np.trace(cov[:2, :2]) > np.trace(f.cov_pos_vel[:2, :2])


def test_gating_rejects_an_outlier_and_counts_it():
    f, p_uav = _tracking_filter()
    p_target = np.array([100.0, 50.0, 0.0])
    for k in range(1, 30):
        f.update(_exact_measurement(0.2 * k, p_target, p_uav, v_uav=(0, 0, 0)))
    predicted, _ = f.predicted_pos_vel(6.0, p_uav, np.zeros(3))
    bad = _exact_measurement(6.0, p_target + np.array([60.0, -40.0, 0.0]), p_uav, v_uav=(0, 0, 0))
    assert f.update(bad) is UpdateOutcome.REJECTED_GATE
    assert f.n_rejected == 1 and f.last_nis > f.config.gate_nis
    np.testing.assert_allclose(f.x[:4], predicted, atol=1e-9)  # predicted only, not pulled
    assert f.update(_exact_measurement(6.2, p_target, p_uav, (0, 0, 0))) is UpdateOutcome.ACCEPTED


def test_reinitialises_when_the_target_moved_away():
    f, p_uav = _tracking_filter()
    p_target = np.array([100.0, 50.0, 0.0])
    for k in range(1, 30):
        f.update(_exact_measurement(0.2 * k, p_target, p_uav, v_uav=(0, 0, 0)))
    jumped = p_target + np.array([80.0, 30.0, 0.0])
    outcomes = [f.update(_exact_measurement(6.0 + 0.2 * k, jumped, p_uav, (0, 0, 0)))
                for k in range(f.config.max_consecutive_rejections + 1)]
    assert outcomes[-1] is UpdateOutcome.REINITIALISED
    assert f.n_reinitialised == 1
    np.testing.assert_allclose(f.position_ne, jumped[:2], atol=1e-6)
    # lost by covariance: a long gap
    f.predict(400.0, p_uav, np.zeros(3))
    assert f.is_lost
    assert f.update(_exact_measurement(400.1, p_target, p_uav, (0, 0, 0))) is \
        UpdateOutcome.REINITIALISED


def test_out_of_sequence_policy():
    f, p_uav = _tracking_filter()
    p_target = np.array([100.0, 50.0, 0.0])
    for k in range(1, 20):
        f.update(_exact_measurement(0.2 * k, p_target, p_uav, (0, 0, 0)))
    f.predict(4.2, p_uav, np.zeros(3))
    assert f.update(_exact_measurement(4.0, p_target, p_uav, (0, 0, 0))) is UpdateOutcome.ACCEPTED
    assert f.t_s == pytest.approx(4.2) and f.last_observed_s == pytest.approx(4.0)
    assert f.update(_exact_measurement(1.0, p_target, p_uav, (0, 0, 0))) is \
        UpdateOutcome.DROPPED_STALE
    assert f.n_dropped == 1


def test_adopt_then_update():
    f, p_uav = _tracking_filter()
    p_peer = np.array([101.0, 49.0])
    cov4 = np.diag([4.0, 9.0, 0.5, 0.5])
    cov4[0, 1] = cov4[1, 0] = 1.0
    f.adopt(p_peer, np.array([0.2, -0.1]), cov4, p_uav, t_s=3.0)
    assert f.t_s == 3.0
    np.testing.assert_allclose(f.cov_pos_vel, cov4)
    rel = np.append(p_peer, 0.0) - p_uav
    assert f.range_m == pytest.approx(np.linalg.norm(rel))
    J = rel[:2] / np.linalg.norm(rel)
    assert f.P[4, 4] == pytest.approx(J @ cov4[:2, :2] @ J + f.config.range_sigma_floor_m**2)
    np.testing.assert_allclose(f.P[4, :4], J @ cov4[:2, :])
    assert np.linalg.eigvalsh(f.P)[0] > 0
    p_target = np.array([100.0, 50.0, 0.0])
    assert f.update(_exact_measurement(3.2, p_target, p_uav, (0, 0, 0))) is UpdateOutcome.ACCEPTED
    assert np.linalg.norm(f.position_ne - p_target[:2]) < np.linalg.norm(p_peer - p_target[:2])


def test_predict_all_is_predict_of_each_filter():
    p_uav, v_uav = np.array([-40.0, 5.0, -100.0]), np.array([12.0, 3.0, 0.0])
    ahead, _ = _tracking_filter(t_s=1.5)  # already past the time: left alone by both
    filters = [_tracking_filter()[0], _tracking_filter(t_s=0.7)[0], ahead]
    one_by_one = [_tracking_filter()[0], _tracking_filter(t_s=0.7)[0], _tracking_filter(t_s=1.5)[0]]
    TargetFilter.predict_all(filters, 1.2, p_uav, v_uav)
    for f in one_by_one:
        f.predict(1.2, p_uav, v_uav)
    for f, g in zip(filters, one_by_one):
        assert f.t_s == g.t_s
        assert f.x.tobytes() == g.x.tobytes() and f.P.tobytes() == g.P.tobytes()
    p_uav[0] = 0.0  # the filters keep checked copies of the caller's arrays
    assert filters[0]._p_uav[0] == -40.0
    with pytest.raises(ValueError, match="p_uav_ned"):
        TargetFilter.predict_all(filters, 2.0, np.array([0.0, np.nan, -100.0]), v_uav)
    TargetFilter.predict_all(filters, 1.2, np.array([0.0, np.nan, -100.0]), v_uav)  # all at 1.2: no-op


def test_stacked_shared_estimates_are_copies_of_each_filter_state():
    filters = [_tracking_filter(t_s=0.1 * k)[0] for k in range(3)]
    filters[1].adopt(np.array([90.0, 60.0]), np.array([1.0, -2.0]), np.diag([9.0, 4.0, 1.0, 2.0]),
                     np.array([0.0, 0.0, -100.0]))
    filters[2]._P[0, 1] += 1e-9  # not exactly symmetric
    p, v, cov = TargetFilter.stacked_shared_estimates(filters)
    assert p.shape == (3, 2) and v.shape == (3, 2) and cov.shape == (3, 4, 4)
    for k, f in enumerate(filters):
        c = f.cov_pos_vel
        assert p[k].tobytes() == f.position_ne.tobytes() and v[k].tobytes() == f.velocity_ne.tobytes()
        assert cov[k].tobytes() == (0.5 * (c + c.T)).tobytes()  # the numpy symmetrisation
        single = f.shared_estimate()
        assert all(a.tobytes() == b.tobytes() for a, b in zip(single, (p[k], v[k], cov[k])))
    p[0, 0] = cov[0, 0, 0] = -1.0
    assert filters[0].x[0] != -1.0 and filters[0].P[0, 0] != -1.0


def test_state_properties_are_copies_that_estimates_may_keep():
    """TrackBank.own_estimate freezes these arrays in place (TrackEstimate.of_fresh_arrays): a
    view into the filter's state would make the estimate change with the filter, and the freeze
    would make the filter's own state read-only."""
    f, _ = _tracking_filter()
    assert f.cov_pos.tobytes() == f.cov_pos_vel[:2, :2].tobytes()
    for arr in (f.position_ne, f.velocity_ne, f.cov_pos, f.cov_pos_vel, *f.shared_estimate()):
        # (the compiled kernel's arrays are owned by a numba buffer: owndata is False for them)
        assert arr.flags.writeable and arr.base is not f._x and arr.base is not f._P
        assert not np.shares_memory(arr, f._x) and not np.shares_memory(arr, f._P)
    frozen = f.position_ne
    frozen.setflags(write=False)
    assert f.position_ne.flags.writeable


def test_nees_helpers():
    f, _ = _tracking_filter()
    P = f.cov_pos_vel
    e = np.array([3.0, -2.0])
    assert f.nees(f.position_ne - e) == pytest.approx(e @ np.linalg.solve(P[:2, :2], e))
    e4 = np.array([3.0, -2.0, 1.0, 0.5])
    x4 = np.concatenate([f.position_ne, f.velocity_ne])
    assert f.nees_pos_vel(x4[:2] - e4[:2], x4[2:] - e4[2:]) == pytest.approx(
        e4 @ np.linalg.solve(P, e4))


def test_config_and_inputs_are_validated():
    with pytest.raises(ValueError):
        FilterConfig(gate_probability=1.5)
    with pytest.raises(ValueError, match="P0"):
        TargetFilter(1, np.zeros(5), -np.eye(5), 0.0, np.zeros(3), np.zeros(3))
    f, p_uav = _tracking_filter()
    with pytest.raises(ValueError, match="cov4"):
        f.adopt(np.zeros(2), np.zeros(2), np.zeros((4, 4)), p_uav)


def _adopted_reference(filt, p_ne, v_ne, cov4, p_uav_ned):
    """The state TargetFilter.adopt took before its checks were compiled: every argument checked
    in Python, in the order cov4, p_uav_ned, p_ne, v_ne (kept as the reference)."""
    from gcs.estimation import _check, _check_values, _is_symmetric_positive_definite_4x4
    from gcs.target_model import state_with_range

    cov_checked, cov_values = _check_values(cov4, (4, 4), "cov4")
    if not _is_symmetric_positive_definite_4x4(cov_values):
        raise ValueError("cov4 must be symmetric positive definite")
    p_uav = _check(p_uav_ned, (3,), "p_uav_ned")
    return state_with_range(_check(p_ne, (2,), "p_ne"), _check(v_ne, (2,), "v_ne"), cov_checked,
                            p_uav, filt.config.range_sigma_floor_m), p_uav


def _adoption_inputs(rng):
    """(p_ne, v_ne, cov4, p_uav_ned) valid, near the tests' limits, and wrong in every way."""
    factor = rng.normal(size=(4, 4))
    cov = factor @ factor.T * np.exp(rng.uniform(-5, 8)) + 1e-6 * np.eye(4)
    args = [rng.normal(0, 100, 2), rng.normal(0, 5, 2), cov, rng.normal(0, 100, 3)]
    case = rng.integers(0, 12)
    k = rng.integers(0, 4)
    if case == 1:  # a non-finite entry in one argument (or more)
        for j in {k, rng.integers(0, 4)}:
            a = np.array(args[j], float)
            a.flat[rng.integers(0, a.size)] = rng.choice([np.nan, np.inf, -np.inf])
            args[j] = a
    elif case == 2:  # a wrong shape
        args[k] = np.zeros(rng.choice([1, 4, 5]))
    elif case == 3:  # asymmetric, at and beyond allclose's tolerance
        c = args[2].copy()
        c[0, 1] = c[1, 0] * (1 + rng.choice([0.5e-5, 2e-5])) + rng.choice([0.0, 1e-8, 3e-8])
        args[2] = c
    elif case == 4:  # not positive definite: semi-definite, indefinite
        c = args[2].copy()
        c[3, 3] = c[3, :3] @ np.linalg.solve(c[:3, :3], c[:3, 3]) * rng.choice([1.0, 0.999, 1 - 1e-15])
        args[2] = c
    elif case == 5:  # something that is not an array of numbers
        args[k] = ("ab", None, {}, [[1, 2], [3]])[rng.integers(0, 4)]
    elif case == 6:  # lists, ints, transposed views: converted as before
        args = [args[0].tolist(), [1, 2], args[2].T, args[3].tolist()]
    elif case == 7:  # a non-finite and a wrong shape: the first in the check order raises
        args[2] = np.full((4, 4), np.nan)
        args[rng.integers(0, 4)] = np.zeros(7)
    return args


def test_adopt_takes_the_state_and_raises_the_errors_of_the_python_checks():
    rng = np.random.default_rng(21)
    base, _ = _tracking_filter()
    outcomes = set()
    for _ in range(3000):
        args = _adoption_inputs(rng)
        filt = TargetFilter(base.target_id, base.x, base.P, base.t_s, base._p_uav, base._v_uav, base.config)
        try:
            (x, P), p_uav = _adopted_reference(filt, *args)
        except Exception as exc:  # noqa: BLE001 - the reference decides which error is right
            with pytest.raises(type(exc)) as raised:
                filt.adopt(*args)
            assert str(raised.value) == str(exc)
            assert filt.x.tobytes() == base.x.tobytes()  # nothing adopted
            outcomes.add(type(exc).__name__)
            continue
        filt.adopt(*args)
        assert filt.x.tobytes() == x.tobytes() and filt.P.tobytes() == P.tobytes()
        assert filt._p_uav.tobytes() == p_uav.tobytes() and not filt._p_uav.flags.writeable
        outcomes.add("adopted")
    assert {"adopted", "ValueError", "TypeError"} <= outcomes


def test_predict_all_in_one_kernel_call_is_predict_of_each_filter_on_random_states():
    rng = np.random.default_rng(31)
    configs = [FilterConfig(), FilterConfig(velocity_tau_s=8.0, max_substep_s=0.05)]
    for trial in range(40):
        p_uav, v_uav = rng.normal(0, 100, 3) - [0, 0, 150], rng.normal(0, 10, 3)
        specs = []
        for _ in range(rng.integers(1, 7)):
            factor = rng.normal(size=(5, 5))
            P = factor @ factor.T * np.exp(rng.uniform(-2, 4)) + 0.1 * np.eye(5)
            x = np.concatenate([rng.normal(0, 200, 2), rng.normal(0, 5, 2), [rng.uniform(100, 400)]])
            config = configs[0] if trial % 2 else configs[rng.integers(0, 2)]  # one config, or mixed
            specs.append((x, P, 10.0 - rng.choice([0.0, 0.05, 0.1, 0.35, 1.5, -0.2]), config))
        batch = [TargetFilter(1, x, P, t, p_uav, v_uav, c) for x, P, t, c in specs]
        single = [TargetFilter(1, x, P, t, p_uav, v_uav, c) for x, P, t, c in specs]
        TargetFilter.predict_all(batch, 10.0, p_uav, v_uav)
        for f in single:
            f.predict(10.0, p_uav, v_uav)
        for f, g in zip(batch, single):
            assert f.t_s == g.t_s and f.x.tobytes() == g.x.tobytes() and f.P.tobytes() == g.P.tobytes()
            assert f._p_uav.tobytes() == g._p_uav.tobytes() and f._v_uav.tobytes() == g._v_uav.tobytes()


def test_is_lost_takes_the_largest_position_variance_as_numpy_computes_it():
    rng = np.random.default_rng(41)
    config = FilterConfig(lost_sigma_m=10.0)
    for _ in range(2000):
        factor = rng.normal(size=(5, 5))
        P = factor @ factor.T * np.exp(rng.uniform(0, 6)) + 1e-3 * np.eye(5)
        if rng.random() < 0.3:  # the major axis at the threshold, on one side or the other
            scale = np.diag([math.sqrt(100.0 / np.linalg.eigvalsh(P[:2, :2])[-1])] * 2 + [1.0] * 3)
            P = scale @ P @ scale
        filt = TargetFilter(1, np.array([0.0, 0.0, 0.0, 0.0, 100.0]), P, 0.0, np.zeros(3), np.zeros(3), config)
        (a, b), (_, d) = P[:2, :2]  # the reference: numpy scalars
        major_var = 0.5 * (a + d) + float(np.hypot(0.5 * (a - d), b))
        assert filt.is_lost is bool(major_var > config.lost_sigma_m**2)


def test_a_long_gap_is_predicted_finite_and_as_many_short_ones():
    """The range's motion holds the UAV at its final position with its final velocity, so in one
    long prediction L^2 falls by 2 |rel . dv| per second when the UAV ends flying at the target.
    A UAV that flew a loop in 60 s and ends 300 m west of the target, flying east: L once went
    through zero in the first 10 s and the covariance to NaN. Position and velocity do not
    depend on L: one long prediction gives what 600 plan-period ones give."""
    gap_s, speed = 60.0, 13.0
    radius = speed * gap_s / (2 * np.pi)
    p_end = np.array([270.0, -80.0, -100.0])
    centre = p_end + [radius, 0.0, 0.0]

    def uav(t_s):  # the loop, ending at p_end flying east
        phi = speed / radius * (t_s - gap_s)
        return (centre + radius * np.array([-np.cos(phi), np.sin(phi), 0.0]),
                speed * np.array([np.sin(phi), np.cos(phi), 0.0]))

    p_start, v_start = uav(0.0)
    slant_m = float(np.linalg.norm(np.array([270.0, 220.0, 0.0]) - p_start))  # L consistent at the start
    x0, P0 = np.array([270.0, 220.0, -0.8, -5.0, slant_m]), np.diag([400.0, 400.0, 2.0, 2.0, 370.0])
    once = TargetFilter(1, x0, P0, 0.0, p_start, v_start, FilterConfig())
    steps = TargetFilter(1, x0, P0, 0.0, p_start, v_start, FilterConfig())
    once.predict(gap_s, *uav(gap_s))
    for k in range(1, int(round(gap_s * 10)) + 1):
        steps.predict(k * 0.1, *uav(k * 0.1))
    assert np.all(np.isfinite(once.P)) and once.x[4] >= 100.0
    np.testing.assert_allclose(once.x[:4], steps.x[:4], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(once.cov_pos_vel, steps.cov_pos_vel, rtol=1e-9)
