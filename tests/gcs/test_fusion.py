"""Algorithm 1 (min-det) and covariance intersection behind the same Fuser interface."""

import math
import sys

import numpy as np
import pytest

from gcs.fusion import (
    CovarianceIntersectionFuser,
    FusedEstimate,
    Fuser,
    MinDetFuser,
    TrackEstimate,
    ci_pair,
    det_2x2,
    log_abs_det,
    predict_cv,
)

FUSERS = [
    MinDetFuser(),
    CovarianceIntersectionFuser(),
    CovarianceIntersectionFuser(criterion="trace"),
]


def _random_spd(rng, scale=10.0):
    a = rng.normal(size=(4, 4))
    return scale * (a @ a.T) / 4 + 0.1 * np.eye(4)


def _estimate(rng, sysid, t=5.0, cov=None):
    return TrackEstimate(7, rng.normal(0, 10, 2), rng.normal(0, 2, 2),
                         _random_spd(rng) if cov is None else cov, t, sysid)


def test_min_det_picks_the_smallest_determinant():
    rng = np.random.default_rng(1)
    base = _random_spd(rng)
    ests = [_estimate(rng, 1, cov=base * 3.0), _estimate(rng, 2, cov=base * 0.5),
            _estimate(rng, 3, cov=base)]
    fused = MinDetFuser().fuse(ests)
    assert fused.sources == (2,) and fused.weights == (1.0,)
    np.testing.assert_allclose(fused.p_ne, ests[1].p_ne)
    np.testing.assert_allclose(fused.cov4, ests[1].cov4)


def test_min_det_position_block_option():
    # a fresh fix: small position, unknown velocity; an old track: larger position, good velocity
    fresh = TrackEstimate(1, [0, 0], [0, 0], np.diag([4.0, 4.0, 100.0, 100.0]), 1.0, 1)
    track = TrackEstimate(1, [1, 1], [1, 0], np.diag([9.0, 9.0, 0.25, 0.25]), 1.0, 2)
    assert MinDetFuser().fuse([fresh, track]).sources == (2,)
    assert MinDetFuser(block="pos").fuse([fresh, track]).sources == (1,)


@pytest.mark.parametrize("seed", range(25))
def test_ci_never_worse_than_min_det(seed):
    rng = np.random.default_rng(100 + seed)
    ests = [_estimate(rng, j, t=5.0 - 0.1 * j) for j in range(int(rng.integers(2, 5)))]
    md = MinDetFuser().fuse(ests)
    ci = CovarianceIntersectionFuser().fuse(ests)
    assert np.linalg.det(ci.cov4) <= np.linalg.det(md.cov4) * (1 + 1e-9)
    assert ci.t_s == md.t_s == 5.0
    assert sum(ci.weights) == pytest.approx(1.0)
    assert np.all(np.linalg.eigvalsh(ci.cov4) > 0)


def test_ci_of_identical_inputs_is_that_input():
    rng = np.random.default_rng(3)
    e = _estimate(rng, 1)
    twin = TrackEstimate(e.target_id, e.p_ne, e.v_ne, e.cov4, e.t_s, 2)
    fused = CovarianceIntersectionFuser().fuse([e, twin])
    np.testing.assert_allclose(fused.p_ne, e.p_ne, atol=1e-9)
    np.testing.assert_allclose(fused.v_ne, e.v_ne, atol=1e-9)
    np.testing.assert_allclose(fused.cov4, e.cov4, rtol=1e-9)


def test_ci_pair_matches_the_formula():
    rng = np.random.default_rng(4)
    Pa, Pb = _random_spd(rng), _random_spd(rng)
    sa, sb = rng.normal(size=4), rng.normal(size=4)
    s, P = ci_pair(sa, Pa, sb, Pb, 0.3)
    info = 0.3 * np.linalg.inv(Pa) + 0.7 * np.linalg.inv(Pb)
    np.testing.assert_allclose(P, np.linalg.inv(info))
    np.testing.assert_allclose(s, np.linalg.solve(info, 0.3 * np.linalg.solve(Pa, sa)
                                                  + 0.7 * np.linalg.solve(Pb, sb)))


