"""Two-step path planner (eqs. 13-17) in constructed cases and against hand computation."""

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import integrate

from gcs import path_planner as pp

ORIGIN = np.zeros(2)


def _reference_growth_integral(rate_coeffs, horizon_s):
    """The numpy closed form the compiled kernel replaced: (K, 2, M), (..., K) -> (..., K)."""
    coeffs = np.asarray(rate_coeffs, float)
    m = coeffs.shape[2]
    product = np.zeros((coeffs.shape[0], 2 * m - 1))  # per target, np.convolve(Pdot_n, Pdot_e)
    for i in range(m):
        product[:, i : i + m] += coeffs[:, 0, i, None] * coeffs[:, 1, :]
    powers = np.arange(1, product.shape[1] + 1)
    horizon = np.asarray(horizon_s, float)[..., None]
    return np.sum(product * horizon**powers / powers, axis=-1)


def _reference_variance_rate_coefficients(cov, q):
    coeffs = np.empty((cov.shape[0], 2, 3))
    coeffs[:, :, 0] = 2.0 * cov[:, (0, 1), (2, 3)]
    coeffs[:, :, 1] = 2.0 * cov[:, (2, 3), (2, 3)]
    coeffs[:, :, 2] = q
    return coeffs


def _plan(p, dets_or_covs, rates=None, velocities=None, excluded=frozenset(), ids=None, **config):
    p = np.asarray(p, float)
    covs = np.array([np.diag([d, 1.0]) if np.isscalar(d) else d for d in dets_or_covs], float)
    rates = np.zeros((len(p), 2)) if rates is None else np.asarray(rates, float)
    velocities = np.zeros_like(p) if velocities is None else np.asarray(velocities, float)
    ids = list(range(len(p))) if ids is None else ids
    return pp.plan_path(ORIGIN, ids, p, velocities, covs, rates, pp.PathPlannerConfig(**config),
                        excluded)


def test_very_uncertain_target_wins_when_w1_dominates():
    plan = _plan([[50.0, 0.0], [600.0, 0.0]], [1.0, 400.0], w_uncertainty=1.0, w_proximity=0.01,
                 w_growth=0.0)
    assert plan.target_id == 1
    assert [o.target_id for o in plan.ranked] == [1, 0]


def test_close_target_wins_when_w2_dominates():
    plan = _plan([[50.0, 0.0], [600.0, 0.0]], [1.0, 400.0], w_uncertainty=0.01, w_proximity=1.0,
                 w_growth=0.0)
    assert plan.target_id == 0


def test_fast_growing_uncertainty_wins_when_w3_dominates():
    plan = _plan([[200.0, 0.0], [-200.0, 0.0]], [1.0, 1.0], rates=[[0.1, 0.1], [2.0, 3.0]],
                 w_uncertainty=0.0, w_proximity=0.0, w_growth=1.0)
    assert plan.target_id == 1


@pytest.mark.parametrize("beta, expected", [(0.0, 1), (0.01, 1), (1.0, 0)])
def test_second_step_decides_through_beta(beta, expected):
    # Proximity only. A (id 0) is the closest target; B (id 1) is a little farther but C (id 2) is
    # 10 m beyond it, so B's second step is worth a lot. Small beta: B wins through f2. Large
    # beta: the second step is discounted away and the closest first target, A, wins.
    p = [[100.0, 0.0], [-110.0, 0.0], [-120.0, 0.0]]
    plan = _plan(p, [1.0, 1.0, 1.0], w_uncertainty=0.0, w_proximity=1.0, w_growth=0.0,
                 beta_per_s=beta, cruise_speed_mps=13.0, airspeed_mps=13.0)
    assert plan.target_id == expected
    by_id = {o.target_id: o for o in plan.ranked}
    assert by_id[1].second_target_id == 2
    t_b_c = (110.0 + 10.0) / 13.0  # eq. (17)
    # 1/d normalised by its largest value over the decision, 1/10 m
    assert by_id[1].value == pytest.approx((1 / 110 + math.exp(-beta * t_b_c) / 10) * 10)


