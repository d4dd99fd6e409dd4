"""A tracker's run manifest: what its tlog records about the run, so a re-run needs no flags.

Both runners write it at the start of every tracker tlog (``cooptrack tracker --tlog`` and the
lockstep runner's ``tlog_dir``) as RUN_MANIFEST chunks (:mod:`protocol.manifest`). The document::

    {"format": 2,                          # this layout
     "cooptrack_version": "0.3.0",
     "runner": "live" | "lockstep",
     "sysid": 1, "method": "independent" | "cooperative" | "custody",
     "seed": 7,                            # the run's seed, null for a tracker given --cue
     "cue": {...},                         # the tracker's cue, exactly (mission.cue.Cue.record)
     "map": null,                          # the tracker's --map GeoJSON, null: the scenario's city
     "gimbal_protocol": "mount" | "v2",    # how the tracker pointed the gimbal
     "signed": true,                       # whether the tracker had a signing key (never the key)
     "scenario": {"name": "default.toml",  # the file it came from
                  "sha256": "...",         # digest of the canonical text below
                  "toml": "..."},          # mission.scenario_text.scenario_toml
     "tracker_overrides": []}              # TrackerSetup fields a lockstep run replaced

:func:`rerun_inputs` turns a manifest (or its absence, in a tlog written before manifests) and the
``replay`` flags into the scenario, cue, map and method of the re-run; a flag that contradicts the
record is a :class:`ManifestConflict`. Format 1 (cooptrack 0.2) had no cue and no map: its re-run
makes the cue from the seed and flies the scenario's city, as that tracker did.
"""

from __future__ import annotations

import hashlib
import tomllib
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from mission.cue import Cue, CueError
from protocol.manifest import ManifestError, manifest_messages
from tools.runtime import GIMBAL_PROTOCOL_NAMES, METHOD_NAMES
from mission.scenario import Scenario, ScenarioError, load_scenario, parse_scenario
from mission.scenario_text import scenario_digest, scenario_toml

MANIFEST_FORMAT = 2
READABLE_FORMATS = (1, 2)


class ManifestConflict(ValueError):
    """A ``replay`` flag that contradicts what the tlog records."""


def cooptrack_version() -> str:
    """The installed cooptrack's version ("unknown" when run from a tree that is not installed)."""
    try:
        return metadata.version("cooptrack")
    except metadata.PackageNotFoundError:
        return "unknown"


@dataclass(frozen=True)
class TrackerRun:
    """Everything a re-run of one tracker needs to know about the run it re-runs."""

    sysid: int
    seed: int | None
    method: str
    scenario: Scenario
    signed: bool
    runner: str
    version: str
    tracker_overrides: tuple[str, ...] = ()
    cue: Cue | None = None  # None: only in a format 1 manifest (the cue came from the seed)
    map_document: dict[str, Any] | None = None  # None: the scenario's generated city
    gimbal_protocol: str = "mount"

    def document(self) -> dict[str, Any]:
        source = self.scenario.source
        return {
            "format": MANIFEST_FORMAT, "cooptrack_version": self.version, "runner": self.runner,
            "sysid": self.sysid, "seed": self.seed, "method": self.method, "signed": self.signed,
            "scenario": {"name": Path(source).name if source else "", "sha256": scenario_digest(self.scenario),
                         "toml": scenario_toml(self.scenario)},
            "tracker_overrides": list(self.tracker_overrides),
            "cue": None if self.cue is None else self.cue.record(),
            "map": self.map_document,
            "gimbal_protocol": self.gimbal_protocol,
        }

    def frames(self, codec: Any) -> list[bytes]:
        """The manifest as encoded RUN_MANIFEST frames (``codec`` is a :class:`protocol.codec.Codec`)."""
        from protocol.dialect import mavlink_module

        return [codec.encode(msg) for msg in manifest_messages(self.document(), mavlink_module())]


