"""decide_path against the form it replaced (commitment by re-ranking, float32 bids one by one)."""

from dataclasses import replace

import numpy as np
import pytest

from gcs import decisions
from gcs import deconfliction as dc
from gcs.path_planner import PathPlannerConfig, plan_path, variance_rate_coefficients
from gcs.tracks import Knowledge


def _reference_decide_path(own_sysid, p_uav, knowledge, accel_psd, config, peer_claims, now_s,
                           current_target_id, commitment):
    rates = variance_rate_coefficients(knowledge.cov_pos_vel, accel_psd)
    plan = plan_path(p_uav, knowledge.target_ids, knowledge.p_ne_m, knowledge.v_ne_mps,
                     knowledge.cov_ne_m2, rates, config)
    ranked = plan.ranked
    if current_target_id is not None and commitment > 0.0:
        ranked = tuple(sorted(
            (replace(o, value=o.value * (1.0 + commitment)) if o.target_id == current_target_id else o
             for o in ranked),
            key=lambda o: (-o.value, o.target_id),
        ))
    shared = tuple(ranked[:decisions.MAX_SHARED_PATH_OPTIONS])
    if not peer_claims:
        return decisions.PathDecision(ranked[0], shared, frozenset()), None
    wire_bids = [dc.PathBid(o.target_id, float(np.float32(o.value))) for o in shared]
    assignment = dc.resolve_paths(own_sysid, wire_bids, peer_claims, now_s)
    option = next((o for o in ranked if o.target_id == assignment.own_target_id), ranked[0])
    return decisions.PathDecision(option, shared, assignment.own_contested_targets), wire_bids


def _knowledge(rng, count):
    a = rng.normal(0.0, 10.0, (count, 4, 4))
    return Knowledge(0.0, tuple(range(10, 10 + count)), rng.normal(0.0, 300.0, (count, 2)),
                     rng.normal(0.0, 5.0, (count, 2)), a @ a.transpose(0, 2, 1) + np.eye(4))


@pytest.mark.parametrize("seed", range(30))
def test_decide_path_matches_the_reference(seed, monkeypatch):
    rng = np.random.default_rng(seed)
    count = int(rng.integers(1, 11))
    knowledge = _knowledge(rng, count)
    p_uav = rng.normal(0.0, 300.0, 2)
    current = int(rng.choice(knowledge.target_ids)) if seed % 3 else None
    commitment = [0.0, 0.2, 3.0][seed % 3]
    peer_bids = tuple(dc.PathBid(t, float(np.float32(rng.uniform(0.0, 3.0)))) for t in knowledge.target_ids)
    claims = {2: dc.PathClaim(2, peer_bids, 0.0)} if seed % 2 else None
    sent = []
    resolve = dc.resolve_paths
    monkeypatch.setattr(dc, "resolve_paths", lambda own, bids, *args: sent.append(bids) or resolve(own, bids, *args))
    got = decisions.decide_path(1, p_uav, knowledge, 0.25, PathPlannerConfig(), claims, 0.0,
                                current_target_id=current, commitment=commitment)
    monkeypatch.setattr(dc, "resolve_paths", resolve)
    expected, expected_bids = _reference_decide_path(1, p_uav, knowledge, 0.25, PathPlannerConfig(),
                                                     claims, 0.0, current, commitment)
    assert got == expected
    assert type(got.shared_options) is tuple
    if claims:
        assert [(b.target_id, np.float64(b.value).tobytes()) for b in sent[0]] == \
               [(b.target_id, np.float64(b.value).tobytes()) for b in expected_bids]


def test_float32_wire_values_round_as_numpy_scalars():
    rng = np.random.default_rng(0)
    values = [*rng.normal(0.0, 1.0, 1000), *(10.0 ** rng.uniform(-50, 50, 1000)), 3.4028235e38,
              3.4028236e38, 1e300, -1e300, 1e-46, 5e-324, 0.0, -0.0, float("inf"), float("nan")]
    with np.errstate(over="ignore"):
        expected = [np.float64(np.float32(v)).tobytes() for v in values]
        got = [np.float64(v).tobytes() for v in np.array(values, np.float32).tolist()]
    assert got == expected


@pytest.mark.parametrize("seed", range(30))
def test_sharing_as_many_options_as_the_team_has_uavs_decides_as_sharing_all(seed):
    rng = np.random.default_rng(100 + seed)
    count = int(rng.integers(1, 9))
    knowledge = _knowledge(rng, count)
    p_uav = rng.normal(0.0, 300.0, 2)
    uavs = int(rng.integers(2, 5))
    claims = {s: dc.PathClaim(s, tuple(dc.PathBid(t, float(np.float32(rng.uniform(0.0, 3.0))))
                                       for t in knowledge.target_ids)[:uavs], 0.0)
              for s in range(2, uavs + 1)}
    whole = decisions.decide_path(1, p_uav, knowledge, 0.25, PathPlannerConfig(), claims, 0.0)
    cut = decisions.decide_path(1, p_uav, knowledge, 0.25, PathPlannerConfig(), claims, 0.0,
                                participants=uavs)
    assert (cut.option, cut.contested_targets) == (whole.option, whole.contested_targets)
    assert cut.shared_options == whole.shared_options[:uavs]


def test_the_options_shared_are_the_best_of_the_wire_values(monkeypatch):
    from gcs.path_planner import PathOption, PathPlan

    # 1 + 1e-9 and 1.0 are the same float32: the resolver ranks target 2 first, as receivers do
    options = tuple(PathOption(t, None, v, v, 0.0, 1.0, (0.0, 0.0))
                    for t, v in ((7, 1.0 + 1e-9), (2, 1.0), (5, 0.5)))
    monkeypatch.setattr(decisions, "plan_path", lambda *args, **kwargs: PathPlan(ranked=options))
    knowledge = _knowledge(np.random.default_rng(0), 3)
    got = decisions.decide_path(1, np.zeros(2), knowledge, 0.25, PathPlannerConfig(), None, 0.0,
                                participants=1)
    assert [o.target_id for o in got.shared_options] == [2]
    assert got.option.target_id == 7  # alone, the planner's best
    both = decisions.decide_path(1, np.zeros(2), knowledge, 0.25, PathPlannerConfig(), None, 0.0,
                                 participants=2)
    assert [o.target_id for o in both.shared_options] == [7, 2]  # the planner's order
