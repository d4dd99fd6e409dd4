"""Navigation error models have the configured statistics and never touch the truth."""

import dataclasses
import math

import numpy as np
import pytest

from vehicle_sim.navigation import NavErrors
from vehicle_sim.pose import Pose
from mission.scenario import load_scenario


@pytest.fixture(scope="module")
def nav_cfg():
    return load_scenario().navigation


def _ensemble(cfg, n, seed=0):
    rng = np.random.default_rng(seed)
    return [NavErrors(cfg, rng) for _ in range(n)], rng


def test_steady_state_statistics(nav_cfg):
    errs, rng = _ensemble(nav_cfg, 3000)
    for e in errs:
        for _ in range(5):
            e.step(2.0)
    bias = np.array([e.bias for e in errs])
    white = np.array([e.white for e in errs])
    deg = math.radians
    c = nav_cfg
    gps_b, gps_w = c.gps_markov_sigma_ne_m, c.gps_white_sigma_ne_m
    att_b, att_w = deg(c.attitude_bias_sigma_deg), deg(c.attitude_white_sigma_deg)
    gim_b, gim_w = deg(c.gimbal_bias_sigma_deg), deg(c.gimbal_white_sigma_deg)
    expected_bias = [gps_b, gps_b, c.gps_markov_sigma_d_m, att_b, att_b,
                     deg(c.heading_bias_sigma_deg), gim_b, gim_b]
    expected_white = [gps_w, gps_w, c.gps_white_sigma_d_m, att_w, att_w,
                      deg(c.heading_white_sigma_deg), gim_w, gim_w]
    np.testing.assert_allclose(bias.std(axis=0), expected_bias, rtol=0.06)
    np.testing.assert_allclose(white.std(axis=0), expected_white, rtol=0.06)
    assert np.all(np.abs(bias.mean(axis=0)) < 0.1 * np.array(expected_bias))


def test_gauss_markov_correlation_time(nav_cfg):
    cfg = dataclasses.replace(nav_cfg, gps_time_constant_s=5.0)
    rng = np.random.default_rng(1)
    e = NavErrors(cfg, rng)
    series = []
    for _ in range(40000):
        e.step(0.5)
        series.append(e.bias[0])
    x = np.array(series)
    lag = 10  # 5 s = one time constant
    rho = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.05)
    assert x.std() == pytest.approx(cfg.gps_markov_sigma_ne_m, rel=0.1)


def test_bias_is_slow_over_a_run(nav_cfg):
    rng = np.random.default_rng(2)
    e = NavErrors(nav_cfg, rng)
    start = e.bias.copy()
    for _ in range(100):
        e.step(1.0)
    # over 100 s a 1100 s GPS process moves by about sigma sqrt(2 * 100 / 1100) ~ 0.9 m at most a few
    assert np.all(np.abs(e.bias[:3] - start[:3]) < 4.0 * np.array([2.1, 2.1, 4.0]) * math.sqrt(2 * 100 / 1100))


def test_reported_pose_adds_errors_and_leaves_truth(nav_cfg):
    rng = np.random.default_rng(3)
    e = NavErrors(nav_cfg, rng)
    truth = Pose(np.array([1.0, 2.0, -100.0]), 0.1, 0.0, 3.1, 0.5, -1.0)
    copy = truth.p_ned_m.copy()
    rep = e.reported_pose(truth)
    np.testing.assert_array_equal(truth.p_ned_m, copy)
    np.testing.assert_allclose(rep.p_ned_m - truth.p_ned_m, e.position_error_ned_m)
    assert rep.roll_rad - truth.roll_rad == pytest.approx(e.attitude_error_rad[0])
    yaw_err = math.remainder(rep.yaw_rad - truth.yaw_rad - e.attitude_error_rad[2], 2 * math.pi)
    assert yaw_err == pytest.approx(0, abs=1e-12)
    assert -math.pi <= rep.yaw_rad < math.pi
    assert rep.gimbal_el_rad - truth.gimbal_el_rad == pytest.approx(e.gimbal_error_rad[1])
    v = np.array([13.0, 0.0, 0.0])
    assert np.linalg.norm(e.reported_velocity_ned_mps(v) - v) < 1.0


