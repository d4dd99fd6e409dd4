"""Experiment metrics against hand-computed answers."""

import numpy as np
import pytest

from tools import metrics


def _record(method, own, team, nees, gimbal=(), path=()):
    own = np.asarray(own, float)
    return metrics.RunRecord(
        method=method,
        seed=0,
        times_s=np.arange(own.shape[1], dtype=float),
        own_abs_error_m=own,
        team_abs_error_m=np.asarray(team, float),
        own_nees=np.asarray(nees, float),
        gimbal_conflicts=tuple(gimbal),
        path_conflicts=tuple(path),
    )


def test_nees_bounds_match_design_reference():
    assert metrics.nees_bounds(2, 100) == pytest.approx((1.63, 2.41), abs=0.01)


def test_improvement_pct_matches_paper_table_ii():
    assert metrics.improvement_pct(63.01, 12.78) == pytest.approx(79.7, abs=0.05)
    assert metrics.improvement_pct(0.0, 1.0) == 0.0


def test_table_one_and_two_means():
    # 1 UAV, 2 time steps, 2 targets. Target 1: north 1 and 3 -> 2; east 2 and 2 -> 2.
    # Target 2: north 10 and 20 -> 15; east 0 and 4 -> 2. Average total north = (2 + 15) / 2.
    own = [[[[1, 2], [10, 0]], [[3, 2], [20, 4]]]]
    team = [[[1, 1], [1, 1]], [[1, 1], [3, 3]]]
    nees = [[[2.0, 2.0], [1.0, 3.0]]]
    rec = _record("independent", own, team, nees)
    m = metrics.summarize_method([rec])
    assert m["per_target"][0]["mean_abs_north_m"] == pytest.approx(2.0)
    assert m["per_target"][1]["mean_abs_north_m"] == pytest.approx(15.0)
    assert m["mean_abs_north_m"] == pytest.approx(8.5)
    assert m["mean_abs_east_m"] == pytest.approx(2.0)
    assert m["team_mean_abs_north_m"] == pytest.approx((1 + 1 + 1 + 3) / 4)
    assert m["anees"] == pytest.approx(2.0)


def test_conflict_fractions_and_histogram():
    own = np.ones((1, 1, 3, 2))
    rec = _record(
        "cooperative",
        own,
        np.ones((1, 3, 2)),
        np.ones((1, 1, 3)),
        gimbal=[metrics.ConflictCounts(10, 7, (3, 0, 4), 2)],
        path=[metrics.ConflictCounts(100, 37, (30, 7, 0), 0)],
    )
    m = metrics.summarize_method([rec])
    assert m["gimbal_conflict_fraction"] == pytest.approx(0.7)
    assert m["path_conflict_fraction"] == pytest.approx(0.37)
    assert m["gimbal_conflict_histogram"] == {"per_target": [3, 0, 4], "multi_target": 2}


def test_summary_has_contract_keys():
    rec_i = _record("independent", np.full((2, 3, 5, 2), 50.0), np.ones((3, 5, 2)), np.ones((2, 3, 5)))
    rec_c = _record("cooperative", np.full((2, 3, 5, 2), 10.0), np.ones((3, 5, 2)), np.ones((2, 3, 5)))
    s = metrics.summarize({"independent": [rec_i], "cooperative": [rec_c]}, "default", 100.0, 7)
    assert set(s) >= {"scenario", "runs", "duration_s", "seed", "methods", "improvement_pct"}
    assert s["improvement_pct"]["north"] == pytest.approx(80.0)
    for key in (
        "mean_abs_north_m", "mean_abs_east_m", "per_target", "team_mean_abs_north_m",
        "team_mean_abs_east_m", "anees", "gimbal_conflict_fraction", "path_conflict_fraction",
    ):
        assert key in s["methods"]["cooperative"]


def test_empty_method_is_refused():
    with pytest.raises(ValueError):
        metrics.summarize_method([])


