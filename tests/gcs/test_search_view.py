"""The view geometry of the road search (gcs.search_view): the camera's view test against the
pinhole projection point by point, and the search aim's clusters against brute force."""

import math

import numpy as np
import pytest

from gcs import search_view as sv
from gcs.pose_history import ReportedPose
from gcs.road_search import RoadNetwork
from gcs.sensor_manager import CameraGeometry
from mission.scenario import load_scenario
from vehicle_sim.world import City

CAMERA = CameraGeometry(math.radians(40), 640, 480, 250.0)


def _city_points(seed, count=600):
    """The default city and ``count`` random points on its streets."""
    city = City(load_scenario().city)
    net = RoadNetwork.from_graph(city.roads)
    rng = np.random.default_rng(seed)
    a, b = net.directed_edges[rng.integers(len(net.directed_edges), size=count)].T
    return city, net.point_ne(a, b, rng.random(count) * net.length_m(a, b))


def test_hypothesis_aim_point_takes_the_heaviest_reachable_cluster():
    p = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0], [120.0, 0.0], [1000.0, 0.0]])
    w = np.array([0.2, 0.2, 0.2, 0.3, 0.1 + 0.0])
    aim, mass = sv.hypothesis_aim_point(p, w, np.array([60.0, 0.0, -100.0]), CAMERA, None)
    np.testing.assert_allclose(aim, [5.0 / 3.0, 5.0 / 3.0])
    assert mass == pytest.approx(0.6)
    assert sv.hypothesis_aim_point(p[4:], w[4:], np.array([0.0, 0.0, -100.0]), CAMERA, None) is None


def _reference_reachable(points_ne_m, p_uav_ned_m, camera, los):
    """reachable's numpy formulation: the row norms of ``ground - p_uav``, then the line of sight
    of the points in range."""
    ground = np.column_stack([points_ne_m, np.zeros(len(points_ne_m))])
    slant = sv.row_norms(ground - p_uav_ned_m)
    reach = slant <= camera.max_range_m
    if los is not None and reach.any():
        reach[reach] = los(p_uav_ned_m, ground[reach])
    return reach, slant


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reachable_equals_the_row_norms_and_line_of_sight(seed):
    city, points = _city_points(seed)
    rng = np.random.default_rng(seed)
    for los in (city.line_of_sight_many, None):
        for _ in range(10):
            p_uav = np.array([*points[rng.integers(len(points))] + rng.normal(0.0, 80.0, 2),
                              -rng.uniform(50.0, 150.0)])
            got = sv.reachable(points, p_uav, CAMERA, los)
            expected = _reference_reachable(points, p_uav, CAMERA, los)
            for g, e in zip(got, expected):
                np.testing.assert_array_equal(g, e)
            assert got[0].any() and not got[0].all()
    reach, slant = sv.reachable(np.zeros((0, 2)), np.array([0.0, 0.0, -100.0]), CAMERA, None)
    assert reach.shape == slant.shape == (0,)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_camera_view_mask_equals_the_pinhole_projection_point_by_point(seed):
    city, points = _city_points(seed)
    rng = np.random.default_rng(seed)
    for _ in range(10):
        pose = ReportedPose.from_gimbal_angles(0.0, np.array([*rng.uniform(-300, 300, 2), -100.0]), np.zeros(3),
                            *rng.normal(0.0, 0.1, 2), rng.uniform(-math.pi, math.pi),
                            rng.uniform(-math.pi, math.pi), -rng.uniform(0.3, 1.5))
        got = sv.camera_view_mask(points, pose, CAMERA, city.line_of_sight_many, 0.9)
        rot = pose.rot_ned_from_camera
        f = CAMERA.focal_length_px
        for p, seen in zip(points, got):
            ground = np.array([p[0], p[1], 0.0])
            x, y, z = rot.T @ (ground - pose.p_ned_m)
            expected = (z > 1e-6 and abs(f * x / z) <= 0.9 * 320 and abs(f * y / z) <= 0.9 * 240
                        and np.linalg.norm(ground - pose.p_ned_m) <= CAMERA.max_range_m
                        and city.line_of_sight(pose.p_ned_m, ground))
            assert bool(seen) == bool(expected)


