"""The compiled kernels of the road hypotheses (gcs.road_kernels) against the numpy formulation
they replace, kept here as the reference: random row sets with fixed seeds in the default city,
and the edge cases (no rows, one row, dead ends, ties, everything pruned but the heaviest)."""

import math

import numpy as np
import pytest

from gcs import road_kernels as kernels
from gcs.road_search import RoadNetwork
from mission.scenario import load_scenario
from vehicle_sim.world import City

CLASS_COUNT = 7


@pytest.fixture(scope="module")
def city_network():
    return RoadNetwork.from_graph(City(load_scenario().city).roads)


def _plus_network():
    """A '+' of four 100 m arms around node 0: every arm ends in a dead end."""
    nodes = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0], [-100.0, 0.0], [0.0, -100.0]])
    return RoadNetwork(nodes, [(1, 2, 3, 4), (0,), (0,), (0,), (0,)])


def _random_rows(net, rng, count, target_count=5, edges=None):
    """(target, a, b, cls, s, u, w) of ``count`` random rows; on ``edges`` random segments only
    (if given: crowded rows, so that many share a merge cell)."""
    pool = net.directed_edges
    if edges is not None:
        pool = pool[rng.choice(len(pool), edges)]
    a, b = pool[rng.integers(len(pool), size=count)].T
    s = rng.random(count) * net.length_m(a, b)
    return (rng.integers(target_count, size=count), a, b, rng.integers(CLASS_COUNT, size=count),
            s, rng.uniform(2.0, 15.0, count), rng.random(count))


# ------------------------------------------------------------------ the numpy references
def _reference_advance(target, a, b, cls, s, u, w, dt_s, net):
    """Propagation by whole-array passes (the numpy formulation)."""
    origin = np.arange(s.size)
    s = s + u * dt_s
    while True:
        length = net.length_m(a, b)
        passed = s >= length
        if not passed.any():
            break
        over = np.flatnonzero(passed)
        nxt = net.next_nodes[b[over]]
        came_from = a[over][:, None]
        ok = (nxt >= 0) & (nxt != came_from)
        dead = ~ok.any(axis=1)
        ok[dead] = nxt[dead] == came_from[dead]
        rows, cols = np.nonzero(ok)
        parent = over[rows]
        rows_next = np.concatenate([np.flatnonzero(~passed), parent])
        branched = slice(rows_next.size - parent.size, None)
        origin = origin[rows_next]
        s, w = s[rows_next], w[rows_next]
        s[branched] -= length[parent]
        w[branched] *= 1.0 / np.count_nonzero(ok, axis=1)[rows]
        a, b = a[rows_next], b[rows_next]
        a[branched] = b[branched]
        b[branched] = nxt[rows, cols]
    return target[origin], a, b, cls[origin], s, u[origin], w


def _reference_merge(target, a, b, cls, s, u, w, node_count, cell_count, merge_length_m):
    cell = np.minimum((s / merge_length_m).astype(np.int64), cell_count - 1)
    key = (((target * node_count + a) * node_count + b) * cell_count + cell) * CLASS_COUNT + cls
    _, first, group = np.unique(key, return_index=True, return_inverse=True)
    total = np.bincount(group, w)
    safe = np.maximum(total, 1e-300)
    return (target[first], a[first], b[first], cls[first],
            np.bincount(group, w * s) / safe, np.bincount(group, w * u) / safe, total)


def _reference_prune(target, a, b, cls, s, u, w, target_count, min_relative_weight, max_hypotheses):
    before = np.bincount(target, w, minlength=target_count)
    order = np.lexsort((-w, target))
    target_sorted, w_sorted = target[order], w[order]
    first = np.searchsorted(target_sorted, target_sorted, side="left")
    keep = ((w_sorted >= min_relative_weight * w_sorted[first])
            & (np.arange(w.size) - first < max_hypotheses))
    total = np.bincount(target_sorted[keep], w_sorted[keep], minlength=target_count)
    with np.errstate(invalid="ignore"):
        dropped = np.where(before > 0.0, 1.0 - total / np.maximum(before, 1e-300), 0.0)
        w_kept = w_sorted[keep] / total[target_sorted[keep]]
    kept = order[keep]
    return (target[kept], a[kept], b[kept], cls[kept], s[kept], u[kept], w_kept, kept,
            np.minimum(np.maximum(dropped, 0.0), 1.0))


