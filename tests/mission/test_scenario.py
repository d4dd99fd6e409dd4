"""Scenario loading: the default file, and every kind of broken file."""

import dataclasses
import re

import numpy as np
import pytest

from vehicle_sim.initial import initial_conditions
from mission.scenario import (
    Scenario,
    ScenarioError,
    default_scenario_path,
    load_scenario,
    parse_scenario,
)


@pytest.fixture(scope="module")
def default_text():
    return default_scenario_path().read_text()


def test_default_matches_paper_section_iv():
    s = load_scenario()
    assert isinstance(s, Scenario)
    assert (s.uavs.count, s.uavs.altitude_m, s.uavs.airspeed_mps) == (2, 100.0, 13.0)
    assert (s.camera.range_m, s.camera.fov_deg) == (250.0, 40.0)
    assert (s.targets.count, s.targets.speed_mps) == (5, 5.0)
    assert (s.sim.duration_s, s.tracker.gimbal_hold_s, s.tracker.plan_period_s) == (100.0, 2.0, 0.1)
    assert s.tracker.gimbal_share_rate_hz == 0.5
    assert 0 < s.camera.detection_probability < 1 and s.camera.pixel_noise_px >= 1
    assert s.sim.telemetry_rate_hz >= 10
    assert s.navigation.attitude_bias_sigma_deg >= 0.5


def test_load_from_path_equals_default(tmp_path, default_text):
    p = tmp_path / "copy.toml"
    p.write_text(default_text)
    assert load_scenario(p) == load_scenario(None)
    assert load_scenario(str(p)).source == str(p)


def test_every_default_value_is_commented(default_text):
    for line in default_text.splitlines():
        if re.match(r"^\s*\w+\s*=", line):
            assert "#" in line, f"undocumented value: {line}"


def _broken(tmp_path, text):
    p = tmp_path / "broken.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(p)
    msg = str(info.value)
    assert str(p) in msg
    return msg


def _replace(text, key_line_start, new_line):
    lines = text.splitlines()
    hits = [i for i, line in enumerate(lines) if line.startswith(key_line_start)]
    assert len(hits) == 1, key_line_start
    lines[hits[0]] = new_line
    return "\n".join(lines) + "\n"


def test_syntax_error(tmp_path, default_text):
    msg = _broken(tmp_path, default_text + "\nthis is = = not toml\n")
    assert "syntax" in msg


def test_missing_key(tmp_path, default_text):
    text = _replace(default_text, "range_m =", "")
    assert "camera.range_m: missing key" in _broken(tmp_path, text)


def test_missing_section(tmp_path, default_text):
    text = default_text.replace("[targets]", "[not_targets]")
    msg = _broken(tmp_path, text)
    assert "not_targets" in msg and "unknown key" in msg


def test_unknown_key(tmp_path, default_text):
    text = default_text.replace("[camera]\n", "[camera]\nzoom = 3\n")
    assert "camera.zoom: unknown key" in _broken(tmp_path, text)


@pytest.mark.parametrize(
    "start,line,expect",
    [
        ("count = 5", 'count = "five"', "targets.count: expected int, got str"),
        ("count = 5", "count = 5.5", "targets.count: expected int, got float"),
        ("speed_mps = 5.0", "speed_mps = true", "targets.speed_mps: expected float, got bool"),
        ("fusion =", 'fusion = "average"', "tracker.fusion: must be one of"),
        ("identity =", 'identity = "partial"', "camera.identity: must be one of ['known', 'none']"),
        ("false_alarms_per_frame =", 'false_alarms_per_frame = "few"',
         "camera.false_alarms_per_frame: expected float, got str"),
    ],
)
def test_wrong_type(tmp_path, default_text, start, line, expect):
    assert expect in _broken(tmp_path, _replace(default_text, start, line))


