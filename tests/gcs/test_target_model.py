"""EKF model functions: Jacobians against finite differences, discretisation."""

import numpy as np
import pytest

from gcs.target_model import (
    GeolocationEKF,
    euler_step,
    measurement_function,
    measurement_jacobian,
    motion_derivative,
    motion_derivative_and_jacobian,
    motion_jacobian,
    process_noise,
    range_from_position,
    state_with_range,
)


def _fd_jacobian(f, x, eps=1e-6):
    cols = [(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(len(x))]
    return np.array(cols).T


@pytest.mark.parametrize("seed", range(5))
def test_motion_jacobian_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    p_u = np.append(rng.uniform(-200, 200, 2), -100.0)
    v_u = np.append(rng.uniform(-13, 13, 2), 0.0)
    x = np.concatenate([rng.uniform(-200, 200, 2), rng.uniform(-5, 5, 2), [rng.uniform(100, 300)]])
    A = motion_jacobian(x, p_u, v_u)
    np.testing.assert_allclose(A, _fd_jacobian(lambda s: motion_derivative(s, p_u, v_u), x),
                               atol=1e-7)


@pytest.mark.parametrize("seed", range(5))
def test_measurement_jacobian_matches_finite_differences(seed):
    rng = np.random.default_rng(10 + seed)
    l = rng.normal(size=3)
    l[2] = abs(l[2])
    l /= np.linalg.norm(l)
    x = np.concatenate([rng.uniform(-200, 200, 2), rng.uniform(-5, 5, 2), [rng.uniform(100, 300)]])
    H = measurement_jacobian(x, l)
    np.testing.assert_allclose(H, _fd_jacobian(lambda s: measurement_function(s, l), x), atol=1e-8)
    # the sign on the L column is minus and the down row is kept
    np.testing.assert_allclose(H[:, 4], -l)
    assert H[2, 4] != 0.0


def test_process_noise_is_white_noise_acceleration():
    Q = process_noise(2.0, 0.5, 0.3)
    q = 0.25
    assert Q[0, 0] == pytest.approx(q * 8 / 3) and Q[0, 2] == pytest.approx(q * 2)
    assert Q[2, 2] == pytest.approx(q * 2) and Q[4, 4] == pytest.approx(0.09 * 2)
    assert np.all(np.linalg.eigvalsh(Q) >= -1e-12)


def test_long_prediction_has_the_velocity_term_eq9_drops():
    # Constant-velocity model, no process noise: after T = 10 s the position variance must be
    # P_pp + T^2 P_vv = 4 + 100; one Euler step of eq. (9) would give 4 (A P + P A' has no
    # position-position term when P_pv = 0).
    P0 = np.diag([4.0, 4.0, 1.0, 1.0, 4.0])
    ekf = GeolocationEKF(np.array([100.0, 0.0, 0.0, 0.0, 141.42]), P0)
    ekf.predict_interval(10.0, np.array([0.0, 0.0, -100.0]), np.zeros(3), 0.1, 0.0, 0.0)
    assert ekf.P[1, 1] == pytest.approx(4.0 + 100.0 * 1.0, rel=1e-9)
    assert np.all(np.linalg.eigvalsh(ekf.P) > 0.0)


def test_prediction_tracks_range_of_a_moving_uav():
    p_t = np.array([0.0, 0.0, 0.0])
    p_u0 = np.array([-150.0, 0.0, -100.0])
    v_u = np.array([10.0, 3.0, 0.0])
    v_t = np.array([2.0, -4.0])
    x0 = np.concatenate([p_t[:2], v_t, [np.linalg.norm(p_t - p_u0)]])
    ekf = GeolocationEKF(x0, np.eye(5))
    ekf.predict_interval(1.0, p_u0 + v_u * 1.0, v_u, 0.02, 0.5, 0.1)
    p_t1 = np.append(v_t * 1.0, 0.0)
    assert ekf.x[4] == pytest.approx(np.linalg.norm(p_t1 - (p_u0 + v_u)), abs=0.02)
    np.testing.assert_allclose(ekf.x[:2], v_t)


def test_range_from_position_is_consistent():
    x = np.array([120.0, 50.0, 1.0, 2.0, 999.0])
    P = np.diag([9.0, 4.0, 1.0, 1.0, 0.0])
    P[0, 2] = P[2, 0] = 0.5
    p_u = np.array([0.0, 0.0, -100.0])
    x2, P2 = range_from_position(x, P, p_u, sigma_floor_m=0.0)
    assert x2[4] == pytest.approx(np.linalg.norm([120.0, 50.0, 100.0]))
    J = np.array([120.0, 50.0]) / x2[4]
    assert P2[4, 4] == pytest.approx(J @ P[:2, :2] @ J)
    assert P2[4, 2] == pytest.approx(J[0] * 0.5)
    assert np.linalg.eigvalsh(P2)[0] > -1e-9


@pytest.mark.parametrize("tau_s", [np.inf, 7.0])
@pytest.mark.parametrize("seed", range(20))
def test_euler_step_has_the_bits_of_the_numpy_step(seed, tau_s):
    # the fast path must give x + dt y and I + dt A exactly as the array arithmetic does,
    # signed zeros included (tobytes), also at the L floor and with zero relative velocity
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 100.0, 5)
    if seed % 4 == 0:
        x[4] = 0.5  # below MIN_RANGE_M
    p_u = rng.normal(0.0, 100.0, 3)
    v_u = rng.normal(0.0, 10.0, 3)
    if seed % 5 == 0:
        v_u = np.array([x[2], x[3], 0.0])  # -0.0 / +0.0 entries in A's last row
    dt = float(rng.uniform(1e-3, 0.5))
    y, A = motion_derivative_and_jacobian(x, p_u, v_u, tau_s)
    x_next, F = euler_step(x.tolist(), p_u.tolist(), v_u.tolist(), dt, tau_s)
    assert np.array(x_next).tobytes() == (x + dt * y).tobytes()
    assert F.tobytes() == (np.eye(5) + dt * A).tobytes()