def _rows_of(target, w):
    """Rows with the given targets and weights, and distinct a, b, cls, s, u (to see them carried)."""
    m = np.arange(w.size)
    return target, m, m + 1, m % CLASS_COUNT, 0.5 * m, 2.0 + m, w


def _reference_miss(target, w, in_view, miss_factor, log_mass, lost):
    log_mass, lost = log_mass.copy(), lost.copy()
    w = np.where(in_view, w * miss_factor, w)
    total = np.bincount(target, w, minlength=log_mass.size)
    seen = np.unique(target[in_view])
    log_mass[seen] += np.log(np.maximum(total[seen], 1e-300))
    lost[seen] = lost[seen] / np.maximum(lost[seen] + (1.0 - lost[seen]) * total[seen], 1e-300)
    return w / np.maximum(total[target], 1e-300), log_mass, lost


def _reference_moments(target, w, x, intrinsic_cov, lost, d_mean, d_cov):
    """Moment matching through a (K, M) one-hot weight matrix."""
    onehot = np.zeros((lost.size, x.shape[0]))
    onehot[target, np.arange(x.shape[0])] = w
    total = onehot.sum(axis=1)
    has = total > 0.0
    total = np.where(has, total, 1.0)
    mean_h = (onehot @ x) / total[:, None]
    centred = x - mean_h[target]
    outer = (centred[:, :, None] * centred[:, None, :]).reshape(-1, 16)
    cov_h = (onehot @ outer).reshape(-1, 4, 4) / total[:, None, None] + intrinsic_cov
    lam = lost[:, None]
    mean = (1.0 - lam) * mean_h + lam * d_mean
    dh, dd = mean_h - mean, d_mean - mean
    cov = ((1.0 - lam)[..., None] * (cov_h + dh[:, :, None] * dh[:, None, :])
           + lam[..., None] * (d_cov + dd[:, :, None] * dd[:, None, :]))
    mean[~has] = np.nan
    cov[~has] = np.nan
    return mean, cov


def _assert_rows_equal(got, expected):
    assert len(got) == len(expected)
    for g, e in zip(got, expected):
        np.testing.assert_array_equal(g, e)
        assert g.dtype == e.dtype


# ------------------------------------------------------------------ propagation
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("dt_s", [0.1, 3.0, 40.0])  # within a segment, one turn, several turns
def test_advance_equals_the_numpy_passes(city_network, seed, dt_s):
    rows = _random_rows(city_network, np.random.default_rng(seed), 300)
    args = (dt_s, city_network.length_table_m, city_network.next_nodes)
    _assert_rows_equal(kernels.advance(*rows, *args), _reference_advance(*rows, dt_s, city_network))


def test_advance_turns_back_at_dead_ends_and_keeps_no_rows_empty():
    net = _plus_network()
    rng = np.random.default_rng(7)
    rows = _random_rows(net, rng, 50, target_count=2)
    for dt_s in (1.0, 15.0, 60.0):  # past the centre and back from the arms' ends
        _assert_rows_equal(kernels.advance(*rows, dt_s, net.length_table_m, net.next_nodes),
                           _reference_advance(*rows, dt_s, net))
    one = tuple(np.array([x]) for x in (0, 0, 1, 0, 95.0, 5.0, 1.0))  # 5 m from the north end
    got = kernels.advance(*one, 2.0, net.length_table_m, net.next_nodes)
    assert (got[1][0], got[2][0], got[4][0]) == (1, 0, 5.0)
    empty = tuple(np.zeros(0, t) for t in (np.int64,) * 4 + (float,) * 3)
    _assert_rows_equal(kernels.advance(*empty, 1.0, net.length_table_m, net.next_nodes), empty)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("dt_s", [0.1, 3.0, 40.0])
