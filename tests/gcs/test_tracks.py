"""The bank of target filters."""

import numpy as np

from gcs.estimation import FilterConfig
from gcs.measurement import AngleNoise
from gcs.pose_history import ReportedPose
from gcs.tracks import TrackBank
from mission.cue import Cue, TargetCue


def test_bank_knowledge_is_the_filters_symmetrised():
    cue = Cue(0.0, (TargetCue(2, np.array([100.0, 50.0]), np.zeros(2), 20.0, 2.0),
                    TargetCue(5, np.array([-80.0, 20.0]), np.zeros(2), 20.0, 2.0)))
    bank = TrackBank(1, cue, 1000.0, AngleNoise(), FilterConfig(), 500.0)
    bank.start(ReportedPose.from_gimbal_angles(0.5, np.array([-50.0, 0.0, -100.0]), np.array([13.0, 0.0, 0.0]),
                            0.0, 0.0, 0.0, 0.0, -0.8))
    bank.filters[5].predict(1.3, np.array([-40.0, 0.0, -100.0]), np.array([13.0, 0.0, 0.0]))
    k = bank.knowledge()
    assert k.t_s == 1.3 and k.target_ids == (2, 5)
    for i, t in enumerate((2, 5)):
        f = bank.filters[t]
        cov = f.cov_pos_vel
        assert k.p_ne_m[i].tobytes() == f.position_ne.tobytes()
        assert k.v_ne_mps[i].tobytes() == f.velocity_ne.tobytes()
        assert k.cov_pos_vel[i].tobytes() == (0.5 * (cov + cov.T)).tobytes()
    assert k.p_ne_m.flags.c_contiguous and k.v_ne_mps.flags.c_contiguous


def _bank_of_target_2():
    """A bank whose cue names target 2, started at a pose looking 0.8 rad down from 100 m."""
    cue = Cue(0.0, (TargetCue(2, np.array([100.0, 50.0]), np.zeros(2), 20.0, 2.0),))
    bank = TrackBank(1, cue, 1000.0, AngleNoise(), FilterConfig(), 500.0)
    pose = ReportedPose.from_gimbal_angles(0.5, np.array([-50.0, 0.0, -100.0]), np.array([13.0, 0.0, 0.0]),
                                           0.0, 0.0, 0.0, 0.0, -0.8)
    bank.start(pose)
    return bank, pose


def test_a_target_not_in_the_cue_starts_at_its_first_detection_and_the_bank_is_bounded():
    from gcs.tracks import MAX_TRACKED_TARGETS

    bank, pose = _bank_of_target_2()
    assert bank.observe(9, 0.0, 0.0, pose).name == "STARTED"  # the image centre: a fix on the ground
    assert bank.target_ids == (2, 9) and bank.filters[9].last_observed_s == 0.5
    fix = bank.filters[9].position_ne
    assert abs(fix[0] - (-50.0 + 100.0 / np.tan(0.8))) < 1.0 and abs(fix[1]) < 1.0
    assert bank.observe(9, 1.0, 1.0, pose).name != "STARTED"  # then it is an update
    for target_id in range(100, 200):
        bank.observe(target_id, 0.0, 0.0, pose)
    assert len(bank.target_ids) == MAX_TRACKED_TARGETS
    assert bank.outcomes["bank_full"] == 100 - (MAX_TRACKED_TARGETS - 2)


def test_a_detection_without_identity_starts_no_track():
    from protocol.messages import NO_TARGET

    bank, pose = _bank_of_target_2()
    assert bank.observe(NO_TARGET, 0.0, 0.0, pose) is None
    assert bank.target_ids == (2,) and bank.outcomes == {"unnamed": 1}


def test_a_started_track_is_deleted_from_the_knowledge_and_a_cued_one_never():
    import pytest

    bank, pose = _bank_of_target_2()
    bank.observe(9, 0.0, 0.0, pose)
    bank.observe(11, 50.0, 0.0, pose)
    bank.delete(9)
    assert bank.target_ids == (2, 11) and 9 not in bank.filters and bank.outcomes["DELETED"] == 1
    assert bank.knowledge().target_ids == (2, 11) and bank.knowledge().p_ne_m.shape == (2, 2)
    with pytest.raises(ValueError, match="the cue's"):
        bank.delete(2)
    bank.delete(9)  # already gone: nothing happens
    assert bank.outcomes["DELETED"] == 1
