"""The scenario's share rates (gcs.cadence): what each tracker sends to the team, and when."""

import collections
import dataclasses

import numpy as np
import pytest

from gcs.cadence import Cadence
from tools.lockstep import LockstepRun
from mission.scenario import ScenarioError, load_scenario, parse_scenario

ESTIMATE, PATH_CLAIM, GIMBAL, PATH = 61001, 61002, 61003, 61008  # PATH: PATH_OPTIONS


def _with_rates(**rates):
    s = load_scenario()
    return dataclasses.replace(s, tracker=dataclasses.replace(s.tracker, **rates))


def _team_sends(scenario, duration_s=12.0):
    """Per (sender, message id): the times it went on the team bus; and tracker 1's GIMBAL_CLAIM
    (epoch, time) sent."""
    run = LockstepRun(scenario, 1, "cooperative")
    sends = collections.defaultdict(list)
    gimbal = []
    send = run.team_bus.send

    def recording_send(src, dst, packet, t_s):
        msg_id = packet[7] | (packet[8] << 8) | (packet[9] << 16)
        sends[(src, msg_id)].append(t_s)
        if src == "t1" and msg_id == GIMBAL:
            gimbal.append((int.from_bytes(packet[18:22], "little"), t_s))  # epoch after time_usec
        return send(src, dst, packet, t_s)

    run.team_bus.send = recording_send
    for i in range(int(round(duration_s / 0.1)) + 1):
        run.step(i * 0.1)
    run.close()
    return sends, gimbal


def _instants(times):
    return sorted(set(np.round(times, 6)))


def test_the_default_rates_share_estimates_and_paths_every_plan_and_gimbals_at_decisions():
    sends, gimbal = _team_sends(load_scenario())
    for src in ("t1", "t2"):
        estimates = sends[(src, ESTIMATE)]
        assert len(estimates) == 5 * len(_instants(estimates))  # every target at each share
        np.testing.assert_allclose(np.diff(_instants(estimates)), 0.1, atol=1e-6)
        paths = sends[(src, PATH)]
        assert len(_instants(paths)) >= 100 and not sends[(src, PATH_CLAIM)]
        np.testing.assert_allclose(np.diff(_instants(paths)), 0.1, atol=1e-6)
        assert len(paths) == len(_instants(paths))  # the decision's options in one message
    epochs_by_time = collections.defaultdict(set)
    for epoch, t in gimbal:
        epochs_by_time[round(t, 6)].add(epoch)
    np.testing.assert_allclose(np.diff(sorted(epochs_by_time)), 2.0, atol=1e-6)  # each decision, once
    assert all(len(e) == 1 for e in epochs_by_time.values())


def test_lower_estimate_and_path_rates_share_at_those_rates():
    sends, _ = _team_sends(_with_rates(estimate_share_rate_hz=2.0, path_share_rate_hz=5.0))
    for src in ("t1", "t2"):
        estimates = _instants(sends[(src, ESTIMATE)])
        np.testing.assert_allclose(np.diff(estimates), 0.5, atol=1e-6)
        assert len(sends[(src, ESTIMATE)]) == 5 * len(estimates)
        paths = _instants(sends[(src, PATH)])
        assert len(paths) >= 50
        np.testing.assert_allclose(np.diff(paths), 0.2, atol=1e-6)


def test_a_gimbal_rate_above_the_decision_rate_resends_the_held_claims():
    _, default = _team_sends(load_scenario())
    _, gimbal = _team_sends(_with_rates(gimbal_share_rate_hz=2.0))
    first_decision = min(t for _, t in gimbal)
    by_epoch = collections.defaultdict(set)
    for epoch, t in gimbal:
        by_epoch[epoch].add(round(t, 6))
    # the same decisions (epochs) as with the default rate, each sent at its decision and then
    # every 0.5 s until the next one, 2 s later
    assert sorted(by_epoch) == sorted({e for e, _ in default})
    for epoch, times in by_epoch.items():
        times = sorted(times)
        if times[0] > first_decision and times[0] < 10.0:
            np.testing.assert_allclose(np.diff(times), 0.5, atol=1e-6)
            assert len(times) == 4


