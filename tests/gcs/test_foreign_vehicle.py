"""A tracker flies a vehicle it did not write (tests/foreign_vehicle.py, stock pymavlink
messages) over a hand-made map, briefed by a cue file's document: it reads the vehicle's camera
from CAMERA_INFORMATION, geolocates the target and commands the vehicle."""

import dataclasses

import numpy as np
import pytest

from gcs.config import tracker_setup
from gcs.tracker import Link, TrackerNode
from gcs.unnamed_detections import DELETE_UNSEEN_S
from mission.cue import Cue
from mission.geojson_map import parse_map
from mission.scenario import OriginConfig, load_scenario
from protocol.codec import Codec
from protocol.dialect import mavlink_module
from protocol.messages import CooptrackMode
from protocol.units import GeoOrigin
from tests.foreign_vehicle import HAND_MAP, ORIGIN, ScriptedVehicle, cue_document, target_position

MAV = mavlink_module()


def _node(mode=CooptrackMode.INDEPENDENT, detector_names=True) -> TrackerNode:
    scenario = load_scenario()
    scenario = dataclasses.replace(scenario, origin=OriginConfig(*ORIGIN), sensor_model=dataclasses.replace(
        scenario.sensor_model, detector_names=detector_names))
    origin = GeoOrigin(*ORIGIN)
    cue = Cue.from_document(cue_document(), origin)
    city = parse_map(HAND_MAP, origin).city
    return TrackerNode(tracker_setup(scenario, cue, city, 1, mode, MAV))


def fly(node: TrackerNode, vehicle: ScriptedVehicle, duration_s: float, step_s: float = 0.1,
        sent: list | None = None):
    """Vehicle and tracker in lockstep, every message through real MAVLink bytes; returns the
    tracker's estimate error of target 7 (m) at every step (NaN while it has no track of it).
    ``sent`` collects what the tracker sends on every link."""
    to_tracker, to_vehicle = (Codec(1, 1), Codec(255, 190)), (Codec(1, 191), Codec(200, 1))
    errors = []
    for i in range(1, int(round(duration_s / step_s)) + 1):
        t_s = i * step_s
        for msg in vehicle.step(step_s):
            node.handle(to_tracker[1].feed(to_tracker[0].encode(msg), end_of_packet=True)[0], Link.VEHICLE, t_s)
        for out in node.tick(t_s):
            if sent is not None:
                sent.append(out)
            if out.link is Link.VEHICLE:
                command = to_vehicle[1].feed(to_vehicle[0].encode(out.message), end_of_packet=True)[0]
                for reply in vehicle.handle(command):
                    node.handle(to_tracker[1].feed(to_tracker[0].encode(reply), end_of_packet=True)[0],
                                Link.VEHICLE, t_s)
        if 7 not in node.tracks.filters:
            errors.append(np.nan)
            continue
        estimate = node.tracks.own_estimate(7)
        errors.append(float(np.hypot(*(estimate.p_ne - target_position(vehicle.t_s)))))
    return np.array(errors)


@pytest.fixture(scope="module")
def flown():
    node, vehicle = _node(), ScriptedVehicle(MAV)
    return node, vehicle, fly(node, vehicle, 90.0)


def test_the_tracker_takes_the_vehicle_s_camera(flown):
    node, vehicle, _ = flown
    assert node.setup.f_px == pytest.approx(vehicle.f_px, rel=1e-6)  # not the scenario's 879 px
    assert (node.setup.camera.image_width_px, node.setup.camera.image_height_px) == (800, 600)
    assert node.setup.camera.max_range_m == 250.0  # the range is the tracker's own configuration
    assert node.camera_query.requests == 1


def test_the_tracker_geolocates_the_target_and_commands_the_vehicle(flown):
    node, vehicle, errors = flown
    assert vehicle.repositions > 0 and vehicle.mount_commands > 20
    assert node.tracks.filters[7].last_observed_s is not None
    assert errors[-300:].mean() < 10.0, errors[-300:].mean()  # the last 30 s
    assert np.hypot(*(vehicle.p_ne - target_position(vehicle.t_s))) < 250.0  # it kept the target in reach


