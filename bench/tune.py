"""Quick tuning harness: a few seeds of both methods, summarised like the experiment command.

Usage::

    .venv/bin/python bench/tune.py OVERRIDES SEEDS DURATION_S [--procs N] [--first-seed S]

``OVERRIDES`` is JSON. Top-level keys ``tracker``, ``uavs``, ``city`` (and any other scenario
section) replace fields of the loaded default scenario; the key ``setup`` replaces fields of each
tracker's :class:`gcs.config.TrackerSetup` after it is built (nested dicts go into nested frozen
dataclasses such as ``planner``, ``sensor_manager``, ``filter_config``; enum fields take the
enum's value string). Example::

    .venv/bin/python bench/tune.py '{"city": {"size_m": 750}, "setup": {"planner": {"w_proximity": 2}}}' 6 100

Prints, per method, the mean absolute north/east error of each UAV's own estimate and of the team's
best, the ANEES, the conflict fractions, the improvement of cooperative over independent, the wall
time and the mean tracker-run time per run. A benchmark, not a test: it never asserts.
"""

from __future__ import annotations

import argparse
import dataclasses
import enum
import json
import sys
import time
from multiprocessing import Pool
from typing import Any

import tools.lockstep as lockstep
from gcs.config import tracker_setup
from tools.metrics import summarize
from mission.scenario import load_scenario


def _replace(obj: Any, changes: dict) -> Any:
    """``dataclasses.replace`` that recurses into nested dataclasses and converts enum values."""
    kwargs = {}
    for name, value in changes.items():
        current = getattr(obj, name)
        if isinstance(value, dict) and dataclasses.is_dataclass(current):
            kwargs[name] = _replace(current, value)
        elif isinstance(current, enum.Enum):
            kwargs[name] = type(current)(value)
        else:
            kwargs[name] = value
    return dataclasses.replace(obj, **kwargs)


def _job(args: tuple[dict, int, str, float]):
    over, seed, method, duration_s = args
    scenario = load_scenario()
    scenario = _replace(scenario, {k: v for k, v in over.items() if k != "setup"})
    setup_changes = over.get("setup")
    if setup_changes:
        lockstep.tracker_setup = lambda *a, **k: _replace(tracker_setup(*a, **k), setup_changes)
    t0 = time.process_time()
    record = lockstep.run_once(scenario, seed, method, duration_s)
    return record, time.process_time() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("overrides", help="JSON overrides (see the module docstring)")
    parser.add_argument("seeds", type=int, help="number of seeds (runs per method)")
    parser.add_argument("duration_s", type=float, help="length of each run, s")
    parser.add_argument("--procs", type=int, default=2, help="worker processes")
    parser.add_argument("--first-seed", type=int, default=0, help="first seed")
    args = parser.parse_args(argv)
    over = json.loads(args.overrides)
    jobs = [(over, seed, method, args.duration_s)
            for seed in range(args.first_seed, args.first_seed + args.seeds)
            for method in ("independent", "cooperative")]
    t0 = time.time()
    with Pool(args.procs) as pool:
        results = pool.map(_job, jobs)
    by_method: dict[str, list] = {"independent": [], "cooperative": []}
    cpu: dict[str, list[float]] = {"independent": [], "cooperative": []}
    for record, cpu_s in results:
        by_method[record.method].append(record)
        cpu[record.method].append(cpu_s)
    summary = summarize(by_method, "default", args.duration_s, args.first_seed)
    for name, m in summary["methods"].items():
        print(f"{name:12s} N {m['mean_abs_north_m']:6.1f} E {m['mean_abs_east_m']:6.1f} | team N "
              f"{m['team_mean_abs_north_m']:6.1f} E {m['team_mean_abs_east_m']:6.1f} | anees "
              f"{m['anees']:5.2f} | gc {m['gimbal_conflict_fraction']:.2f} pc "
              f"{m['path_conflict_fraction']:.2f} | cpu/run {sum(cpu[name]) / len(cpu[name]):.1f}s")
        print("             per target N/E:", " ".join(
            f"{t['mean_abs_north_m']:.0f}/{t['mean_abs_east_m']:.0f}" for t in m["per_target"]))
    imp, team = summary["improvement_pct"], summary["team_improvement_pct"]
    print(f"improvement N {imp['north']:.1f}% E {imp['east']:.1f}% | team N {team['north']:.1f}% "
          f"E {team['east']:.1f}% | wall {time.time() - t0:.0f}s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