@pytest.mark.parametrize("max_hypotheses", [5, 128])
def test_propagate_equals_advance_merge_prune_and_states(city_network, seed, dt_s, max_hypotheses):
    net = city_network
    rows = _random_rows(net, np.random.default_rng(seed), 300, target_count=3, edges=40)
    cells = int(math.ceil(net.max_length_m / 5.0)) + 1
    got = kernels.propagate(*rows, dt_s, net.length_table_m, net.next_nodes, cells, CLASS_COUNT, 5.0,
                            1e-4, max_hypotheses, 4, net.node_ne_m, net.direction_table)
    moved = _reference_advance(*rows, dt_s, net)
    merged = _reference_merge(*moved, len(net.node_ne_m), cells, 5.0)
    *kept, _, dropped = _reference_prune(*merged, 4, 1e-4, max_hypotheses)
    _, a, b, _, s, u, _ = kept
    expected = (*kept, dropped, net.point_ne(a, b, s), u[:, None] * net.direction(a, b))
    _assert_rows_equal(got, expected)
    assert got[7][3] == 0.0  # target 3 has no rows


# ------------------------------------------------------------------ merging and pruning
@pytest.mark.parametrize("seed", range(4))
def test_merge_cells_equals_unique_and_bincount(city_network, seed):
    # crowded: 400 rows on 6 segments and 2 targets, so that most cells hold several rows
    rows = _random_rows(city_network, np.random.default_rng(seed), 400, target_count=2, edges=6)
    cells = int(math.ceil(city_network.max_length_m / 5.0)) + 1
    n = len(city_network.node_ne_m)
    got = kernels.merge_cells(*rows, n, cells, CLASS_COUNT, 5.0)
    _assert_rows_equal(got, _reference_merge(*rows, n, cells, 5.0))
    assert got[0].size < 400


def test_merge_cells_of_one_row_and_of_none(city_network):
    n = len(city_network.node_ne_m)
    one = _random_rows(city_network, np.random.default_rng(0), 1)
    _assert_rows_equal(kernels.merge_cells(*one, n, 50, CLASS_COUNT, 5.0), _reference_merge(*one, n, 50, 5.0))
    empty = tuple(x[:0] for x in one)
    _assert_rows_equal(kernels.merge_cells(*empty, n, 50, CLASS_COUNT, 5.0), empty)


