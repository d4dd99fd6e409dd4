"""The map as data: the road graph of hand-made streets and line of sight through prisms."""

import numpy as np
import pytest

from mission.city_map import Building, CityMap, Street, road_graph_from_streets, segments_hit_boxes


def _street(*points, width=10.0):
    return Street(np.array(points, float), width)


def test_crossing_streets_meet_at_a_node():
    graph = road_graph_from_streets([_street((0, -100), (0, 100)), _street((-50, 0), (50, 0))])
    nodes = {tuple(np.round(p, 6)) for p in graph.node_ne_m}
    assert nodes == {(0.0, -100.0), (0.0, 100.0), (-50.0, 0.0), (50.0, 0.0), (0.0, 0.0)}
    centre = next(k for k, p in enumerate(graph.node_ne_m) if np.allclose(p, 0.0))
    assert len(graph.neighbors[centre]) == 4 and len(graph.edges) == 4


def test_a_bent_street_that_starts_on_another_joins_it():
    """A T-junction (an end on the other street's middle), a bend, and ends within 0.5 m merged."""
    graph = road_graph_from_streets([_street((0, -100), (0, 100)),
                                     _street((0.3, 40), (80, 40), (80, 120))])
    joint = next(k for k, p in enumerate(graph.node_ne_m) if np.allclose(p, (0.0, 40.0)))
    assert len(graph.neighbors[joint]) == 3  # north-south both ways, and the branch
    assert len(graph.node_ne_m) == 5 and len(graph.edges) == 4


def test_a_rectangle_prism_blocks_as_its_box():
    """The prism test (footprint edges and height) against the box test, random segments."""
    rng = np.random.default_rng(3)
    lo = rng.uniform(-60, 40, (30, 2))
    hi = lo + rng.uniform(1.0, 30, (30, 2))
    heights = rng.uniform(5, 60, 30)
    rings = [np.array([[a[0], a[1]], [a[0], b[1]], [b[0], b[1]], [b[0], a[1]]]) for a, b in zip(lo, hi)]
    rotated = [r[[1, 2, 3, 0]] + 0.0 for r in rings]  # same rectangles, vertices in another order
    p0 = rng.uniform(-80, 80, (4000, 3)) * [1, 1, 0.5] - [0, 0, 40]
    p1 = rng.uniform(-80, 80, (4000, 3)) * [1, 1, 0.5] - [0, 0, 40]
    boxes = (np.c_[lo, -heights], np.c_[hi, np.zeros(30)])
    expected = ~segments_hit_boxes(p0, p1, *boxes)
    # a 5-vertex ring (a vertex on an edge's middle) is not "a box": the prism test runs
    general = [np.insert(r, 1, 0.5 * (r[0] + r[1]), axis=0) for r in rotated]
    street = [_street((-100, 0), (100, 0))]
    for footprints in (rings, general):
        city = CityMap(street, [Building(r, h) for r, h in zip(footprints, heights)])
        got = city.line_of_sight_many(p0, p1)
        assert (got != expected).sum() <= 2  # only grazing cases may differ
    assert CityMap(street, [Building(r, h) for r, h in zip(general, heights)])._is_box.sum() == 0
    assert 0.1 < 1 - expected.mean() < 0.9


def _l_block():
    """An L: [0, 100] x [0, 40] plus [0, 40] x [40, 100] (north, east), 30 m tall; its notch
    [40, 100] x [40, 100] is open."""
    ring = np.array([[0, 0], [100, 0], [100, 40], [40, 40], [40, 100], [0, 100]], float)
    return CityMap([_street((-10, -10), (-10, 200))], [Building(ring, 30.0)])


@pytest.mark.parametrize(("start", "end", "clear"), [
    ((70, 70, -20), (90, 90, -5), True),     # inside the notch, low: no wall
    ((70, 70, -20), (70, 20, -20), False),   # from the notch into the L's arm
    ((70, 70, -5), (20, 70, -5), False),     # through the other arm
    ((70, 70, -35), (20, 20, -35), True),    # above the roof
    ((120, 70, -100), (70, 70, 0), True),    # down into the notch from outside
    ((120, 20, -100), (60, 20, 0), False),   # down onto the arm's roof
    ((20, 120, -100), (20, 80, -31), True),  # ends just above the roof
    ((100, 0, -10), (100, 40, -10), True),   # along the outer wall: grazing, not blocked
])
def test_a_non_convex_prism_by_hand(start, end, clear):
    assert _l_block().line_of_sight(np.array(start, float), np.array(end, float)) is clear


def test_a_vertical_segment_and_nan_and_zero_length():
    city = _l_block()
    assert not city.line_of_sight(np.array([20.0, 20.0, -50.0]), np.array([20.0, 20.0, -10.0]))
    assert city.line_of_sight(np.array([70.0, 70.0, -50.0]), np.array([70.0, 70.0, -10.0]))
    assert city.line_of_sight(np.array([20.0, 20.0, -10.0]), np.array([20.0, 20.0, -10.0]))
    assert city.line_of_sight(np.array([np.nan, 20.0, -10.0]), np.array([20.0, 90.0, -10.0]))


def test_a_map_needs_a_street():
    with pytest.raises(ValueError, match="at least one street"):
        CityMap([], [])