def tracker_run(document: dict[str, Any], where: str) -> TrackerRun:
    """The :class:`TrackerRun` a manifest describes; ManifestError names what is wrong."""
    try:
        if document["format"] not in READABLE_FORMATS:
            raise ManifestError(f"{where}: run manifest format {document['format']!r} is not one of "
                                f"{READABLE_FORMATS}: this cooptrack cannot read it")
        recorded = document["scenario"]
        text, source = recorded["toml"], f"the scenario {recorded['name']} recorded in {where}"
        if hashlib.sha256(text.encode("utf-8")).hexdigest() != recorded["sha256"]:  # the canonical text's
            raise ManifestError(f"{where}: the recorded scenario does not match its recorded digest")
        scenario = parse_scenario(_with_later_keys(_scenario_text_of_0_2(text) if document["format"] == 1 else text),
                                  source)
        method, seed, sysid = document["method"], document["seed"], document["sysid"]
        cue = map_document = None
        gimbal_protocol = "mount"
        if document["format"] >= 2:
            cue = Cue.from_record(document["cue"], source=f"the cue recorded in {where}")
            map_document = document["map"]
            gimbal_protocol = document["gimbal_protocol"]
        if gimbal_protocol not in GIMBAL_PROTOCOL_NAMES:
            raise ManifestError(f"{where}: run manifest names an unknown gimbal protocol {gimbal_protocol!r}")
        seed_ok = isinstance(seed, int) or (seed is None and cue is not None)
        if method not in METHOD_NAMES or not seed_ok or not isinstance(sysid, int):
            raise ManifestError(f"{where}: run manifest has an invalid method, seed or sysid")
        if map_document is not None and not isinstance(map_document, dict):
            raise ManifestError(f"{where}: run manifest's map is not a GeoJSON object")
        return TrackerRun(sysid=sysid, seed=seed, method=method, scenario=scenario,
                          signed=bool(document["signed"]), runner=str(document["runner"]),
                          version=str(document["cooptrack_version"]),
                          tracker_overrides=tuple(document.get("tracker_overrides", ())),
                          cue=cue, map_document=map_document, gimbal_protocol=gimbal_protocol)
    except (KeyError, TypeError) as exc:
        raise ManifestError(f"{where}: run manifest lacks or garbles {exc}") from None
    except CueError as exc:
        raise ManifestError(str(exc)) from None
    except ScenarioError as exc:
        raise ManifestError(str(exc)) from None


def _scenario_text_of_0_2(text: str) -> str:
    """A scenario recorded by cooptrack 0.2 (manifest format 1), with what 0.3 added as that
    tracker had it: a pan-tilt gimbal, and a sensor model equal to the simulated errors (0.2 built
    R from ``[navigation]`` and ``[camera] pixel_noise_px``)."""
    data = tomllib.loads(text)
    nav, cam = data.get("navigation", {}), data.get("camera", {})
    model = {"pixel_px": cam.get("pixel_noise_px"),
             "attitude_bias_deg": nav.get("attitude_bias_sigma_deg"),
             "attitude_white_deg": nav.get("attitude_white_sigma_deg"),
             "heading_bias_deg": nav.get("heading_bias_sigma_deg"),
             "heading_white_deg": nav.get("heading_white_sigma_deg"),
             "gimbal_bias_deg": nav.get("gimbal_bias_sigma_deg"),
             "gimbal_white_deg": nav.get("gimbal_white_sigma_deg"),
             "gps_bias_ne_m": nav.get("gps_markov_sigma_ne_m"), "gps_bias_d_m": nav.get("gps_markov_sigma_d_m"),
             "gps_white_ne_m": nav.get("gps_white_sigma_ne_m"), "gps_white_d_m": nav.get("gps_white_sigma_d_m")}
    if "sensor_model" not in data:
        text += "\n[sensor_model]\n" + "".join(f"{k} = {v!r}\n" for k, v in model.items() if v is not None)
    if "kind" not in data.get("gimbal", {}):
        text = text.replace("[gimbal]\n", '[gimbal]\nkind = "pan_tilt"\n', 1)
    return text


