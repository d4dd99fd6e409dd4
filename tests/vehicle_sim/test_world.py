"""City geometry and line of sight against hand-built cases, a brute-force sampler and the numpy
slab test the compiled one replaced."""

import dataclasses

import numpy as np
import pytest

from mission.scenario import load_scenario
from mission.city_map import segments_hit_boxes
from vehicle_sim.world import City

GRAZE_M = 1e-6


def reference_segments_hit_boxes(p0, p1, box_min, box_max):
    """The former numpy slab test, vectorized over K segments x B boxes (p0 (K, 3) or (1, 3))."""
    p0, p1 = np.atleast_2d(p0), np.atleast_2d(p1)
    p0 = np.broadcast_to(p0, p1.shape)
    d = p1 - p0  # (K, 3)
    rel_lo = box_min[None, :, :] - p0[:, None, :]  # (K, B, 3)
    rel_hi = box_max[None, :, :] - p0[:, None, :]
    parallel = (d == 0.0)[:, None, :]
    safe_d = np.where(d == 0.0, 1.0, d)[:, None, :]
    t1, t2 = rel_lo / safe_d, rel_hi / safe_d
    inside = (rel_lo < 0.0) & (rel_hi > 0.0)  # p0 strictly within the slab
    t_lo = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    t_hi = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    t_enter = np.maximum(t_lo.max(axis=-1), 0.0)  # (K, B)
    t_exit = np.minimum(t_hi.min(axis=-1), 1.0)
    length_m = np.linalg.norm(d, axis=-1)[:, None]
    with np.errstate(invalid="ignore"):  # -inf * 0 for a zero-length segment outside a slab
        return ((t_exit - t_enter) * length_m > GRAZE_M).any(axis=-1)


@pytest.fixture(scope="module")
def city():
    """The hand-checked layout: the default city's streets and buildings on a 1 km square (8 x 8 blocks)."""
    return City(dataclasses.replace(load_scenario().city, size_m=1000.0))


def test_layout(city):
    cfg = city.config
    assert city.street_coords_m.size == 9
    assert city.bounds_ne_m == (-500.0, 500.0, -500.0, 500.0)
    assert 0 < city.n_buildings <= 64
    h = city.building_heights_m
    assert h.min() >= cfg.building_height_min_m and h.max() <= cfg.building_height_max_m
    assert h.std() > 5.0  # varied heights
    # buildings stay off the streets
    corners = np.concatenate([city.box_min_ned_m[:, :2], city.box_max_ned_m[:, :2]])
    assert not np.any(city.is_on_road(corners))
    assert np.all(city.box_max_ned_m[:, 2] == 0.0) and np.all(city.box_min_ned_m[:, 2] < 0.0)


def test_deterministic_from_map_seed(city):
    again = City(city.config)
    np.testing.assert_array_equal(again.box_min_ned_m, city.box_min_ned_m)
    other = City(dataclasses.replace(city.config, map_seed=city.config.map_seed + 1))
    assert not np.array_equal(other.building_heights_m, city.building_heights_m[: other.n_buildings])


def test_road_graph(city):
    g = city.roads
    assert g.node_ne_m.shape == (81, 2)
    degrees = sorted({len(n) for n in g.neighbors})
    assert degrees == [2, 3, 4]
    assert len(g.edges) == 2 * 9 * 8
    for a, b in g.edges:  # neighbours are one block apart along one axis
        d = np.abs(g.node_ne_m[a] - g.node_ne_m[b])
        assert sorted(d.tolist()) == [0.0, 125.0]


def test_is_on_road(city):
    assert city.is_on_road(np.array([0.0, 37.0]))
    assert city.is_on_road(np.array([-500.0, 499.0]))
    assert city.is_on_road(np.array([9.9, 60.0]))
    assert not city.is_on_road(np.array([62.5, 62.5]))
    assert not city.is_on_road(np.array([0.0, 520.0]))
    assert city.is_on_road(np.zeros((4, 2))).shape == (4,)


def _one_box(lo, hi):
    return np.array([lo], float), np.array([hi], float)