def test_a_target_not_in_the_cue_is_tracked_from_its_first_detection():
    """The cue names another target (id 3); target 7 starts untracked, then is found."""
    scenario = dataclasses.replace(load_scenario(), origin=OriginConfig(*ORIGIN))
    origin = GeoOrigin(*ORIGIN)
    document = cue_document()
    document["targets"][0]["id"] = 3
    document["targets"][0]["lat_deg"] += 0.003  # somewhere else in the city
    node = TrackerNode(tracker_setup(scenario, Cue.from_document(document, origin),
                                     parse_map(HAND_MAP, origin).city, 1, CooptrackMode.COOPERATIVE, MAV))
    assert node.tracks.target_ids == (3,) and 7 not in node.tracks.filters
    vehicle = ScriptedVehicle(MAV, mount_pitch_deg=-30.0, mount_yaw_deg=40.0)  # looking at Main Street
    sent = []
    errors = fly(node, vehicle, 60.0, sent=sent)
    errors = errors[np.isfinite(errors)]
    shared = {o.message.target_id for o in sent if o.link is Link.TEAM and o.message.get_type() == "TARGET_ESTIMATE"}
    assert node.tracks.target_ids == (3, 7) and node.tracks.outcomes.get("STARTED") == 1
    assert 7 in node.team.target_ids and shared == {3, 7}  # its estimates go to the team too
    assert len(node.search.target_ids) == 2 and node.search.hypotheses.target_count == 2
    assert errors.size > 100 and np.mean(errors[-100:]) < 10.0, errors[-100:]


def test_a_cooperating_tracker_s_stages_take_the_vehicle_s_camera():
    node, vehicle = _node(CooptrackMode.COOPERATIVE), ScriptedVehicle(MAV)
    fly(node, vehicle, 3.0)
    assert node.setup.f_px == pytest.approx(vehicle.f_px, rel=1e-6)
    assert node.team_fusion.setup is node.setup and node.search.camera is node.setup.camera
    assert node.setup.camera.image_width_px == vehicle.image_w_px


@pytest.mark.parametrize("clutter_per_frame", [0.0, 0.1])
def test_detections_without_identity_are_associated_to_the_cued_track(clutter_per_frame):
    """The detector names nothing (id 65535) and, in the second case, adds a false alarm every
    tenth frame (issue 18's rate): global nearest neighbour gives the target's detections to the cued track 7,
    and false alarms, which do not repeat, start no track (or a few that lead nowhere)."""
    node = _node(detector_names=False)
    vehicle = ScriptedVehicle(MAV, reported_id=65535, clutter_per_frame=clutter_per_frame)
    errors = fly(node, vehicle, 90.0)
    assert node.namer.assigned > 500, (node.namer.assigned, node.namer.unassigned)
    assert errors[-300:].mean() < 10.0, errors[-300:].mean()
    started = [t for t in node.tracks.target_ids if t != 7]
    if clutter_per_frame == 0.0:
        assert started == [] and node.namer.unassigned < 0.05 * node.namer.assigned
    else:
        assert node.namer.unassigned > 50 and node.namer.tentative.dropped > 40
        assert len(node.namer.started) <= 0.02 * node.namer.unassigned, (node.namer.started, node.namer.unassigned)
        # a false alarm's track, unseen for DELETE_UNSEEN_S, is deleted: none left unseen that long
        deleted = [t for t in node.namer.started if t not in node.tracks.filters]
        assert node.tracks.outcomes.get("DELETED", 0) == len(deleted)
        for t in started:
            assert node.now_s - node.tracks.filters[t].last_observed_s <= DELETE_UNSEEN_S + 0.2
        assert set(node.search.target_ids) - set(node.tracks.target_ids) == set(deleted)


def test_a_detector_that_names_targets_gives_its_unnamed_detections_to_no_named_track():
    """[sensor_model] detector_names = true: the unnamed detections of target 7 are something
    the detector does not know, so they start a track of their own rather than feed track 7."""
    node = _node()
    fly(node, ScriptedVehicle(MAV, reported_id=65535), 30.0)
    assert node.namer.assigned > 0 and node.namer.started == [20100]
    assert node.tracks.filters[7].last_observed_s is None  # the cued track took none of them


