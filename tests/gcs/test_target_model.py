"""EKF model functions: Jacobians against finite differences, discretisation, and the compiled
kernels against the numpy/filterpy implementation they replaced (kept here as the reference)."""

import math

import numpy as np
import pytest

from filterpy.kalman import ExtendedKalmanFilter

from gcs.target_model import (
    MIN_RANGE_M,
    ekf_update,
    measurement_function,
    measurement_jacobian,
    motion_derivative_and_jacobian,
    predict_interval,
    process_noise,
    range_from_position,
    range_rate,
    state_with_range,
)


# ------------------------------------------------------------------ numpy references
def _reference_derivative_and_jacobian(x, p_u, v_u, tau_s):
    """y (5,) and A (5, 5) of eq. (8), from the relative geometry in numpy."""
    dp = np.array([x[0], x[1], 0.0]) - p_u  # p_t - p_u
    dv = np.array([x[2], x[3], 0.0]) - v_u  # v_t - v_u
    L = max(x[4], MIN_RANGE_M)
    decay = 0.0 if math.isinf(tau_s) else -1.0 / tau_s
    y = np.array([x[2], x[3], decay * x[2], decay * x[3], (dp @ dv) / L])
    A = np.zeros((5, 5))
    A[0, 2] = A[1, 3] = 1.0
    A[2, 2] = A[3, 3] = decay
    A[4] = [dv[0] / L, dv[1] / L, dp[0] / L, dp[1] / L, -(dp @ dv) / L**2]
    return y, A


def _reference_process_noise(dt, sigma_a, sigma_l):
    q = sigma_a**2
    block = q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
    Q = np.zeros((5, 5))
    Q[np.ix_([0, 2], [0, 2])] = Q[np.ix_([1, 3], [1, 3])] = block
    Q[4, 4] = sigma_l**2 * dt
    return Q


def _reference_predict_interval(x, P, dt_s, p_end, v_u, max_substep_s, sigma_a, sigma_l, tau_s):
    """The filterpy-era prediction: numpy's F @ P @ F.T per sub-step."""
    if dt_s <= 0.0:
        return x.copy(), P.copy()
    n = max(1, math.ceil(dt_s / max_substep_s - 1e-9))
    dt = dt_s / n
    Q = _reference_process_noise(dt, sigma_a, sigma_l)
    for k in range(n):
        y, A = _reference_derivative_and_jacobian(x, p_end - v_u * (dt_s - k * dt), v_u, tau_s)
        F = np.eye(5) + dt * A
        x = x + dt * y
        P = F @ P @ F.T + Q
    return x, P


def _reference_update(x, P, z, R, l):
    """filterpy's EKF update (Joseph form) and NIS = y' S^-1 y by numpy's solve."""
    H = np.zeros((3, 5))
    H[0, 0] = H[1, 1] = 1.0
    H[:, 4] = -l

    def hx(s):
        return np.array([s[0], s[1], 0.0]) - s[4] * l

    y = z - hx(x)
    nis = float(y @ np.linalg.solve(H @ P @ H.T + R, y))
    ekf = ExtendedKalmanFilter(dim_x=5, dim_z=3)
    ekf.x, ekf.P = x.copy(), P.copy()
    ekf.update(z, lambda s: H, hx, R=R)
    return nis, ekf.x, 0.5 * (ekf.P + ekf.P.T)


def _read_only(a):
    a = np.array(a, float)
    a.setflags(write=False)
    return a


def _random_case(rng):
    x = np.concatenate([rng.uniform(-300, 300, 2), rng.normal(0, 5, 2), [rng.uniform(50, 400)]])
    m = rng.normal(0.0, 2.0, (5, 5))
    P = m @ m.T + 0.1 * np.eye(5)
    p_u = _read_only(np.append(rng.uniform(-300, 300, 2), -100.0))
    v_u = _read_only(np.append(rng.uniform(-13, 13, 2), rng.normal(0, 0.5)))
    return x, P, p_u, v_u


def _fd_jacobian(f, x, eps=1e-6):
    cols = [(f(x + eps * e) - f(x - eps * e)) / (2 * eps) for e in np.eye(len(x))]
    return np.array(cols).T


