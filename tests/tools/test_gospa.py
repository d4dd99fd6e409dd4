"""GOSPA against an independent brute force over all assignments, and against Stone Soup's
GOSPAMetric (c = 100 m, p = 1, alpha = 2) on the same inputs."""

from __future__ import annotations

import datetime
import itertools

import numpy as np
import pytest

from tools.gospa import assign, gospa


def _brute_force(x, y, c, p):
    """min over every partial assignment of the GOSPA sum (alpha = 2), by enumeration."""
    best = None
    for k in range(min(len(x), len(y)) + 1):
        for xs in itertools.combinations(range(len(x)), k):
            for ys in itertools.permutations(range(len(y)), k):
                d = [float(np.hypot(*(x[i] - y[j]))) for i, j in zip(xs, ys)]
                if any(v >= c for v in d):
                    continue  # only pairs within the cut-off may be assigned
                value = sum(v**p for v in d) + c**p / 2 * (len(x) + len(y) - 2 * k)
                best = value if best is None else min(best, value)
    return best ** (1 / p)


@pytest.mark.parametrize("seed", range(12))
def test_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-150, 150, (rng.integers(0, 5), 2))
    y = rng.uniform(-150, 150, (rng.integers(0, 5), 2))
    for p in (1.0, 2.0):
        assert gospa(x, y, 100.0, p).total == pytest.approx(_brute_force(x, y, 100.0, p), rel=1e-12, abs=1e-9)


def test_parts_by_hand():
    truth = np.array([[0.0, 0.0], [500.0, 0.0]])
    estimates = np.array([[3.0, 4.0], [0.0, 900.0], [0.0, -900.0]])
    g = gospa(estimates, truth)
    # one pair 5 m apart; the second truth is missed (50), two estimates are false (50 each)
    assert (g.localisation, g.missed, g.false, g.total) == pytest.approx((5.0, 50.0, 100.0, 155.0))


def test_against_stone_soup():
    from stonesoup.metricgenerator.ospametric import GOSPAMetric
    from stonesoup.measures import Euclidean
    from stonesoup.types.state import State

    metric = GOSPAMetric(c=100.0, p=1.0, measure=Euclidean((0, 1)))
    now = datetime.datetime(2026, 1, 1)
    rng = np.random.default_rng(42)
    for _ in range(40):
        x = rng.uniform(-200, 200, (rng.integers(0, 7), 2))
        y = rng.uniform(-200, 200, (rng.integers(0 if len(x) else 1, 7), 2))  # Stone Soup needs one state
        reference, _ = metric.compute_gospa_metric([State(v.reshape(2, 1), timestamp=now) for v in x],
                                                   [State(v.reshape(2, 1), timestamp=now) for v in y])
        ours = gospa(x, y)
        assert ours.total == pytest.approx(reference.value["distance"], abs=1e-9)
        assert ours.localisation == pytest.approx(reference.value["localisation"], abs=1e-9)
        assert ours.missed == pytest.approx(reference.value["missed"], abs=1e-9)
        assert ours.false == pytest.approx(reference.value["false"], abs=1e-9)


@pytest.mark.parametrize("seed", range(12))
def test_the_assignment_is_an_optimal_one(seed):
    """The pairs :func:`assign` returns, each within c, cost the brute-force minimum; every
    estimate is paired at most once, and the false count is the estimates left over."""
    rng = np.random.default_rng(100 + seed)
    x = rng.uniform(-150, 150, (rng.integers(0, 5), 2))
    y = rng.uniform(-150, 150, (rng.integers(0, 5), 2))
    a = assign(x, y)
    pairs = [(int(i), j) for j, i in enumerate(a.estimate_of_truth) if i >= 0]
    assert len({i for i, _ in pairs}) == len(pairs)
    distances = [float(np.hypot(*(x[i] - y[j]))) for i, j in pairs]
    assert all(d < 100.0 for d in distances)
    value = sum(distances) + 50.0 * (len(x) + len(y) - 2 * len(pairs))
    assert value == pytest.approx(_brute_force(x, y, 100.0, 1.0), rel=1e-12, abs=1e-9)
    assert a.false_estimates == len(x) - len(pairs) and a.gospa == gospa(x, y)
