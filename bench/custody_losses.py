"""Why the team loses its targets: the cause of each loss of custody, and how long until regained.

A target is *held* while some UAV observed it within the last second (``bench/camera_coverage.py``'s
rule); a loss is a step at which a held target stops being held. At that step, for the UAV that
observed it last, the cause is classified as: its gimbal is centred on another target (and
whether its path still is on this one), the target is out of range, occluded, or in view but
missed. Default scenario, cooperative method (or the one given), 100 s runs.

Usage: python bench/custody_losses.py [RUNS] [PROCESSES] [METHOD]. Seeds 1..RUNS. Prints the
shares; asserts nothing.
"""

from __future__ import annotations

import sys
from collections import Counter
from multiprocessing import Pool

import numpy as np

from tools.lockstep import LockstepRun
from mission.scenario import load_scenario

HELD_WITHIN_S = 1.0
FAR_M = 230.0
"""Horizontal distance beyond which a target counts as out of the camera's range, m."""


def _cause(run: LockstepRun, uav, k: int, true_p_ne: np.ndarray) -> str:
    tracker, target_id = uav.tracker, k + 1
    held = tracker.gimbal_pose
    centre = held.pose.centre_target_id if held is not None and held.pose.target_ids else tracker.path_target_id
    if centre != target_id:
        path = "path still on it" if tracker.path_target_id == target_id else "path on another too"
        return f"gimbal centred on another target ({path})"
    p_uav = np.asarray(uav.vehicle.sim.state.p_ned_m, float)
    target = np.array([*true_p_ne[k], 0.0])
    if np.hypot(*(target[:2] - p_uav[:2])) > FAR_M:
        return "out of range"
    if not run.city.line_of_sight(p_uav, target):
        return "occluded"
    return "aimed at it, in view, missed"


def _job(args: tuple[int, str]) -> tuple[Counter, list[float]]:
    seed, method = args
    scenario = load_scenario()
    run = LockstepRun(scenario, seed, method)
    step_s = scenario.tracker.plan_period_s
    causes, gaps, lost_at, was_held = Counter(), [], {}, None
    try:
        for i in range(int(round(scenario.sim.duration_s / step_s)) + 1):
            t_s = i * step_s
            run.step(t_s)
            if t_s < 2.0:
                continue
            true_p, _ = run.truth.state_at(t_s)
            last = [max(((u.tracker.tracks.filters[k + 1].last_observed_s or -np.inf), j)
                        for j, u in enumerate(run.uavs)) for k in range(true_p.shape[0])]
            held = np.array([t_s - s <= HELD_WITHIN_S for s, _ in last])
            if was_held is not None:
                for k in np.flatnonzero(was_held & ~held):
                    causes[_cause(run, run.uavs[last[k][1]], k, true_p)] += 1
                    lost_at[k] = t_s
                for k in np.flatnonzero(~was_held & held):
                    if k in lost_at:
                        gaps.append(t_s - lost_at.pop(k))
            was_held = held
    finally:
        run.close()
    return causes, gaps


def main(argv: list[str]) -> int:
    runs = int(argv[0]) if argv else 8
    processes = int(argv[1]) if len(argv) > 1 else 2
    method = argv[2] if len(argv) > 2 else "cooperative"
    with Pool(processes) as pool:
        results = pool.map(_job, [(seed, method) for seed in range(1, runs + 1)])
    causes = sum((c for c, _ in results), Counter())
    gaps = np.array([g for _, run_gaps in results for g in run_gaps])
    total = sum(causes.values())
    print(f"losses of custody, {method}, default scenario, seeds 1-{runs}: {total / runs:.1f} per run")
    for cause, count in causes.most_common():
        print(f"| {cause} | {count / total:.0%} |")
    if gaps.size:
        print(f"regained: {gaps.size} of {total}; time to regain median {np.median(gaps):.1f} s, "
              f"mean {gaps.mean():.1f} s, 90th percentile {np.percentile(gaps, 90):.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
