"""One geolocation EKF per target (paper section II-B, eqs. 8-10; Algorithm 1's adoption).

Source: the paper's eqs. (8)-(10); Beard & McLain ch. 13 (docs/architecture.md#ekf). The model (state
``x = [pn, pe, vn, ve, L]``, motion, Jacobians, discretisation) is in :mod:`gcs.target_model`;
this module adds time keeping, gating, re-initialisation and the peer-adoption path.

How a :class:`TargetFilter` moves through time:

* ``predict(t, p_uav, v_uav)`` advances to ``t`` (no-op for ``t <=`` the filter time). The UAV
  pose is the one at ``t``; the filter keeps it for the range rate L' of later steps. After a
  gap longer than ``FilterConfig.range_reset_gap_s`` the constant-velocity UAV assumption behind
  the L prediction no longer holds (a loitering UAV turns), so L is reset to ||p_t - p_u|| with
  covariance consistent with the position (:func:`gcs.target_model.range_from_position`).
* ``update(m)`` first predicts to the capture time ``m.t_s``. **Out of sequence**: a measurement
  older than the filter time by at most ``max_lag_s`` is applied at the current time, with a
  first-order correction of the motion over the lag ``tau``: the target was ``v tau`` back and
  the range ``L' tau`` shorter, so ``z`` is shifted by ``tau ([v, 0] - L' l)``, and ``R`` gains
  ``tau^2 P_vv`` for the uncertainty of that shift. Older measurements are dropped and counted.
* Gating: the normalised innovation squared NIS = y^T S^-1 y is compared with the chi-square
  quantile ``gate_probability`` for 3 dof; a measurement beyond it is rejected and counted.
* Lost target: if the position's 1-sigma major axis exceeds ``lost_sigma_m``, or
  ``max_consecutive_rejections`` measurements in a row were gated out (the filter has diverged
  from a target that is clearly being seen), the next measurement re-initialises the filter from
  its flat-ground intersection (:func:`gcs.measurement.ground_fix`), velocity unknown. The fix
  is weighted as the one frame it is (``R_single``, bias variances not inflated): no earlier
  frame in the filter shares its bias.
* Re-detection of a searched target (:meth:`TargetFilter.redetect`): the caller has combined the
  detection with the target's road hypotheses (:mod:`gcs.redetection`); the filter takes that
  posterior, and the detection counts as used. A broad, multimodal prior must not go through
  the EKF update: its L row, linearised about a mean that may lie between two streets, holds the
  range so tightly that a wrongly placed estimate takes dozens of frames to pull across.
"""

from __future__ import annotations

import enum
import functools
import math

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from scipy.stats import chi2

from gcs.measurement import GeometryError, LosMeasurement, ground_fix
from gcs.target_model import (
    DIM_X,
    IDX_L,
    IDX_POS,
    IDX_PV,
    IDX_VEL,
    checked_state_with_range,
    ekf_update,
    predict_interval,
    predict_intervals,
    range_from_position,
    range_rate,
    shared_estimate,
    shared_estimates,
    state_with_range,
)
from protocol.validation import is_positive_definite_4x4


@functools.lru_cache(maxsize=64)
def chi2_quantile(probability: float, dof: int) -> float:
    """chi2.ppf(probability, dof), cached: gates ask for the same few quantiles every step."""
    return float(chi2.ppf(probability, dof))