@pytest.mark.parametrize("key, value, why", [
    ("estimate_share_rate_hz", 20.0, "1/tracker.plan_period_s"),
    ("path_share_rate_hz", 10.5, "1/tracker.plan_period_s"),
    ("gimbal_share_rate_hz", 0.25, "1/tracker.gimbal_hold_s"),
])
def test_rates_that_cannot_be_honoured_are_refused(key, value, why):
    text = load_scenario().source
    with open(text, encoding="utf-8") as f:
        lines = f.read().splitlines()
    edited = "\n".join(f"{key} = {value}" if line.split("=")[0].strip() == key else line for line in lines)
    with pytest.raises(ScenarioError, match=f"tracker.{key}.*{why}"):
        parse_scenario(edited)


def test_a_cadence_is_due_at_every_plan_of_its_period_despite_rounding():
    cadence = Cadence(0.1)
    plan, instants = 0.0, []
    for _ in range(1000):  # a schedule summed in steps of 0.1, as the tracker's
        instants.append(plan)
        plan += 0.1
    assert all(cadence.due(t) for t in instants)
    assert all(Cadence(0.1).due(i * 0.1) for i in range(3))


def test_a_cadence_keeps_its_phase_and_does_not_pile_up_after_a_gap():
    cadence = Cadence(0.5)
    due = [round(t, 6) for t in (i * 0.1 for i in range(30)) if cadence.due(t)]
    assert due == [0.0, 0.5, 1.0, 1.5, 2.0, 2.5]
    cadence = Cadence(0.5)
    assert cadence.due(0.0) and cadence.due(3.7)  # late: due once, not seven times
    assert not cadence.due(3.8) and not cadence.due(3.9) and cadence.due(4.0)
    cadence.restart(4.1)
    assert not cadence.due(4.5) and cadence.due(4.6)


def test_a_cadence_of_period_zero_is_always_due_and_a_negative_period_is_refused():
    cadence = Cadence(0.0)
    assert all(cadence.due(t) for t in (0.0, 0.0, 0.1))
    with pytest.raises(ValueError):
        Cadence(-1.0)
    with pytest.raises(ValueError):
        Cadence(float("nan"))


@pytest.mark.parametrize("rate_hz, max_age_s, timeout_s", [(10.0, 2.0, 1.0), (1.0, 2.0, 2.0), (0.25, 8.0, 8.0)])
def test_peers_stay_fresh_for_two_share_periods(rate_hz, max_age_s, timeout_s, monkeypatch):
    from gcs import decisions
    from tools.simulated_mission import simulated_tracker_setup
    from protocol.dialect import mavlink_module
    from protocol.messages import CooptrackMode

    scenario = _with_rates(estimate_share_rate_hz=rate_hz, path_share_rate_hz=rate_hz)
    setup = simulated_tracker_setup(scenario, 1, 1, CooptrackMode.COOPERATIVE, mavlink_module())
    assert (setup.team_fusion.peer_estimate_max_age_s, setup.sharing.path_claim_timeout_s) == (max_age_s, timeout_s)
    timeouts = []
    decide = decisions.decide_path
    monkeypatch.setattr(decisions, "decide_path",
                        lambda *args, **kw: timeouts.append(args[7].claim_timeout_s) or decide(*args, **kw))
    run = LockstepRun(scenario, 1, "cooperative")
    for i in range(5):
        run.step(i * 0.1)
    run.close()
    assert timeouts and set(timeouts) == {timeout_s}


def test_a_cadence_gives_the_scheduled_instant_a_late_tick_meets():
    schedule = Cadence(0.1, first_s=0.0)
    assert schedule.scheduled(0.0) == 0.0
    assert schedule.scheduled(0.05) is None
    assert schedule.scheduled(0.1 - 1e-7) == pytest.approx(0.1)  # a rounding error early: on time
    assert schedule.scheduled(0.43) == pytest.approx(0.4)  # late: the latest instant it meets
    assert schedule.scheduled(0.45) is None and schedule.scheduled(0.5) == pytest.approx(0.5)