def _uncued_node(sysid: int) -> TrackerNode:
    """A cooperating tracker whose cue names another target (id 3) and whose detector names
    nothing: target 7 is a track it starts from detections, with an id of its own block."""
    scenario = load_scenario()
    scenario = dataclasses.replace(scenario, origin=OriginConfig(*ORIGIN), sensor_model=dataclasses.replace(
        scenario.sensor_model, detector_names=False))
    origin = GeoOrigin(*ORIGIN)
    document = cue_document()
    document["targets"][0]["id"] = 3
    document["targets"][0]["lat_deg"] += 0.003  # somewhere else in the city
    return TrackerNode(tracker_setup(scenario, Cue.from_document(document, origin),
                                     parse_map(HAND_MAP, origin).city, sysid, CooptrackMode.COOPERATIVE, MAV))


def test_two_trackers_that_start_their_own_tracks_of_one_target_pair_them_and_agree_on_its_label():
    """Issue 18's team labels end to end: two trackers, two scripted vehicles, one target no
    cue names; each starts its own track (20100 and 20200), their TARGET_ESTIMATEs (each with
    its own track number) cross the team link as MAVLink bytes, and both settle on the lower
    label, then hold the other's estimate of it for Algorithm 1."""
    nodes = [_uncued_node(1), _uncued_node(2)]
    vehicles = [ScriptedVehicle(MAV, sysid=1, reported_id=65535, mount_pitch_deg=-30.0, mount_yaw_deg=40.0),
                ScriptedVehicle(MAV, sysid=2, reported_id=65535, mount_pitch_deg=-30.0, mount_yaw_deg=40.0,
                                p_ne=np.array([-120.0, -230.0]), rng=np.random.default_rng(8))]
    links = [((Codec(s, 1), Codec(255, 190)), (Codec(s, 191), Codec(200, 1)), Codec(s, 191)) for s in (1, 2)]
    team_rx = Codec(255, 190)
    for i in range(1, 601):
        t_s = i * 0.1
        for node, vehicle, (to_tracker, to_vehicle, team_tx) in zip(nodes, vehicles, links):
            for msg in vehicle.step(0.1):
                node.handle(to_tracker[1].feed(to_tracker[0].encode(msg), end_of_packet=True)[0], Link.VEHICLE, t_s)
        for n, (node, vehicle, (to_tracker, to_vehicle, team_tx)) in enumerate(zip(nodes, vehicles, links)):
            for out in node.tick(t_s):
                if out.link is Link.VEHICLE:
                    command = to_vehicle[1].feed(to_vehicle[0].encode(out.message), end_of_packet=True)[0]
                    for reply in vehicle.handle(command):
                        node.handle(to_tracker[1].feed(to_tracker[0].encode(reply), end_of_packet=True)[0],
                                    Link.VEHICLE, t_s)
                elif out.link is Link.TEAM:
                    heard = team_rx.feed(team_tx.encode(out.message), end_of_packet=True)[0]
                    nodes[1 - n].handle(heard, Link.TEAM, t_s)
    first, second = nodes
    assert first.namer.started[0] == 20100 and second.namer.started[0] == 20200
    assert 20100 in first.tracks.target_ids and 20200 in second.tracks.target_ids
    assert first.labels.label_of(20100) == 20100 and second.labels.label_of(20200) == 20100
    # the second paired its track with the first's (lower label); the first then hears its own
    # label back and resolves the second's estimates by it, with no pairing of its own
    assert second.labels.counters.associated >= 1 and first.labels.counters.associated == 0
    assert [p.source_sysid for p in first.team.peer_estimates(20100, first.now_s, 2.0)] == [2]
    assert [p.source_sysid for p in second.team.peer_estimates(20200, second.now_s, 2.0)] == [1]
    for node, own in ((first, 20100), (second, 20200)):
        error = np.hypot(*(node.tracks.own_estimate(own).p_ne - target_position(vehicles[0].t_s)))
        assert error < 15.0, (node.sysid, error)


def test_a_tracker_whose_track_ids_ran_out_starts_no_track_and_counts_it(caplog):
    """Ids are never reused (a deleted track's label may still be in a peer's hands): once the
    tracker's block is spent, a confirmed candidate starts nothing, counted and logged once."""
    node = _node()
    node.namer._next_id = node.namer._last_id + 1  # as after 100 tracks started
    with caplog.at_level("WARNING", logger="gcs.unnamed_detections"):
        fly(node, ScriptedVehicle(MAV, reported_id=65535), 30.0)
    assert node.namer.started == [] and node.namer.refused > 10
    assert len([r for r in caplog.records if "no track id left" in r.message]) == 1