@pytest.mark.parametrize("seed", range(5))
def test_motion_jacobian_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    p_u = np.append(rng.uniform(-200, 200, 2), -100.0)
    v_u = np.append(rng.uniform(-13, 13, 2), 0.0)
    x = np.concatenate([rng.uniform(-200, 200, 2), rng.uniform(-5, 5, 2), [rng.uniform(100, 300)]])
    A = motion_derivative_and_jacobian(x, p_u, v_u, math.inf)[1]
    np.testing.assert_allclose(
        A, _fd_jacobian(lambda s: motion_derivative_and_jacobian(s, p_u, v_u, math.inf)[0], x),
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
    x0 = np.array([100.0, 0.0, 0.0, 0.0, 141.42])
    _, P = predict_interval(x0, P0, 10.0, np.array([0.0, 0.0, -100.0]), np.zeros(3), 0.1, 0.0, 0.0,
                            math.inf)
    assert P[1, 1] == pytest.approx(4.0 + 100.0 * 1.0, rel=1e-9)
    assert np.all(np.linalg.eigvalsh(P) > 0.0)


def test_prediction_tracks_range_of_a_moving_uav():
    p_t = np.array([0.0, 0.0, 0.0])
    p_u0 = np.array([-150.0, 0.0, -100.0])
    v_u = np.array([10.0, 3.0, 0.0])
    v_t = np.array([2.0, -4.0])
    x0 = np.concatenate([p_t[:2], v_t, [np.linalg.norm(p_t - p_u0)]])
    x, _ = predict_interval(x0, np.eye(5), 1.0, p_u0 + v_u * 1.0, v_u, 0.02, 0.5, 0.1, math.inf)
    p_t1 = np.append(v_t * 1.0, 0.0)
    assert x[4] == pytest.approx(np.linalg.norm(p_t1 - (p_u0 + v_u)), abs=0.02)
    np.testing.assert_allclose(x[:2], v_t)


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
def test_motion_model_matches_the_numpy_reference(seed, tau_s):
    # also at the L floor and with zero relative velocity (signed zeros in A's last row)
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 100.0, 5)
    if seed % 4 == 0:
        x[4] = 0.5  # below MIN_RANGE_M
    p_u = rng.normal(0.0, 100.0, 3)
    v_u = rng.normal(0.0, 10.0, 3)
    if seed % 5 == 0:
        v_u = np.array([x[2], x[3], 0.0])
    y, A = motion_derivative_and_jacobian(x, p_u, v_u, tau_s)
    y_ref, A_ref = _reference_derivative_and_jacobian(x, p_u, v_u, tau_s)
    np.testing.assert_allclose(y, y_ref, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(A, A_ref, rtol=1e-14, atol=0.0)
    assert range_rate(x, p_u, v_u) == pytest.approx(y_ref[4], rel=1e-14, abs=1e-14)
    np.testing.assert_allclose(process_noise(0.1 + seed, 0.5, 0.3),
                               _reference_process_noise(0.1 + seed, 0.5, 0.3), rtol=1e-15)


@pytest.mark.parametrize("tau_s", [np.inf, 7.0])
@pytest.mark.parametrize("seed", range(20))
def test_predict_interval_matches_the_numpy_reference(seed, tau_s):
    rng = np.random.default_rng(100 + seed)
    x, P, p_u, v_u = _random_case(rng)
    dt_s = [0.1, 0.05, 0.37, 2.5, 1e-7][seed % 5]  # one, one short, several sub-steps; tiny
    if seed % 7 == 0:
        x[4] = 0.3  # below the range floor
    args = (dt_s, p_u, v_u, 0.1, 0.5, 0.5, tau_s)
    x_new, P_new = predict_interval(x, P, *args)
    x_ref, P_ref = _reference_predict_interval(x, P, *args)
    np.testing.assert_allclose(x_new, x_ref, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(P_new, P_ref, rtol=1e-12, atol=1e-12 * np.abs(P_ref).max())
    assert not np.shares_memory(x_new, x) and not np.shares_memory(P_new, P)


@pytest.mark.parametrize("dt_s", [0.0, -0.5])
def test_predict_interval_of_no_time_is_a_copy(dt_s):
    x, P, p_u, v_u = _random_case(np.random.default_rng(7))
    x_new, P_new = predict_interval(x, P, dt_s, p_u, v_u, 0.1, 0.5, 0.5, math.inf)
    assert x_new.tobytes() == x.tobytes() and P_new.tobytes() == P.tobytes()
    assert not np.shares_memory(x_new, x) and not np.shares_memory(P_new, P)


@pytest.mark.parametrize("seed", range(30))
def test_ekf_update_matches_filterpy(seed):
    rng = np.random.default_rng(200 + seed)
    x, P, p_u, _ = _random_case(rng)
    if seed % 3 == 1:  # nearly singular prior: one direction known to 1e-6 m
        u = rng.normal(size=5)
        u /= np.linalg.norm(u)
        P = np.eye(5) * 1e-12 + 25.0 * (np.eye(5) - np.outer(u, u))
    l = rng.normal(size=3)
    l[2] = abs(l[2]) + 0.2
    l = _read_only(l / np.linalg.norm(l))
    R = _read_only(np.diag(rng.uniform(0.5, 20.0, 3)) + 2.0 * np.outer(l, l))
    z = _read_only(np.array([x[0], x[1], 0.0]) - x[4] * l + rng.normal(0.0, 3.0, 3))
    nis, x_new, P_new = ekf_update(x, P, z, R, l)
    nis_ref, x_ref, P_ref = _reference_update(x, P, z, R, l)
    assert nis == pytest.approx(nis_ref, rel=1e-9)
    np.testing.assert_allclose(x_new, x_ref, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(P_new, P_ref, rtol=1e-8, atol=1e-9 * np.abs(P_ref).max())
    np.testing.assert_array_equal(P_new, P_new.T)


def test_ekf_update_of_an_exact_measurement_does_not_move():
    x, P, _, _ = _random_case(np.random.default_rng(3))
    l = _read_only(np.array([0.6, 0.0, 0.8]))
    z = _read_only(np.array([x[0], x[1], 0.0]) - x[4] * l)
    nis, x_new, P_new = ekf_update(x, P, z, _read_only(np.eye(3)), l)
    assert nis == 0.0
    np.testing.assert_array_equal(x_new, x)
    assert np.all(np.linalg.eigvalsh(P_new) > 0.0) and np.all(np.diag(P_new) <= np.diag(P))


def _reference_range_from_position(x, P, p_u, sigma_floor_m):
    """L and its covariance rows from the position, in numpy (the form the kernel replaced)."""
    x, P = np.array(x, float), np.array(P, float)
    dp = np.array([x[0], x[1], 0.0]) - p_u
    x[4] = max(math.sqrt(dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2]), MIN_RANGE_M)
    J = np.array([dp[0] / x[4], dp[1] / x[4]])
    cross = J[0] * P[0, :4] + J[1] * P[1, :4]  # J P_4
    P[4, :4] = P[:4, 4] = cross
    P[4, 4] = J[0] * cross[0] + J[1] * cross[1] + sigma_floor_m**2
    return x, P


@pytest.mark.parametrize("seed", range(10))
def test_state_with_range_has_the_bits_of_the_numpy_reference(seed):
    rng = np.random.default_rng(seed)
    p_ne, v_ne = rng.normal(0.0, 200.0, 2), rng.normal(0.0, 5.0, 2)
    m = rng.normal(0.0, 3.0, (4, 4))
    cov4 = m @ m.T + np.eye(4)
    p_u = np.array([*rng.normal(0.0, 200.0, 2), -100.0])
    if seed == 0:
        p_u = np.array([p_ne[0], p_ne[1], -0.5])  # below MIN_RANGE_M
    x0 = np.concatenate([p_ne, v_ne, [rng.uniform(0, 500)]])
    P0 = rng.normal(0.0, 1.0, (5, 5))  # the old L row and column are replaced whole
    P0[:4, :4] = cov4
    x_ref, P_ref = _reference_range_from_position(x0, P0, p_u, 1.0)
    x, P = state_with_range(p_ne, v_ne, cov4, _read_only(p_u), 1.0)
    assert x.tobytes() == x_ref.tobytes()
    assert P.tobytes() == P_ref.tobytes()
    x2, P2 = range_from_position(x0, P0, p_u.tolist(), 1.0)
    assert x2.tobytes() == x_ref.tobytes() and P2.tobytes() == P_ref.tobytes()
    assert not np.shares_memory(P2, P0) and not np.shares_memory(x2, x0)
