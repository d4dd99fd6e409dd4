"""Where the error comes from: each target's error by how long the team has not observed it.

At every sample (0.5 s, from t = 2 s) of a lockstep run, for every UAV's own estimate of every
target: the absolute position error (north and east combined, m) and the time since the *team*
last observed that target itself (the latest own observation of any UAV). Binned by that time,
it gives each bin's share of the samples, its mean error, and its share of the total error
(share x mean / overall mean): whether the error is many targets a little stale or a few lost for
long. Default scenario, 100 s runs, seeds 1..RUNS.

Usage: python -m bench.error_budget [RUNS] [PROCESSES] [METHOD], from the project root (it imports
its neighbours in ``bench/``). Prints a table; asserts nothing.
"""

from __future__ import annotations

import sys
from multiprocessing import Pool

import numpy as np

from bench.sampled_run import runs_processes_method, sample_instants
from mission.scenario import load_scenario

BIN_EDGES_S = (0.0, 1.0, 5.0, 15.0, 30.0, 60.0, np.inf)
"""Time since the team's last own observation of a target, s."""


def _job(args: tuple[int, str]) -> tuple[np.ndarray, np.ndarray]:
    """(staleness s, |error| m) of every (sample, UAV, target) of one run."""
    seed, method = args
    stale, error = [], []
    for t_s, run in sample_instants(load_scenario(), seed, method):
        true_p, _ = run.truth.state_at(t_s)
        ids = run.uavs[0].tracker.tracks.target_ids
        last = np.array([max((u.tracker.tracks.filters[t].last_observed_s or -np.inf) for u in run.uavs)
                         for t in ids])
        since = np.where(np.isfinite(last), t_s - last, t_s)  # never observed: since the start
        for uav in run.uavs:
            k = uav.tracker.tracks.knowledge()
            stale.append(since)
            error.append(np.hypot(*(k.p_ne_m - true_p).T))
    return np.concatenate(stale), np.concatenate(error)


def main(argv: list[str]) -> int:
    runs, processes, method = runs_processes_method(argv, 30)
    with Pool(processes) as pool:
        results = pool.map(_job, [(seed, method) for seed in range(1, runs + 1)])
    stale = np.concatenate([s for s, _ in results])
    error = np.concatenate([e for _, e in results])
    print(f"{method}, default scenario, seeds 1-{runs}, 100 s; each UAV's own estimate of each target, "
          f"every 0.5 s from 2 s: mean position error {error.mean():.1f} m (north and east combined)")
    print("| not observed by the team for | share of samples | mean error (m) | share of the error |")
    print("|---|---|---|---|")
    for lo, hi in zip(BIN_EDGES_S[:-1], BIN_EDGES_S[1:]):
        inside = (stale >= lo) & (stale < hi)
        if not inside.any():
            continue
        span = f"{lo:g}-{hi:g} s" if np.isfinite(hi) else f"{lo:g} s or more"
        print(f"| {span} | {inside.mean():.1%} | {error[inside].mean():.1f} | "
              f"{error[inside].sum() / error.sum():.1%} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
