"""Run manifests of both formats: 2 (this version: cue, map, gimbal protocol) and 1 (cooptrack 0.2)."""

import hashlib
import re

import pytest

from mission.scenario import load_scenario
from mission.scenario_text import scenario_toml
from protocol.manifest import ManifestError
from tools.run_manifest import TrackerRun, tracker_run
from tools.simulated_mission import recorded_mission
from vehicle_sim.initial import mission_cue


def _format_1_document(seed=7):
    """A manifest as cooptrack 0.2 wrote it: its canonical scenario had no [sensor_model], no
    gimbal kind and no detector identity or false alarms."""
    text = _without_sharing_keys(_without_detector_keys(scenario_toml(load_scenario())))
    text = re.sub(r"\[sensor_model\]\n(?:[^\[\n][^\n]*\n)*\n?", "", text)
    text = text.replace('kind = "pan_tilt"\n', "")
    assert "sensor_model" not in text and "kind =" not in text
    return {"format": 1, "cooptrack_version": "0.2.0", "runner": "lockstep", "sysid": 1, "seed": seed,
            "method": "cooperative", "signed": False, "tracker_overrides": [],
            "scenario": {"name": "default.toml", "sha256": hashlib.sha256(text.encode()).hexdigest(), "toml": text}}


def _without_detector_keys(text):
    """A canonical scenario as written before [camera] gained identity and false_alarms_per_frame."""
    text = text.replace('identity = "known"\n', "").replace("false_alarms_per_frame = 0.0\n", "")
    assert "identity" not in text and "false_alarms" not in text
    return text


def _without_sharing_keys(text):
    """A canonical scenario as written before [tracker] gained the event sharing's keys (and the
    path claims' message, which came after them)."""
    text = re.sub(r"^(estimate_sharing|event_share_\w+|path_claim_message) = .*\n", "", text, flags=re.M)
    assert "estimate_sharing" not in text and "event_share" not in text and "path_claim" not in text
    return text


def test_a_manifest_written_before_event_sharing_re_runs_sharing_periodically_whatever_the_team():
    import dataclasses

    base = load_scenario()
    scenario = dataclasses.replace(base, uavs=dataclasses.replace(base.uavs, count=16))  # "auto": events
    assert scenario.tracker.shares_by_events(16)
    document = TrackerRun(sysid=1, seed=3, method="cooperative", scenario=scenario, signed=False,
                          runner="lockstep", version="0.3.0", cue=mission_cue(scenario, 3)).document()
    text = _without_sharing_keys(document["scenario"]["toml"])
    document["scenario"].update(toml=text, sha256=hashlib.sha256(text.encode()).hexdigest())
    tracker = tracker_run(document, "older.tlog").scenario.tracker
    assert tracker.estimate_sharing == "periodic" and not tracker.shares_by_events(16)
    assert tracker == dataclasses.replace(scenario.tracker, estimate_sharing="periodic", path_claim_message="PATH_CLAIM")


def test_a_manifest_written_before_path_options_re_runs_sending_path_claims():
    """A tracker of before PATH_OPTIONS sent one PATH_CLAIM per option: its re-run does too."""
    import dataclasses

    scenario = load_scenario()
    document = TrackerRun(sysid=1, seed=3, method="cooperative", scenario=scenario, signed=False,
                          runner="lockstep", version="0.3.0", cue=mission_cue(scenario, 3)).document()
    text = re.sub(r"^path_claim_message = .*\n", "", document["scenario"]["toml"], flags=re.M)
    document["scenario"].update(toml=text, sha256=hashlib.sha256(text.encode()).hexdigest())
    tracker = tracker_run(document, "older.tlog").scenario.tracker
    assert tracker == dataclasses.replace(scenario.tracker, path_claim_message="PATH_CLAIM")


def test_a_format_2_manifest_written_before_the_detector_keys_re_runs_with_named_detections():
    scenario = load_scenario()
    document = TrackerRun(sysid=1, seed=3, method="cooperative", scenario=scenario, signed=False,
                          runner="lockstep", version="0.3.0", cue=mission_cue(scenario, 3)).document()
    text = _without_detector_keys(document["scenario"]["toml"])
    document["scenario"].update(toml=text, sha256=hashlib.sha256(text.encode()).hexdigest())
    assert tracker_run(document, "older.tlog").scenario == scenario


def test_a_format_1_manifest_re_runs_as_that_tracker_did():
    run = tracker_run(_format_1_document(), "old.tlog")
    default = load_scenario()
    assert run.scenario.sensor_model == default.sensor_model  # 0.2's R: the simulated errors
    assert run.scenario.tracker.estimate_sharing == "periodic"
    assert run.scenario.gimbal.kind == "pan_tilt" and run.cue is None and run.gimbal_protocol == "mount"
    cue, city = recorded_mission(run.scenario, run.seed, run.cue, run.map_document)
    assert cue.p_ne_m.tobytes() == mission_cue(default, 7).p_ne_m.tobytes() and city.n_buildings == 32


def test_a_format_2_manifest_round_trips():
    scenario = load_scenario()
    run = TrackerRun(sysid=2, seed=None, method="custody", scenario=scenario, signed=True, runner="live",
                     version="0.3.0", cue=mission_cue(scenario, 4), gimbal_protocol="v2")
    back = tracker_run(run.document(), "new.tlog")
    assert back.cue.p_ne_m.tobytes() == run.cue.p_ne_m.tobytes() and back.seed is None
    assert (back.gimbal_protocol, back.method, back.map_document) == ("v2", "custody", None)


@pytest.mark.parametrize("change", ["digest", "protocol"])
def test_a_damaged_manifest_is_refused(change):
    scenario = load_scenario()
    document = TrackerRun(sysid=1, seed=3, method="cooperative", scenario=scenario, signed=False,
                          runner="lockstep", version="0.3.0", cue=mission_cue(scenario, 3)).document()
    if change == "digest":
        document["scenario"]["toml"] = document["scenario"]["toml"].replace("count = 5", "count = 4")
    else:
        document["gimbal_protocol"] = "v3"
    with pytest.raises(ManifestError):
        tracker_run(document, "bad.tlog")