def test_tracker_events_are_averaged_per_uav_and_run():
    own, team, nees = np.ones((2, 3, 5, 2)), np.ones((3, 5, 2)), np.ones((2, 3, 5))
    a, b = _record("cooperative", own, team, nees), _record("cooperative", own, team, nees)
    a.extra.update(filter_outcomes=[{"ACCEPTED": 10}, {"ACCEPTED": 20, "REDETECTED": 2}],
                   search_starts=[{"seeded": 3, "reseeded": 1}, {"seeded": 5, "reseeded": 0}])
    b.extra.update(filter_outcomes=[{"ACCEPTED": 30}, {"ACCEPTED": 40}],
                   search_starts=[{"seeded": 0, "reseeded": 0}, {"seeded": 4, "reseeded": 3}])
    events = metrics.summarize_method([a, b])["tracker_events_per_uav_run"]
    assert events == {"filter.accepted": 25.0, "filter.redetected": 0.5,
                      "search.reseeded": 1.0, "search.seeded": 3.0}
    # with event sharing, what it sent and held back (a run of periodic sharing records {})
    a.extra.update(event_shares=[{"sent": 8, "skipped": 92}, {"sent": 4, "skipped": 96}])
    b.extra.update(event_shares=[{}, {}])
    events = metrics.summarize_method([a, b])["tracker_events_per_uav_run"]
    assert (events["event_share.sent"], events["event_share.skipped"]) == (3.0, 47.0)
    # runs recorded without the counts (records built by hand) give no events, not an error
    assert metrics.summarize_method([_record("cooperative", own, team, nees)])["tracker_events_per_uav_run"] == {}


def test_coverage_by_hand():
    # 2 UAVs, samples at t = 1, 2, 3 s (the first is before COVERAGE_FROM_S), 2 targets
    seen = np.array([[[True, True], [True, False], [False, False]],
                     [[True, True], [False, False], [False, True]]])
    rec = metrics.RunRecord("cooperative", 0, np.array([1.0, 2.0, 3.0]), np.ones((2, 3, 2, 2)),
                            np.ones((3, 2, 2)), np.ones((2, 3, 2)), own_seen=seen)
    c = metrics.coverage_summary([rec])
    # from t = 2 s: the team sees target 1 at 2 s and target 2 at 3 s: 2 of 4 target-samples
    assert c["team"] == pytest.approx(0.5)
    assert c["per_uav"] == pytest.approx([0.25, 0.25])
    assert c["team_holds_0_1_2_3plus"] == pytest.approx([0.0, 1.0, 0.0, 0.0])


def test_gospa_summary_by_hand():
    parts = np.zeros((1, 2, 3))
    parts[0, 0] = (10.0, 50.0, 0.0)
    parts[0, 1] = (20.0, 0.0, 50.0)
    rec = metrics.RunRecord("independent", 0, np.array([1.0, 2.0]), np.ones((1, 2, 1, 2)),
                            np.ones((2, 1, 2)), np.ones((1, 2, 1)), own_gospa_m=parts)
    g = metrics.gospa_summary([rec])
    assert g["mean_m"] == pytest.approx(65.0) and g["vs_time_m"] == pytest.approx([60.0, 70.0])
    assert (g["localisation_m"], g["missed_m"], g["false_m"]) == pytest.approx((15.0, 25.0, 25.0))


def test_team_link_load_by_hand():
    # 2 UAVs over 100 s sent 100 kB of estimates and 25 kB of path claims; 4 UAVs over 50 s 50 kB
    a = metrics.RunRecord("cooperative", 0, np.array([50.0, 100.0]), np.ones((2, 2, 1, 2)), np.ones((2, 1, 2)),
                          np.ones((2, 2, 1)),
                          extra={"team_link": {"bytes_sent": {"TARGET_ESTIMATE": 100_000, "PATH_CLAIM": 25_000}}})
    b = metrics.RunRecord("cooperative", 1, np.array([25.0, 50.0]), np.ones((4, 2, 1, 2)), np.ones((2, 1, 2)),
                          np.ones((4, 2, 1)), extra={"team_link": {"bytes_sent": {"TARGET_ESTIMATE": 50_000}}})
    load = metrics.team_link_kbps_per_uav([a, b])
    # a: 8e-3 * 100e3 / 100 / 2 = 4 kbit/s of estimates, 1 of claims; b: 8e-3 * 50e3 / 50 / 4 = 2
    assert load["by_message"] == pytest.approx({"TARGET_ESTIMATE": 3.0, "PATH_CLAIM": 0.5})
    assert load["total"] == pytest.approx(3.5)
    assert metrics.team_link_kbps_per_uav([_record("independent", np.ones((1, 2, 1, 2)), np.ones((2, 1, 2)),
                                                   np.ones((1, 2, 1)))]) is None


