"""Readying the compiled (numba) kernels before a real-time loop needs them.

numba compiles a kernel at its first call for each combination of argument types (dtype, rank,
layout, read-only or not), or loads that compilation from its cache on disk (``__pycache__``
beside the source, invalidated whenever the source file changes). Loading takes milliseconds;
compiling takes seconds per kernel. A live tracker that met a new combination inside its loop
would stall for the whole of a short run, so :class:`gcs.tracker.TrackerNode` calls
:func:`warm_up` when it is built (before the tracker reports that it is up): every kernel of the
tracker's path is called once with the argument types that path passes - the filters', fusion's
and the planners' kernels directly, the road search's through its public methods on a one-block
road network, the messages' through :func:`protocol.kernel_warmup.warm_up`. Afterwards, each call
is one dispatch to a compiled kernel (a few microseconds for all of them; about 0.3 s in a fresh
process that loads them from the cache; tens of seconds on a cold cache, once per checkout).

The types used here are those the wrappers produce (``tests/gcs/test_kernel_warmup.py`` runs
the tracker's paths and checks that none adds a compilation); the values are arbitrary.
"""

from __future__ import annotations

import numpy as np

from gcs import fusion, path_planner, sensor_manager, target_model
from gcs.pose_history import ReportedPose
from gcs.road_search import RoadHypotheses, RoadNetwork, RoadSearchConfig
from gcs.search_view import camera_view_mask, heaviest_cluster, reachable
from gcs.sensor_manager import CameraGeometry
from protocol import kernel_warmup as protocol_kernels
from mission.frames import rot_ned_from_body
from mission.city_map import Building, CityMap, Street


def _read_only(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def warm_up() -> None:
    """Compile, or load from numba's cache, every kernel for the tracker's argument types."""
    x, P = np.array([100.0, 50.0, 3.0, -2.0, 150.0]), np.eye(5)
    p_uav, v_uav = _read_only(np.array([0.0, 0.0, -100.0])), _read_only(np.array([12.0, 0.0, 0.0]))
    los = _read_only(np.array([0.6, 0.0, 0.8]))
    # filters (gcs.estimation): prediction, update, out-of-sequence range rate, states
    target_model.predict_interval(x, P, 0.1, p_uav, v_uav, 0.1, 0.5, 0.5, np.inf)
    target_model.predict_intervals(x[None], P[None], np.array([0.1]), p_uav, v_uav, 0.1, 0.5, 0.5, np.inf)  # all
    target_model.ekf_update(x, P, p_uav, _read_only(np.eye(3)), los)
    target_model.range_rate(x, p_uav, v_uav)
    target_model.shared_estimate(x, P)
    target_model.shared_estimates(x[None], P[None])
    target_model.range_from_position(x, P, p_uav, 1.0)  # (the adopted covariance is a block)
    target_model.state_with_range(x[:2].copy(), x[2:4].copy(), np.eye(4), p_uav, 1.0)
    target_model.checked_state_with_range(x[:2].copy(), x[2:4].copy(), np.eye(4), p_uav, 1.0)  # adopt
    # fusion (Algorithm 1): estimates hold read-only arrays
    p_ne, v_ne, cov4 = (_read_only(a) for a in (x[:2].copy(), x[2:4].copy(), np.eye(4)))
    fusion.constant_velocity_prediction(p_ne, v_ne, cov4, 0.1, 0.5)
    fusion.log_abs_det(np.eye(4), 4)
    # path (eqs. 13-17) over the bank's knowledge: covariance blocks of the stacked (K, 4, 4)
    stacked = np.eye(4)[None].repeat(2, axis=0)
    rates = path_planner.variance_rate_coefficients(stacked, 0.25)
    path_planner.two_step_values(np.zeros(2), np.array([[0.0, 100.0], [100.0, 0.0]]), stacked[:, :2, :2],
                                 rates, np.array([1, 2]), 10.0, 13.0, 13.0, 0.05, (1.0, 1.0, 1.0), True,
                                 (1.0, 1.0, 1.0))
    # gimbal: the search pattern's aim point, from one target's rows of the knowledge
    sensor_manager.search_aim_point(np.zeros((1, 2))[0], stacked[0, :2, :2], 30.0, 0)
    _warm_up_road_search()
    protocol_kernels.warm_up()  # the team messages' covariance check and geodetic conversions
    # the mission kernels the tracker calls from Python: the map's line of sight (its read-only
    # buildings, a box and a prism, new points), and the body rotation of the gimbal angles
    _tiny_map().line_of_sight_many(np.array([0.0, 0.0, -100.0]), np.array([[30.0, 30.0, 0.0]]))
    rot_ned_from_body(0.0, 0.0, 0.0)


def _tiny_map() -> CityMap:
    """One street, a box-shaped building and a triangular one."""
    box = np.array([[10.0, 10.0], [10.0, 20.0], [20.0, 20.0], [20.0, 10.0]])
    triangle = np.array([[25.0, 25.0], [25.0, 35.0], [35.0, 25.0]])
    return CityMap([Street(np.array([[0.0, 0.0], [0.0, 50.0]]), 10.0)],
                   [Building(box, 20.0), Building(triangle, 20.0)])


def _warm_up_road_search() -> None:
    """The road hypotheses' kernels (gcs.road_kernels) and the view test's, through the calls
    :class:`gcs.target_search.TargetSearch` makes, on one 100 m block with two targets."""
    corners = _read_only(np.array([[0.0, 0.0], [0.0, 100.0], [100.0, 100.0], [100.0, 0.0]]))  # as the map's
    network = RoadNetwork(corners, [[1, 3], [0, 2], [1, 3], [0, 2]])
    hypotheses = RoadHypotheses(network, 2, RoadSearchConfig(max_hypotheses=8))
    cov4 = np.diag([400.0, 400.0, 4.0, 4.0])
    for k in range(2):
        hypotheses.seed(k, np.array([50.0, 0.0, 0.0, 5.0]), cov4, 5.0)
    hypotheses.propagate(0.1)
    pose = ReportedPose.from_gimbal_angles(0.0, np.array([50.0, 0.0, -100.0]), np.array([13.0, 0.0, 0.0]),
                                           0.0, 0.0, 0.0, 0.0, -1.2)
    camera = CameraGeometry(0.7, 640, 480, 250.0)
    in_view = camera_view_mask(hypotheses.positions(), pose, camera, None, 0.9)
    hypotheses.apply_miss(in_view)
    hypotheses.moments()
    rows = hypotheses.rows(0)  # the aim points' clusters (TargetSearch.path_aim_point)
    heaviest_cluster(hypotheses.positions(rows), hypotheses.w[rows], 40.0)
    hypotheses.seed(1, np.array([50.0, 0.0, 0.0, 5.0]), cov4, 5.0)  # positions of fresh seeds
    hypotheses.positions()
    fresh = hypotheses.positions(hypotheses.rows(0))  # new (writable) points: a re-seed's, the peers' claims
    camera_view_mask(fresh, pose, camera, None, 0.9)
    reachable(fresh, pose.p_ned_m, camera, None)  # the search aims (TargetSearch.aim_point)
