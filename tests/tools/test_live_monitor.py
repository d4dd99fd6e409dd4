"""The live run's monitor: its samples of error, coverage and GOSPA from the trackers' shared
estimates, against hand-computed answers."""

from __future__ import annotations

import numpy as np
import pytest

from protocol import messages
from protocol.codec import Codec
from protocol.units import GeoOrigin
from tools.live_monitor import LiveMonitor
from mission.scenario import load_scenario
from vehicle_sim.targets import TargetTruth
from vehicle_sim.world import City


@pytest.fixture(scope="module")
def setting():
    scenario = load_scenario()
    o = scenario.origin
    return TargetTruth(City(scenario.city), scenario.targets, 3), GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m)


def _send(monitor, origin, sysid, target_id, time_s, p_ne_m, last_observed_s):
    est = messages.TargetEstimate(time_s, target_id, np.asarray(p_ne_m, float), np.zeros(2),
                                  np.diag([25.0, 25.0, 1.0, 1.0]), last_observed_s)
    wire = Codec(sysid, 191).encode(est.to_mavlink(origin))
    monitor.on_message(Codec(255, 190).feed(wire, end_of_packet=True)[0])


def test_a_sample_scores_error_coverage_and_gospa(setting):
    truth, origin = setting
    monitor = LiveMonitor(truth, origin, 2, 5, "cooperative")
    t_s = 10.0
    true_p, _ = truth.state_at(t_s)
    offsets = {1: np.array([3.0, 4.0]), 2: np.array([0.0, 300.0])}  # UAV 2 is 300 m off everywhere
    for uav in (1, 2):
        for k in range(5):
            # UAV 1 observed targets 1-2 within the last second, target 3 two seconds ago; UAV 2 none
            seen = (t_s - 0.5 if k < 2 else t_s - 2.0 if k == 2 else None) if uav == 1 else None
            _send(monitor, origin, uav, k + 1, t_s, true_p[k] + offsets[uav], seen)
    monitor.sample(t_s)
    record = monitor.record(3, 0.1, 2.0)
    assert record.own_abs_error_m[0, 0] == pytest.approx(np.tile([3.0, 4.0], (5, 1)), abs=0.02)
    assert record.own_seen[:, 0].tolist() == [[True, True, False, False, False], [False] * 5]
    # UAV 1: five pairs 5 m apart; UAV 2: every estimate beyond the 100 m cut-off unless another
    # target's truth is near it, so compare with the definition directly
    assert record.own_gospa_m[0, 0] == pytest.approx([25.0, 0.0, 0.0], abs=0.1)
    from tools.gospa import gospa

    expected = gospa(true_p + offsets[2], true_p)
    assert record.own_gospa_m[1, 0] == pytest.approx(
        [expected.localisation, expected.missed, expected.false], abs=0.1)
    first = np.array(monitor.first_uav_estimates()["estimate_ne_m"][0])
    assert first == pytest.approx(true_p + offsets[1], abs=0.02)


def test_nothing_is_sampled_before_every_tracker_has_every_target(setting):
    truth, origin = setting
    monitor = LiveMonitor(truth, origin, 2, 5, "cooperative")
    _send(monitor, origin, 1, 1, 1.0, truth.state_at(1.0)[0][0], 1.0)
    monitor.sample(1.0)
    assert monitor.record(3, 0.1, 2.0) is None


def test_gospa_scores_only_the_estimates_a_tracker_reports(setting):
    """An estimate whose covariance says the tracker does not know where the target is (1-sigma
    60 m: gcs.reporting) is not scored: its target counts as missed (c / 2), not as well false."""
    truth, origin = setting
    monitor = LiveMonitor(truth, origin, 1, 5, "cooperative")
    t_s = 10.0
    true_p, _ = truth.state_at(t_s)
    for k in range(5):
        est = messages.TargetEstimate(t_s, k + 1, true_p[k] + [3.0, 4.0], np.zeros(2),
                                      np.diag([3600.0 if k == 4 else 25.0] * 2 + [1.0, 1.0]), None)
        wire = Codec(1, 191).encode(est.to_mavlink(origin))
        monitor.on_message(Codec(255, 190).feed(wire, end_of_packet=True)[0])
    monitor.sample(t_s)
    assert monitor.record(3, 0.1, 2.0).own_gospa_m[0, 0] == pytest.approx([20.0, 50.0, 0.0], abs=0.1)