def test_value_matches_hand_computation_with_all_terms():
    p = [[30.0, 40.0], [0.0, -100.0]]
    covs = [np.diag([4.0, 9.0]), np.diag([16.0, 1.0])]
    rates = [[1.0, 2.0], [3.0, 1.0]]
    w1, w2, w3, beta, speed = 1.0, 2.0, 3.0, 0.1, 10.0
    plan = _plan(p, covs, rates=rates, w_uncertainty=w1, w_proximity=w2, w_growth=w3,
                 beta_per_s=beta, cruise_speed_mps=speed, airspeed_mps=speed, min_distance_m=1.0)
    d_u = [50.0, 100.0]
    d_01 = math.hypot(30.0, 140.0)
    det = [36.0, 16.0]
    t_u = [d / speed for d in d_u]  # eq. (15)
    growth_1 = [1.0 * 2.0 * t_u[0], 3.0 * 1.0 * t_u[1]]  # constant rates: Pdot_n Pdot_e t
    t_uj = {0: (d_u[0] + d_01) / speed, 1: (d_u[1] + d_01) / speed}  # eq. (17), keyed by i
    growth_2 = {0: 3.0 * t_uj[0], 1: 2.0 * t_uj[1]}  # integral of the *second* target
    det_scale, inv_scale = 36.0, 1.0 / 50.0
    growth_scale = max(growth_1 + list(growth_2.values()))
    for i, j in ((0, 1), (1, 0)):
        f1 = w1 * det[i] / det_scale + w2 / d_u[i] / inv_scale + w3 * growth_1[i] / growth_scale
        f2 = math.exp(-beta * t_uj[i]) * (
            w1 * det[j] / det_scale + w2 / d_01 / inv_scale + w3 * growth_2[i] / growth_scale
        )
        option = plan.option_for(i)
        assert option.second_target_id == j
        assert option.first_step_value == pytest.approx(f1, rel=1e-12)
        assert option.second_step_value == pytest.approx(f2, rel=1e-12)
        assert option.value == pytest.approx(f1 + f2, rel=1e-12)


def test_max_normalisation_is_scale_free():
    p = [[100.0, 20.0], [-50.0, 300.0], [200.0, -200.0]]
    rates = [[0.5, 1.0], [2.0, 0.1], [1.0, 1.0]]
    base = _plan(p, [2.0, 5.0, 3.0], rates=rates)
    scaled = _plan(p, [20.0, 50.0, 30.0], rates=np.asarray(rates) * 7.0)
    assert [o.value for o in base.ranked] == pytest.approx([o.value for o in scaled.ranked])
    fixed = _plan(p, [2.0, 5.0, 3.0], rates=rates, normalization=pp.TermNormalization.FIXED)
    fixed_scaled = _plan(p, [20.0, 50.0, 30.0], rates=rates,
                         normalization=pp.TermNormalization.FIXED)
    assert fixed_scaled.value > fixed.value  # fixed scales keep absolute magnitudes


def test_growth_integral_matches_quadrature():
    coeffs = np.array([[[1.0, -0.2, 0.05], [0.5, 0.3, 0.0]], [[2.0, 0.0, 0.0], [3.0, 0.0, 0.0]]])
    horizon = np.array([7.0, 4.0])
    for k in range(2):
        rate_n = np.polynomial.Polynomial(coeffs[k, 0])
        rate_e = np.polynomial.Polynomial(coeffs[k, 1])
        expected, _ = integrate.quad(lambda t: rate_n(t) * rate_e(t), 0.0, horizon[k])
        assert pp.growth_integral(coeffs, horizon[None])[0, k] == pytest.approx(expected, rel=1e-10)
    assert pp.growth_integral(coeffs[1:, :, :1], np.array([[4.0]]))[0, 0] == pytest.approx(24.0)


@pytest.mark.parametrize("seed", range(10))
def test_growth_integral_and_rates_match_the_numpy_reference(seed):
    rng = np.random.default_rng(seed)
    count, m = 1 + seed % 6, 1 + seed % 3
    coeffs = rng.normal(0.0, 10.0, (count, 2, m))
    horizons = rng.uniform(0.0, 60.0, (count + 1, count))
    horizons[0, 0] = 0.0  # zero horizon: zero integral
    np.testing.assert_allclose(pp.growth_integral(coeffs, horizons),
                               _reference_growth_integral(coeffs, horizons), rtol=1e-12, atol=1e-9)
    assert pp.growth_integral(coeffs, horizons)[0, 0] == 0.0
    a = rng.normal(size=(count, 4, 4))
    cov4 = a @ a.transpose(0, 2, 1)
    np.testing.assert_array_equal(pp.variance_rate_coefficients(cov4, 0.3),
                                  _reference_variance_rate_coefficients(cov4, 0.3))


def test_variance_rate_coefficients_match_propagated_covariance():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(4, 4))
    cov = a @ a.T + np.eye(4)
    q = 0.7

    def propagated(t):  # constant velocity, continuous white-noise acceleration
        f = np.eye(4) + t * np.eye(4, k=2)
        block = np.array([[t**3 / 3, t**2 / 2], [t**2 / 2, t]]) * q
        qd = np.zeros((4, 4))
        qd[np.ix_([0, 2], [0, 2])] = block
        qd[np.ix_([1, 3], [1, 3])] = block
        return f @ cov @ f.T + qd

    coeffs = pp.variance_rate_coefficients(cov[None], q)[0]
    for t in (0.0, 1.5, 4.0):
        h = 1e-5
        rate = (np.diag(propagated(t + h)) - np.diag(propagated(t - h)))[:2] / (2 * h)
        np.testing.assert_allclose([np.polyval(c[::-1], t) for c in coeffs], rate, rtol=1e-6)


