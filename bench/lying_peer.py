"""What one lying peer does to the team: cooperative runs with no liar, with a liar and
the peer guard on (the default), and with a liar and the guard off. Prints a table; asserts nothing.

Usage: python bench/lying_peer.py [RUNS] [DURATION_S]
"""

from __future__ import annotations

import sys
import time
from multiprocessing import Pool

import numpy as np

from gcs.peer_guard import GuardConfig
from tools.lockstep import run_once
from mission.scenario import load_scenario

CASES = {
    "no liar": {"liars": 0},
    "liar, guard on": {"liars": 1},
    "liar, guard off": {"liars": 1, "setup_overrides": {"peer_guard": GuardConfig(enabled=False)}},
}


def _job(args):
    case, seed, duration_s = args
    record = run_once(load_scenario(), seed, "cooperative", duration_s, **CASES[case])
    return case, record.own_abs_error_m.mean(axis=(0, 1, 2)), record.team_abs_error_m.mean(axis=(0, 1))


def main(argv: list[str]) -> int:
    runs = int(argv[0]) if argv else 10
    duration_s = float(argv[1]) if len(argv) > 1 else 100.0
    t0 = time.time()
    with Pool(2) as pool:
        results = pool.map(_job, [(c, seed, duration_s) for seed in range(1, runs + 1) for c in CASES])
    print(f"one lying peer, {runs} cooperative runs of {duration_s:.0f} s ({time.time() - t0:.0f} s wall)")
    print("| case | own north (m) | own east (m) | team north (m) | team east (m) |")
    print("|---|---|---|---|---|")
    for case in CASES:
        own = np.mean([r[1] for r in results if r[0] == case], axis=0)
        team = np.mean([r[2] for r in results if r[0] == case], axis=0)
        print(f"| {case} | {own[0]:.1f} | {own[1]:.1f} | {team[0]:.1f} | {team[1]:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
