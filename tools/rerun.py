"""Re-running a tracker on its recorded input (``cooptrack replay --rerun``); see tools.replay."""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import groupby
from pathlib import Path

import numpy as np


class RerunError(ValueError):
    """The tlog cannot be re-run (not a tracker's tlog, or its scenario does not load)."""


@dataclass(frozen=True)
class RerunReport:
    ok: bool
    text: str
    notes: tuple[str, ...] = ()  # what the user should know besides the verdict (stderr)


def _decode(records):
    from protocol.codec import Codec

    codec = Codec(255, 190)
    out = []
    for t_us, raw in records:
        msgs = codec.feed(raw, end_of_packet=True)
        out.append((t_us, raw, msgs[0] if msgs else None))
    return out


def _tracker_identity(decoded) -> tuple[int, str]:
    """(sysid, method) of the tracker that wrote the tlog: its vehicle (component 1) is the only
    autopilot in it, and the tracker's own TRACKER_STATUS says its mode."""
    from gcs.config import method_name
    from protocol.messages import CooptrackMode

    sysid = next((m.get_srcSystem() for _, _, m in decoded if m is not None and m.get_srcComponent() == 1), None)
    if sysid is None:
        raise RerunError("no vehicle traffic in it: not a cooptrack tracker's tlog")
    for _, _, msg in decoded:
        if msg is not None and msg.get_type() == "TRACKER_STATUS" and msg.get_srcSystem() == sysid:
            try:
                return sysid, method_name(CooptrackMode(msg.mode))
            except ValueError:
                raise RerunError(f"its TRACKER_STATUS names an unknown mode {msg.mode}") from None
    raise RerunError(f"no TRACKER_STATUS from system {sysid} in it: not a cooptrack tracker's tlog")


def rerun(records, tolerance_m: float, truncated: bool = False, *, seed: int | None = None,
          scenario_path: Path | None = None, where: str = "the tlog") -> RerunReport:
    """Re-run the tracker of a tlog's ``records`` and compare what it sends with what was recorded.

    Scenario, cue, map and method come from the tlog's run manifest (:mod:`tools.run_manifest`);
    ``seed`` and ``scenario_path`` (the ``replay`` flags, None when not given) must agree with it,
    or stand in for it in a tlog written before manifests. Raises RerunError for a tlog that cannot
    be re-run and ManifestConflict for a flag that contradicts the record.
    """
    from gcs.config import METHOD_MODES, tracker_setup
    from gcs.gimbal_control import GimbalProtocol
    from gcs.tracker import MAV_COMP_ID_ONBOARD_COMPUTER, TrackerNode
    from mission.geojson_map import MapError
    from tools.simulated_mission import recorded_mission
    from protocol.dialect import mavlink_module
    from protocol.manifest import ManifestError
    from tools.lockstep import TLOG_EPOCH_US
    from tools.run_manifest import rerun_inputs
    from tools.runtime import DEFAULT_SEED
    from mission.scenario import ScenarioError

    if truncated:  # the last time step may be cut short: compare up to the step before it
        last = records[-1][0]
        records = [r for r in records if r[0] != last]
    try:
        recorded, decoded = _split_manifest(_decode(records), where)
        sysid, status_method = _tracker_identity(decoded)
        if recorded is not None and recorded.sysid != sysid:
            raise RerunError(f"its run manifest names tracker {recorded.sysid}, its traffic tracker {sysid}")
        inputs = rerun_inputs(recorded, seed, scenario_path, DEFAULT_SEED)
        cue, city = recorded_mission(inputs.scenario, inputs.seed, inputs.cue, inputs.map_document)
    except (ManifestError, ScenarioError, MapError) as exc:
        raise RerunError(str(exc)) from None
    method = inputs.method or status_method
    mode = METHOD_MODES[method]
    node = TrackerNode(tracker_setup(inputs.scenario, cue, city, sysid, mode, mavlink_module(),
                                     gimbal_protocol=GimbalProtocol(inputs.gimbal_protocol)))
    own = (sysid, MAV_COMP_ID_ONBOARD_COMPUTER)
    lockstep = abs(records[0][0] - TLOG_EPOCH_US) < 86_400_000_000
    if lockstep:
        report = _rerun_lockstep(node, decoded, own, sysid)
    else:
        report = _rerun_live(node, decoded, own, sysid, tolerance_m)
    return RerunReport(report.ok, report.text, inputs.notes)