def test_records_without_coverage_or_gospa_summarize_to_none():
    rec = _record("independent", np.ones((1, 2, 1, 2)), np.ones((2, 1, 2)), np.ones((1, 2, 1)))
    m = metrics.summarize_method([rec])
    assert m["coverage"] is None and m["gospa"] is None


def test_error_windows_by_hand():
    # 1 UAV, samples at 50, 100, 150, 200, 250 s, 1 target; north errors 1, 3, 10, 20, 40
    own = np.zeros((1, 5, 1, 2))
    own[0, :, 0, 0] = [1, 3, 10, 20, 40]
    rec = metrics.RunRecord("cooperative", 0, np.array([50.0, 100.0, 150.0, 200.0, 250.0]), own,
                            np.zeros((5, 1, 2)), np.ones((1, 5, 1)))
    windows = metrics.error_windows([rec])
    assert [(w["from_s"], w["to_s"]) for w in windows] == [(0.0, 100.0), (100.0, 200.0), (200.0, 250.0)]
    assert [w["mean_abs_north_m"] for w in windows] == pytest.approx([2.0, 15.0, 40.0])


def test_a_sliver_of_a_last_window_joins_the_one_before():
    """A live run sampled past its planned 200 s, at 200.4 s: no "200-200.4 s" window."""
    own = np.zeros((1, 5, 1, 2))
    own[0, :, 0, 0] = [1, 3, 10, 20, 40]
    rec = metrics.RunRecord("cooperative", 0, np.array([50.0, 100.0, 150.0, 200.0, 200.4]), own,
                            np.zeros((5, 1, 2)), np.ones((1, 5, 1)))
    windows = metrics.error_windows([rec])
    assert [(w["from_s"], w["to_s"]) for w in windows] == [(0.0, 100.0), (100.0, 200.4)]
    assert [w["mean_abs_north_m"] for w in windows] == pytest.approx([2.0, 70.0 / 3.0])


def test_longest_far_off_by_hand():
    # 1 UAV, 6 samples 0.5 s apart, 2 targets: target 1 is 200 m off at samples 2-4 (3 in a row),
    # target 2 at samples 0 and 5 (1 each); an error of 150 m exactly is not "farther"
    own = np.zeros((1, 6, 2, 2))
    own[0, 2:5, 0, 0] = 200.0
    own[0, [0, 5], 1, 1] = 160.0
    own[0, 1, 0, 0] = 150.0
    rec = metrics.RunRecord("cooperative", 0, np.arange(1, 7) * 0.5, own, np.zeros((6, 2, 2)), np.ones((1, 6, 2)))
    far = metrics.longest_far_off([rec])
    assert far == {"far_m": 150.0, "max_s": 1.5, "mean_s": pytest.approx((1.5 + 0.5) / 2)}


# ---------------------------------------------------------------- through GOSPA's assignment
NO = metrics.NO_TRACK


def test_assigned_sample_by_hand():
    """Tracks 7, 3 and 9; target 1 at the origin, target 2 at (500, 0). Track 3 is 5 m from
    target 2 and track 7 is 40 m from target 1 but called after neither; track 9 is 900 m from
    both: a false track. The pairing is by position, not by the ids."""
    truth = np.array([[0.0, 0.0], [500.0, 0.0]])
    tracks = np.array([[24.0, -32.0], [503.0, 4.0], [0.0, 900.0]])
    a = metrics.assigned_sample(tracks, truth)
    assert metrics.clear_mot_match(tracks, [7, 3, 9], truth).tolist() == [7, 3]
    np.testing.assert_allclose(a.abs_error_m, [[24.0, 32.0], [3.0, 4.0]])
    assert a.false_tracks == 1
    assert a.gospa_parts == pytest.approx((45.0, 0.0, 50.0))


