"""The mission cue: its file, its exact record, its errors, and the simulated run's cue."""

import json
import math

import numpy as np
import pytest

from mission.cue import Cue, CueError, TargetCue, read_cue, write_cue
from mission.scenario import load_scenario
from protocol.units import GeoOrigin
from vehicle_sim.initial import CUE_VELOCITY_SIGMA_MPS, initial_conditions, mission_cue

ORIGIN = GeoOrigin(47.3977, 8.5456, 488.0)


def _cue():
    return Cue(2.5, (TargetCue(3, np.array([120.0, -40.5]), np.array([4.0, -1.0]), 15.0, 0.5),
                     TargetCue(9, np.array([-300.25, 10.0]), np.array([0.0, 5.0]), 25.0, 2.0)))


def test_the_file_round_trips_within_a_millimetre(tmp_path):
    path = tmp_path / "cue.json"
    write_cue(path, _cue(), ORIGIN)
    back = read_cue(path, ORIGIN)
    assert back.time_s == 2.5 and back.target_ids == (3, 9)
    np.testing.assert_allclose(back.p_ne_m, _cue().p_ne_m, atol=1e-3)
    np.testing.assert_array_equal(back.v_ne_mps, _cue().v_ne_mps)
    assert [t.sigma_pos_m for t in back.targets] == [15.0, 25.0]
    document = json.loads(path.read_text())
    assert set(document["targets"][0]) == {"id", "lat_deg", "lon_deg", "vn_mps", "ve_mps", "sigma_pos_m",
                                           "sigma_vel_mps"}
    # 120 m north of the origin is about 0.00108 degrees of latitude
    assert document["targets"][0]["lat_deg"] - ORIGIN.lat_deg == pytest.approx(120.0 / 111_200, rel=0.01)


def test_the_record_is_exact_through_json():
    back = Cue.from_record(json.loads(json.dumps(_cue().record())))
    assert back.p_ne_m.tobytes() == _cue().p_ne_m.tobytes()
    assert back.v_ne_mps.tobytes() == _cue().v_ne_mps.tobytes() and back.time_s == 2.5


def test_targets_come_in_id_order_and_time_defaults_to_zero():
    entry = {"lat_deg": 47.3977, "lon_deg": 8.5456, "vn_mps": 0, "ve_mps": 0, "sigma_pos_m": 5, "sigma_vel_mps": 1}
    cue = Cue.from_document({"targets": [{"id": 4, **entry}, {"id": 2, **entry}]}, ORIGIN)
    assert cue.target_ids == (2, 4) and cue.time_s == 0.0
    np.testing.assert_allclose(cue.p_ne_m, 0.0, atol=1e-6)


GOOD = {"id": 1, "lat_deg": 47.3977, "lon_deg": 8.5456, "vn_mps": 1.0, "ve_mps": 0.0, "sigma_pos_m": 20.0,
        "sigma_vel_mps": 1.0}


@pytest.mark.parametrize(("document", "words"), [
    ([], "expected an object"),
    ({"time_s": 0.0}, "expected an object"),
    ({"targets": [], "extra": 1}, "expected an object"),
    ({"time_s": -1.0, "targets": []}, "must not be negative"),
    ({"time_s": "0", "targets": []}, "expected a finite number"),
    ({"targets": {}}, "targets must be a list"),
    ({"targets": []}, "the cue names no target"),
    ({"targets": [7]}, "targets[0]: expected an object"),
    ({"targets": [{**GOOD, "id": -1}]}, "id must be an integer from 0 to 65534"),
    ({"targets": [{**GOOD, "id": True}]}, "id must be an integer"),
    ({"targets": [{**GOOD, "id": 65535}]}, "id must be an integer"),
    ({"targets": [{k: v for k, v in GOOD.items() if k != "vn_mps"}]}, "missing ['vn_mps']"),
    ({"targets": [{**GOOD, "colour": "red"}]}, "unknown ['colour']"),
    ({"targets": [{**GOOD, "lat_deg": math.nan}]}, "lat_deg: expected a finite number"),
    ({"targets": [{**GOOD, "lat_deg": 91.0}]}, "not a geodetic position"),
    ({"targets": [{**GOOD, "sigma_pos_m": 0.0}]}, "sigma_pos_m must be positive"),
    ({"targets": [GOOD, GOOD]}, "a target id appears twice"),
])
def test_a_broken_cue_is_a_clear_error(document, words):
    with pytest.raises(CueError) as err:
        Cue.from_document(document, ORIGIN, source="c.json")
    assert "c.json" in str(err.value) and words in str(err.value)


def test_a_file_that_is_not_json_is_a_clear_error(tmp_path):
    path = tmp_path / "cue.json"
    path.write_text("{not json")
    with pytest.raises(CueError, match="cannot read the cue"):
        read_cue(path, ORIGIN)
    with pytest.raises(CueError, match="cannot read the cue"):
        read_cue(tmp_path / "missing.json", ORIGIN)


def test_the_simulated_cue_is_the_true_start_plus_the_seed_s_errors():
    """By hand: target k's errors are default_rng([seed, 4, k]) normal draws, position then velocity."""
    scenario = load_scenario()
    start = initial_conditions(scenario, 11)
    cue = mission_cue(scenario, 11)
    assert cue.target_ids == tuple(range(1, scenario.targets.count + 1)) and cue.time_s == 0.0
    for k, target in enumerate(cue.targets):
        rng = np.random.default_rng([11, 4, k])
        np.testing.assert_array_equal(target.p_ne_m, start.target_p_ne_m[k] + rng.normal(0.0, 20.0, 2))
        np.testing.assert_array_equal(target.v_ne_mps, start.target_v_ne_mps[k] + rng.normal(0.0, 1.0, 2))
        assert target.sigma_pos_m == scenario.tracker.cue_position_sigma_m
        assert target.sigma_vel_mps == CUE_VELOCITY_SIGMA_MPS
    assert not np.array_equal(mission_cue(scenario, 12).p_ne_m, cue.p_ne_m)
