"""Motion and measurement model of the geolocation EKF (paper eqs. 8-10), as pure functions.

Source: the paper's section II-B; Beard & McLain, *Small Unmanned Aircraft*, ch. 13 (DESIGN.md
section 4). :mod:`gcs.estimation` wraps these in a stateful per-target filter.

State (eq. 8), shape (5,):

    x = [pn, pe, vn, ve, L]

target north/east position (m) and velocity (m/s) on flat ground (down = 0), and the slant range
L (m) from the UAV to the target. The UAV position p_u (3,) and velocity v_u (3,) in NED are
inputs ``u``.

Motion (eq. 8), continuous time, x' = y(x, u) + q(t):

    y = [vn, ve, 0, 0, L'],   L' = (p_t - p_u) . (v_t - v_u) / L,
    p_t = [pn, pe, 0],  v_t = [vn, ve, 0].

Jacobian A = dy/dx (5, 5): rows 0-1 pick vn, ve; row 4 is

    dL'/dpn = (v_t - v_u)_n / L      dL'/dvn = (p_t - p_u)_n / L
    dL'/dpe = (v_t - v_u)_e / L      dL'/dve = (p_t - p_u)_e / L
    dL'/dL  = -L' / L

Velocity reversion (an addition to the paper). With ``velocity_tau_s`` finite the velocity rows
are -v / tau (an integrated Ornstein-Uhlenbeck, "Singer", model): a target on a street grid turns
every block, so the constant-velocity extrapolation of a target nobody sees runs off the map at
the last known speed; with reversion the prediction stops about v tau further on and the
covariance keeps growing. tau = inf is the paper's model.

Discretisation. Eq. (9) is one Euler step, P- = P + Ts (A P + P A^T + Q). It drops the
Ts^2 A P A^T term, which for a constant-velocity target is the position growth Ts^2 P_vv: after a
revisit gap of seconds this under-states the position covariance badly, and P can lose definiteness.
Here a step of any length is split into sub-steps of at most ``max_substep_s``; each applies

    x <- x + dt y(x, u)                       (eq. 9, first line)
    F = I + dt A                              (exact for the constant-velocity block)
    P <- F P F^T + Q_d(dt)                    (eq. 9 plus its second-order term)

with Q_d the exact discretisation of white-noise acceleration of spectral density sigma_a^2 per
axis, plus ``sigma_range_rate^2 dt`` on L (L' noise from the UAV's velocity and the model).

Measurement (eq. 10): the UAV position, z = p_u (3,), predicted by

    h(x) = [pn, pe, 0] - L l_i,        H = dh/dx = [[1, 0, 0, 0, -l_n],
                                                    [0, 1, 0, 0, -l_e],
                                                    [0, 0, 0, 0, -l_d]]      (3, 5)

(minus sign on the L column; the down row carries the flat-ground range information).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from filterpy.kalman import ExtendedKalmanFilter

DIM_X = 5
DIM_Z = 3
IDX_POS = slice(0, 2)
IDX_VEL = slice(2, 4)
IDX_PV = slice(0, 4)
IDX_L = 4
MIN_RANGE_M = 1.0
"""Floor on L in the L' denominator (the model is singular at L = 0)."""


def _rel(x: np.ndarray, p_uav_ned: np.ndarray, v_uav_ned: np.ndarray):
    p_t = np.array([x[0], x[1], 0.0])
    v_t = np.array([x[2], x[3], 0.0])
    return p_t - np.asarray(p_uav_ned, float), v_t - np.asarray(v_uav_ned, float)


def range_rate(x: np.ndarray, p_uav_ned: np.ndarray, v_uav_ned: np.ndarray) -> float:
    """L' = (p_t - p_u) . (v_t - v_u) / L (m/s), with the state's L."""
    dp, dv = _rel(x, p_uav_ned, v_uav_ned)
    return float(dp @ dv) / max(float(x[IDX_L]), MIN_RANGE_M)


def motion_derivative(
    x: np.ndarray, p_uav_ned: np.ndarray, v_uav_ned: np.ndarray, velocity_tau_s: float = math.inf
) -> np.ndarray:
    """y(x, u) of eq. (8), (5,); with a finite ``velocity_tau_s`` the velocity reverts to zero."""
    return motion_derivative_and_jacobian(x, p_uav_ned, v_uav_ned, velocity_tau_s)[0]


