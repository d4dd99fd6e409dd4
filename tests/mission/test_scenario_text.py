"""The canonical TOML text of a scenario: it parses back to the same scenario, and its digest
tells scenarios apart."""

from __future__ import annotations

import dataclasses
import tomllib

from mission.scenario import default_scenario_path, load_scenario, parse_scenario
from mission.scenario_text import scenario_digest, scenario_toml


def test_the_default_scenario_round_trips():
    scenario = load_scenario()
    text = scenario_toml(scenario)
    assert parse_scenario(text) == scenario
    # the same values as the commented file, read by an independent parser
    assert tomllib.loads(text) == tomllib.loads(default_scenario_path().read_text())


def test_a_changed_value_changes_the_digest_and_a_comment_does_not(tmp_path):
    original = default_scenario_path().read_text()
    commented = tmp_path / "commented.toml"
    commented.write_text("# a comment of my own\n" + original)
    changed = tmp_path / "changed.toml"
    changed.write_text(original.replace("duration_s = 100.0", "duration_s = 50.0"))
    base = scenario_digest(load_scenario())
    assert scenario_digest(load_scenario(commented)) == base
    assert scenario_digest(load_scenario(changed)) != base


def test_awkward_floats_round_trip():
    scenario = load_scenario()
    odd = dataclasses.replace(scenario, camera=dataclasses.replace(
        scenario.camera, pixel_noise_px=1e-17, range_m=250.1 + 0.2, frame_rate_hz=100.0 / 3.0))
    assert parse_scenario(scenario_toml(odd)) == odd
