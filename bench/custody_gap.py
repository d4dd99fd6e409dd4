"""Where a method's remaining error comes from: how long each target goes unobserved, how fast
the error grows while it is, per target, and what the same growth would cost with the clairvoyant
bound's observations.

From each lockstep run (:func:`tools.lockstep.run_once`, default scenario, 100 s) of the method:
every 0.5 s from t = 2 s (the coverage rule's samples, ``bench/camera_coverage.py``), each
target's *staleness*: 0 while some UAV detected it within the last second, else the time since
the last sample at which one had, plus that second. Each UAV's own absolute error, the mean of
north and east, is binned by the staleness. The clairvoyant bound (:func:`bench.coverage_bound.fly_bound`,
the same seeds, the same vehicles and cameras) gives its own staleness shares; mapping them through
the method's error per bin answers: *with the observations the bound makes, and this tracker's
growth between them, what would the error be?* A planner can change when targets are observed;
how fast the error grows between observations is the estimator's (and the targets' turns).

Usage: python -m bench.custody_gap [RUNS] [PROCESSES] [METHOD], from the project root. Seeds
1..RUNS. Prints tables; asserts nothing.
"""

from __future__ import annotations

import sys
from multiprocessing import Pool

import numpy as np

from bench.coverage_bound import fly_bound
from bench.sampled_run import runs_processes_method
from tools.metrics import SEEN_WITHIN_S
from mission.scenario import load_scenario

BIN_EDGES_S = (0.0, 1.0, 5.0, 15.0, 30.0, 60.0, np.inf)


def staleness_s(times_s: np.ndarray, team_seen: np.ndarray) -> np.ndarray:
    """(T, K) staleness of each target at each sample (module docstring) from ``team_seen``
    (T, K), whether some UAV saw it within :data:`SEEN_WITHIN_S` of each sample at ``times_s``.
    Never seen: the time since the start."""
    out = np.empty(team_seen.shape)
    last = np.full(team_seen.shape[1], -np.inf)
    for i, t_s in enumerate(times_s):
        last = np.where(team_seen[i], t_s, last)
        out[i] = np.where(team_seen[i], 0.0, np.where(np.isfinite(last), t_s - last + SEEN_WITHIN_S, t_s))
    return out


def _method_job(args: tuple[int, str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(staleness, error, target index) of every (UAV, sample, target) of one run of a method."""
    from tools.lockstep import run_once

    seed, method = args
    scenario = load_scenario()
    record = run_once(scenario, seed, method, scenario.sim.duration_s)
    stale = staleness_s(record.times_s, record.own_seen.any(axis=0))  # (T, K)
    error = record.own_abs_error_m.mean(axis=3)  # (U, T, K), the mean of north and east
    target = np.broadcast_to(np.arange(error.shape[2]), error.shape)
    return np.broadcast_to(stale, error.shape).ravel(), error.ravel(), target.ravel()


def _bound_job(seed: int) -> np.ndarray:
    """The staleness of every (sample, target) of the clairvoyant bound's run of a seed."""
    record = fly_bound(load_scenario(), seed)
    return staleness_s(record.times_s, record.own_seen.any(axis=0)).ravel()


def _bins(stale: np.ndarray) -> list[np.ndarray]:
    return [(stale >= lo) & (stale < hi) for lo, hi in zip(BIN_EDGES_S[:-1], BIN_EDGES_S[1:])]


def _span(lo: float, hi: float) -> str:
    return f"{lo:g}-{hi:g} s" if np.isfinite(hi) else f"{lo:g} s or more"


def main(argv: list[str]) -> int:
    runs, processes, method = runs_processes_method(argv, 30, "custody")
    seeds = range(1, runs + 1)
    with Pool(processes) as pool:
        measured = pool.map(_method_job, [(s, method) for s in seeds])
        bound = np.concatenate(pool.map(_bound_job, seeds))
    stale = np.concatenate([m[0] for m in measured])
    error = np.concatenate([m[1] for m in measured])
    target = np.concatenate([m[2] for m in measured])
    print(f"{method}, default scenario, seeds 1-{runs}, 100 s: mean own error {error.mean():.1f} m per axis "
          f"(north and east averaged); every 0.5 s from 2 s")
    print()
    print("| not observed by the team for | share of samples | mean error per axis (m) | share of the error "
          "| the bound's share of samples |")
    print("|---|---|---|---|---|")
    what_if = 0.0
    for (lo, hi), inside, bound_inside in zip(zip(BIN_EDGES_S[:-1], BIN_EDGES_S[1:]), _bins(stale), _bins(bound)):
        if not inside.any():
            continue
        mean = error[inside].mean()
        what_if += bound_inside.mean() * mean
        print(f"| {_span(lo, hi)} | {inside.mean():.1%} | {mean:.1f} | {error[inside].sum() / error.sum():.1%} "
              f"| {bound_inside.mean():.1%} |")
    print()
    print(f"With the bound's observations and this tracker's error per bin: {what_if:.1f} m per axis "
          f"(measured {error.mean():.1f} m).")
    print()
    print("| target | mean error per axis (m) | share of samples unobserved 15 s or more | "
          "error growth while unobserved 1-30 s (m/s) |")
    print("|---|---|---|---|")
    for k in np.unique(target):
        mine = target == k
        growing = mine & (stale >= 1.0) & (stale < 30.0)
        slope = np.polyfit(stale[growing], error[growing], 1)[0] if growing.sum() > 2 else float("nan")
        print(f"| {k + 1} | {error[mine].mean():.1f} | {(stale[mine] >= 15.0).mean():.1%} | {slope:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