def motion_jacobian(
    x: np.ndarray, p_uav_ned: np.ndarray, v_uav_ned: np.ndarray, velocity_tau_s: float = math.inf
) -> np.ndarray:
    """A = dy/dx at x (5, 5), the system Jacobian of eq. (9)."""
    return motion_derivative_and_jacobian(x, p_uav_ned, v_uav_ned, velocity_tau_s)[1]


def _motion_terms(x, p_uav_ned, v_uav_ned, velocity_tau_s: float) -> tuple[float, ...]:
    """(decay, L', dL'/dpn, dL'/dpe, dL'/dvn, dL'/dve, dL'/dL) at x, in Python floats.

    ``decay`` is -1 / tau, the velocity rows of y and A (0 for the paper's tau = inf).
    """
    pn, pe, vn, ve, L = x
    un, ue, ud = p_uav_ned
    wn, we, wd = v_uav_ned
    dpn, dpe, dvn, dve = pn - un, pe - ue, vn - wn, ve - we  # p_t - p_u, v_t - v_u (p_t, v_t at down 0)
    closing = dpn * dvn + dpe * dve + ud * wd  # (p_t - p_u).(v_t - v_u)
    L = max(L, MIN_RANGE_M)
    decay = 0.0 if math.isinf(velocity_tau_s) else -1.0 / velocity_tau_s
    # dL'/d[pn, pe] = (v_t - v_u)_ne / L ;  dL'/d[vn, ve] = (p_t - p_u)_ne / L ;
    # dL'/dL = -(p_t - p_u).(v_t - v_u) / L^2
    return decay, closing / L, dvn / L, dve / L, dpn / L, dpe / L, -closing / L**2


def motion_derivative_and_jacobian(
    x: np.ndarray, p_uav_ned: np.ndarray, v_uav_ned: np.ndarray, velocity_tau_s: float = math.inf
) -> tuple[np.ndarray, np.ndarray]:
    """(y(x, u) (5,), A = dy/dx (5, 5)) at x: eq. (8) and the system Jacobian of eq. (9),
    from one evaluation of the relative geometry."""
    xs = np.asarray(x, float).tolist()
    decay, range_rate_mps, *row_l = _motion_terms(
        xs, np.asarray(p_uav_ned, float).tolist(), np.asarray(v_uav_ned, float).tolist(), velocity_tau_s)
    vn, ve = xs[2], xs[3]
    # eq. (8): y = (vn, ve, 0, 0, L'); the velocity rows are -v / tau (0 for the paper's tau = inf)
    y = np.array([vn, ve, decay * vn, decay * ve, range_rate_mps])
    A = np.array([
        [0.0, 0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, decay, 0.0, 0.0],
        [0.0, 0.0, 0.0, decay, 0.0],
        row_l,
    ])
    return y, A


def euler_step(
    x: list[float], p_uav_ned: list[float], v_uav_ned: list[float], dt_s: float,
    velocity_tau_s: float = math.inf,
) -> tuple[list[float], np.ndarray]:
    """(x + dt y(x, u) as a list of 5 floats, F = I + dt A (5, 5)): one sub-step of eq. (9).

    ``x``, ``p_uav_ned``, ``v_uav_ned`` are lists of Python floats; ``dt_s`` > 0 and finite.
    The same operations as :func:`motion_derivative_and_jacobian` followed by ``x + dt * y`` and
    ``I + dt * A`` in numpy, element by element in Python floats: each numpy element operation
    is one correctly rounded IEEE operation, so every bit is the same (a test compares them), at
    a fraction of the cost of building and combining small arrays. The constant entries of A
    (0 and 1) give ``I + dt * A`` entries 1, 0 and dt exactly.
    """
    decay, range_rate_mps, a40, a41, a42, a43, a44 = _motion_terms(x, p_uav_ned, v_uav_ned, velocity_tau_s)
    pn, pe, vn, ve, L = x
    x_next = [pn + dt_s * vn, pe + dt_s * ve, vn + dt_s * (decay * vn), ve + dt_s * (decay * ve),
              L + dt_s * range_rate_mps]
    f_vel = 1.0 + dt_s * decay
    F = np.array([  # one flat list, reshaped: numpy reads it faster than 5 nested rows
        1.0, 0.0, dt_s, 0.0, 0.0,
        0.0, 1.0, 0.0, dt_s, 0.0,
        0.0, 0.0, f_vel, 0.0, 0.0,
        0.0, 0.0, 0.0, f_vel, 0.0,
        0.0 + dt_s * a40, 0.0 + dt_s * a41, 0.0 + dt_s * a42, 0.0 + dt_s * a43, 1.0 + dt_s * a44,
    ]).reshape(DIM_X, DIM_X)
    return x_next, F


