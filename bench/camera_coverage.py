"""How much of the time the cameras see the targets, and what a UAV that sees none is doing.

The study behind `docs/results/gain_study.md`, "Coverage". Runs both methods on seeds 0..RUNS-1
of the default scenario and, every 0.5 s after the first 2 s, counts:

- per UAV, the share of targets it observed itself within the last second (its filter's last
  accepted detection); the team's share (observed by either UAV); how many targets the team
  holds at once;
- for a UAV that observes no target, what its camera is aimed at: a target being searched for
  (road hypotheses own its estimate), or a tracked target that is out of range, occluded, or in
  plain view but not detected.

Usage: python -m bench.camera_coverage [RUNS] [PROCESSES], from the project root (it imports
its neighbours in ``bench/``). Prints a table; asserts nothing.
"""

from __future__ import annotations

import sys
from collections import Counter
from multiprocessing import Pool

import numpy as np

from bench.sampled_run import sample_instants
from tools.lockstep import LockstepRun
from mission.scenario import load_scenario

FRESH_S = 1.0
"""A target observed within this long counts as seen, s."""
FAR_M = 230.0
"""Horizontal distance beyond which a target counts as out of the camera's range (250 m slant at
100 m altitude), m."""
METHODS = ("independent", "cooperative")


def _seen(tracker, t_s: float) -> np.ndarray:
    filters = tracker.tracks.filters
    return np.array([filters[k].last_observed_s is not None and t_s - filters[k].last_observed_s <= FRESH_S
                     for k in sorted(filters)])


def _idle_reason(run: LockstepRun, uav, true_p_ne: np.ndarray) -> str:
    """What the camera of a UAV that sees no target is aimed at."""
    tracker = uav.tracker
    held = tracker.gimbal_pose
    centre = held.pose.centre_target_id if held is not None and held.pose.target_ids else tracker.path_target_id
    if tracker.search.is_searching(centre):
        return "aimed at a searched target"
    p_uav = np.asarray(uav.vehicle.sim.state.p_ned_m, float)
    target = np.array([*true_p_ne[sorted(tracker.tracks.filters).index(centre)], 0.0])
    if np.hypot(*(target[:2] - p_uav[:2])) > FAR_M:
        return "aimed at a tracked target out of range"
    if not run.city.line_of_sight(p_uav, target):
        return "aimed at a tracked target, occluded"
    return "aimed at a tracked target in view, not detected"


def _job(args: tuple[int, str]) -> tuple[str, np.ndarray, Counter]:
    seed, method = args
    seen, idle = [], Counter()
    for t_s, run in sample_instants(load_scenario(), seed, method):
        true_p, _ = run.truth.state_at(t_s)
        row = [_seen(u.tracker, t_s) for u in run.uavs]
        seen.append(row)
        for uav, sees in zip(run.uavs, row):
            idle["samples"] += 1
            if not sees.any():
                idle[_idle_reason(run, uav, true_p)] += 1
    return method, np.array(seen), idle


def main(argv: list[str]) -> int:
    runs = int(argv[0]) if argv else 6
    processes = int(argv[1]) if len(argv) > 1 else 2
    with Pool(processes) as pool:
        results = pool.map(_job, [(seed, m) for seed in range(runs) for m in METHODS])
    print(f"coverage, default scenario, seeds 0-{runs - 1}, samples every 0.5 s after 2 s")
    print("| method | each UAV sees (share of targets) | team sees | team holds 0 / 1 / 2 / 3+ targets |"
          " UAV sees none: searching / out of range / occluded / in view |")
    print("|---|---|---|---|---|")
    for method in METHODS:
        seen = np.concatenate([s for m, s, _ in results if m == method])  # (samples, UAVs, targets)
        idle = sum((c for m, _, c in results if m == method), Counter())
        held = seen.any(axis=1).sum(axis=1)
        counts = np.bincount(np.minimum(held, 3), minlength=4) / len(held)
        reasons = [idle[r] / idle["samples"] for r in (
            "aimed at a searched target", "aimed at a tracked target out of range",
            "aimed at a tracked target, occluded", "aimed at a tracked target in view, not detected")]
        print(f"| {method} | {' / '.join(f'{x:.1%}' for x in seen.mean(axis=(0, 2)))} "
              f"| {seen.any(axis=1).mean():.1%} | {' / '.join(f'{x:.0%}' for x in counts)} "
              f"| {' / '.join(f'{x:.1%}' for x in reasons)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