@pytest.mark.parametrize(
    "p0,p1,blocked",
    [
        ([5, -5, -5], [5, 15, -5], True),  # straight through
        ([0, -5, -15], [0, 15, -15], False),  # above the roof
        ([-5, -5, -5], [-5, 15, -5], False),  # beside it
        ([0, -5, -10], [0, 15, -10], False),  # grazing the roof plane
        ([-1, 0, -20], [-1, 0, 5], False),  # axis-parallel, vertical beside it
        ([5, 5, -20], [5, 5, 5], True),  # axis-parallel, vertical through it
        ([5, 5, -20], [5, 5, -12], False),  # stops above the roof
        ([-10, -10, -30], [10, 10, 0], True),  # diagonal down through the roof
        ([-10, -10, -30], [-1, -1, 0], False),  # lands in front of it
    ],
)
def test_slab_cases(p0, p1, blocked):
    lo, hi = _one_box([0, 0, -10], [10, 10, 0])
    got = segments_hit_boxes(np.array([p0], float), np.array([p1], float), lo, hi)
    assert bool(got[0]) is blocked


def test_slab_matches_dense_sampling():
    rng = np.random.default_rng(5)
    lo = rng.uniform(-50, 30, (20, 3)) * [1, 1, 0] + [0, 0, -40]
    lo[:, 2] = -rng.uniform(5, 40, 20)
    hi = lo + rng.uniform(5, 20, (20, 3))
    hi[:, 2] = 0.0
    p0 = rng.uniform(-80, 80, (300, 3))
    p0[:, 2] = -rng.uniform(0, 60, 300)
    p1 = rng.uniform(-80, 80, (300, 3))
    p1[:, 2] = -rng.uniform(0, 60, 300)
    got = segments_hit_boxes(p0, p1, lo, hi)
    s = np.linspace(0, 1, 4001)[None, :, None]
    pts = p0[:, None, :] + s * (p1 - p0)[:, None, :]  # (K, S, 3)
    inside = ((pts[:, :, None, :] > lo) & (pts[:, :, None, :] < hi)).all(-1).any(-1).any(-1)
    # sampling can only miss thin crossings: where it sees a hit, so must the slab test
    assert np.all(got[inside])
    assert np.mean(got == inside) > 0.98


def test_city_line_of_sight(city):
    b = 0  # a building: look across it at ground level and from high above
    lo, hi = city.box_min_ned_m[b], city.box_max_ned_m[b]
    mid_n = 0.5 * (lo[0] + hi[0])
    west = np.array([mid_n, lo[1] - 10.0, -1.0])
    east = np.array([mid_n, hi[1] + 10.0, 0.0])
    assert not city.line_of_sight(west, east)
    above = np.array([mid_n, lo[1] - 10.0, -200.0])
    assert city.line_of_sight(above, east + [0.0, 0.0, -150.0])  # both ends above the roofs
    many = city.line_of_sight_many(above, np.stack([east, west]))
    assert many.shape == (2,) and many.dtype == bool
    assert many[1]  # straight down next to the wall


def _random_segments(rng, k):
    """Segments from the air to the ground and across the city, some touching box faces exactly."""
    p0 = rng.uniform(-120, 120, (k, 3))
    p0[:, 2] = -rng.uniform(0, 120, k)
    p1 = rng.uniform(-120, 120, (k, 3))
    p1[:, 2] = rng.choice([0.0, -20.0, -60.0], k)
    return p0, p1


def test_compiled_slab_test_is_the_numpy_one(city):
    """Random segments over the city, many ending exactly on box faces and street lines."""
    rng = np.random.default_rng(8)
    lo, hi = city.box_min_ned_m, city.box_max_ned_m
    p0, p1 = _random_segments(rng, 3000)
    p1[:300, :2] = np.round(p1[:300, :2] / 5.0) * 5.0  # ends on box faces and street lines
    p0[300:400, :2] = np.round(p0[300:400, :2] / 5.0) * 5.0  # starts on them
    expected = reference_segments_hit_boxes(p0, p1, lo, hi)
    np.testing.assert_array_equal(segments_hit_boxes(p0, p1, lo, hi), expected)
    assert 0.05 < expected.mean() < 0.95
    uav = np.array([13.0, -41.0, -100.0])  # one start for all, as the camera and the tracker call it
    one = reference_segments_hit_boxes(uav, p1, lo, hi)
    np.testing.assert_array_equal(segments_hit_boxes(uav, p1, lo, hi), one)
    np.testing.assert_array_equal(city.line_of_sight_many(uav, p1), ~one)
    np.testing.assert_array_equal(city.line_of_sight_many(p0, p1), ~expected)
    for k in range(0, 400, 2):  # one and two segments at a time
        np.testing.assert_array_equal(city.line_of_sight_many(uav, p1[k : k + 1]), ~one[k : k + 1])
        np.testing.assert_array_equal(city.line_of_sight_many(p0[k : k + 2], p1[k : k + 2]), ~expected[k : k + 2])
        assert city.line_of_sight(p0[k], p1[k]) is not bool(expected[k])


