"""Truth logs of live runs: merge the vehicles' parts, read trajectories back (for Fig. 4)."""

from __future__ import annotations

import heapq
from pathlib import Path

from protocol.codec import Codec
from protocol.tlog import TlogWriter, read_tlog


def merge_truth_logs(parts: list[Path], merged: Path) -> int:
    """Merge tlogs by record time into ``merged``; the parts are removed. Returns the records."""
    streams = [list(read_tlog(p)) for p in parts]
    count = 0
    with TlogWriter(merged) as writer:
        for t_us, raw in heapq.merge(*streams, key=lambda rec: rec[0]):
            writer.write(t_us, raw)
            count += 1
    for p in parts:
        p.unlink()
    return count


def trajectories_from_truth_log(path: Path, scenario, period_s: float = 1.0) -> dict | None:
    """True UAV (SIM_STATE) and target (TARGET_TRUTH) tracks, one sample per ``period_s``.

    Each vehicle writes, at every telemetry instant, the targets' TARGET_TRUTH (which carries the
    simulated time) and then its own SIM_STATE; a SIM_STATE belongs to the time of the
    TARGET_TRUTH before it from the same vehicle.
    """
    from protocol.units import GeoOrigin

    o = scenario.origin
    origin = GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m)
    codec = Codec(255, 190)
    targets: dict[int, dict[int, list[float]]] = {}
    uavs: dict[int, dict[int, list[float]]] = {}
    slot_of_vehicle: dict[int, int] = {}
    for _, raw in read_tlog(path):
        for msg in codec.feed(raw, end_of_packet=True):
            kind, sysid = msg.get_type(), msg.get_srcSystem()
            if kind == "TARGET_TRUTH":
                slot = int(round(msg.time_usec * 1e-6 / period_s))
                slot_of_vehicle[sysid] = slot
                targets.setdefault(slot, {})[msg.target_id] = [msg.north_m, msg.east_m]
            elif kind == "SIM_STATE" and sysid in slot_of_vehicle:
                ned = origin.to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7)
                uavs.setdefault(slot_of_vehicle[sysid], {})[sysid] = [float(ned[0]), float(ned[1])]
    ids = sorted({u for per_slot in uavs.values() for u in per_slot})
    slots = [s for s in sorted(targets) if s in uavs and len(uavs[s]) == len(ids)]
    if not slots:
        return None
    return {
        "times_s": [s * period_s for s in slots],
        "target_ne_m": [[targets[s][k] for k in sorted(targets[s])] for s in slots],
        "uav_ne_m": [[uavs[s][u] for u in ids] for s in slots],
    }
