"""Which tracks a tracker reports (gcs.reporting): the expected cut error of a Gaussian against
its closed form and a sampled one, and the report rule's break-even."""

import math

import numpy as np
import pytest

from gcs.reporting import expected_cut_error_m, reported


@pytest.mark.parametrize("sigma_m", [5.0, 40.0, 120.0])
def test_the_expected_cut_error_of_a_round_gaussian_is_the_rayleigh_closed_form(sigma_m):
    """|e| is Rayleigh: E[min(|e|, c)] = sigma sqrt(pi / 2) erf(c / (sigma sqrt 2))."""
    exact = sigma_m * math.sqrt(math.pi / 2.0) * math.erf(100.0 / (sigma_m * math.sqrt(2.0)))
    assert expected_cut_error_m(np.eye(2) * sigma_m**2) == pytest.approx(exact, rel=1e-9)


def test_the_expected_cut_error_of_an_elongated_gaussian_matches_samples():
    cov = np.array([[900.0, 400.0], [400.0, 2500.0]])
    e = np.random.default_rng(1).multivariate_normal([0.0, 0.0], cov, 200_000)
    sampled = np.minimum(np.hypot(*e.T), 100.0)
    assert expected_cut_error_m(cov) == pytest.approx(sampled.mean(), abs=4.0 * sampled.std() / math.sqrt(e.shape[0]))


def test_a_track_is_reported_below_about_40_m_of_round_sigma():
    """Reported, a track costs E[min(|e|, 100)]; unreported, its target costs 50 m: the break-even
    round sigma is between 40 and 41 m (49.5 and 50.6 m expected). One covariance or many."""
    covs = np.array([np.eye(2) * 40.0**2, np.eye(2) * 41.0**2, np.diag([10.0**2, 200.0**2])])
    assert reported(covs).tolist() == [True, False, False]  # the last: long along one axis
    assert expected_cut_error_m(covs).shape == (3,)
    assert reported(np.zeros((0, 2, 2))).shape == (0,)
