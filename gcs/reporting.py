"""Which of its tracks a tracker reports as located: those whose report lowers the expected GOSPA.

GOSPA (c, p = 1, alpha = 2; :mod:`tools.gospa`) charges a reported track its distance to the
target it is assigned, at most c (a pair at or beyond c costs c / 2 false plus c / 2 missed), and
an unreported target c / 2 missed. Under the track's own Gaussian of covariance Sigma, reporting
it costs E[min(|e|, c)], not reporting it c / 2: the track is reported when

    E[min(|e|, c)] < c / 2,

the optimal GOSPA estimate (the one minimising the expected GOSPA under the posterior; Garcia-
Fernandez and Svensson, "Spooky effect in optimal OSPA estimation and how GOSPA solves it", Proc.
FUSION 2019) for one target of certain existence, the other targets' share of the assignment
neglected. For a round Gaussian the break-even 1-sigma is 40.4 m at c = 100 m. In polar form,
with g(theta) = u^T Sigma^-1 u along the direction u,

    E[min(|e|, c)] = (1 / (2 pi sqrt|Sigma|)) int_0^2pi sqrt(pi / (2 g)) erf(c sqrt(g / 2)) / g dtheta,

here by the midpoint rule over 64 directions of a half turn (the error is symmetric).

A track not reported is still tracked, shared and planned for; the ground station gets every track
with its covariance. The metrics score the reported ones (docs/architecture.md#metrics).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import erf

REPORT_CUTOFF_M = 100.0
"""GOSPA's cut-off c (m): the distance beyond which a position is of no use (the metrics' c)."""
_ANGLES = np.linspace(0.0, math.pi, 64, endpoint=False) + math.pi / 128.0
_DIRECTIONS = np.stack([np.cos(_ANGLES), np.sin(_ANGLES)], axis=1)  # (64, 2)


def expected_cut_error_m(cov_ne_m2: np.ndarray, c: float = REPORT_CUTOFF_M) -> np.ndarray:
    """E[min(|e|, c)] (m) of a zero-mean 2-D Gaussian error of each covariance of
    ``cov_ne_m2`` ((2, 2) or (N, 2, 2); module docstring). Returns a float or (N,)."""
    cov = np.asarray(cov_ne_m2, float)
    info = np.linalg.inv(cov)
    g = np.einsum("ai,...ij,aj->...a", _DIRECTIONS, info, _DIRECTIONS)  # (..., 64)
    inner = np.sqrt(math.pi / (2.0 * g)) * erf(c * np.sqrt(g / 2.0)) / g
    return inner.mean(axis=-1) / np.sqrt(np.linalg.det(cov))


def reported(cov_ne_m2: np.ndarray, c: float = REPORT_CUTOFF_M) -> np.ndarray:
    """Whether each track of position covariance ``cov_ne_m2`` ((N, 2, 2)) is reported: its
    report lowers the expected GOSPA (module docstring). Returns (N,) bool."""
    cov = np.asarray(cov_ne_m2, float).reshape(-1, 2, 2)
    if not cov.shape[0]:
        return np.zeros(0, bool)
    return expected_cut_error_m(cov, c) < c / 2.0
