"""How much keeping custody of the path target buys: Method 2 with other path commitments.

``TrackerSetup.path_commitment`` (default 0.2, ``gcs/decisions.py``) raises the value of the
current path target by that fraction before the path options are ranked (eqs. 13-17): the larger
it is, the longer a UAV stays with the target it flies to. This runs the cooperative method of
the default scenario on seeds 1..RUNS with each commitment and prints each one's own error,
coverage, GOSPA and ANEES, and its paired difference from the default (mean and 95 % interval
over the seeds, Student's t). A study for the custody method, not a change of Method 2.

Usage: python bench/commitment_study.py [RUNS] [PROCESSES] [COMMITMENT ...]. Prints a table;
asserts nothing.
"""

from __future__ import annotations

import sys
from multiprocessing import Pool

import numpy as np
from scipy import stats

from tools.lockstep import run_once
from tools.metrics import summarize_method
from mission.scenario import load_scenario

DEFAULT_COMMITMENT = 0.2


def _job(args: tuple[int, float]):
    seed, commitment = args
    return run_once(load_scenario(), seed, "cooperative", 100.0,
                    setup_overrides={"path_commitment": commitment})


def _paired(a: np.ndarray, b: np.ndarray) -> str:
    d = b - a
    half = stats.t.ppf(0.975, d.size - 1) * d.std(ddof=1) / np.sqrt(d.size) if d.size > 1 else np.nan
    return f"{d.mean():+.1f} [{d.mean() - half:+.1f}, {d.mean() + half:+.1f}]"


def main(argv: list[str]) -> int:
    runs = int(argv[0]) if argv else 30
    processes = int(argv[1]) if len(argv) > 1 else 2
    commitments = [float(c) for c in argv[2:]] or [DEFAULT_COMMITMENT, 0.5, 1.0, 2.0]
    if DEFAULT_COMMITMENT not in commitments:
        commitments.insert(0, DEFAULT_COMMITMENT)
    seeds = range(1, runs + 1)
    with Pool(processes) as pool:
        records = {c: pool.map(_job, [(s, c) for s in seeds]) for c in commitments}
    own = {c: np.array([r.own_abs_error_m.mean(axis=(0, 1, 2)) for r in recs]) for c, recs in records.items()}
    base = own[DEFAULT_COMMITMENT]
    print(f"cooperative method, default scenario, seeds 1-{runs}, 100 s; paired differences from "
          f"commitment {DEFAULT_COMMITMENT} with their 95 % intervals")
    print("| commitment | own north (m) | own east (m) | north difference | east difference "
          "| team coverage | GOSPA (m) | ANEES |")
    print("|---|---|---|---|---|---|---|---|")
    for c, recs in records.items():
        m = summarize_method(recs)
        print(f"| {c:g} | {m['mean_abs_north_m']:.1f} | {m['mean_abs_east_m']:.1f} | "
              f"{_paired(base[:, 0], own[c][:, 0])} | {_paired(base[:, 1], own[c][:, 1])} | "
              f"{100 * m['coverage']['team']:.1f} % | {m['gospa']['mean_m']:.1f} | {m['anees']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
