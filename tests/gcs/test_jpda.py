"""JPDA's association probabilities (gcs.jpda) by hand and against Stone Soup's JPDA."""

import datetime

import numpy as np
import pytest

from gcs.association import gate_distance, gnn_assign, mahalanobis
from gcs.jpda import JpdaConfig, clusters, jpda

CONFIG = JpdaConfig(detection_probability=0.9, gate_probability=0.99, clutter_density_per_m2=1e-3)


def _gauss(d2, s_det):
    return np.exp(-0.5 * d2) / (2.0 * np.pi * np.sqrt(s_det))


def test_one_track_two_detections_by_hand():
    """PDA of one track: beta_j = L_j / (1 - P_D P_G + L_1 + L_2), L_j = P_D N_j / lambda."""
    track_p, track_cov = np.array([[0.0, 0.0]]), np.array([np.eye(2) * 3.0])
    fix_p, fix_cov = np.array([[2.0, 0.0], [0.0, -4.0]]), np.array([np.eye(2)] * 2)
    result = jpda(track_p, track_cov, fix_p, fix_cov, CONFIG)
    # S = 4 I: squared distances 1 and 4, det S = 16
    l1, l2 = (0.9 * _gauss(d2, 16.0) / 1e-3 for d2 in (1.0, 4.0))
    miss = 1.0 - 0.9 * 0.99
    total = miss + l1 + l2
    np.testing.assert_allclose(result.beta, [[l1 / total, l2 / total]], rtol=1e-12)
    np.testing.assert_allclose(result.beta_miss, [miss / total], rtol=1e-12)
    assert result.fallbacks == 0 and 0.8 < result.beta[0, 0] < 0.82  # e^1.5 times detection 1's: not a hard decision


def test_two_tracks_share_a_detection_by_hand():
    """Tracks 0 and 1 both gate detection 0, only track 1 detection 1: three feasible events
    besides those with misses; each track's row sums to 1 and detection 0's column to at most 1."""
    track_p, track_cov = np.array([[0.0, 0.0], [4.0, 0.0]]), np.array([np.eye(2)] * 2)
    fix_p, fix_cov = np.array([[2.0, 0.0], [5.0, 0.0]]), np.array([np.eye(2)] * 2)
    result = jpda(track_p, track_cov, fix_p, fix_cov, CONFIG)
    r = np.array([[0.9 * _gauss(2.0**2 / 2, 4.0) / 1e-3, 0.0],  # detection 1 is 5/sqrt(2) off track 0
                  [0.9 * _gauss(2.0**2 / 2, 4.0) / 1e-3, 0.9 * _gauss(1.0 / 2, 4.0) / 1e-3]])
    assert mahalanobis(track_p, track_cov, fix_p, fix_cov)[0, 1] > CONFIG.gate  # outside track 0's gate
    m = 1.0 - 0.9 * 0.99
    events = {(-1, -1): m * m, (0, -1): r[0, 0] * m, (-1, 0): m * r[1, 0], (-1, 1): m * r[1, 1],
              (0, 1): r[0, 0] * r[1, 1]}
    total = sum(events.values())
    assert result.beta[0, 0] == pytest.approx((events[(0, -1)] + events[(0, 1)]) / total, rel=1e-12)
    assert result.beta[1, 0] == pytest.approx(events[(-1, 0)] / total, rel=1e-12)
    assert result.beta[1, 1] == pytest.approx((events[(-1, 1)] + events[(0, 1)]) / total, rel=1e-12)
    np.testing.assert_allclose(result.beta.sum(axis=1) + result.beta_miss, 1.0, rtol=1e-12)


def test_clusters_and_the_fallback_to_gnn():
    gated = np.array([[1, 0, 0], [1, 1, 0], [0, 0, 0], [0, 0, 1]], bool)
    assert clusters(gated) == [([0, 1], [0, 1]), ([3], [2])]
    # three tracks on three detections at one place: 4^3 = 64 events bound, over a cap of 10
    track_p = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    fix_p = track_p + 0.1
    covs = np.array([np.eye(2)] * 3)
    capped = jpda(track_p, covs, fix_p, covs, JpdaConfig(0.9, 0.99, 1e-3, max_events=10))
    assert capped.fallbacks == 1
    pairs = gnn_assign(mahalanobis(track_p, covs, fix_p, covs), capped_gate := gate_distance(0.99))
    assert capped_gate == pytest.approx(CONFIG.gate)
    expected = np.zeros((3, 3))
    for i, j in pairs:
        expected[i, j] = 1.0
    np.testing.assert_array_equal(capped.beta, expected)
    assert jpda(track_p, covs, fix_p, covs, CONFIG).fallbacks == 0  # 64 events: enumerated