def _with_later_keys(text: str) -> str:
    """A recorded scenario with the keys added since, as that tracker's vehicles had them:
    ``[camera] identity = "known"`` and ``false_alarms_per_frame = 0.0`` (every detection named,
    no clutter), ``[sensor_model] detector_names = true`` and ``association = "gnn"``, and
    ``[tracker] estimate_sharing = "periodic"`` (every team shared so before the option, whatever
    its size) with the event sharing's defaults, and ``path_claim_message = "PATH_CLAIM"`` (one
    message per path option, as trackers sent them before PATH_OPTIONS)."""
    data = tomllib.loads(text)
    camera = data.get("camera", {})
    added = "".join(line for key, line in (("identity", 'identity = "known"\n'),
                                           ("false_alarms_per_frame", "false_alarms_per_frame = 0.0\n"))
                    if key not in camera)
    text = text.replace("[camera]\n", "[camera]\n" + added, 1) if added else text
    if "detector_names" not in data.get("sensor_model", {"detector_names": None}):
        text = text.replace("[sensor_model]\n", "[sensor_model]\ndetector_names = true\n", 1)
    if "association" not in data.get("sensor_model", {"association": None}):
        text = text.replace("[sensor_model]\n", '[sensor_model]\nassociation = "gnn"\n', 1)
    tracker = data.get("tracker", {})
    added = "".join(line for key, line in (("estimate_sharing", 'estimate_sharing = "periodic"\n'),
                                           ("event_share_threshold_nats", "event_share_threshold_nats = 1.0\n"),
                                           ("event_share_refresh_s", "event_share_refresh_s = 5.0\n"),
                                           ("event_share_repeats", "event_share_repeats = 0\n"),
                                           ("path_claim_message", 'path_claim_message = "PATH_CLAIM"\n'))
                    if key not in tracker)
    return text.replace("[tracker]\n", "[tracker]\n" + added, 1) if added else text


@dataclass(frozen=True)
class RerunInputs:
    seed: int | None  # None: a tracker that was given its cue
    scenario: Scenario
    method: str | None  # None: take it from the tlog's TRACKER_STATUS
    notes: tuple[str, ...]  # what the user should know (printed on stderr)
    cue: Cue | None = None  # None: the cue of the seed
    map_document: dict[str, Any] | None = None  # None: the scenario's generated city
    gimbal_protocol: str = "mount"


def rerun_inputs(recorded: TrackerRun | None, seed_flag: int | None, scenario_flag: Path | None,
                 default_seed: int) -> RerunInputs:
    """Seed, scenario and method of a re-run: the recorded ones, checked against the flags.

    Raises ManifestConflict for a flag that contradicts the record, ScenarioError for a
    ``--scenario`` that does not load.
    """
    flag_scenario = load_scenario(scenario_flag) if scenario_flag is not None else None
    if recorded is None:
        seed = default_seed if seed_flag is None else seed_flag
        scenario = flag_scenario if flag_scenario is not None else load_scenario()
        note = (f"the tlog has no run manifest (written before cooptrack 0.2.0): re-running with seed "
                f"{seed} and scenario {Path(scenario.source).name}; pass the run's --seed and --scenario")
        return RerunInputs(seed, scenario, None, (note,))
    if seed_flag is not None and recorded.seed is None:
        raise ManifestConflict("the tlog records the tracker's cue, not a seed: leave --seed out")
    if seed_flag is not None and seed_flag != recorded.seed:
        raise ManifestConflict(f"the tlog records seed {recorded.seed}; --seed {seed_flag} contradicts "
                               f"it (leave --seed out to use the recorded one)")
    if flag_scenario is not None and scenario_digest(flag_scenario) != scenario_digest(recorded.scenario):
        raise ManifestConflict(f"--scenario {scenario_flag} is not the scenario the tlog records "
                               f"({recorded.scenario.source}): leave --scenario out to use the recorded one")
    if recorded.tracker_overrides:
        raise ManifestConflict(f"the run replaced tracker settings ({', '.join(recorded.tracker_overrides)}) "
                               f"that the manifest does not carry: it cannot be re-run from its tlog")
    notes = []
    if recorded.version != cooptrack_version():
        notes.append(f"recorded by cooptrack {recorded.version}, re-run by {cooptrack_version()}: "
                     f"a difference may come from the change of version")
    return RerunInputs(recorded.seed, recorded.scenario, recorded.method, tuple(notes), recorded.cue,
                       recorded.map_document, recorded.gimbal_protocol)