def test_two_complementary_estimates_ci_is_strictly_better():
    a = TrackEstimate(1, [0, 0], [0, 0], np.diag([1.0, 100.0, 1.0, 1.0]), 2.0, 1)
    b = TrackEstimate(1, [0, 0], [0, 0], np.diag([100.0, 1.0, 1.0, 1.0]), 2.0, 2)
    ci = CovarianceIntersectionFuser().fuse([a, b])
    assert np.linalg.det(ci.cov4) < 0.5 * np.linalg.det(a.cov4)
    assert set(ci.sources) == {1, 2}


def test_estimates_are_predicted_to_a_common_time():
    old = TrackEstimate(1, [0.0, 0.0], [5.0, 0.0], np.eye(4), 1.0, 1)
    s, P = predict_cv(old, 3.0, 0.5)
    np.testing.assert_allclose(s, [10.0, 0.0, 5.0, 0.0])
    assert P[0, 0] == pytest.approx(1 + 4 * 1 + 0.25 * 8 / 3)
    new = TrackEstimate(1, [10.0, 0.0], [5.0, 0.0], 0.5 * np.eye(4), 3.0, 2)
    fused = MinDetFuser().fuse([old, new])
    assert fused.t_s == 3.0 and fused.sources == (2,)
    # at an explicit later time both are predicted
    assert MinDetFuser().fuse([old, new], t_s=4.0).p_ne[0] == pytest.approx(15.0)


def _reference_predict_cv(p, v, cov, dt, sigma_a):
    """The numpy prediction the compiled kernel replaced."""
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    a, q = abs(dt), sigma_a**2
    Q = np.zeros((4, 4))
    for i in range(2):
        Q[i, i] = q * a**3 / 3.0
        Q[i, i + 2] = Q[i + 2, i] = q * dt * a / 2.0
        Q[i + 2, i + 2] = q * a
    return F @ np.concatenate([p, v]), F @ cov @ F.T + Q