def process_noise(dt_s: float, sigma_accel_mps2: float, sigma_range_rate_mps: float) -> np.ndarray:
    """Q_d (5, 5) over ``dt_s``: white-noise acceleration on [p, v] per axis, random walk on L.

    Per axis: q [[dt^3/3, dt^2/2], [dt^2/2, dt]] with q = sigma_a^2; on L: sigma_Ldot^2 dt.
    """
    q = sigma_accel_mps2**2
    Q = np.zeros((DIM_X, DIM_X))
    for i in range(2):
        Q[i, i] = q * dt_s**3 / 3.0
        Q[i, i + 2] = Q[i + 2, i] = q * dt_s**2 / 2.0
        Q[i + 2, i + 2] = q * dt_s
    Q[4, 4] = sigma_range_rate_mps**2 * dt_s
    return Q


@functools.lru_cache(maxsize=64)
def _shared_process_noise(dt_s: float, sigma_accel_mps2: float, sigma_range_rate_mps: float) -> np.ndarray:
    """:func:`process_noise`, read-only and kept per argument: the plan period repeats one dt."""
    Q = process_noise(dt_s, sigma_accel_mps2, sigma_range_rate_mps)
    Q.setflags(write=False)
    return Q


def measurement_function(x: np.ndarray, los_ned: np.ndarray) -> np.ndarray:
    """h(x) = [pn, pe, 0] - L l_i (3,): the UAV position the state predicts (eq. 10)."""
    # h(x) = p_k - L l_i
    return np.array([x[0], x[1], 0.0]) - x[IDX_L] * np.asarray(los_ned, float)


def measurement_jacobian(x: np.ndarray, los_ned: np.ndarray) -> np.ndarray:
    """H = dh/dx (3, 5) (eq. 10); independent of x, h is linear in the state given l_i."""
    l = np.asarray(los_ned, float)
    H = np.zeros((DIM_Z, DIM_X))
    H[0, 0] = H[1, 1] = 1.0
    H[:, 4] = -l
    return H