def _stone_soup_jpda(track_p, track_cov, fix_p, fix_cov, config):
    """Stone Soup's JPDA marginals (beta (T, D), beta_miss (T,)) on the same positions: a
    still 2-D state, a linear Gaussian position measurement per detection with the fix's
    covariance, so its S_ij = P_i + R_j is ours."""
    from stonesoup.dataassociator.probability import JPDA
    from stonesoup.hypothesiser.probability import PDAHypothesiser
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, RandomWalk
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.types.detection import Detection
    from stonesoup.types.state import GaussianState
    from stonesoup.types.track import Track
    from stonesoup.updater.kalman import KalmanUpdater

    now = datetime.datetime(2026, 1, 1)
    still = CombinedLinearGaussianTransitionModel([RandomWalk(0.0), RandomWalk(0.0)])
    model = LinearGaussian(ndim_state=2, mapping=(0, 1), noise_covar=np.eye(2))
    hypothesiser = PDAHypothesiser(KalmanPredictor(still), KalmanUpdater(model),
                                   clutter_spatial_density=config.clutter_density_per_m2,
                                   prob_detect=config.detection_probability, prob_gate=config.gate_probability)
    tracks = [Track([GaussianState(p.reshape(2, 1), c, timestamp=now)]) for p, c in zip(track_p, track_cov)]
    detections = [Detection(p.reshape(2, 1), timestamp=now,
                            measurement_model=LinearGaussian(ndim_state=2, mapping=(0, 1), noise_covar=c))
                  for p, c in zip(fix_p, fix_cov)]
    hypotheses = JPDA(hypothesiser).associate(set(tracks), set(detections), now)
    beta, beta_miss = np.zeros((len(tracks), len(detections))), np.zeros(len(tracks))
    for i, track in enumerate(tracks):
        for h in hypotheses[track]:
            if h:
                beta[i, detections.index(h.measurement)] = float(h.probability)
            else:
                beta_miss[i] = float(h.probability)
    return beta, beta_miss


def _covariances(rng, n, scale):
    a = rng.normal(size=(n, 2, 2)) * scale
    return a @ a.transpose(0, 2, 1) + np.eye(2) * scale**2 * 0.1


def test_the_probabilities_are_stone_soup_s():
    """300 crowded frames (1-4 tracks, 1-5 detections in the same 60 m): the marginals agree
    with Stone Soup's JPDA to 1e-9. Stone Soup enumerates every track's hypotheses jointly (no
    clusters): that the two agree also checks that events factor over our clusters."""
    pytest.importorskip("stonesoup")
    rng = np.random.default_rng(12)
    config = JpdaConfig(detection_probability=0.85, gate_probability=0.99, clutter_density_per_m2=2e-4)
    shared, split = 0, 0
    for _ in range(300):
        n_tracks, n_dets = rng.integers(1, 5), rng.integers(1, 6)
        track_p, fix_p = rng.uniform(0, 60, (n_tracks, 2)), rng.uniform(0, 60, (n_dets, 2))
        track_cov, fix_cov = _covariances(rng, n_tracks, 10.0), _covariances(rng, n_dets, 3.0)
        ours = jpda(track_p, track_cov, fix_p, fix_cov, config)
        beta, beta_miss = _stone_soup_jpda(track_p, track_cov, fix_p, fix_cov, config)
        np.testing.assert_allclose(ours.beta, beta, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(ours.beta_miss, beta_miss, rtol=1e-9, atol=1e-12)
        assert ours.fallbacks == 0
        gated = ours.beta > 0.0
        shared += int((gated.sum(axis=0) > 1).any())  # a detection two tracks contend for
        split += int(len(clusters(gated)) > 1)
    assert shared > 100 and split > 20  # contested frames, and frames of several clusters