def _split_manifest(decoded, where: str):
    """(the recorded TrackerRun or None, the records that are not manifest chunks)."""
    from protocol.manifest import ManifestAssembler
    from tools.run_manifest import tracker_run

    assembler = ManifestAssembler()
    rest = [rec for rec in decoded if not assembler.feed(rec[2])]
    document = assembler.document()
    return (tracker_run(document, where) if document is not None else None), rest


def _source(msg):
    return (msg.get_srcSystem(), msg.get_srcComponent())


def _rerun_lockstep(node, decoded, own, sysid) -> RerunReport:
    from gcs.tracker import Link
    from protocol.codec import Codec
    from tools.lockstep import TLOG_EPOCH_US

    vehicle_codec, team_codec = Codec(sysid, own[1]), Codec(sysid, own[1])
    compared = 0
    for t_us, group in groupby(decoded, key=lambda rec: rec[0]):
        group = list(group)
        # the lockstep runner's own clock: step index times the plan period, float for float
        step_s = node.setup.plan_period_s
        t_s = round((t_us - TLOG_EPOCH_US) * 1e-6 / step_s) * step_s
        sent = [raw for _, raw, msg in group if msg is not None and _source(msg) == own]
        for _, _, msg in group:
            if msg is None or _source(msg) == own:
                continue
            link = Link.VEHICLE if msg.get_srcSystem() == sysid else Link.TEAM
            node.handle(msg, link, t_s)
        produced = []
        for out in node.tick(t_s):
            if out.link is Link.GCS:
                continue  # the lockstep runner drops it too
            codec = vehicle_codec if out.link is Link.VEHICLE else team_codec
            produced.append((out.message.get_type(), codec.encode(out.message)))
        for i, (recorded, (kind, frame)) in enumerate(zip(sent, produced)):
            if recorded != frame:
                return RerunReport(False, f"first divergence at t = {t_s:.2f} s, message {i} of the "
                                          f"step ({kind}): recorded {recorded.hex()} but re-run sent {frame.hex()}")
        if len(sent) != len(produced):
            return RerunReport(False, f"first divergence at t = {t_s:.2f} s: recorded {len(sent)} "
                                      f"messages sent, the re-run sent {len(produced)}")
        compared += len(sent)
    return RerunReport(True, f"lockstep re-run of tracker {sysid}: all {compared} sent messages "
                             f"reproduced byte for byte")


def _rerun_live(node, decoded, own, sysid, tolerance_m) -> RerunReport:
    from gcs.tracker import Link
    from protocol.messages import TargetEstimate

    origin = node.setup.origin
    t_s = 0.0
    recorded: dict[int, list] = {}
    produced: dict[int, list] = {}
    next_tick = 0.0
    for _, _, msg in decoded:
        if msg is None:
            continue
        if _source(msg) == own:
            if msg.get_type() == "TARGET_ESTIMATE":
                est = TargetEstimate.from_mavlink(msg, origin)
                recorded.setdefault(est.target_id, []).append(est)
            continue
        if msg.get_srcSystem() == sysid and hasattr(msg, "time_boot_ms"):
            t_s = max(t_s, msg.time_boot_ms * 1e-3)
        node.handle(msg, Link.VEHICLE if msg.get_srcSystem() == sysid else Link.TEAM, t_s)
        while t_s >= next_tick:
            for out in node.tick(next_tick):
                if out.link is not Link.GCS and out.message.get_type() == "TARGET_ESTIMATE":
                    est = TargetEstimate.from_mavlink(out.message, origin)
                    produced.setdefault(est.target_id, []).append(est)
            next_tick += node.setup.plan_period_s
    differences = []
    for target_id, mine in produced.items():
        theirs = recorded.get(target_id, [])
        times = np.array([e.time_s for e in theirs])
        for est in mine:
            if times.size == 0:
                break
            j = int(np.argmin(np.abs(times - est.time_s)))
            if abs(times[j] - est.time_s) <= 0.2:
                differences.append(float(np.hypot(*(est.p_ne_m - theirs[j].p_ne_m))))
    if not differences:
        return RerunReport(False, "live re-run: no estimates to compare")
    mean, worst = float(np.mean(differences)), float(np.max(differences))
    ok = mean <= tolerance_m and math.isfinite(mean)
    verdict = "within" if ok else "beyond"
    return RerunReport(ok, f"live re-run of tracker {sysid}: {len(differences)} estimates compared, mean "
                           f"position difference {mean:.2f} m ({verdict} the {tolerance_m:g} m tolerance on "
                           f"the mean), largest {worst:.2f} m (a live tracker's clock is not recorded, so "
                           f"it is not reproduced exactly)")
