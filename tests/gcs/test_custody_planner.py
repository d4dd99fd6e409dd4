"""One UAV's custody planner (gcs/custody_planner.py): two planners agree on the team's groups from
each other's bids and fly within reach of their own group, its stalest part first."""

from __future__ import annotations

import numpy as np

from gcs.custody import CustodyConfig
from gcs.custody_planner import CustodyPlanner, CustodyView, ViewGeometry, viewpoint_candidates
from gcs.road_search import RoadNetwork

CONFIG = CustodyConfig()
GEOMETRY = ViewGeometry(altitude_m=100.0, orbit_radius_m=40.0, slant_range_m=250.0)
# four targets: two in the west, two in the east, 1 km apart
TARGETS = np.array([[0.0, -520.0], [60.0, -480.0], [0.0, 480.0], [-60.0, 520.0]])
UAVS = {1: np.array([0.0, -600.0]), 2: np.array([0.0, 600.0])}
CANDIDATES = np.array([[0.0, -500.0], [0.0, 0.0], [0.0, 500.0]])


def _near(point, side: str) -> bool:
    """Whether ``point`` sees both targets of a side: within the camera's ground range of each."""
    pair = TARGETS[:2] if side == "west" else TARGETS[2:]
    return bool((np.hypot(*(pair - np.asarray(point)).T) <= GEOMETRY.ground_range_m).all())


def _view(since_s, sigma_m=(30.0, 30.0, 30.0, 30.0)) -> CustodyView:
    return CustodyView(target_ids=(1, 2, 3, 4), where_ne_m=TARGETS, ahead_ne_m=TARGETS,
                       sigma_m=np.asarray(sigma_m, float), since_seen_s=np.asarray(since_s, float))


def _planner(sysid: int) -> CustodyPlanner:
    return CustodyPlanner(sysid, CONFIG, GEOMETRY, CANDIDATES, 13.0, None)


def test_two_planners_agree_on_the_groups_from_each_others_bids():
    planners = {s: _planner(s) for s in UAVS}
    view = _view([10.0, 10.0, 10.0, 10.0])
    for _ in range(3):  # a few plans, each with the other's latest bids
        for s, planner in planners.items():
            peer = {o: p.bids for o, p in planners.items() if o != s and p.bids}
            decision = planner.decide(UAVS[s], view, peer, rebid=True, reconsider=True)
    assert planners[1].group == {1, 2} and planners[2].group == {3, 4}
    assert _near(planners[1].viewpoint_ne_m, "west") and _near(decision.viewpoint_ne_m, "east")


def test_alone_a_planner_keeps_every_target_and_names_the_most_uncertain():
    planner = _planner(1)
    decision = planner.decide(UAVS[1], _view([1.0, 20.0, 40.0, 5.0], (10.0, 50.0, 20.0, 5.0)), {},
                              rebid=True, reconsider=True)
    assert decision.group == {1, 2, 3, 4} and decision.path_target_id == 2


def test_the_viewpoint_is_kept_between_reconsiderations():
    planner = _planner(1)
    first = planner.decide(UAVS[1], _view([0.0, 0.0, 60.0, 60.0]), {}, rebid=True, reconsider=True)
    assert _near(first.viewpoint_ne_m, "east")  # the stale pair, 1 km away, over the fresh one here
    # the west pair is now far staler; not reconsidered, the flight holds its course
    held = planner.decide(UAVS[1], _view([90.0, 90.0, 0.0, 0.0]), {}, rebid=False, reconsider=False)
    np.testing.assert_array_equal(held.viewpoint_ne_m, first.viewpoint_ne_m)
    moved = planner.decide(UAVS[1], _view([90.0, 90.0, 0.0, 0.0]), {}, rebid=True, reconsider=True)
    assert _near(moved.viewpoint_ne_m, "west")


def test_bids_change_only_when_sent_so_the_team_allocates_from_what_it_holds():
    planner = _planner(1)
    planner.decide(UAVS[1], _view([10.0] * 4), {}, rebid=True, reconsider=True)
    sent = dict(planner.bids)
    planner.decide(np.array([0.0, 600.0]), _view([10.0] * 4), {}, rebid=False, reconsider=True)
    assert planner.bids == sent  # moved 1.2 km, but the bids the peers hold are still these
    planner.decide(np.array([0.0, 600.0]), _view([10.0] * 4), {}, rebid=True, reconsider=True)
    assert planner.bids != sent and planner.bids[3] < sent[3]


def test_viewpoint_candidates_are_the_intersections_and_street_midpoints():
    # a square of four intersections, four streets
    network = RoadNetwork(np.array([[0.0, 0.0], [0.0, 100.0], [100.0, 0.0], [100.0, 100.0]]),
                          [[1, 2], [0, 3], [0, 3], [1, 2]])
    points = viewpoint_candidates(network)
    expected = {(0.0, 0.0), (0.0, 100.0), (100.0, 0.0), (100.0, 100.0),
                (0.0, 50.0), (50.0, 0.0), (50.0, 100.0), (100.0, 50.0)}
    assert {tuple(p) for p in points.tolist()} == expected and len(points) == 8
    assert viewpoint_candidates(None).shape == (0, 2)
