"""Global nearest-neighbour association (gcs.association) against Stone Soup's, and by hand."""

import datetime

import numpy as np
import pytest

from gcs.association import TentativeTracks, gate_distance, gnn_assign, mahalanobis


def test_by_hand():
    # track 0 is nearest detection 0, but detection 0 is track 1's only one within the gate
    distance = np.array([[1.0, 2.0], [1.5, 9.0]])
    assert gnn_assign(distance, 4.0) == [(0, 1), (1, 0)]
    assert gnn_assign(distance, 1.2) == [(0, 0)]  # only one pair is within this gate
    assert gnn_assign(np.zeros((0, 3)), 4.0) == [] and gnn_assign(np.zeros((2, 0)), 4.0) == []
    p = np.array([[0.0, 0.0]])
    d = mahalanobis(p, np.array([np.eye(2) * 3.0]), np.array([[2.0, 0.0]]), np.array([np.eye(2)]))
    assert d[0, 0] == pytest.approx(1.0)  # 2 m over sqrt(3 + 1) m
    assert gate_distance(0.9999) == pytest.approx(np.sqrt(-2.0 * np.log(1e-4)))  # chi2(2)'s quantile


def _stone_soup_assignment(track_p, track_cov, fix_p, fix_cov, gate):
    from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
    from stonesoup.hypothesiser.distance import DistanceHypothesiser
    from stonesoup.measures import Mahalanobis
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
    hypothesiser = DistanceHypothesiser(KalmanPredictor(still), KalmanUpdater(model), Mahalanobis(),
                                        missed_distance=gate)
    tracks = [Track([GaussianState(p.reshape(2, 1), c, timestamp=now)]) for p, c in zip(track_p, track_cov)]
    detections = [Detection(p.reshape(2, 1), timestamp=now,
                            measurement_model=LinearGaussian(ndim_state=2, mapping=(0, 1), noise_covar=c))
                  for p, c in zip(fix_p, fix_cov)]
    hypotheses = GNNWith2DAssignment(hypothesiser).associate(set(tracks), set(detections), now)
    return sorted((tracks.index(t), detections.index(h.measurement)) for t, h in hypotheses.items() if h)


def _covariances(rng, n, scale):
    a = rng.normal(size=(n, 2, 2)) * scale
    return a @ a.transpose(0, 2, 1) + np.eye(2) * scale**2 * 0.1


def test_the_assignments_are_stone_soup_s():
    """Crowded frames (tracks and detections in the same 100 m), 200 of them."""
    pytest.importorskip("stonesoup")
    rng = np.random.default_rng(11)
    gate = gate_distance()
    contested = 0
    for _ in range(200):
        n_tracks, n_dets = rng.integers(1, 6), rng.integers(1, 7)
        track_p, fix_p = rng.uniform(0, 100, (n_tracks, 2)), rng.uniform(0, 100, (n_dets, 2))
        track_cov, fix_cov = _covariances(rng, n_tracks, 15.0), _covariances(rng, n_dets, 5.0)
        distance = mahalanobis(track_p, track_cov, fix_p, fix_cov)
        ours = gnn_assign(distance, gate)
        assert ours == _stone_soup_assignment(track_p, track_cov, fix_p, fix_cov, gate)
        contested += int((distance <= gate).sum() > len(ours))
    assert contested > 50  # most frames offered a choice


def test_a_candidate_is_confirmed_two_frames_of_three_and_a_false_alarm_dropped():
    tentative = TentativeTracks()
    cov = np.eye(2) * 4.0
    here, elsewhere = np.array([10.0, 10.0]), np.array([300.0, -50.0])
    assert tentative.offer([(here, cov), (elsewhere, cov)]) == []  # two candidates
    assert tentative.offer([]) == []                                # both miss a frame
    assert tentative.offer([(elsewhere + 900.0, cov), (here + 1.0, cov)]) == [1]  # the first is back
    assert tentative.dropped == 1  # the false alarm is gone; the new one far off is a candidate
    assert len(tentative.candidates) == 1 and np.allclose(tentative.candidates[0].p_ne, elsewhere + 900.0)