def test_excluded_targets_and_edge_cases():
    p = [[100.0, 0.0], [200.0, 0.0], [300.0, 0.0]]
    plan = _plan(p, [1.0, 50.0, 2.0], excluded={8}, ids=[7, 8, 9])
    assert {o.target_id for o in plan.ranked} == {7, 9}
    assert all(o.second_target_id != 8 for o in plan.ranked)
    single = _plan(p, [1.0, 50.0, 2.0], excluded={7, 8}, ids=[7, 8, 9])
    assert single.target_id == 9 and single.second_target_id is None
    assert single.chosen.second_step_value == 0.0
    assert _plan(p, [1.0, 1.0, 1.0], excluded={0, 1, 2}) is None


@pytest.mark.parametrize("aim, expected", [(pp.AimPoint.ARRIVAL, (130.0, 40.0)),
                                           (pp.AimPoint.CURRENT, (130.0, 0.0))])
def test_aim_point(aim, expected):
    plan = _plan([[130.0, 0.0]], [1.0], velocities=[[0.0, 4.0]], aim=aim, cruise_speed_mps=13.0)
    assert plan.aim_point_ne_m == pytest.approx(expected)  # t_ui = 130 / 13 = 10 s


def test_ties_rank_by_lower_id():
    plan = _plan([[100.0, 0.0], [-100.0, 0.0]], [1.0, 1.0], ids=[5, 3])
    assert [o.target_id for o in plan.ranked] == [3, 5]


@pytest.mark.parametrize("kwargs", [{"cruise_speed_mps": 0.0}, {"beta_per_s": -0.1},
                                    {"min_distance_m": 0.0}])
def test_config_rejects_bad_values(kwargs):
    with pytest.raises(ValueError):
        pp.PathPlannerConfig(**kwargs)


def _values_step_by_step(p_uav, p, cov, rates, config):
    """f1 (K,) and f2 (K, K) of eqs. (14)-(17), each step on its own arrays (the plain layout)."""
    d_first = np.maximum(np.linalg.norm(p - p_uav, axis=-1), config.min_distance_m)
    t_first = d_first / config.cruise_speed_mps
    d_pair = np.maximum(np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1), config.min_distance_m)
    t_second = (d_first[:, None] + d_pair) / config.airspeed_mps
    det = cov[:, 0, 0] * cov[:, 1, 1] - cov[:, 0, 1] * cov[:, 1, 0]
    growth_first = _reference_growth_integral(rates, t_first)
    growth_second = _reference_growth_integral(rates, t_second)
    pairs = ~np.eye(len(p), dtype=bool)
    det_scale = np.abs(det).max()
    inv_scale = max(np.abs(1.0 / d_first).max(), np.abs(1.0 / d_pair[pairs]).max())
    growth_scale = max(np.abs(growth_first).max(), np.abs(growth_second[pairs]).max())
    w1, w2, w3 = config.w_uncertainty, config.w_proximity, config.w_growth
    f1 = w1 * det / det_scale + w2 / d_first / inv_scale + w3 * growth_first / growth_scale
    f2 = np.exp(-config.beta_per_s * t_second) * (
        w1 * det[None, :] / det_scale + w2 / d_pair / inv_scale + w3 * growth_second / growth_scale)
    return f1, f2, t_first


@pytest.mark.parametrize("count", [2, 3, 5, 8])
def test_both_steps_in_one_layout_equal_each_step_on_its_own(count):
    rng = np.random.default_rng(count)
    config = pp.PathPlannerConfig(w_proximity=2.0, w_growth=0.5, beta_per_s=0.05, min_distance_m=10.0)
    for _ in range(20):
        p_uav = rng.uniform(-400.0, 400.0, 2)
        p = rng.uniform(-400.0, 400.0, (count, 2))
        p[0] = p_uav + rng.normal(0.0, 3.0, 2)  # one target under the UAV: the distance floor
        a = rng.normal(size=(count, 4, 4))
        cov4 = a @ a.transpose(0, 2, 1) * rng.uniform(1.0, 400.0, (count, 1, 1))
        rates = pp.variance_rate_coefficients(cov4, 0.3)
        v = rng.normal(0.0, 5.0, (count, 2))
        plan = pp.plan_path(p_uav, range(count), p, v, cov4[:, :2, :2], rates, config)
        f1, f2, t_first = _values_step_by_step(p_uav, p, cov4[:, :2, :2], rates, config)
        for option in plan.ranked:
            i, j = option.target_id, option.second_target_id
            assert j == min((c for c in range(count) if c != i), key=lambda c: -f2[i, c])
            # the same formulas; only the order of rounding may differ (compiled vs numpy)
            assert option.first_step_value == pytest.approx(f1[i], rel=1e-12, abs=1e-15)
            assert option.second_step_value == pytest.approx(f2[i, j], rel=1e-12, abs=1e-15)
            assert option.arrival_time_s == t_first[i]
            assert option.aim_point_ne_m == tuple(p[i] + v[i] * t_first[i])