@pytest.mark.parametrize("seed", range(20))
def test_prediction_matches_the_numpy_reference(seed):
    rng = np.random.default_rng(300 + seed)
    est = _estimate(rng, 1, t=5.0, cov=_random_spd(rng, scale=10.0 ** rng.uniform(-3, 4)))
    t = 5.0 + [0.0, 0.1, -0.4, 12.0, 300.0][seed % 5]  # no time, forwards, backwards, long
    s, P = predict_cv(est, t, 0.5)
    s_ref, P_ref = _reference_predict_cv(est.p_ne, est.v_ne, est.cov4, t - 5.0, 0.5)
    np.testing.assert_allclose(s, s_ref, rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(P, P_ref, rtol=1e-12, atol=1e-13 * np.abs(P_ref).max())
    if t == 5.0:
        np.testing.assert_array_equal(P, est.cov4)
        np.testing.assert_array_equal(s, est.state)
    assert P.flags.writeable and not np.shares_memory(P, est.cov4)


@pytest.mark.parametrize("seed", range(10))
def test_log_abs_det_is_numpys_slogdet(seed):
    rng = np.random.default_rng(400 + seed)
    P = _random_spd(rng, scale=10.0 ** rng.uniform(-6, 6))
    if seed % 3 == 0:  # nearly singular: one direction known to 1e-7
        u = rng.normal(size=4)
        u /= np.linalg.norm(u)
        P = np.eye(4) * 1e-14 + 9.0 * (np.eye(4) - np.outer(u, u))
    for size in (2, 4):
        expected = np.linalg.slogdet(P[:size, :size])[1]
        assert log_abs_det(P, size) == pytest.approx(expected, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("fuser", FUSERS, ids=["min_det", "ci_det", "ci_trace"])
def test_same_interface(fuser):
    rng = np.random.default_rng(9)
    ests = [_estimate(rng, 1), _estimate(rng, 2, t=4.5)]
    f: Fuser = fuser
    out = f.fuse(ests)
    assert isinstance(out, FusedEstimate)
    assert out.target_id == 7 and out.p_ne.shape == (2,) and out.cov4.shape == (4, 4)
    assert f.fuse(ests[:1]).sources == (1,)
    with pytest.raises(ValueError):
        f.fuse([])
    with pytest.raises(ValueError, match="different targets"):
        f.fuse([ests[0], TrackEstimate(8, [0, 0], [0, 0], np.eye(4), 5.0, 3)])


def test_track_estimate_validates():
    with pytest.raises(ValueError, match="positive definite"):
        TrackEstimate(1, [0, 0], [0, 0], -np.eye(4), 0.0, 1)
    with pytest.raises(ValueError, match="shape"):
        TrackEstimate(1, [0, 0, 0], [0, 0], np.eye(4), 0.0, 1)


def test_track_estimate_from_a_peer_message_is_the_validated_estimate():
    from protocol.messages import TargetEstimate

    rng = np.random.default_rng(4)
    cov = _random_spd(rng)
    est = TargetEstimate(5.0, 7, [12.0, -3.0], [1.5, 0.5], cov, 4.5)
    track = TrackEstimate.from_message(est, 2)
    built = TrackEstimate(7, est.p_ne_m, est.v_ne_mps, est.cov, 5.0, 2)
    for name in ("p_ne", "v_ne", "cov4"):
        np.testing.assert_array_equal(getattr(track, name), getattr(built, name))
        assert not getattr(track, name).flags.writeable
    assert (track.target_id, track.t_s, track.source_sysid) == (7, 5.0, 2)
    # a message may carry a semi-definite covariance (float32 round-off); a track may not
    singular = np.diag([4.0, 4.0, 1.0, 0.0])
    with pytest.raises(ValueError, match="positive definite"):
        TrackEstimate.from_message(TargetEstimate(5.0, 7, [0, 0], [0, 0], singular), 2)


def _fresh(rng):
    return rng.normal(0, 10, 2), rng.normal(0, 2, 2), _random_spd(rng)


def test_an_estimate_of_fresh_arrays_is_the_constructed_one_without_copies():
    rng = np.random.default_rng(5)
    p, v, cov = _fresh(rng)
    built = TrackEstimate(7, p, v, cov, 5.0, 2)
    fresh = TrackEstimate.of_fresh_arrays(7, p, v, cov, 5.0, 2)
    assert fresh.p_ne is p and fresh.v_ne is v and fresh.cov4 is cov  # kept, not copied
    for name in ("p_ne", "v_ne", "cov4"):
        np.testing.assert_array_equal(getattr(fresh, name), getattr(built, name))
        assert not getattr(fresh, name).flags.writeable
    assert vars(fresh).keys() == vars(built).keys()
    assert (fresh.target_id, fresh.t_s, fresh.source_sysid) == (7, 5.0, 2)


@pytest.mark.parametrize("bad, match", [
    ({"cov4": -np.eye(4)}, "positive definite"),
    ({"cov4": np.eye(4) + np.triu(np.ones((4, 4)), 1)}, "symmetric"),
    ({"cov4": np.diag([1.0, 1.0, np.nan, 1.0])}, "finite"),
    ({"p_ne": np.array([0.0, np.inf])}, "finite"),
    ({"v_ne": np.zeros(3)}, "shape"),
])
def test_an_estimate_of_fresh_arrays_refuses_what_the_constructor_refuses(bad, match):
    rng = np.random.default_rng(6)
    p, v, cov = _fresh(rng)
    fields = {"p_ne": p, "v_ne": v, "cov4": cov, **bad}
    with pytest.raises(ValueError, match=match):
        TrackEstimate(7, fields["p_ne"], fields["v_ne"], fields["cov4"], 5.0, 2)
    with pytest.raises(ValueError, match=match):
        TrackEstimate.of_fresh_arrays(7, fields["p_ne"], fields["v_ne"], fields["cov4"], 5.0, 2)


def test_the_floored_estimate_adds_the_floor_and_keeps_the_rest():
    rng = np.random.default_rng(7)
    est = _estimate(rng, 3)
    floor = np.diag([4.0, 4.0, 0.04, 0.04])
    floored = est.plus_diagonal_floor(floor)
    np.testing.assert_array_equal(floored.cov4, est.cov4 + floor)
    assert not floored.cov4.flags.writeable and type(floored) is TrackEstimate
    assert {k: v for k, v in vars(floored).items() if k != "cov4"} == \
        {k: v for k, v in vars(est).items() if k != "cov4"}


def _bits(x: float) -> bytes:
    return np.float64(x).tobytes()


def test_det_2x2_is_numpys_det_to_the_last_bit_at_every_scale():
    rng = np.random.default_rng(11)
    for low, high in ((-5, 5), (-40, 40), (-720, 700), (-720, -690)):  # the last: subnormal pivots
        matrices = rng.normal(size=(4000, 2, 2)) * np.exp(rng.uniform(low, high, size=(4000, 2, 2)))
        with np.errstate(all="ignore"):
            expected = np.linalg.det(matrices).tolist()
        assert [_bits(det_2x2(m)) for m in matrices] == [_bits(d) for d in expected]


def test_det_2x2_is_numpys_det_of_covariances():
    rng = np.random.default_rng(12)
    factors = rng.normal(size=(4000, 2, 3))
    covariances = factors @ factors.transpose(0, 2, 1) * np.exp(rng.uniform(-20, 40, size=(4000, 1, 1)))
    expected = np.linalg.det(covariances).tolist()
    assert [_bits(det_2x2(c)) for c in covariances] == [_bits(d) for d in expected]


@pytest.mark.parametrize("matrix", [
    [[0.0, 0.0], [0.0, 0.0]], [[-0.0, 1.0], [0.0, 1.0]], [[1.0, 2.0], [2.0, 4.0]],  # singular
    [[3.0, 1.0], [0.0, 0.0]], [[0.0, 1.0], [0.0, 2.0]], [[0.0, 1.0], [1.0, 0.0]],
    [[2.0, 3.0], [2.0, 5.0]], [[2.0, 3.0], [-2.0, 5.0]], [[-2.0, 3.0], [2.0, 5.0]],  # pivot ties
    [[1e200, 0.0], [0.0, 1e200]], [[-1e200, 0.0], [0.0, 1e200]],  # overflow
    [[1e154, 1.0], [1.0, 1e154]], [[1e-200, 0.0], [0.0, 1e-200]],  # near overflow, underflow
    [[5e-324, 0.0], [0.0, 1.0]], [[3e-310, 2.0], [-2.9e-310, 1.0]], [[5e-324, 0.0], [1e-320, 1.0]],
    [[2.2250738585072014e-308, 1.0], [1e-308, 3.0]],  # the smallest normal pivot
])
def test_det_2x2_edge_cases_are_numpys(matrix):
    matrix = np.array(matrix)
    with np.errstate(all="ignore"):
        expected = float(np.linalg.det(matrix))
    assert _bits(det_2x2(matrix)) == _bits(expected)


def _reference_det_2x2(matrix):
    """det_2x2 as it was first written: the sign from math.copysign of both pivots."""
    (a, b), (c, d) = matrix.tolist()
    sign = 1.0
    if abs(c) > abs(a):
        a, b, c, d = c, d, a, b
        sign = -1.0
    if a == 0.0:
        return 0.0
    if abs(a) < sys.float_info.min:
        return float(np.linalg.det(matrix))
    multiplier = c * (1.0 / a)
    u11 = d - multiplier * b
    if u11 == 0.0:
        return 0.0
    sign = sign * math.copysign(1.0, a) * math.copysign(1.0, u11)
    try:
        return sign * math.exp(math.log(abs(a)) + math.log(abs(u11)))
    except OverflowError:
        return sign * math.inf


def test_det_2x2_matches_its_first_form_to_the_bit_even_on_non_finite_entries():
    rng = np.random.default_rng(13)
    matrices = rng.normal(size=(6000, 2, 2)) * np.exp(rng.uniform(-720, 700, size=(6000, 2, 2)))
    specials = np.array([np.nan, -np.nan, np.inf, -np.inf, 0.0, -0.0, 1.0, -1.0])
    mask = rng.random((6000, 2, 2)) < 0.15
    matrices[mask] = rng.choice(specials, mask.sum())
    with np.errstate(all="ignore"):
        assert [_bits(det_2x2(m)) for m in matrices] == [_bits(_reference_det_2x2(m)) for m in matrices]