def test_zero_noise_config_reports_truth(nav_cfg):
    zero = dataclasses.replace(
        nav_cfg, **{f.name: 0.0 for f in dataclasses.fields(nav_cfg) if "sigma" in f.name}
    )
    rng = np.random.default_rng(0)
    e = NavErrors(zero, rng)
    e.step(0.1)
    truth = Pose(np.array([1.0, 2.0, -100.0]), 0.1, 0.0, 0.2, 0.5, -1.0)
    rep = e.reported_pose(truth)
    np.testing.assert_array_equal(rep.p_ned_m, truth.p_ned_m)
    got = (rep.roll_rad, rep.pitch_rad, rep.yaw_rad, rep.gimbal_az_rad, rep.gimbal_el_rad)
    assert got == pytest.approx((0.1, 0.0, 0.2, 0.5, -1.0), abs=1e-12)


def test_block_draws_are_the_per_step_draws(nav_cfg):
    """step() draws its normals many steps ahead: the same numbers as one draw of 19 per step."""
    e = NavErrors(nav_cfg, np.random.default_rng(4))
    reference = np.random.default_rng(4)
    bias = e.bias_sigma * reference.normal(size=8)
    reference.normal(size=8 + 3)  # the initial white and velocity noise
    for k in range(700):  # crosses block boundaries
        dt = 0.02 if k % 3 else 0.1
        z = reference.normal(size=19)
        a = np.exp(-dt / e.time_constant_s)
        bias = a * bias + e.bias_sigma * np.sqrt(1.0 - a * a) * z[:8]
        e.step(dt)
        np.testing.assert_array_equal(e.bias, bias)
        if k % 7 == 0:
            np.testing.assert_array_equal(e.white, e.white_sigma * z[8:16])
            np.testing.assert_array_equal(e.velocity_white_mps, nav_cfg.gps_velocity_sigma_mps * z[16:])


def _array_reported_pose(nav, true_pose):
    """The reported pose with the errors as array operations (the former form)."""
    from mission.frames import wrap_pi

    e = nav.total
    return Pose(
        p_ned_m=true_pose.p_ned_m + e[0:3],
        roll_rad=float(true_pose.roll_rad + e[3]),
        pitch_rad=float(true_pose.pitch_rad + e[4]),
        yaw_rad=wrap_pi(float(true_pose.yaw_rad + e[5])),
        gimbal_az_rad=wrap_pi(float(true_pose.gimbal_az_rad + e[6])),
        gimbal_el_rad=float(true_pose.gimbal_el_rad + e[7]),
    )


def test_reported_pose_is_the_array_sums_bit_for_bit(nav_cfg):
    rng = np.random.default_rng(5)
    nav = NavErrors(nav_cfg, np.random.default_rng(6))
    for k in range(300):
        nav.step(0.02)
        scale = 1e-300 if k % 50 == 0 else 1e4 if k % 50 == 1 else 300.0  # tiny and huge positions too
        truth = Pose(rng.normal(0, scale, 3), *rng.uniform(-3.2, 3.2, 5))
        if k % 3 == 0:
            truth = Pose(truth.p_ned_m, np.float64(0.3), 0.0, math.pi, -math.pi, -1.0)  # numpy scalar, wrap edges
        got, expected = nav.reported_pose(truth), _array_reported_pose(nav, truth)
        np.testing.assert_array_equal(got.p_ned_m, expected.p_ned_m)
        assert not got.p_ned_m.flags.writeable
        for name in ("roll_rad", "pitch_rad", "yaw_rad", "gimbal_az_rad", "gimbal_el_rad"):
            assert getattr(got, name) == getattr(expected, name) and type(getattr(got, name)) is float, name
