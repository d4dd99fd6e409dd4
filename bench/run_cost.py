"""Where one lockstep run's CPU goes: the paper experiment's cost, part by part.

Runs one 100 s run of each method (after a short warm-up run, so compiled kernels and imports are
not counted) with timers wrapped around the stages of a step, and prints each stage's CPU time
(s of ``time.process_time``, a stage's time includes the stages within it) and the messages the
run put on each link, by type. Timers cost about a microsecond a call, counted in their stage.
Asserts nothing.

Usage: python bench/run_cost.py [SEED] [METHOD ...]   (default: seed 2, independent cooperative)
"""

from __future__ import annotations

import collections
import sys
import time
from pathlib import Path

STAGES = [  # (module, class, method): the parts of a lockstep step, outermost first
    ("tools.lockstep", "LockstepRun", "_step_vehicle"),
    ("vehicle_sim.node", "VehicleNode", "step"),
    ("tools.lockstep", "LockstepRun", "_step_tracker"),
    ("gcs.tracker", "TrackerNode", "handle"),
    ("gcs.team", "TeamState", "on_message"),
    ("gcs.tracker", "TrackerNode", "tick"),
    ("gcs.tracker", "TrackerNode", "_process_detections"),
    ("gcs.tracker", "TrackerNode", "_plan"),
    ("gcs.tracks", "TrackBank", "predict"),
    ("gcs.team_fusion", "TeamFusion", "step"),
    ("gcs.target_search", "TargetSearch", "step"),
    ("gcs.tracker", "TrackerNode", "_paper_decisions"),
    ("gcs.tracker", "TrackerNode", "_gimbal_decisions"),
    ("gcs.tracker", "TrackerNode", "_share_estimates"),
    ("tools.lockstep", "LockstepRun", "sample"),
]


def _timed(cpu: collections.Counter) -> None:
    import importlib

    for module, cls_name, name in STAGES:
        cls = getattr(importlib.import_module(module), cls_name)
        inner, key = getattr(cls, name), f"{cls_name}.{name}"

        def timed(*args, _inner=inner, _key=key, **kwargs):
            start = time.process_time()
            try:
                return _inner(*args, **kwargs)
            finally:
                cpu[_key] += time.process_time() - start

        setattr(cls, name, timed)


def _count_messages(run, counts: collections.Counter) -> None:
    from protocol.dialect import mavlink_module

    names = {i: m.msgname for i, m in mavlink_module().mavlink_map.items()}
    for bus, link in ((run.vehicle_bus, "vehicle"), (run.team_bus, "team")):
        def counted(src, dst, packet, t_s, _send=bus.send, _link=link):
            counts[(_link, names.get(packet[7] | (packet[8] << 8) | (packet[9] << 16), "?"))] += 1
            return _send(src, dst, packet, t_s)

        bus.send = counted


def main(argv=None) -> int:
    args = argv if argv is not None else sys.argv[1:]
    seed = int(args[0]) if args else 2
    methods = args[1:] or ["independent", "cooperative"]
    from mission.scenario import load_scenario
    from tools.lockstep import LockstepRun, run_once

    scenario = load_scenario(None)
    run_once(scenario, seed, "cooperative", 10.0)  # warm-up: kernels loaded, modules imported
    cpu: collections.Counter = collections.Counter()
    _timed(cpu)
    for method in methods:
        cpu.clear()
        counts: collections.Counter = collections.Counter()
        run = LockstepRun(scenario, seed, method)
        _count_messages(run, counts)
        start = time.process_time()
        run.run(100.0)
        total = time.process_time() - start
        print(f"{method}, seed {seed}, 100 s: {total:.2f} s CPU")
        for _, cls_name, name in STAGES:
            print(f"  {cls_name + '.' + name:36s} {cpu[f'{cls_name}.{name}']:6.2f} s")
        print(f"  messages: {sum(counts.values())}")
        for (link, kind), n in counts.most_common():
            print(f"    {link:8s} {kind:32s} {n:6d}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    raise SystemExit(main())
