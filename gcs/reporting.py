"""Which tracks count as reported (the ones the metrics score): those whose report lowers the
expected GOSPA, decided from each track's own covariance, never the truth.

GOSPA (c, p = 1, alpha = 2; :mod:`tools.gospa`) charges a reported track its distance to the
target it is assigned, at most c (a pair at or beyond c costs c / 2 false plus c / 2 missed), and
an unreported target c / 2 missed. Under the track's own Gaussian of covariance Sigma, reporting
it costs E[min(|e|, c)], not reporting it c / 2: the track is reported when

    E[min(|e|, c)] < c / 2,

the optimal GOSPA estimate (the one minimising the expected GOSPA under the posterior; Garcia-
Fernandez and Svensson, "Spooky effect in optimal OSPA estimation and how GOSPA solves it", Proc.
FUSION 2019) for one target of certain existence, the other targets' share of the assignment
neglected. For a round Gaussian the break-even 1-sigma is 40.4 m at c = 100 m.

With e = V diag(s1, s2) z, z standard normal in polar form z = rho (cos phi, sin phi) (rho
Rayleigh of scale 1, phi uniform), |e| = rho s(phi) with s(phi)^2 = s1^2 cos^2 phi + s2^2 sin^2 phi,
and a Rayleigh variable of scale s has E[min(R, c)] = s sqrt(pi / 2) erf(c / (s sqrt 2)), so

    E[min(|e|, c)] = (1 / pi) int_0^pi s(phi) sqrt(pi / 2) erf(c / (s(phi) sqrt 2)) dphi,

here by the midpoint rule over 64 angles: the integrand is smooth however elongated the
Gaussian (s(phi) stays between s2 and s1).

The rule is the evaluators' convention (``tools.lockstep``, ``tools.live_monitor``): the tracker
tracks, shares and plans for every track, and its ground station gets every one with its
covariance (docs/architecture.md#metrics).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import erf

REPORT_CUTOFF_M = 100.0
"""GOSPA's cut-off c (m): the distance beyond which a position is of no use (the metrics' c)."""
_PHI = np.linspace(0.0, math.pi, 64, endpoint=False) + math.pi / 128.0  # midpoints of a half turn


def expected_cut_error_m(cov_ne_m2: np.ndarray, c: float = REPORT_CUTOFF_M) -> np.ndarray:
    """E[min(|e|, c)] (m) of a zero-mean 2-D Gaussian error of each covariance of
    ``cov_ne_m2`` ((2, 2) or (N, 2, 2); module docstring). Returns a float or (N,)."""
    variances = np.maximum(np.linalg.eigvalsh(np.asarray(cov_ne_m2, float)), 0.0)  # (..., 2)
    s = np.sqrt(variances[..., :1] * np.cos(_PHI) ** 2 + variances[..., 1:] * np.sin(_PHI) ** 2)  # (..., 64)
    s = np.maximum(s, 1e-12)
    return (s * math.sqrt(math.pi / 2.0) * erf(c / (s * math.sqrt(2.0)))).mean(axis=-1)


def reported(cov_ne_m2: np.ndarray, c: float = REPORT_CUTOFF_M) -> np.ndarray:
    """Whether each track of position covariance ``cov_ne_m2`` ((N, 2, 2)) is reported: its
    report lowers the expected GOSPA (module docstring). Returns (N,) bool."""
    cov = np.asarray(cov_ne_m2, float).reshape(-1, 2, 2)
    if not cov.shape[0]:
        return np.zeros(0, bool)
    return expected_cut_error_m(cov, c) < c / 2.0