@dataclass(frozen=True)
class FilterConfig:
    """Tuning of a :class:`TargetFilter` (units in the names).

    sigma_accel_mps2: white-noise acceleration of the target per axis (Q), m/s^2.
    sigma_range_rate_mps: random-walk noise on L (Q[4, 4] = sigma^2 dt), m/s.
    max_substep_s: longest prediction sub-step, s.
    gate_probability: chi-square probability of the NIS gate (3 dof).
    max_lag_s: oldest out-of-sequence measurement still applied, s behind the filter time.
    lost_sigma_m: position 1-sigma major axis beyond which the target counts as lost, m.
    max_consecutive_rejections: gated-out measurements in a row that count the target as lost.
    range_reset_gap_s: prediction gap after which L is re-derived from the position, s.
    initial_speed_sigma_mps: velocity 1-sigma per axis when the velocity is unknown, m/s.
    range_sigma_floor_m: extra 1-sigma on L whenever L is derived from the position, m.
    velocity_tau_s: correlation time of the target velocity, s (inf: the paper's constant
        velocity; see :mod:`gcs.target_model`).
    """

    sigma_accel_mps2: float = 0.5
    sigma_range_rate_mps: float = 0.5
    max_substep_s: float = 0.1
    gate_probability: float = 0.9999
    max_lag_s: float = 0.5
    lost_sigma_m: float = 150.0
    max_consecutive_rejections: int = 5
    range_reset_gap_s: float = 1.0
    initial_speed_sigma_mps: float = 5.0
    range_sigma_floor_m: float = 1.0
    velocity_tau_s: float = math.inf

    def __post_init__(self) -> None:
        if not 0.0 < self.gate_probability < 1.0:
            raise ValueError(f"gate_probability must be in (0, 1), got {self.gate_probability}")
        for name in ("sigma_accel_mps2", "sigma_range_rate_mps", "max_lag_s"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("max_substep_s", "lost_sigma_m", "initial_speed_sigma_mps"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.max_consecutive_rejections < 1:
            raise ValueError("max_consecutive_rejections must be >= 1")

    @property
    def gate_nis(self) -> float:
        """NIS threshold: chi2.ppf(gate_probability, 3)."""
        return chi2_quantile(self.gate_probability, 3)


class UpdateOutcome(enum.Enum):
    """What :meth:`TargetFilter.update` did with a measurement."""

    ACCEPTED = "accepted"
    REJECTED_GATE = "rejected_gate"
    REINITIALISED = "reinitialised"
    REDETECTED = "redetected"
    DROPPED_STALE = "dropped_stale"
    DROPPED_GEOMETRY = "dropped_geometry"
    STARTED = "started"  # the first detection of a target not in the cue (gcs.tracks.TrackBank)


def _check(a, shape: tuple[int, ...], name: str) -> np.ndarray:
    return _check_values(a, shape, name)[0]


def _read_only(arr: np.ndarray) -> np.ndarray:
    """``arr`` itself, made read-only. The filter's UAV arrays are shared and never written;
    read-only throughout, they are also one argument type for the compiled kernels."""
    arr.setflags(write=False)
    return arr


def _check_values(a, shape: tuple[int, ...], name: str) -> tuple[np.ndarray, list[float]]:
    """(:func:`_check`'s float array, its entries as a flat list of Python floats)."""
    arr = np.array(a, dtype=float)
    values = arr.ravel().tolist()
    # Python floats: a numpy reduction costs more than the check itself on a few values
    if arr.shape != shape or not all(map(math.isfinite, values)):
        raise ValueError(f"{name} must be a finite array of shape {shape}, got {arr.shape}")
    return arr, values


_UPPER_PAIRS = tuple((i, j) for i in range(4) for j in range(i + 1, 4))
"""(i, j) of the upper triangle of a 4x4, without the diagonal."""


def _is_symmetric_positive_definite_4x4(flat: list[float]) -> bool:
    """``np.allclose(a, a.T)`` and positive definite, for the 16 entries of a finite (4, 4) ``a``
    row by row, in Python floats.

    Symmetry uses allclose's own test, |a_ij - a_ji| <= 1e-8 + 1e-5 |a_ji| for every i, j;
    definiteness the pivots of a Cholesky factorisation (the smallest eigenvalue is > 0 exactly
    when they all are).
    """
    for i, j in _UPPER_PAIRS:  # each pair tested both ways, as allclose(a, a.T) does
        upper, lower = flat[4 * i + j], flat[4 * j + i]
        if abs(upper - lower) > 1e-8 + 1e-5 * min(abs(upper), abs(lower)):
            return False
    return is_positive_definite_4x4(flat)


def pda_mixture(states: Sequence[tuple[np.ndarray, np.ndarray]],
                weights: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(x (n,), P (n, n)): the moments of the Gaussian mixture sum_j w_j N(x_j, P_j), weights
    summing to 1: x = sum_j w_j x_j, P = sum_j w_j (P_j + (x_j - x)(x_j - x)') (the PDA
    update's combination, :meth:`TargetFilter.update_pda`), symmetrised."""
    w = np.asarray(weights, float)
    xs = np.array([x for x, _ in states])
    x = w @ xs
    d = xs - x
    P = np.einsum("j,jab->ab", w, np.array([p for _, p in states])) + np.einsum("j,ja,jb->ab", w, d, d)
    return x, 0.5 * (P + P.T)


class TargetFilter:
    """Geolocation EKF of one target; see the module docstring for the time and gating policy.

    Args:
        target_id: the target's id.
        x0: initial state [pn, pe, vn, ve, L] (5,), m and m/s.
        P0: initial covariance (5, 5).
        t_s: time of x0, s.
        p_uav_ned, v_uav_ned: UAV position (3,) m and velocity (3,) m/s at ``t_s``.
        config: tuning.
    """

    def __init__(
        self,
        target_id: int,
        x0: np.ndarray,
        P0: np.ndarray,
        t_s: float,
        p_uav_ned: np.ndarray,
        v_uav_ned: np.ndarray,
        config: FilterConfig = FilterConfig(),
    ):
        P0 = _check(P0, (DIM_X, DIM_X), "P0")
        if not np.allclose(P0, P0.T) or np.linalg.eigvalsh(P0)[0] <= 0.0:
            raise ValueError("P0 must be symmetric positive definite")
        self.target_id = target_id
        self.config = config
        self._x = _check(x0, (DIM_X,), "x0")
        self._P = P0
        self._t_s = float(t_s)
        self._p_uav = _read_only(_check(p_uav_ned, (3,), "p_uav_ned"))
        self._v_uav = _read_only(_check(v_uav_ned, (3,), "v_uav_ned"))
        self._gate_nis = config.gate_nis
        self._last_observed_s: float | None = None
        self._consecutive_rejections = 0
        self.last_nis: float | None = None
        self.n_accepted = 0
        self.n_rejected = 0
        self.n_reinitialised = 0
        self.n_dropped = 0

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_cue(
        cls,
        target_id: int,
        t_s: float,
        p_ne: np.ndarray,
        sigma_m: float,
        p_uav_ned: np.ndarray,
        v_uav_ned: np.ndarray,
        config: FilterConfig = FilterConfig(),
    ) -> TargetFilter:
        """A filter from a rough cue: position ``p_ne`` (2,) m with 1-sigma ``sigma_m`` per axis.

        Velocity is unknown: zero with 1-sigma ``config.initial_speed_sigma_mps`` per axis. L is
        ||p_t - p_u|| with its covariance derived from the position's.
        """
        x = np.zeros(DIM_X)
        x[IDX_POS] = _check(p_ne, (2,), "p_ne")
        P = np.diag([sigma_m**2] * 2 + [config.initial_speed_sigma_mps**2] * 2 + [0.0])
        x, P = range_from_position(x, P, p_uav_ned, config.range_sigma_floor_m)
        return cls(target_id, x, P, t_s, p_uav_ned, v_uav_ned, config)

    @classmethod
    def from_measurement(
        cls, target_id: int, m: LosMeasurement, config: FilterConfig = FilterConfig()
    ) -> TargetFilter:
        """A filter from one detection's flat-ground fix (velocity unknown).

        Raises GeometryError if the line of sight misses the ground.
        """
        p_ne, cov = ground_fix(m, single_frame=True)
        x = np.zeros(DIM_X)
        x[IDX_POS] = p_ne
        P = np.zeros((DIM_X, DIM_X))
        P[IDX_POS, IDX_POS] = cov
        P[IDX_VEL, IDX_VEL] = np.eye(2) * config.initial_speed_sigma_mps**2
        x, P = range_from_position(x, P, m.p_uav_ned_m, config.range_sigma_floor_m)
        filt = cls(target_id, x, P, m.t_s, m.p_uav_ned_m, m.v_uav_ned_mps, config)
        filt._last_observed_s = m.t_s
        return filt

    # ----------------------------------------------------------------- accessors
    @property
    def t_s(self) -> float:
        """Time of the current estimate, s."""
        return self._t_s

    @property
    def x(self) -> np.ndarray:
        """State [pn, pe, vn, ve, L] (5,) (a copy)."""
        return self._x.copy()

    @property
    def P(self) -> np.ndarray:
        """State covariance (5, 5) (a copy)."""
        return self._P.copy()

    @property
    def position_ne(self) -> np.ndarray:
        """Target [pn, pe] (2,) m."""
        return self._x[IDX_POS].copy()

    @property
    def velocity_ne(self) -> np.ndarray:
        """Target [vn, ve] (2,) m/s."""
        return self._x[IDX_VEL].copy()

    @property
    def range_m(self) -> float:
        """The range state L, m."""
        return float(self._x[IDX_L])

    @property
    def cov_pos(self) -> np.ndarray:
        """Covariance (2, 2) of [pn, pe] (a copy)."""
        return self._P[IDX_POS, IDX_POS].copy()

    @property
    def cov_pos_vel(self) -> np.ndarray:
        """Covariance (4, 4) of [pn, pe, vn, ve]."""
        return self._P[IDX_PV, IDX_PV].copy()

    def shared_estimate(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p (2,) m, v (2,) m/s, cov (4, 4) symmetrised) of [pn, pe, vn, ve]: what the team
        shares of this estimate, as new arrays (:func:`gcs.target_model.shared_estimate`)."""
        return shared_estimate(self._x, self._P)

    @staticmethod
    def stacked_shared_estimates(filters: Sequence[TargetFilter]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`shared_estimate` of K filters, stacked: (p (K, 2), v (K, 2), cov (K, 4, 4));
        a tracker reads all its filters at every plan."""
        return shared_estimates(np.array([f._x for f in filters]), np.array([f._P for f in filters]))

    @property
    def last_observed_s(self) -> float | None:
        """Capture time of the latest own measurement used, s (None if never observed)."""
        return self._last_observed_s

    @property
    def is_lost(self) -> bool:
        """True when the next measurement would re-initialise the filter (module docstring)."""
        (a, b), (_, d) = self._P[IDX_POS, IDX_POS].tolist()
        major_var = 0.5 * (a + d) + float(np.hypot(0.5 * (a - d), b))  # 2x2 largest eigenvalue
        return (
            major_var > self.config.lost_sigma_m**2
            or self._consecutive_rejections >= self.config.max_consecutive_rejections
        )

    def nees(self, true_p_ne: np.ndarray) -> float:
        """Position NEES e^T P_pp^-1 e (chi-square, 2 dof, if consistent)."""
        e = self.position_ne - _check(true_p_ne, (2,), "true_p_ne")
        return float(e @ np.linalg.solve(self._P[IDX_POS, IDX_POS], e))

    def nees_pos_vel(self, true_p_ne: np.ndarray, true_v_ne: np.ndarray) -> float:
        """Position-velocity NEES (chi-square, 4 dof, if consistent)."""
        e = self._x[IDX_PV] - np.concatenate(
            [_check(true_p_ne, (2,), "true_p_ne"), _check(true_v_ne, (2,), "true_v_ne")]
        )
        return float(e @ np.linalg.solve(self._P[IDX_PV, IDX_PV], e))

    # ----------------------------------------------------------------- time update
    def predict(self, t_s: float, p_uav_ned: np.ndarray, v_uav_ned: np.ndarray) -> None:
        """Advance to ``t_s`` (eq. 9, sub-stepped); no-op if ``t_s`` <= the filter time.

        ``p_uav_ned`` (3,) m and ``v_uav_ned`` (3,) m/s are the UAV's state at ``t_s``.
        """
        if float(t_s) - self._t_s <= 0.0:
            return
        self._advance(float(t_s), _read_only(_check(p_uav_ned, (3,), "p_uav_ned")),
                      _read_only(_check(v_uav_ned, (3,), "v_uav_ned")))

    @staticmethod
    def predict_all(
        filters: Iterable[TargetFilter], t_s: float, p_uav_ned: np.ndarray, v_uav_ned: np.ndarray
    ) -> None:
        """:meth:`predict` of every filter to ``t_s`` from one UAV state, checked once.

        As with :meth:`predict`, the UAV state is checked only if some filter is behind ``t_s``.
        The checked arrays are made read-only and shared by the filters (none writes to them).
        Filters of one config are predicted by one kernel call
        (:func:`gcs.target_model.predict_intervals`, each row as :meth:`predict` would).
        """
        t_s = float(t_s)
        behind = [filt for filt in filters if t_s - filt._t_s > 0.0]
        if not behind:
            return
        p_uav = _read_only(_check(p_uav_ned, (3,), "p_uav_ned"))
        v_uav = _read_only(_check(v_uav_ned, (3,), "v_uav_ned"))
        cfg = behind[0].config
        long_gaps = [filt for filt in behind if t_s - filt._t_s > filt.config.range_reset_gap_s]
        if long_gaps or len(behind) == 1 or any(filt.config is not cfg for filt in behind):
            for filt in behind:
                filt._advance(t_s, p_uav, v_uav)
            return
        dts = [t_s - filt._t_s for filt in behind]
        # eq. (9), sub-stepped, of every filter (gcs.target_model.predict_intervals)
        xs, Ps = predict_intervals(np.array([filt._x for filt in behind]), np.array([filt._P for filt in behind]),
                                   np.array(dts), p_uav, v_uav, cfg.max_substep_s, cfg.sigma_accel_mps2,
                                   cfg.sigma_range_rate_mps, cfg.velocity_tau_s)
        for filt, x, P in zip(behind, xs, Ps):  # rows that only this filter holds (no long gaps here)
            filt._take_prediction(t_s, x, P, p_uav, v_uav, reset_range=False)

    def _advance(self, t_s: float, p_uav: np.ndarray, v_uav: np.ndarray) -> None:
        """:meth:`predict` for ``t_s`` after the filter time and checked, read-only UAV arrays.

        A gap longer than ``range_reset_gap_s`` is predicted in pieces no longer than that, the
        UAV at each piece's end taken back along its velocity and L derived from the position
        after each: the range's motion model holds the UAV's velocity constant at the position it
        is given, which over tens of seconds would drive L through zero (and the covariance to
        NaN)."""
        cfg = self.config
        pieces = max(1, math.ceil((t_s - self._t_s) / cfg.range_reset_gap_s - 1e-9))
        start_s = self._t_s
        for i in range(1, pieces + 1):
            end_s = t_s if i == pieces else start_s + (t_s - start_s) * i / pieces
            dt = end_s - self._t_s
            # the UAV at the piece's end, back along its velocity (the last piece's: as given)
            p_end = p_uav if i == pieces else _read_only(p_uav - (t_s - end_s) * v_uav)
            # eq. (9), sub-stepped (gcs.target_model.predict_interval)
            x, P = predict_interval(self._x, self._P, dt, p_end, v_uav, cfg.max_substep_s,
                                    cfg.sigma_accel_mps2, cfg.sigma_range_rate_mps, cfg.velocity_tau_s)
            self._take_prediction(end_s, x, P, p_end, v_uav, reset_range=dt > cfg.range_reset_gap_s or pieces > 1)

    def _take_prediction(self, t_s: float, x: np.ndarray, P: np.ndarray, p_uav: np.ndarray,
                         v_uav: np.ndarray, reset_range: bool) -> None:
        """Take the state ``x``, ``P`` predicted to ``t_s`` (:meth:`_advance`); after a gap longer
        than ``range_reset_gap_s`` (``reset_range``), L is derived from the position again."""
        cfg = self.config
        if reset_range:
            x, P = range_from_position(x, P, p_uav, cfg.range_sigma_floor_m)
        self._set_state(x, P)
        self._t_s = t_s
        self._p_uav, self._v_uav = p_uav, v_uav

    def predicted_pos_vel(
        self, t_s: float, p_uav_ned: np.ndarray, v_uav_ned: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """([pn, pe, vn, ve] (4,), cov (4, 4)) predicted to ``t_s`` without changing the filter."""
        twin = TargetFilter(self.target_id, self._x, self._P, self._t_s,
                            self._p_uav, self._v_uav, self.config)
        twin.predict(t_s, p_uav_ned, v_uav_ned)
        return twin.x[IDX_PV], twin.cov_pos_vel

    # ----------------------------------------------------------------- measurement update
    def update(self, m: LosMeasurement) -> UpdateOutcome:
        """Apply one line-of-sight measurement (eq. 10, Joseph form); see the module docstring."""
        lag = self._lag_behind(m)
        if lag is None:
            return UpdateOutcome.DROPPED_STALE
        if self.is_lost:
            return self._reinitialise(m)

        z, R = self._lagged(m, lag)
        # eq. (10), Joseph form, and NIS = y' S^-1 y (gcs.target_model.ekf_update)
        nis, x_post, P_post = ekf_update(self._x, self._P, z, R, m.los_ned)
        self.last_nis = nis
        if nis > self._gate_nis:
            self.n_rejected += 1
            self._consecutive_rejections += 1
            return UpdateOutcome.REJECTED_GATE
        self._set_state(x_post, P_post)
        self._consecutive_rejections = 0
        self._observed(m.t_s)
        self.n_accepted += 1
        return UpdateOutcome.ACCEPTED

    def _lag_behind(self, m: LosMeasurement) -> float | None:
        """How far (s) the filter is ahead of measurement ``m``, predicted to it first if ``m`` is
        newer (lag 0); None, counted as dropped, if ``m`` is older than ``max_lag_s``."""
        lag = self._t_s - m.t_s
        if lag > self.config.max_lag_s:
            self.n_dropped += 1
            return None
        if lag < 0.0:
            self.predict(m.t_s, m.p_uav_ned_m, m.v_uav_ned_mps)
            lag = 0.0
        return lag

    def update_pda(self, ms: Sequence[LosMeasurement], betas: Sequence[float]) -> UpdateOutcome:
        """The PDA update with one frame's measurements ``ms`` and their association
        probabilities ``betas`` (1 - sum(betas): that none is the target's; :mod:`gcs.jpda`).

        Bar-Shalom, Daum and Huang, "The probabilistic data association filter", IEEE Control
        Systems 29(6), 2009 (the PDAF's state update): x+ = x + K sum_j beta_j nu_j and
        P+ = beta_0 P + (1 - beta_0) P_c + P~, P~ = K (sum_j beta_j nu_j nu_j' - nu nu') K'.
        Here each detection has its own line of sight, so its own H_j, R_j and gain K_j: the
        update is the same moment match written per hypothesis (Stone Soup's ``PDAUpdater``
        with ``gm_method``, a Gaussian mixture reduction), x+ = sum_j beta_j x_j and
        P+ = sum_j beta_j (P_j + (x_j - x+)(x_j - x+)'), j = 0 the prior and j >= 1 the
        EKF update with detection j (:meth:`update`'s, lag and Joseph form included). With a
        common H and R, x_j = x + K nu_j and P_j = P_c: this is the equation above.

        A measurement beyond the NIS gate counts as none (its beta goes to beta_0); if all are,
        the update is rejected as :meth:`update`'s. A lost filter re-initialises from the most
        probable measurement; a stale frame is dropped. All ``ms`` are of one frame (one t_s).
        """
        betas = [float(b) for b in betas]
        if not ms or len(ms) != len(betas) or min(betas) < 0.0 or sum(betas) > 1.0 + 1e-9:
            raise ValueError(f"one beta in [0, 1] per measurement, summing to <= 1, got {betas}")
        if any(m.t_s != ms[0].t_s for m in ms):
            raise ValueError("the measurements of a PDA update are of one frame (one t_s)")
        first = ms[int(np.argmax(betas))]
        lag = self._lag_behind(first)
        if lag is None:
            return UpdateOutcome.DROPPED_STALE
        if self.is_lost:
            return self._reinitialise(first)
        states, weights = self._pda_hypotheses(ms, betas, lag, first)
        if not weights:
            self.n_rejected += 1
            self._consecutive_rejections += 1
            return UpdateOutcome.REJECTED_GATE
        # beta_0 takes the gated-out measurements' betas
        self._set_state(*pda_mixture([(self._x, self._P), *states], [max(0.0, 1.0 - sum(weights)), *weights]))
        self._consecutive_rejections = 0
        self._observed(first.t_s)
        self.n_accepted += 1
        return UpdateOutcome.ACCEPTED

    def _pda_hypotheses(self, ms: Sequence[LosMeasurement], betas: list[float], lag: float,
                        first: LosMeasurement) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[float]]:
        """(EKF posteriors (x_j, P_j), betas) of the measurements of a PDA update within the NIS
        gate and of beta > 0 (eq. 10, as :meth:`update`); ``last_nis`` becomes ``first``'s NIS."""
        states, weights = [], []
        for m, beta in zip(ms, betas):
            z, R = self._lagged(m, lag)
            nis, x_j, P_j = ekf_update(self._x, self._P, z, R, m.los_ned)
            if m is first:
                self.last_nis = nis
            if nis <= self._gate_nis and beta > 0.0:
                states.append((x_j, P_j))
                weights.append(beta)
        return states, weights

    def restart(self, m: LosMeasurement) -> UpdateOutcome:
        """Forget the estimate and start again from ``m``'s flat-ground fix (velocity unknown)."""
        return self._reinitialise(m)

    def redetect(self, m: LosMeasurement, p_ne: np.ndarray, v_ne: np.ndarray, cov4: np.ndarray) -> UpdateOutcome:
        """Take the posterior ``[p, v]``, ``cov4`` of a searched target given detection ``m``
        (module docstring); ``m`` counts as this filter's latest observation."""
        self.adopt(p_ne, v_ne, cov4, m.p_uav_ned_m, t_s=m.t_s, v_uav_ned=m.v_uav_ned_mps)
        self._observed(m.t_s)
        self.n_accepted += 1
        return UpdateOutcome.REDETECTED

    def _lagged(self, m: LosMeasurement, lag: float) -> tuple[np.ndarray, np.ndarray]:
        """(z (3,), R (3, 3)) of ``m`` applied ``lag`` s after its capture (module docstring):
        z <- z + tau ([v, 0] - L' l), R <- R + tau^2 P_vv; ``m``'s own arrays if lag is 0."""
        z, R = m.p_uav_ned_m, m.R  # read-only: replaced, not modified, below
        if lag > 0.0:
            x = self._x
            v_t = np.array([x[2], x[3], 0.0])
            z = _read_only(z + lag * (v_t - range_rate(x, self._p_uav, self._v_uav) * m.los_ned))
            R = R.copy()
            R[:2, :2] += lag**2 * self._P[IDX_VEL, IDX_VEL]
            R = _read_only(R)
        return z, R

    def _reinitialise(self, m: LosMeasurement) -> UpdateOutcome:
        try:
            fresh = TargetFilter.from_measurement(self.target_id, m, self.config)
        except GeometryError:
            self.n_dropped += 1
            return UpdateOutcome.DROPPED_GEOMETRY
        self._set_state(fresh._x, fresh._P)
        self._t_s = max(self._t_s, m.t_s)
        self._p_uav, self._v_uav = m.p_uav_ned_m, m.v_uav_ned_mps  # read-only
        self._consecutive_rejections = 0
        self._observed(m.t_s)
        self.n_reinitialised += 1
        return UpdateOutcome.REINITIALISED

    # ----------------------------------------------------------------- peers (Algorithm 1)
    def adopt(
        self,
        p_ne: np.ndarray,
        v_ne: np.ndarray,
        cov4: np.ndarray,
        p_uav_ned: np.ndarray,
        t_s: float | None = None,
        v_uav_ned: np.ndarray | None = None,
    ) -> None:
        """Replace the estimate by a fused one (Algorithm 1): position, velocity, covariance.

        ``p_ne`` (2,) m, ``v_ne`` (2,) m/s, ``cov4`` (4, 4) of [pn, pe, vn, ve]; ``p_uav_ned``
        (3,) is this UAV's position at the estimate's time ``t_s`` (default: the filter time).
        L is re-derived as ||p_t - p_u||, with variance and cross-covariances J P J^T and J P
        from the adopted position covariance (:func:`gcs.target_model.range_from_position`).
        """
        x, P, p_uav = self._adopted_state(p_ne, v_ne, cov4, p_uav_ned)
        self._set_state(x, P)
        if t_s is not None:
            self._t_s = float(t_s)
        self._p_uav = p_uav
        if v_uav_ned is not None:
            self._v_uav = _read_only(_check(v_uav_ned, (3,), "v_uav_ned"))
        self._consecutive_rejections = 0

    def _adopted_state(self, p_ne, v_ne, cov4, p_uav_ned) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x (5,), P (5, 5), the UAV position read-only) of the estimate :meth:`adopt` takes.

        The checks and the state are one kernel (:func:`gcs.target_model.checked_state_with_range`);
        what it refuses is checked again one argument at a time (:meth:`_adopted_state_in_order`),
        which raises the ValueError of the first wrong one.
        """
        floor_m = self.config.range_sigma_floor_m
        try:
            p, v, cov, p_uav = (np.array(a, dtype=float, order="C") for a in (p_ne, v_ne, cov4, p_uav_ned))
        except (TypeError, ValueError, OverflowError):
            return self._adopted_state_in_order(p_ne, v_ne, cov4, p_uav_ned)
        if p.shape == (2,) and v.shape == (2,) and cov.shape == (4, 4) and p_uav.shape == (3,):
            ok, x, P = checked_state_with_range(p, v, cov, _read_only(p_uav), floor_m)
            if ok:
                return x, P, p_uav
        return self._adopted_state_in_order(p_ne, v_ne, cov4, p_uav_ned)

    def _adopted_state_in_order(self, p_ne, v_ne, cov4, p_uav_ned) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_adopted_state` by Python checks in the order cov4, p_uav_ned, p_ne, v_ne."""
        cov_checked, cov_values = _check_values(cov4, (4, 4), "cov4")
        if not _is_symmetric_positive_definite_4x4(cov_values):
            raise ValueError("cov4 must be symmetric positive definite")
        p_uav = _read_only(_check(p_uav_ned, (3,), "p_uav_ned"))
        x, P = state_with_range(_check(p_ne, (2,), "p_ne"), _check(v_ne, (2,), "v_ne"), cov_checked,
                                p_uav, self.config.range_sigma_floor_m)
        return x, P, p_uav

    # ----------------------------------------------------------------- internals
    def _set_state(self, x: np.ndarray, P: np.ndarray) -> None:
        """Take float arrays x (5,) and P (5, 5) that nothing else holds (not copied)."""
        self._x = x
        self._P = P

    def _observed(self, t_s: float) -> None:
        last = self._last_observed_s
        self._last_observed_s = t_s if last is None else max(last, t_s)