def _view_mask_of_every_point(points_ne_m, pose, camera, los, margin):
    """camera_view_mask's tests on every point at once (no range-first subset)."""
    ground = np.column_stack([points_ne_m, np.zeros(len(points_ne_m))])
    rel = ground - pose.p_ned_m
    rel_cam = rel @ pose.rot_ned_from_camera
    depth = rel_cam[:, 2]
    ahead = depth > 1e-6
    half = np.array([margin * 0.5 * camera.image_width_px, margin * 0.5 * camera.image_height_px])
    pixel = camera.focal_length_px * rel_cam[:, :2] / np.where(ahead, depth, 1.0)[:, None]
    mask = (ahead & (np.abs(pixel) <= half).all(axis=1)
            & (np.linalg.norm(rel, axis=1) <= camera.max_range_m))
    mask[mask] = los(pose.p_ned_m, ground[mask])
    return mask


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_camera_view_mask_of_the_points_in_range_equals_every_point_tested(seed):
    city, points = _city_points(seed)
    rng = np.random.default_rng(seed)
    for _ in range(20):
        # over a hypothesis, looking down at it: many points in range, some in view
        p_uav = np.array([*points[rng.integers(len(points))] + rng.normal(0.0, 50.0, 2), -100.0])
        pose = ReportedPose.from_gimbal_angles(0.0, p_uav, np.zeros(3), *rng.normal(0.0, 0.1, 2),
                            rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi),
                            -rng.uniform(0.5, 1.5))
        got = sv.camera_view_mask(points, pose, CAMERA, city.line_of_sight_many, 0.9)
        np.testing.assert_array_equal(
            got, _view_mask_of_every_point(points, pose, CAMERA, city.line_of_sight_many, 0.9))


def test_heaviest_cluster_equals_brute_force_distances():
    rng = np.random.default_rng(4)
    for _ in range(20):
        p = rng.uniform(-200.0, 200.0, (60, 2))
        w = rng.random(60)
        radius = rng.uniform(10.0, 80.0, 60)
        inside = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2) <= radius[:, None]
        np.testing.assert_array_equal(sv.heaviest_cluster(p, w, radius), inside[np.argmax(inside @ w)])
        inside = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2) <= 40.0
        np.testing.assert_array_equal(sv.heaviest_cluster(p, w, 40.0), inside[np.argmax(inside @ w)])


def _gram_heaviest_cluster(p, w, radius):
    """The numpy formulation the kernel replaced: squared distances |a|^2 + |b|^2 - 2 a.b."""
    radius = np.asarray(radius, float)
    radius2 = (radius * radius)[:, None] if radius.ndim else float(radius * radius)
    sq = np.add.reduce(p * p, axis=1)
    twice_dot = p @ p.T
    twice_dot *= 2.0
    d2 = np.add.outer(sq, sq)
    d2 -= twice_dot
    inside = d2 <= radius2
    return inside[int(np.argmax(inside @ w))]


@pytest.mark.parametrize("count", [1, 2, 7, 50, 128, 300])
def test_heaviest_cluster_equals_the_gram_formulation(count):
    rng = np.random.default_rng(count)
    for _ in range(10):
        p = rng.uniform(-300.0, 300.0, (count, 2))
        w = rng.random(count)
        for radius in (rng.uniform(10.0, 80.0, count), 40.0):
            np.testing.assert_array_equal(sv.heaviest_cluster(p, w, radius), _gram_heaviest_cluster(p, w, radius))


