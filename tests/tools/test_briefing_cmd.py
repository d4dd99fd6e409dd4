"""``cooptrack cue``, ``cooptrack map export``, and the tracker's --cue and --map."""

import json

from mission.cue import read_cue
from mission.geojson_map import read_map
from mission.scenario import load_scenario
from tests.foreign_vehicle import HAND_MAP
from tests.support import cli_status, cue_file
from tools.simulated_mission import scenario_origin
from vehicle_sim.initial import mission_cue


def test_cue_writes_the_experiment_s_cue(tmp_path, capsys):
    assert cli_status(["cue", "--seed", "17", "--out", str(tmp_path / "cue.json")]) == 0
    assert "the cue of 5 targets, seed 17" in capsys.readouterr().out
    scenario = load_scenario()
    cue = read_cue(tmp_path / "cue.json", scenario_origin(scenario))
    assert abs(cue.p_ne_m - mission_cue(scenario, 17).p_ne_m).max() < 1e-3


def test_map_export_writes_the_scenario_s_city(tmp_path, capsys):
    assert cli_status(["map", "export", "--out", str(tmp_path / "city.geojson")]) == 0
    assert "14 streets and 32 buildings" in capsys.readouterr().out
    loaded = read_map(tmp_path / "city.geojson", scenario_origin(load_scenario()))
    assert loaded.city.n_buildings == 32 and len(loaded.city.roads.node_ne_m) == 49


def test_a_broken_scenario_or_an_unwritable_file_is_a_usage_error(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[origin]\n")
    assert cli_status(["cue", "--scenario", str(bad), "--out", str(tmp_path / "c.json")]) == 2
    assert "bad.toml" in capsys.readouterr().err
    assert cli_status(["map", "export", "--out", str(tmp_path / "no such folder" / "m.geojson")]) == 2
    assert "cannot write it" in capsys.readouterr().err
    assert cli_status(["map"]) == 2  # the action is required


def test_the_tracker_refuses_a_broken_cue_or_map_clearly(tmp_path, capsys):
    base = ["tracker", "--sysid", "1", "--vehicle", "127.0.0.1:9", "--duration", "0.1"]
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({"targets": [{"id": 1}]}))
    assert cli_status([*base, "--cue", str(broken)]) == 2
    err = capsys.readouterr().err
    assert "broken.json: targets[0]: missing" in err
    hand = tmp_path / "hand.geojson"
    hand.write_text(json.dumps({**HAND_MAP, "features": HAND_MAP["features"][3:]}))  # buildings only
    assert cli_status([*base, "--cue", str(cue_file(tmp_path)), "--map", str(hand)]) == 2
    assert "hand.geojson: no streets" in capsys.readouterr().err
    assert cli_status(base) == 2  # --cue is required
