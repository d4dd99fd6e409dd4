"""JPDA's association probabilities (gcs.jpda) and the PDA filter update
(gcs.estimation.TargetFilter.update_pda), by hand and against Stone Soup's JPDA and PDAUpdater."""

import datetime

import numpy as np
import pytest

from gcs.association import gate_distance, gnn_assign, mahalanobis
from gcs.estimation import TargetFilter, UpdateOutcome, pda_mixture
from gcs.jpda import JpdaConfig, clusters, jpda
from gcs.measurement import LosMeasurement
from gcs.target_model import measurement_function, measurement_jacobian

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


# --------------------------------------------------------------------------- the PDA update


def _two_filters():
    from tests.gcs.test_estimation import _exact_measurement, _tracking_filter

    f, p_uav = _tracking_filter()
    p_target = np.array([100.0, 50.0, 0.0])
    for k in range(1, 20):
        f.update(_exact_measurement(0.2 * k, p_target, p_uav, v_uav=(0, 0, 0)))
    twin = TargetFilter(f.target_id, f.x, f.P, f.t_s, p_uav, np.zeros(3), f.config)
    return f, twin, p_uav, p_target


def test_with_one_detection_of_beta_one_the_pda_update_is_the_ekf_update():
    from tests.gcs.test_estimation import _exact_measurement

    f, twin, p_uav, p_target = _two_filters()
    for t_s in (4.0, 3.9):  # the second out of sequence (0.1 s behind the filter)
        m = _exact_measurement(t_s, p_target + np.array([1.5, -1.0, 0.0]), p_uav, v_uav=(0, 0, 0))
        assert f.update(m) is UpdateOutcome.ACCEPTED
        assert twin.update_pda([m], [1.0]) is UpdateOutcome.ACCEPTED
        np.testing.assert_allclose(twin.x, f.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(twin.P, f.P, rtol=0, atol=1e-12)
        assert twin.last_nis == pytest.approx(f.last_nis) and twin.last_observed_s == f.last_observed_s


def test_two_detections_give_the_weighted_mean_and_the_spread_of_innovations():
    """One line of sight and one R, two measured positions z_1, z_2 (so one H and one gain K):
    x+ = x + K nu, nu = sum_j beta_j nu_j, and P+ = beta_0 P + (1 - beta_0) P_c + P~ with
    P~ = K (sum_j beta_j nu_j nu_j' - nu nu') K' (Bar-Shalom, Daum and Huang 2009)."""
    from tests.gcs.test_estimation import _exact_measurement

    f, _, p_uav, p_target = _two_filters()
    m = _exact_measurement(4.0, p_target, p_uav, v_uav=(0, 0, 0))
    ms = [LosMeasurement(4.0, m.los_ned, m.p_uav_ned_m + dz, m.v_uav_ned_mps, m.R)
          for dz in (np.array([1.0, -0.5, 0.0]), np.array([-2.0, 1.5, 0.5]))]
    betas = [0.6, 0.3]
    f.predict(4.0, p_uav, np.zeros(3))
    x, P = f.x, f.P
    H = measurement_jacobian(x, m.los_ned)
    S = H @ P @ H.T + m.R
    K = P @ H.T @ np.linalg.inv(S)
    nus = [mj.p_uav_ned_m - measurement_function(x, m.los_ned) for mj in ms]
    nu = sum(b * n for b, n in zip(betas, nus))
    I_KH = np.eye(5) - K @ H
    P_c = I_KH @ P @ I_KH.T + K @ m.R @ K.T  # eq. (10), Joseph form
    spread = K @ (sum(b * np.outer(n, n) for b, n in zip(betas, nus)) - np.outer(nu, nu)) @ K.T
    assert f.update_pda(ms, betas) is UpdateOutcome.ACCEPTED
    np.testing.assert_allclose(f.x, x + K @ nu, rtol=0, atol=1e-9)
    np.testing.assert_allclose(f.P, 0.1 * P + 0.9 * P_c + spread, rtol=1e-9, atol=1e-9)
    # the spread grew the position covariance (along the innovations' difference: about rank 1)
    assert np.trace(spread[:2, :2]) > 0.1 and np.linalg.eigvalsh(spread).min() > -1e-12


def test_a_detection_beyond_the_gate_counts_as_none():
    from tests.gcs.test_estimation import _exact_measurement

    f, twin, p_uav, p_target = _two_filters()
    near = _exact_measurement(4.0, p_target + np.array([1.0, 0.0, 0.0]), p_uav, v_uav=(0, 0, 0))
    far = _exact_measurement(4.0, p_target + np.array([60.0, -40.0, 0.0]), p_uav, v_uav=(0, 0, 0))
    assert f.update_pda([near, far], [0.5, 0.3]) is UpdateOutcome.ACCEPTED
    assert twin.update_pda([near], [0.5]) is UpdateOutcome.ACCEPTED  # the same: beta_0 = 0.5
    np.testing.assert_allclose(f.x, twin.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(f.P, twin.P, rtol=0, atol=1e-12)
    x = f.x
    assert f.update_pda([far], [0.9]) is UpdateOutcome.REJECTED_GATE and f.n_rejected == 1
    np.testing.assert_array_equal(f.x, x)
    with pytest.raises(ValueError):
        f.update_pda([near, far], [0.7, 0.7])


def test_the_mixture_is_stone_soup_s_pda_update():
    """pda_mixture of the per-hypothesis Kalman posteriors against Stone Soup's PDAUpdater in
    its innovation form (gm_method False), linear 2-D position measurements of a still 4-D
    state: 50 random frames."""
    pytest.importorskip("stonesoup")
    from stonesoup.hypothesiser.probability import PDAHypothesiser
    from stonesoup.models.measurement.linear import LinearGaussian
    from stonesoup.models.transition.linear import CombinedLinearGaussianTransitionModel, ConstantVelocity
    from stonesoup.predictor.kalman import KalmanPredictor
    from stonesoup.types.detection import Detection
    from stonesoup.types.state import GaussianState
    from stonesoup.types.track import Track
    from stonesoup.updater.kalman import KalmanUpdater
    from stonesoup.updater.probability import PDAUpdater

    now = datetime.datetime(2026, 1, 1)
    still = CombinedLinearGaussianTransitionModel([ConstantVelocity(0.0), ConstantVelocity(0.0)])
    H = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])  # Stone Soup's order: (n, vn, e, ve)
    R = np.diag([4.0, 9.0])
    model = LinearGaussian(ndim_state=4, mapping=(0, 2), noise_covar=R)
    hypothesiser = PDAHypothesiser(KalmanPredictor(still), KalmanUpdater(model), clutter_spatial_density=1e-3,
                                   prob_detect=0.9, prob_gate=0.99)
    rng = np.random.default_rng(13)
    for _ in range(50):
        x0 = rng.normal(0.0, 10.0, 4)
        P0 = _covariances(rng, 1, 1.0)[0]
        P0 = np.kron(np.eye(2), P0) + np.eye(4) * 5.0
        track = Track([GaussianState(x0.reshape(4, 1), P0, timestamp=now)])
        detections = {Detection((H @ x0 + rng.normal(0.0, 4.0, 2)).reshape(2, 1), timestamp=now,
                                measurement_model=model) for _ in range(rng.integers(1, 4))}
        hypotheses = hypothesiser.hypothesise(track, detections, now)
        theirs = PDAUpdater(model).update(hypotheses)
        S = H @ P0 @ H.T + R
        K = P0 @ H.T @ np.linalg.inv(S)
        states, weights = [], []
        for h in hypotheses:
            weights.append(float(h.probability))
            if h:
                z = np.asarray(h.measurement.state_vector, float).ravel()
                states.append((x0 + K @ (z - H @ x0), (np.eye(4) - K @ H) @ P0))
            else:
                states.append((x0, P0))
        x, P = pda_mixture(states, weights)
        np.testing.assert_allclose(x, np.asarray(theirs.state_vector, float).ravel(), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(P, np.asarray(theirs.covar, float), rtol=1e-9, atol=1e-9)