@pytest.mark.parametrize(
    "start,line,expect",
    [
        (
            "detection_probability =",
            "detection_probability = 1.5",
            "camera.detection_probability: 1.5 is out of range",
        ),
        ("airspeed_mps =", "airspeed_mps = 0", "uavs.airspeed_mps: 0.0 is out of range [5.0, 30.0]"),
        ("lat_deg =", "lat_deg = 91", "origin.lat_deg"),
        ("pixel_noise_px =", "pixel_noise_px = -1", "camera.pixel_noise_px"),
        ("false_alarms_per_frame =", "false_alarms_per_frame = -0.1",
         "camera.false_alarms_per_frame: -0.1 is out of range [0.0, 100.0]"),
        ("false_alarms_per_frame =", "false_alarms_per_frame = 1e6",
         "camera.false_alarms_per_frame: 1000000.0 is out of range [0.0, 100.0]"),
        ("loiter_radius_m =", "loiter_radius_m = 20.0", "uavs.loiter_radius_m: must be at least"),
        ("block_pitch_m =", "block_pitch_m = 130.0", "city.block_pitch_m: city.size_m"),
        ("building_height_min_m =", "building_height_min_m = 70.0", "city.building_height_min_m"),
        ("el_max_deg =", "el_max_deg = -95.0", "gimbal.el_max_deg"),
        ("physics_step_s =", "physics_step_s = 0.5", "sim.physics_step_s"),
    ],
)
def test_out_of_range(tmp_path, default_text, start, line, expect):
    assert expect in _broken(tmp_path, _replace(default_text, start, line))


@pytest.mark.parametrize(
    "start,line,expect",
    [
        # counts: at least one of everything
        ("count = 5", "count = 0", "targets.count: 0 is out of range [1, 1000]"),
        ("count = 5", "count = -3", "targets.count: -3 is out of range [1, 1000]"),
        ("count = 2", "count = 0", "uavs.count: 0 is out of range [1, 64]"),
        ("image_width_px =", "image_width_px = 0", "camera.image_width_px: 0 is out of range [1, inf]"),
        ("gimbal_candidates =", "gimbal_candidates = 0", "tracker.gimbal_candidates: 0 is out of range [1, inf]"),
        ("monte_carlo_runs =", "monte_carlo_runs = 0", "sim.monte_carlo_runs: 0 is out of range [1, 100000]"),
        # periods and rates: none zero, none absurdly fast
        ("plan_period_s =", "plan_period_s = 0", "tracker.plan_period_s: 0.0 is out of range [0.01, 10.0]"),
        ("physics_step_s =", "physics_step_s = 0", "sim.physics_step_s: 0.0 is out of range [0.001, 1.0]"),
        ("frame_rate_hz =", "frame_rate_hz = 1e9",
         "camera.frame_rate_hz: 1000000000.0 is out of range (0.0, 100.0]"),
        ("telemetry_rate_hz =", "telemetry_rate_hz = 0",
         "sim.telemetry_rate_hz: 0.0 is out of range (0.0, 100.0]"),
        ("duration_s =", "duration_s = 1e9", "sim.duration_s: 1000000000.0 is out of range (0.0, 86400.0]"),
        ("detection_probability =", "detection_probability = 1.0",
         "camera.detection_probability: 1.0 is out of range (0.0, 1.0)"),
        # what the simulated vehicle's parameters accept
        ("airspeed_mps =", "airspeed_mps = 40", "uavs.airspeed_mps: 40.0 is out of range [5.0, 30.0]"),
        ("max_rate_dps =", "max_rate_dps = 1000", "gimbal.max_rate_dps: 1000.0 is out of range [1.0, 360.0]"),
        ("loiter_radius_m =", "loiter_radius_m = 5000",
         "uavs.loiter_radius_m: 5000.0 is out of range (0.0, 1000.0]"),
        # physically absurd values that overflow a message field or a covariance later
        ("altitude_m =", "altitude_m = 1e9", "uavs.altitude_m: 1000000000.0 is out of range (0.0, 3000.0]"),
        ("speed_mps = 5.0", "speed_mps = 1e9", "targets.speed_mps: 1000000000.0 is out of range (0.0, 50.0]"),
        ("gps_velocity_sigma_mps =", "gps_velocity_sigma_mps = 1e9", "navigation.gps_velocity_sigma_mps"),
        ("heading_bias_sigma_deg =", "heading_bias_sigma_deg = 1e9",
         "navigation.heading_bias_sigma_deg: 1000000000.0 is out of range [0.0, 30.0]"),
        ("cue_position_sigma_m =", "cue_position_sigma_m = 1e9", "tracker.cue_position_sigma_m"),
        # the city and the flight over it
        ("size_m =", "size_m = 100.0", "city.block_pitch_m: city.size_m (100.0) must be a whole number of blocks"),
        ("block_pitch_m =", "block_pitch_m = 15.0", "city.block_pitch_m: 50 blocks along a side; at most 40"),
        ("altitude_m =", "altitude_m = 50.0",
         "uavs.altitude_m: 50.0 must be above city.building_height_max_m (60.0)"),
    ],
)
def test_values_that_would_break_a_run_later_are_refused(tmp_path, default_text, start, line, expect):
    assert expect in _broken(tmp_path, _replace(default_text, start, line))