def test_predict_sub_step_matches_predict_interval():
    x0 = np.array([100.0, 50.0, 3.0, -2.0, 150.0])
    P0 = np.diag([4.0, 4.0, 1.0, 1.0, 9.0])
    p_end, v_u = np.array([10.0, -20.0, -100.0]), np.array([12.0, 5.0, 0.1])
    stepped, whole = GeolocationEKF(x0, P0), GeolocationEKF(x0, P0)
    whole.predict_interval(0.3, p_end, v_u, 0.1, 0.5, 0.5)
    dt = 0.3 / 3
    stepped._dt, stepped.Q, stepped._v_uav = dt, process_noise(dt, 0.5, 0.5), v_u
    for k in range(3):
        stepped._p_uav = p_end - v_u * (0.3 - k * dt)
        stepped.predict()
    np.testing.assert_array_equal(stepped.x, whole.x)
    np.testing.assert_array_equal(stepped.P, whole.P)
    np.testing.assert_array_equal(whole.P_prior, whole.P)


@pytest.mark.parametrize("seed", range(10))
def test_state_with_range_has_the_bits_of_range_from_position(seed):
    rng = np.random.default_rng(seed)
    p_ne, v_ne = rng.normal(0.0, 200.0, 2), rng.normal(0.0, 5.0, 2)
    m = rng.normal(0.0, 3.0, (4, 4))
    cov4 = m @ m.T + np.eye(4)
    p_u = np.array([*rng.normal(0.0, 200.0, 2), -100.0])
    if seed == 0:
        p_u = np.array([p_ne[0], p_ne[1], -0.5])  # below MIN_RANGE_M
    x0 = np.zeros(5)
    x0[:2], x0[2:4] = p_ne, v_ne
    P0 = np.zeros((5, 5))
    P0[:4, :4] = cov4
    x_ref, P_ref = range_from_position(x0, P0, p_u, 1.0)
    x, P = state_with_range(p_ne.tolist(), v_ne.tolist(), cov4.ravel().tolist(), p_u.tolist(), 1.0)
    assert x.tobytes() == x_ref.tobytes()
    assert P.tobytes() == P_ref.tobytes()