def range_from_position(
    x: np.ndarray, P: np.ndarray, p_uav_ned: np.ndarray, sigma_floor_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Reset L to ||p_t - p_u|| and its covariance rows to match the position covariance.

    L = ||p_t - p_u|| with p_t = [pn, pe, 0]; J = dL/dx = [dp_n / L, dp_e / L, 0, 0, 0];
    P_Lx = J P, P_LL = J P J^T + sigma_floor^2. Returns new (x (5,), P (5, 5)).
    """
    x = np.array(x, float)
    P = np.array(P, float)
    L, cross, var_L = _range_terms(
        float(x[0]), float(x[1]), [float(c) for c in p_uav_ned], P[0, :4].tolist(), P[1, :4].tolist(),
        sigma_floor_m)
    x[IDX_L] = L
    P[IDX_L, :4] = P[:4, IDX_L] = cross
    P[IDX_L, IDX_L] = var_L
    return x, P


def state_with_range(
    p_ne: list[float], v_ne: list[float], cov4: list[float], p_uav_ned: list[float], sigma_floor_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(x (5,), P (5, 5)) of a position-velocity estimate, L derived from the position.

    The result of :func:`range_from_position` for x = [p, v, 0] and P = [[cov4, 0], [0, 0]],
    built at once from Python floats (``cov4`` is the 16 entries of the (4, 4) row by row):
    the same operations, without building and copying the intermediate arrays (a test
    compares the two). A tracker adopts a fused estimate for most targets at every plan.
    """
    row0, row1, row2, row3 = cov4[0:4], cov4[4:8], cov4[8:12], cov4[12:16]
    L, cross, var_L = _range_terms(p_ne[0], p_ne[1], p_uav_ned, row0, row1, sigma_floor_m)
    c0, c1, c2, c3 = cross
    x = np.array([*p_ne, *v_ne, L])
    # one flat list, reshaped: numpy reads it faster than 5 nested rows
    P = np.array([*row0, c0, *row1, c1, *row2, c2, *row3, c3, c0, c1, c2, c3, var_L]).reshape(DIM_X, DIM_X)
    return x, P


def _range_terms(
    pn: float, pe: float, p_uav_ned: list[float], P_row0: list[float], P_row1: list[float],
    sigma_floor_m: float,
) -> tuple[float, list[float], float]:
    """(L, P_Lx = J P_4 (4 floats), P_LL) of :func:`range_from_position`, in Python floats,
    from the target position and the first two rows of P's [p, v] block (4 floats each)."""
    un, ue, ud = p_uav_ned
    dn, de = pn - un, pe - ue  # dp = p_t - p_u with p_t = [pn, pe, 0]
    L = max(math.sqrt(dn * dn + de * de + ud * ud), MIN_RANGE_M)
    jn, je = dn / L, de / L  # J[0:2]; the rest of J is zero
    cross = [jn * a + je * b for a, b in zip(P_row0, P_row1)]  # J P_4 (4,)
    return L, cross, jn * cross[0] + je * cross[1] + sigma_floor_m**2  # J P_4 J^T


class GeolocationEKF(ExtendedKalmanFilter):
    """filterpy EKF with the nonlinear motion model of eq. (8) in ``predict_x`` / ``predict``.

    ``x`` is kept 1-D, shape (5,). The UAV inputs of the current step are set by
    :meth:`predict_interval`; ``update`` is filterpy's (Joseph form, eq. 10) with the
    ``measurement_jacobian`` / ``measurement_function`` callables.
    """

    def __init__(self, x0: np.ndarray, P0: np.ndarray):
        super().__init__(dim_x=DIM_X, dim_z=DIM_Z)
        self.x = np.array(x0, float).reshape(DIM_X)
        self.P = np.array(P0, float).reshape(DIM_X, DIM_X)
        self.x_prior = self.x.copy()
        self.P_prior = self.P.copy()
        self.x_post = self.x.copy()
        self.P_post = self.P.copy()
        self._p_uav = np.zeros(3)
        self._v_uav = np.zeros(3)
        self._dt = 0.0
        self.velocity_tau_s = math.inf

    def predict_x(self, u=0) -> None:
        """x <- x + dt y(x, u) (eq. 9, first line) for the current sub-step."""
        # eq. (9): x_k = x_{k-1} + Ts y(x_{k-1}, u_k)
        self.x = self.x + self._dt * motion_derivative(self.x, self._p_uav, self._v_uav, self.velocity_tau_s)

    def predict(self, u=0) -> None:
        """One sub-step of ``_dt`` with the UAV inputs ``_p_uav``, ``_v_uav`` (filterpy's hook)."""
        self._substep(self._p_uav.tolist(), self._v_uav.tolist())
        self.x_prior = self.x.copy()
        self.P_prior = self.P.copy()

    def _substep(self, p_uav_ned: list[float], v_uav_ned: list[float]) -> None:
        """F = I + dt A at the prior x, then x and P <- F P F^T + Q."""
        # eq. (9): x_k = x_{k-1} + Ts y(x_{k-1}, u_k), and F from the same y evaluation
        x_next, self.F = euler_step(self.x.tolist(), p_uav_ned, v_uav_ned, self._dt, self.velocity_tau_s)
        self.x = np.array(x_next)
        # eq. (9) with the dt^2 A P A' term: P- = F P F' + Q_d
        self.P = self.F @ self.P @ self.F.T + self.Q

    def predict_interval(
        self,
        dt_s: float,
        p_uav_end_ned: np.ndarray,
        v_uav_ned: np.ndarray,
        max_substep_s: float,
        sigma_accel_mps2: float,
        sigma_range_rate_mps: float,
    ) -> None:
        """Advance by ``dt_s`` in sub-steps of at most ``max_substep_s``.

        The UAV is at ``p_uav_end_ned`` at the end of the interval, moving at constant
        ``v_uav_ned``; its position during the interval is extrapolated backwards from the end.
        The priors (``x_prior``, ``P_prior``) are set once, at the end.
        """
        if dt_s <= 0.0:
            return
        n = max(1, math.ceil(dt_s / max_substep_s - 1e-9))
        self._dt = dt_s / n
        self.Q = _shared_process_noise(self._dt, sigma_accel_mps2, sigma_range_rate_mps)
        p_end = np.asarray(p_uav_end_ned, float)
        self._v_uav = np.asarray(v_uav_ned, float)
        end, velocity = p_end.tolist(), self._v_uav.tolist()
        for k in range(n):
            # UAV position at the start of sub-step k: p_end - v (dt - k dt_sub), per axis
            back_s = dt_s - k * self._dt
            self._substep([p - v * back_s for p, v in zip(end, velocity)], velocity)
        self._p_uav = p_end
        self.x_prior = self.x.copy()
        self.P_prior = self.P.copy()