@pytest.mark.parametrize("count", [40, 128, 200])
def test_heaviest_cluster_decides_grid_pairs_on_the_radius_as_the_gram_formulation(count):
    # hypotheses on a 5 m grid far from the origin: many pairs exactly 40 m apart, each decided
    # by the rounding of the Gram formula, which the kernel must reproduce
    rng = np.random.default_rng(count)
    for _ in range(10):
        p = rng.integers(-12, 12, (count, 2)) * 5.0 + np.array([1234.5, -987.5])
        w = rng.random(count)
        on_radius = np.isclose(np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1)), 40.0)
        assert on_radius.any()
        for row in range(0, count, 7):
            ws = np.where(np.arange(count) == row, 1e3, w)  # every row's cluster wins once
            np.testing.assert_array_equal(sv.heaviest_cluster(p, ws, 40.0), _gram_heaviest_cluster(p, ws, 40.0))


def test_gram_matrix_equals_the_product_with_the_transpose():
    # the same BLAS call as ``p @ p.T`` (its tail blocks round differently from a general
    # product): every size up to past two 128-row blocks, random and street-grid points
    rng = np.random.default_rng(9)
    for count in range(1, 300):
        grid = rng.integers(-12, 12, (count, 2)) * 5.0 + np.array([1234.5, -987.5])
        for p in (rng.uniform(-500.0, 500.0, (count, 2)), grid, grid + rng.normal(0.0, 1e-3, (count, 2))):
            gram = sv.gram_matrix(p)
            assert gram.flags.c_contiguous and gram.shape[1] % 2 == 1
            np.testing.assert_array_equal(gram[:, :count], p @ p.T)


def test_camera_view_mask_edge_cases():
    pose = ReportedPose.from_gimbal_angles(0.0, np.array([0.0, 0.0, -100.0]), np.zeros(3), 0.0, 0.0, 0.0, 0.0, -math.pi / 2)

    def no_query(p_from, p_to):
        raise AssertionError("line of sight asked for points out of view")

    assert sv.camera_view_mask(np.zeros((0, 2)), pose, CAMERA, no_query).shape == (0,)
    # straight below: in view; out of range (250 m slant); behind the camera at the image's edge
    far = np.array([[0.0, 0.0], [0.0, 300.0]])
    np.testing.assert_array_equal(sv.camera_view_mask(far[1:], pose, CAMERA, no_query), [False])
    np.testing.assert_array_equal(sv.camera_view_mask(far, pose, CAMERA, None), [True, False])
    # the image's half width at 100 m depth: 100 tan(20 deg) east of the nadir (x right = east)
    edge_m = 100.0 * math.tan(math.radians(20.0))
    inside = np.array([[0.0, edge_m * 0.999], [0.0, edge_m * 1.001], [0.0, -edge_m * 0.999]])
    np.testing.assert_array_equal(sv.camera_view_mask(inside, pose, CAMERA, None), [True, False, True])
    np.testing.assert_array_equal(sv.camera_view_mask(inside, pose, CAMERA, None, 0.9), [False, False, False])
    looking_up = ReportedPose.from_gimbal_angles(0.0, np.array([0.0, 0.0, -100.0]), np.zeros(3), 0.0, 0.0, 0.0, 0.0, math.pi / 2)
    np.testing.assert_array_equal(sv.camera_view_mask(far[:1], looking_up, CAMERA, None), [False])


def test_heaviest_cluster_edge_cases():
    assert sv.heaviest_cluster(np.zeros((0, 2)), np.zeros(0), 40.0).shape == (0,)
    one = sv.heaviest_cluster(np.array([[3.0, 4.0]]), np.array([0.2]), 1.0)
    np.testing.assert_array_equal(one, [True])
    # two equal clusters 100 m apart: the first centre wins the tie
    p = np.array([[0.0, 0.0], [10.0, 0.0], [100.0, 0.0], [110.0, 0.0]])
    np.testing.assert_array_equal(sv.heaviest_cluster(p, np.full(4, 0.25), 20.0), [True, True, False, False])
    # a point exactly on the radius (integer coordinates: the distance is exact) is a member
    p = np.array([[0.0, 0.0], [30.0, 40.0], [0.0, -50.0 - 1e-9]])
    members = sv.heaviest_cluster(p, np.array([0.5, 0.3, 0.2]), 50.0)
    np.testing.assert_array_equal(members, [True, True, False])