def _at_the_edges(default_text, lines):
    text = default_text
    for start, line in lines:
        text = _replace(text, start, line)
    return parse_scenario(text, source="edges")


@pytest.mark.parametrize("lines", [
    [("count = 2", "count = 1"), ("count = 5", "count = 1"), ("size_m =", "size_m = 125.0")],
    [(f"{name} =", f"{name} = {value}") for name, value in (
        ("gps_markov_sigma_ne_m", 100.0), ("gps_markov_sigma_d_m", 100.0), ("gps_white_sigma_ne_m", 100.0),
        ("gps_white_sigma_d_m", 100.0), ("gps_velocity_sigma_mps", 10.0), ("attitude_bias_sigma_deg", 30.0),
        ("attitude_white_sigma_deg", 30.0), ("heading_bias_sigma_deg", 30.0), ("heading_white_sigma_deg", 30.0),
        ("gimbal_bias_sigma_deg", 30.0), ("gimbal_white_sigma_deg", 30.0), ("cue_position_sigma_m", 10000.0),
        ("speed_mps", 50.0), ("altitude_m", 3000.0), ("loiter_radius_m", 1000.0))],
], ids=["fewest", "noisiest"])
def test_a_scenario_at_the_edges_of_the_ranges_runs(default_text, lines):
    from tools.lockstep import run_once

    record = run_once(_at_the_edges(default_text, lines), 1, "cooperative", 3.0)
    assert record.times_s.size > 0


def test_unreadable_file(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "nope.toml")


def test_parse_scenario_names_source(default_text):
    with pytest.raises(ScenarioError, match="^mine: "):
        parse_scenario(default_text.replace("count = 2", "count = 0"), source="mine")


def test_configs_are_frozen():
    s = load_scenario()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.uavs.count = 3


def test_initial_conditions_deterministic_and_random():
    s = load_scenario()
    a, b, c = initial_conditions(s, 11), initial_conditions(s, 11), initial_conditions(s, 12)
    np.testing.assert_array_equal(a.target_p_ne_m, b.target_p_ne_m)
    for ua, ub in zip(a.uav_states, b.uav_states):
        np.testing.assert_array_equal(ua.p_ned_m, ub.p_ned_m)
        assert ua.yaw_rad == ub.yaw_rad
    assert not np.allclose(a.target_p_ne_m, c.target_p_ne_m)
    assert len(a.uav_states) == 2 and a.target_p_ne_m.shape == (5, 2)
    for u in a.uav_states:
        assert u.p_ned_m[2] == -100.0 and u.airspeed_mps == 13.0
        assert np.all(np.abs(u.p_ned_m[:2]) <= 500.0)
    np.testing.assert_allclose(np.linalg.norm(a.target_v_ne_mps, axis=1), 5.0)


def test_the_default_detector_names_every_target_and_makes_no_false_alarms():
    """The paper's experiment: every detection carries its target's id, and there is no clutter."""
    camera = load_scenario().camera
    assert (camera.identity, camera.false_alarms_per_frame) == ("known", 0.0)


def test_every_scenario_file_the_docs_run_loads():
    """The studies' scenario files (docs/results/*/scenario.toml) are inputs of documented
    commands: a new required key must reach them too."""
    from pathlib import Path

    files = sorted((Path(__file__).resolve().parents[2] / "docs" / "results").rglob("scenario.toml"))
    assert len(files) >= 4
    for path in files:
        camera = load_scenario(path).camera
        if "association" not in path.parts:  # the studies before names: the paper's detector
            assert (camera.identity, camera.false_alarms_per_frame) == ("known", 0.0), path


def test_the_association_of_unnamed_detections_is_gnn_unless_jpda_is_asked(tmp_path, default_text):
    """[sensor_model] association: "gnn" in every shipped scenario (their results unchanged),
    "jpda" on request, carried into the trackers' setup; anything else is refused by name."""
    from protocol.messages import CooptrackMode
    from tools.simulated_mission import simulated_tracker_setup

    assert load_scenario().sensor_model.association == "gnn"
    text = _replace(default_text, "association ", 'association = "jpda"  # as asked')
    p = tmp_path / "jpda.toml"
    p.write_text(text)
    scenario = load_scenario(p)
    assert scenario.sensor_model.association == "jpda"
    setup = simulated_tracker_setup(scenario, 1, 1, CooptrackMode.COOPERATIVE, None)
    assert setup.association == "jpda"
    msg = _broken(tmp_path, _replace(default_text, "association ", 'association = "pda"  # no'))
    assert "sensor_model.association: must be one of ['gnn', 'jpda'], got 'pda'" in msg