def test_axis_parallel_segments(city):
    rng = np.random.default_rng(9)
    p0, p1 = _random_segments(rng, 500)
    p1[::2, 0] = p0[::2, 0]  # no north motion on every other segment ...
    p1[::3, :2] = p0[::3, :2]  # ... and vertical ones
    p1[::5, 2] = p0[::5, 2]  # ... and level ones
    lo, hi = city.box_min_ned_m, city.box_max_ned_m
    expected = reference_segments_hit_boxes(p0, p1, lo, hi)
    np.testing.assert_array_equal(segments_hit_boxes(p0, p1, lo, hi), expected)
    np.testing.assert_array_equal(city.line_of_sight_many(p0, p1), ~expected)


def test_random_boxes_against_the_numpy_slab_test():
    """Overlapping boxes of any size, segments anywhere (including inside boxes)."""
    rng = np.random.default_rng(10)
    lo = rng.uniform(-60, 40, (40, 3))
    hi = lo + rng.uniform(0.5, 30, (40, 3))
    p0 = rng.uniform(-80, 80, (2000, 3))
    p1 = rng.uniform(-80, 80, (2000, 3))
    p1[:200] = np.round(p1[:200])  # some on faces of boxes with integer corners below
    lo[:10], hi[:10] = np.round(lo[:10]), np.round(hi[:10]) + 1.0
    expected = reference_segments_hit_boxes(p0, p1, lo, hi)
    assert 0.2 < expected.mean() < 0.98
    np.testing.assert_array_equal(segments_hit_boxes(p0, p1, lo, hi), expected)


@pytest.mark.parametrize(
    "p0,p1,blocked",
    [
        ([0, -5, -5], [0, 15, -5], False),  # along a wall, in its plane
        ([0, -5, -15], [0, 15, 5], False),  # diagonally in a wall's plane
        ([1e-9, -5, -5], [1e-9, 15, -5], True),  # just inside the wall
        ([-5, 5, -5], [5, -5, -5], False),  # through the corner edge exactly
        ([-5, 5 + 1e-7, -5], [5, -5 + 1e-7, -5], False),  # cuts the corner for less than 1 um
        ([-5, 5 + 1e-5, -5], [5, -5 + 1e-5, -5], True),  # ... for 14 um
        ([5, 5, -5], [50, 50, -50], True),  # starts inside
        ([5, 5, -5], [6, 6, -6], True),  # starts and ends inside
        ([5, 5, -5], [5, 5, -5], False),  # zero length, inside
        ([50, 5, -5], [50, 5, -5], False),  # zero length, outside
        ([10, 5, -5], [20, 5, -5], False),  # starts on a face, leaves
        ([-5, 5, -5], [0, 5, -5], False),  # ends on a face
        ([np.nan, 5, -5], [20, 5, -5], False),  # NaN never blocks
        ([-5, 5, -5], [15, 5, np.nan], False),
    ],
)
def test_slab_edge_cases(p0, p1, blocked):
    lo, hi = _one_box([0, 0, -10], [10, 10, 0])
    p0, p1 = np.array([p0], float), np.array([p1], float)
    assert bool(reference_segments_hit_boxes(p0, p1, lo, hi)[0]) is blocked
    assert bool(segments_hit_boxes(p0, p1, lo, hi)[0]) is blocked


def test_no_buildings_and_no_segments(city):
    p0, p1 = _random_segments(np.random.default_rng(11), 20)
    none = np.zeros((0, 3))
    np.testing.assert_array_equal(segments_hit_boxes(p0, p1, none, none), np.zeros(20, bool))
    assert city.line_of_sight_many(p0[0], none).shape == (0,)
    assert segments_hit_boxes(none, none, city.box_min_ned_m, city.box_max_ned_m).shape == (0,)


def test_bad_shapes_are_refused(city):
    p0, p1 = _random_segments(np.random.default_rng(12), 5)
    with pytest.raises(ValueError, match="starts"):
        city.line_of_sight_many(p0[:2], p1)
    with pytest.raises(ValueError, match="starts"):
        city.line_of_sight_many(p0[0], p1[:, :2])
    with pytest.raises(ValueError, match="boxes"):
        segments_hit_boxes(p0, p1, city.box_min_ned_m, city.box_max_ned_m[:3])