def test_assigned_sample_of_a_missed_target_and_of_no_tracks():
    a = metrics.assigned_sample(np.array([[0.0, 150.0]]), np.array([[0.0, 0.0]]))
    assert a.false_tracks == 1 and np.isnan(a.abs_error_m).all()
    assert metrics.clear_mot_match(np.array([[0.0, 150.0]]), [1], np.array([[0.0, 0.0]])).tolist() == [NO]
    none = metrics.assigned_sample(np.zeros((0, 2)), np.array([[0.0, 0.0], [1.0, 1.0]]))
    assert none.false_tracks == 0 and none.gospa_parts == (0.0, 100.0, 0.0)
    assert metrics.clear_mot_match(np.zeros((0, 2)), [], np.array([[0.0, 0.0], [1.0, 1.0]])).tolist() == [NO, NO]


def test_a_target_keeps_its_track_while_it_stays_within_the_cutoff():
    """CLEAR MOT's first step: targets 1 and 2 at 0 and 60 m; track 4 was target 1's and is now
    35 m from it but 25 m from target 2, track 5 was target 2's and is 45 m from it, 15 m from
    target 1. GOSPA's assignment would swap them (40 m against 80 m); the matches stay."""
    truth = np.array([[0.0, 0.0], [60.0, 0.0]])
    tracks = np.array([[35.0, 0.0], [15.0, 0.0]])
    previous = np.array([4, 5])
    assert metrics.clear_mot_match(tracks, [4, 5], truth).tolist() == [5, 4]
    assert metrics.clear_mot_match(tracks, [4, 5], truth, previous).tolist() == [4, 5]
    # a match no longer within c is dropped, and the target takes the nearest free track
    far = np.array([[160.0, 0.0], [15.0, 0.0], [0.0, 5.0]])
    assert metrics.clear_mot_match(far, [4, 5, 6], truth, previous).tolist() == [6, 5]
    # a previous track no longer reported (held lost) matches nothing
    assert metrics.clear_mot_match(tracks[1:], [5], truth, previous).tolist() == [NO, 5]


def test_identity_switches_by_hand():
    # one UAV, two targets over 8 samples; target 1's track: 1 1 2 2 - 3 3 1 -> three switches
    # (1 to 2, 2 to 3 across the gap, 3 to 1: CLEAR MOT's mismatches); target 2's: 5 5 - - 5 5 6 6
    # -> one (a gap back to the same track is none)
    track = np.array([[[1, 5], [1, 5], [2, NO], [2, NO], [NO, 5], [3, 5], [3, 6], [1, 6]]])
    assert metrics.identity_switches(track).tolist() == [3, 1]


def _assignment_record(track, errors, false_tracks, times, unreported_tracks=None):
    u, t, k = track.shape
    return metrics.RunRecord("cooperative", 0, np.asarray(times, float), np.zeros((u, t, k, 2)),
                             np.zeros((t, k, 2)), np.ones((u, t, k)), own_matched_track=track,
                             own_assigned_abs_error_m=errors, own_false_tracks=np.asarray(false_tracks),
                             own_unreported_tracks=None if unreported_tracks is None else np.asarray(unreported_tracks))


