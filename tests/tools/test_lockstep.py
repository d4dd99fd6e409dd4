"""Lockstep runs: determinism, tlogs, and what cooperation changes."""

import numpy as np
import pytest

from protocol.dialect import register_with_pymavlink
from tools.lockstep import LockstepRun, run_once
from mission.scenario import load_scenario


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


def test_same_seed_same_run(scenario):
    a = run_once(scenario, 5, "cooperative", 10.0)
    b = run_once(scenario, 5, "cooperative", 10.0)
    np.testing.assert_array_equal(a.own_abs_error_m, b.own_abs_error_m)
    np.testing.assert_array_equal(a.own_nees, b.own_nees)


def test_record_shapes(scenario):
    rec = run_once(scenario, 2, "independent", 5.0, sample_period_s=1.0)
    uavs, targets = scenario.uavs.count, scenario.targets.count
    assert rec.own_abs_error_m.shape == (uavs, 5, targets, 2)
    assert rec.team_abs_error_m.shape == (5, targets, 2)
    assert rec.own_nees.shape == (uavs, 5, targets)
    assert np.all(np.isfinite(rec.own_abs_error_m)) and np.all(rec.own_nees >= 0)


def test_team_best_is_no_worse_than_both_uavs_on_average(scenario):
    rec = run_once(scenario, 3, "independent", 20.0)
    # The team's best is per target the UAV with the smallest covariance: on average it is
    # closer to the truth than the average UAV.
    assert rec.team_abs_error_m.mean() <= rec.own_abs_error_m.mean() + 1e-9


def test_independent_trackers_share_nothing(scenario, tmp_path):
    run = LockstepRun(scenario, 4, "independent", tlog_dir=tmp_path)
    for i in range(30):
        run.step(i * 0.1)
    assert run.team_bus.pending() == 0
    assert all(u.team_codec.stats.packets_ok == 0 for u in run.uavs)
    run.close()


def test_tlogs_hold_both_trackers_estimates_and_commands(scenario, tmp_path):
    run_once(scenario, 6, "cooperative", 6.0, tlog_dir=tmp_path)
    mavutil = register_with_pymavlink()
    seen = set()
    conn = mavutil.mavlink_connection(str(tmp_path / "tracker1.tlog"))
    while (msg := conn.recv_match()) is not None:
        seen.add((msg.get_srcSystem(), msg.get_type()))
        if msg.get_type() == "COMMAND_LONG":
            seen.add(("cmd", msg.command))
    conn.close()
    assert {(1, "TARGET_ESTIMATE"), (2, "TARGET_ESTIMATE"), (1, "PATH_OPTIONS"), (2, "GIMBAL_CLAIM")} <= seen
    assert ("cmd", 205) in seen  # MAV_CMD_DO_MOUNT_CONTROL
    assert (1, "COMMAND_INT") in seen  # MAV_CMD_DO_REPOSITION


def test_path_options_and_path_claims_give_the_same_run_in_fewer_messages(scenario):
    """The ranked path targets in one PATH_OPTIONS or one PATH_CLAIM each: the same auction, so
    the same run, number for number; the link carries one path message per decision, not two."""
    import dataclasses

    tracker = dataclasses.replace(scenario.tracker, path_claim_message="PATH_CLAIM")
    claims = dataclasses.replace(scenario, tracker=tracker)
    by_options, by_claims = run_once(scenario, 3, "cooperative", 20.0), run_once(claims, 3, "cooperative", 20.0)
    for name in ("own_abs_error_m", "team_abs_error_m", "own_nees", "own_gospa_m"):
        np.testing.assert_array_equal(getattr(by_options, name), getattr(by_claims, name))
    assert by_options.path_conflicts == by_claims.path_conflicts
    options_sent = by_options.extra["team_link"]["bytes_sent"]
    claims_sent = by_claims.extra["team_link"]["bytes_sent"]
    assert "PATH_CLAIM" not in options_sent and "PATH_OPTIONS" not in claims_sent
    decisions = 2 * 200  # two trackers, a decision every 0.1 s for 20 s (and the first at 0 s)
    sent, rest = divmod(options_sent["PATH_OPTIONS"], 83)  # 83-byte frames
    assert rest == 0 and decisions <= sent <= decisions + 2
    # two options a decision, frames of 39-41 bytes (MAVLink 2 cuts a payload's trailing zeros)
    assert 2 * 39 * sent <= claims_sent["PATH_CLAIM"] <= 2 * 41 * sent


def test_unknown_method_is_refused(scenario):
    with pytest.raises(ValueError, match="method"):
        LockstepRun(scenario, 1, "telepathic")


def test_run_record_counts_search_starts(scenario):
    rec = run_once(scenario, 1, "cooperative", 20.0)
    starts = rec.extra["search_starts"]
    assert len(starts) == scenario.uavs.count
    # five cued targets, two cameras: some target goes unobserved and is searched for
    assert all(s["seeded"] >= 1 for s in starts)
    outcomes = rec.extra["filter_outcomes"]
    assert sum(o.get("ACCEPTED", 0) for o in outcomes) > 0


@pytest.mark.parametrize("duration_s", [0.0, 0.2, float("nan")])
def test_run_shorter_than_one_sample_is_refused_and_closes_its_logs(scenario, tmp_path, duration_s):
    run = LockstepRun(scenario, 1, "cooperative", tlog_dir=tmp_path)
    with pytest.raises(ValueError, match="shorter than one sample period"):
        run.run(duration_s)
    assert all(u.tlog.closed for u in run.uavs)


def test_the_ground_station_link_is_dropped_unencoded(scenario, tmp_path):
    from protocol.codec import Codec, sender
    from protocol.tlog import read_tlog_messages

    run = LockstepRun(scenario, 6, "cooperative", tlog_dir=tmp_path)
    for i in range(21):  # the trackers publish their tracks for a ground station at 0, 1 and 2 s
        run.step(i * 0.1)
    run.close()
    uav = run.uavs[0]
    sent = [msg for _, msg in read_tlog_messages(tmp_path / "tracker1.tlog", Codec(255, 190))
            if sender(msg) == (1, 191) and msg.get_type() != "RUN_MANIFEST"]
    assert not [msg for msg in sent if msg.get_type() == "ADSB_VEHICLE"]
    # every frame the tracker's codecs encoded is in its tlog: nothing was encoded for the ground station
    assert len(sent) == uav.tracker_codec.stats.packets_sent + uav.team_codec.stats.packets_sent


def test_the_assignment_to_the_truth_is_recorded_and_agrees_with_the_ids(scenario):
    """Where a target is matched to its own track (identities known), the error through GOSPA's
    assignment is nearly always the id-based error (the two differ only where the optimal
    assignment swaps two near targets that CLEAR MOT's matches keep); a UAV's tracks are its 5
    cued ones, reported (assigned or false) or not."""
    rec = run_once(scenario, 2, "cooperative", 10.0)
    uavs, samples, targets = rec.own_nees.shape
    assert rec.own_matched_track.shape == (uavs, samples, targets)
    assert rec.own_assigned_abs_error_m.shape == (uavs, samples, targets, 2) and rec.own_false_tracks.shape == (uavs, samples)
    own = rec.own_matched_track == np.arange(1, targets + 1)
    assert own.mean() > 0.9
    same = (rec.own_assigned_abs_error_m == rec.own_abs_error_m).all(axis=-1)
    assert same[own].mean() > 0.95
    assigned = (~np.isnan(rec.own_assigned_abs_error_m[..., 0])).sum(axis=2)
    np.testing.assert_array_equal(assigned + rec.own_false_tracks + rec.own_unreported_tracks, targets)
