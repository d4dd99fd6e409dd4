"""Re-detection of a searched target: its road hypotheses updated by the detection's fix.

An addition to the paper (with :mod:`gcs.road_search`). While a target is unobserved its belief
is a mixture of road hypotheses; its moment-matched Gaussian is broad and, after a few
intersections, multimodal. Handing that Gaussian to the EKF update (eq. 10) and then applying
the detection is wrong twice over: the EKF's range row, linearised about a mean that may lie
between two streets, pins the range so tightly that the estimate takes many frames to pull
across (it is then confidently wrong); and the road direction each hypothesis knows is lost.

The exact Bayesian step for a Gaussian mixture and a linear-Gaussian measurement (e.g.
Bar-Shalom, Li and Kirubarajan, *Estimation with Applications to Tracking and Navigation*, 2001,
section 11.6 on mixtures; Ulmke and Koch, IEEE T-AES 2006, for road hypotheses) is used instead.
Hypothesis ``h`` is ``N([p_h, v_h], diag(sigma_p^2 I, sigma_v^2 I))`` with weight ``w_h``; the
detection's flat-ground fix is ``f = p + n``, ``n ~ N(0, C)`` (one frame's covariance,
:func:`gcs.measurement.ground_fix` with ``single_frame``). With ``S = sigma_p^2 I + C``:

    d_h^2 = (f - p_h)^T S^-1 (f - p_h),          w_h' ~ w_h exp(-d_h^2 / 2),
    p_h'  = p_h + sigma_p^2 S^-1 (f - p_h),      P_p' = sigma_p^2 I - sigma_p^4 S^-1,

velocities unchanged. The set's diffuse component (probability ``lost``, mean ``m_d``, covariance
``P_d``; :class:`gcs.road_search.RoadHypotheses`) is one more Gaussian term, updated the same way
with its own ``S_d = P_d,pp + C``; its weight becomes ``lost N(f; m_d,p, S_d)`` against
``(1 - lost) sum_h w_h N(f; p_h, S)``. The posterior is moment-matched into one Gaussian of
[pn, pe, vn, ve]: the hypotheses' velocities along their streets seed the EKF's velocity, and the
diffuse term keeps that velocity from being trusted beyond what the set deserves. If no
hypothesis is within the ``gate_d2`` chi-square gate the set had lost the target: there is no
posterior, and the caller restarts the filter from the fix alone.

Units: metres, m/s. Pure functions.
"""

from __future__ import annotations

import numpy as np

REDETECTION_GATE_D2 = 18.42
"""Chi-square 2-dof gate (99.99 %) on d_h^2: beyond it no hypothesis explains the detection."""


def detection_posterior(
    points_ne_m: np.ndarray,
    velocities_ne_mps: np.ndarray,
    weights: np.ndarray,
    fix_ne_m: np.ndarray,
    fix_cov_m2: np.ndarray,
    sigma_position_m: float,
    sigma_velocity_mps: float,
    gate_d2: float = REDETECTION_GATE_D2,
    diffuse: tuple[float, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Posterior (mean (4,), cov (4, 4)) of [pn, pe, vn, ve] given the fix (module docstring).

    ``points_ne_m`` and ``velocities_ne_mps`` (M, 2) and ``weights`` (M,) are the hypotheses at
    the detection's time; ``fix_ne_m`` (2,) and ``fix_cov_m2`` (2, 2) the fix; ``diffuse`` the
    set's diffuse component (lost probability, mean (4,), cov (4, 4)). None when no hypothesis
    lies within the gate (or there are none).
    """
    p = np.asarray(points_ne_m, float).reshape(-1, 2)
    v = np.asarray(velocities_ne_mps, float).reshape(-1, 2)
    w = np.asarray(weights, float).reshape(-1)
    if p.shape[0] == 0 or w.sum() <= 0.0:
        return None
    var_p = sigma_position_m**2
    S = var_p * np.eye(2) + np.asarray(fix_cov_m2, float)
    S_inv = np.linalg.inv(S)
    innovation = np.asarray(fix_ne_m, float) - p  # (M, 2)
    d2 = np.einsum("mi,ij,mj->m", innovation, S_inv, innovation)
    if d2.min() > gate_d2:
        return None
    fix = np.asarray(fix_ne_m, float)
    C = np.asarray(fix_cov_m2, float)
    # log of each term's weight: log w_h - d_h^2 / 2 - log det(2 pi S) / 2
    log_w = np.log(np.maximum(w / w.sum(), 1e-300)) - 0.5 * d2 - 0.5 * np.log(np.linalg.det(2 * np.pi * S))
    gain = var_p * S_inv  # sigma_p^2 S^-1
    means = [np.column_stack([p + innovation @ gain.T, v])]  # (M, 4) component posterior means
    hyp_cov = np.zeros((4, 4))
    hyp_cov[:2, :2] = var_p * np.eye(2) - var_p * gain  # P_p' = sigma_p^2 I - sigma_p^4 S^-1
    hyp_cov[2:, 2:] = sigma_velocity_mps**2 * np.eye(2)
    covs = [np.broadcast_to(hyp_cov, (p.shape[0], 4, 4))]
    if diffuse is not None and diffuse[0] > 0.0:
        lost, d_mean, d_cov = diffuse[0], np.asarray(diffuse[1], float), np.asarray(diffuse[2], float)
        log_w = log_w + np.log1p(-lost)
        d_mean_post, d_cov_post, d_log_like = _gaussian_position_update(d_mean, d_cov, fix, C)
        log_w = np.append(log_w, np.log(lost) + d_log_like)
        means.append(d_mean_post[None, :])
        covs.append(d_cov_post[None, :, :])
    x, P = np.concatenate(means), np.concatenate(covs)
    w_post = np.exp(log_w - log_w.max())
    w_post /= w_post.sum()
    mean = w_post @ x
    centred = x - mean
    cov = np.einsum("m,mij->ij", w_post, P) + (w_post[:, None] * centred).T @ centred
    return mean, 0.5 * (cov + cov.T)


def _gaussian_position_update(
    mean4: np.ndarray, cov4: np.ndarray, fix: np.ndarray, C: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Kalman update of N(mean4, cov4) by a position fix N(fix, C): (mean, cov, log likelihood)."""
    S = cov4[:2, :2] + C
    S_inv = np.linalg.inv(S)
    y = fix - mean4[:2]
    K = cov4[:, :2] @ S_inv  # (4, 2)
    mean = mean4 + K @ y
    cov = cov4 - K @ cov4[:2, :]
    log_like = -0.5 * float(y @ S_inv @ y) - 0.5 * float(np.log(np.linalg.det(2 * np.pi * S)))
    return mean, 0.5 * (cov + cov.T), log_like