def test_assignment_summary_by_hand():
    track = np.array([[[1, 5], [1, 5], [2, 5], [2, 5], [NO, 5], [3, 5], [3, 5], [1, 5]]])
    errors = np.zeros((1, 8, 2, 2))
    errors[0, :, 0] = [[1.0, 2.0]] * 8
    errors[0, 4, 0] = np.nan  # target 1 unassigned at sample 5
    errors[0, :, 1] = [[10.0, 0.0]] * 4 + [[20.0, 4.0]] * 4
    rec = _assignment_record(track, errors, [[0, 0, 1, 1, 2, 0, 0, 0]], np.arange(1, 9) * 0.5,
                             [[0, 0, 0, 0, 1, 1, 0, 0]])
    a = metrics.assignment_summary([rec])
    # 8 samples every 0.5 s stand for 4 s: 3 switches -> 75 per 100 s, 0 -> 0; their mean 37.5
    assert a["identity_switches_per_target_per_100s"] == pytest.approx(37.5)
    assert a["false_tracks_per_uav"] == pytest.approx(4 / 8)
    assert a["unreported_tracks_per_uav"] == pytest.approx(2 / 8)
    t1, t2 = a["per_target"]
    assert (t1["mean_abs_north_m"], t1["mean_abs_east_m"], t1["assigned_fraction"]) == pytest.approx((1.0, 2.0, 7 / 8))
    assert (t2["mean_abs_north_m"], t2["mean_abs_east_m"], t2["assigned_fraction"]) == pytest.approx((15.0, 2.0, 1.0))
    assert (a["mean_abs_north_m"], a["mean_abs_east_m"]) == pytest.approx((8.0, 2.0))
    assert metrics.summarize_method([rec])["assignment"] == a


def test_a_target_never_assigned_has_no_error_and_is_left_out_of_the_mean():
    track = np.array([[[1, NO], [1, NO]]])
    errors = np.full((1, 2, 2, 2), np.nan)
    errors[0, :, 0] = [3.0, 4.0]
    a = metrics.assignment_summary([_assignment_record(track, errors, [[1, 1]], [0.5, 1.0])])
    assert a["per_target"][1]["mean_abs_north_m"] is None and a["per_target"][1]["assigned_fraction"] == 0.0
    assert (a["mean_abs_north_m"], a["mean_abs_east_m"]) == pytest.approx((3.0, 4.0))


def test_the_error_through_the_assignment_is_the_id_based_error_near_each_target():
    """Estimates a few metres from their own targets, targets far apart: the optimal assignment
    pairs each estimate with its own target, so Table II through it is Table II by id."""
    rng = np.random.default_rng(3)
    uavs, samples, k = 2, 30, 5
    truth = rng.uniform(-50.0, 50.0, (samples, k, 2)) + np.arange(k)[None, :, None] * 300.0
    estimates = truth[None] + rng.normal(0.0, 8.0, (uavs, samples, k, 2))
    ids = [11, 12, 13, 14, 15]
    track, errors, false = (np.empty((uavs, samples, k), int), np.empty((uavs, samples, k, 2)),
                            np.empty((uavs, samples), int))
    for u in range(uavs):
        for t in range(samples):
            a = metrics.assigned_sample(estimates[u, t], truth[t])
            track[u, t] = metrics.clear_mot_match(estimates[u, t], ids, truth[t], track[u, t - 1] if t else None)
            errors[u, t], false[u, t] = a.abs_error_m, a.false_tracks
    by_id = np.abs(estimates - truth[None])
    record = metrics.RunRecord("cooperative", 0, np.arange(1, samples + 1) * 0.5, by_id, by_id[0], np.ones((uavs, samples, k)),
                               own_matched_track=track, own_assigned_abs_error_m=errors, own_false_tracks=false)
    m = metrics.summarize_method([record])
    a = m["assignment"]
    assert (track == np.array(ids)).all() and a["identity_switches_per_target_per_100s"] == 0.0
    assert a["false_tracks_per_uav"] == 0.0
    for mine, theirs in zip(a["per_target"], m["per_target"]):
        assert mine["mean_abs_north_m"] == pytest.approx(theirs["mean_abs_north_m"], rel=1e-12)
        assert mine["mean_abs_east_m"] == pytest.approx(theirs["mean_abs_east_m"], rel=1e-12)
    assert (a["mean_abs_north_m"], a["mean_abs_east_m"]) == pytest.approx((m["mean_abs_north_m"], m["mean_abs_east_m"]))


def test_records_without_the_assignment_summarize_to_none():
    rec = _record("independent", np.ones((1, 2, 1, 2)), np.ones((2, 1, 2)), np.ones((1, 2, 1)))
    assert metrics.summarize_method([rec])["assignment"] is None