def _reference_plan_path(p_uav, target_ids, p_ne, v_ne, cov_ne, rate_coeffs, config, committed_id,
                         commitment):
    """The ranking that plan_path replaced: PathOptions in target order, sorted, and the
    commitment applied afterwards by ``dataclasses.replace`` and a second sort."""
    ids = [int(i) for i in target_ids]
    p, v = np.asarray(p_ne, float), np.asarray(v_ne, float)
    rates = np.asarray(rate_coeffs, float)
    rates = rates[..., None] if rates.ndim == 2 else rates
    fixed = (config.reference_det_m4, 1.0 / config.reference_distance_m, config.reference_growth_m4_per_s)
    first, second, best, t_first = pp.two_step_values(
        np.array(p_uav, float), p, np.asarray(cov_ne, float), rates, np.array(ids), config.min_distance_m,
        config.cruise_speed_mps, config.airspeed_mps, config.beta_per_s,
        (config.w_uncertainty, config.w_proximity, config.w_growth),
        config.normalization is pp.TermNormalization.MAX, fixed)
    aim = p + v * t_first[:, None] if config.aim is pp.AimPoint.ARRIVAL else p
    options = []
    for i, j in enumerate(best.tolist()):
        second_value = second.tolist()[i][j] if j >= 0 else 0.0
        options.append(pp.PathOption(ids[i], ids[j] if j >= 0 else None, first.tolist()[i] + second_value,
                                     first.tolist()[i], second_value, t_first.tolist()[i],
                                     tuple(aim.tolist()[i])))
    options.sort(key=lambda o: (-o.value, o.target_id))
    if committed_id is not None and commitment > 0.0:
        options = sorted((replace(o, value=o.value * (1.0 + commitment)) if o.target_id == committed_id else o
                          for o in options), key=lambda o: (-o.value, o.target_id))
    return tuple(options)


def _option_bits(option):
    return [(name, np.array(value, float).tobytes() if isinstance(value, (float, tuple)) else value)
            for name, value in vars(option).items()]


@pytest.mark.parametrize("seed", range(40))
def test_ranking_and_commitment_match_the_reference(seed):
    rng = np.random.default_rng(seed)
    count = int(rng.integers(1, 7))
    ids = [int(i) for i in rng.choice(20, count, replace=False)]
    if seed % 5 == 0:
        ids = [3] * count  # duplicate ids: the order of equal keys
    p = rng.normal(0.0, 300.0, (count, 2))
    if seed % 4 == 1:
        p[:] = p[0]  # identical targets: equal values
    v = rng.normal(0.0, 5.0, (count, 2))
    a = rng.normal(0.0, 10.0, (count, 4, 4))
    cov4 = a @ a.transpose(0, 2, 1) + np.eye(4)
    if seed % 7 == 3:
        cov4[0, 0, 0] = np.nan  # a NaN value: the sort's comparisons are all false
    rates = pp.variance_rate_coefficients(cov4, 0.25)
    config = pp.PathPlannerConfig(
        normalization=pp.TermNormalization.MAX if seed % 2 else pp.TermNormalization.FIXED,
        aim=pp.AimPoint.ARRIVAL if seed % 3 else pp.AimPoint.CURRENT)
    p_uav = rng.normal(0.0, 300.0, 2)
    for committed_id, commitment in [(None, 0.2), (ids[-1], 0.0), (ids[-1], 0.2), (ids[0], 5.0),
                                     (ids[0], float("nan")), (99, 0.2)]:
        plan = pp.plan_path(p_uav, ids, p, v, cov4[:, :2, :2], rates, config,
                            committed_target_id=committed_id, commitment=commitment)
        expected = _reference_plan_path(p_uav, ids, p, v, cov4[:, :2, :2], rates, config, committed_id,
                                        commitment)
        assert [_option_bits(o) for o in plan.ranked] == [_option_bits(o) for o in expected]
        assert all(type(o) is pp.PathOption for o in plan.ranked)