@pytest.mark.parametrize("seed", range(3))
def test_stable_argsort_equals_the_merge_sort(seed):
    # spans of the radix passes (one to six), past the radix range, negative keys, many ties
    rng = np.random.default_rng(seed)
    for count in (0, 1, 2, 3, 17, 300, 2000):
        for span in (1, 2, 7, 255, 256, 1 << 20, 1 << 40, kernels.RADIX_SPAN_LIMIT, 1 << 62):
            for offset in (0, 12345, -span // 2, -(1 << 62)):
                key = rng.integers(0, span, count) + offset
                np.testing.assert_array_equal(kernels.stable_argsort(key), np.argsort(key, kind="mergesort"))
    edges = np.array([0, kernels.RADIX_SPAN_LIMIT - 1, 0, kernels.RADIX_SPAN_LIMIT - 1, 5])
    np.testing.assert_array_equal(kernels.stable_argsort(edges), [0, 2, 4, 1, 3])


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("max_hypotheses", [1, 20, 128])
def test_prune_equals_the_lexsort(seed, max_hypotheses):
    rng = np.random.default_rng(seed)
    w = rng.random(500) ** 8  # a wide range: many rows under the 1e-4 floor
    w[rng.integers(500, size=100)] = 0.25  # ties, some on the cap's boundary
    rows = _rows_of(rng.integers(5, size=500), w)
    got = kernels.prune(*rows, 6, 1e-4, max_hypotheses)  # target 5 has no rows
    _assert_rows_equal(got, _reference_prune(*rows, 6, 1e-4, max_hypotheses))
    assert got[-1][5] == 0.0


@pytest.mark.parametrize("seed", range(3))
def test_prune_orders_ties_zeros_and_nan_as_the_lexsort(seed):
    # each target's run sorted apart must give the one stable sort's order: many equal weights,
    # +0 and -0 (equal), and NaN (last) in shuffled targets
    rng = np.random.default_rng(seed)
    w = rng.choice([0.5, 0.25, 0.0, -0.0, 1e-3, np.nan], size=300)
    rows = _rows_of(rng.integers(4, size=300), w)
    got = kernels.prune(*rows, 4, 0.0, 300)
    order = np.lexsort((-w, rows[0]))
    kept = order[~np.isnan(w[order])]  # NaN fails the floor; the rest of each run is kept
    np.testing.assert_array_equal(got[7], kept)


@pytest.mark.parametrize("seed", range(4))
def test_prune_of_runs_already_heaviest_first_equals_the_lexsort(seed):
    # rows as a miss update leaves them: some targets' runs already in order (with ties, +0 and
    # -0), others not, one with a NaN first or last (a sorted-looking run with NaN is sorted)
    rng = np.random.default_rng(seed)
    target = np.repeat(np.arange(6), 40)
    w = rng.choice([0.5, 0.25, 0.1, 1e-3, 0.0], size=target.size)
    for k in range(4):
        run = slice(40 * k, 40 * (k + 1))
        w[run] = -np.sort(-w[run])
    w[40 * 2 + 39] = -0.0
    w[40 * 3] = np.nan
    w[40 * 4 + 39] = np.nan
    for shuffled in (np.arange(target.size), rng.permutation(target.size)):
        rows = _rows_of(target[shuffled], w[shuffled])
        for cap in (5, 40):
            _assert_rows_equal(kernels.prune(*rows, 6, 1e-4, cap), _reference_prune(*rows, 6, 1e-4, cap))
        order = np.lexsort((-w[shuffled], target[shuffled]))
        np.testing.assert_array_equal(kernels.prune(*rows, 6, 0.0, 40)[7], order[~np.isnan(w[shuffled][order])])


def test_prune_edge_cases():
    # one row; one target; all but the heaviest under the floor; equal weights; all zero; none
    cases = [
        (np.array([0]), np.array([0.3])),
        (np.zeros(4, np.int64), np.array([1.0, 1e-6, 1e-7, 1e-5])),
        (np.zeros(4, np.int64), np.full(4, 0.25)),
        (np.array([1, 1, 0]), np.array([0.0, 0.0, 0.5])),
        (np.zeros(0, np.int64), np.zeros(0)),
    ]
    for target, w in cases:
        for cap in (1, 2, 10):
            rows = _rows_of(target, w)
            _assert_rows_equal(kernels.prune(*rows, 2, 1e-4, cap), _reference_prune(*rows, 2, 1e-4, cap))
    *_, w_kept, kept, dropped = kernels.prune(*_rows_of(np.zeros(4, np.int64), np.full(4, 0.25)), 1, 1e-4, 2)
    np.testing.assert_array_equal(kept, [0, 1])  # a tie keeps the first rows
    np.testing.assert_array_equal(w_kept, [0.5, 0.5])
    np.testing.assert_array_equal(dropped, [0.5])


# ------------------------------------------------------------------ negative information
@pytest.mark.parametrize("seed", range(4))
def test_miss_update_equals_the_numpy_form(seed):
    rng = np.random.default_rng(seed)
    target = rng.integers(4, size=300)
    w = rng.random(300)
    in_view = rng.random(300) < 0.2
    in_view[target == 3] = False  # a target with nothing in view keeps its mass
    log_mass, lost = rng.normal(-1.0, 1.0, 5), rng.random(5)  # target 4 has no rows
    got = kernels.miss_update(target, w, in_view, 0.1, log_mass, lost)
    expected = _reference_miss(target, w, in_view, 0.1, log_mass, lost)
    _assert_rows_equal(got, expected)
    assert got[1][3] == log_mass[3] and got[2][4] == lost[4]
    # everything in view with p_D -> 1: the guard keeps the result finite
    all_seen = kernels.miss_update(target, w, np.ones(300, bool), 0.0, log_mass, lost)
    _assert_rows_equal(all_seen, _reference_miss(target, w, np.ones(300, bool), 0.0, log_mass, lost))
    assert np.all(np.isfinite(all_seen[1]))


# ------------------------------------------------------------------ states and moments
@pytest.mark.parametrize("seed", range(3))
def test_road_states_equal_the_segment_geometry(city_network, seed):
    _, a, b, _, s, u, _ = _random_rows(city_network, np.random.default_rng(seed), 200)
    positions, velocities = kernels.road_states(a, b, s, u, city_network.node_ne_m,
                                                city_network.direction_table)
    np.testing.assert_array_equal(positions, city_network.point_ne(a, b, s))
    np.testing.assert_array_equal(velocities, u[:, None] * city_network.direction(a, b))
    np.testing.assert_allclose(np.linalg.norm(velocities, axis=1), u)


def test_diffuse_components_by_hand():
    mean, cov = kernels.diffuse_components(np.array([[3.0, 4.0], [0.0, 0.0]]), np.array([100.0, 10.0]),
                                           np.array([10.0, 1000.0]), np.array([5.0, 2.0]), 1.3,
                                           np.array([1e4, 2e4]))
    np.testing.assert_array_equal(mean, [[3.0, 4.0, 0.0, 0.0], [0.0] * 4])
    # growth (u_max t)^2 / 4 with u_max = 6.5 m/s; the second is capped at the area's variance
    np.testing.assert_allclose(cov[0], np.diag([100.0 + 65.0**2 / 4] * 2 + [12.5] * 2))
    np.testing.assert_allclose(cov[1], np.diag([1e4, 2e4, 2.0, 2.0]))


@pytest.mark.parametrize("seed", range(4))
def test_mixture_moments_equal_the_one_hot_products(city_network, seed):
    rng = np.random.default_rng(seed)
    target, a, b, _, s, u, w = _random_rows(city_network, rng, 400, target_count=5)
    target[target == 4] = 3  # target 4 has no rows: NaN
    positions, velocities = kernels.road_states(a, b, s, u, city_network.node_ne_m,
                                                city_network.direction_table)
    intrinsic = np.diag([25.0, 25.0, 0.25, 0.25])
    lost = rng.random(5) * 0.5
    lost[0] = 0.0
    d_mean = rng.normal(0.0, 100.0, (5, 4))
    d_cov = np.array([np.diag(rng.uniform(10.0, 1e4, 4)) for _ in range(5)])
    mean, cov = kernels.mixture_moments(target, w, positions, velocities, intrinsic, lost, d_mean, d_cov)
    ref_mean, ref_cov = _reference_moments(target, w, np.column_stack([positions, velocities]),
                                           intrinsic, lost, d_mean, d_cov)
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-12, atol=1e-9)  # only the sums' order differs
    np.testing.assert_allclose(cov, ref_cov, rtol=1e-12, atol=1e-6)
    assert np.all(np.isnan(mean[4])) and np.all(np.isnan(cov[4]))
    np.testing.assert_array_equal(cov[:4], cov[:4].transpose(0, 2, 1))  # exactly symmetric


def test_mixture_moments_of_one_row():
    mean, cov = kernels.mixture_moments(np.array([0]), np.array([1.0]), np.array([[30.0, 0.0]]),
                                        np.array([[4.0, 0.0]]), np.diag([4.0, 4.0, 0.25, 0.25]),
                                        np.array([0.0]), np.zeros((1, 4)), np.zeros((1, 4, 4)))
    np.testing.assert_array_equal(mean, [[30.0, 0.0, 4.0, 0.0]])
    np.testing.assert_array_equal(cov, [np.diag([4.0, 4.0, 0.25, 0.25])])
