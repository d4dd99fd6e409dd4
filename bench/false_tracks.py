"""Where the false tracks come from: the study behind docs/results/association.md, "False tracks".

A *false track* is a track that GOSPA's optimal assignment (c = 100 m) gives no target.
``summary.json`` counts those the UAV reports (:mod:`gcs.reporting`: the tracks whose report
lowers the expected GOSPA). This study counts them among every track the UAV holds but those
whose 1-sigma major axis exceeds the filter's lost limit (150 m), as if it reported them all.
Runs Method 2 on seeds 1..RUNS of a scenario and, at the bench's sample instants (every 0.5 s
from 2 s, ``bench/sampled_run.py``), splits those false tracks per UAV:

- by the track's 1-sigma major axis (m): a track 100 m off with a 120 m sigma is imprecise but
  consistent; one with 20 m is wrong;
- by its origin: the cue's tracks, and those started from detections (:mod:`gcs.unnamed_detections`);
- whether a true target lies within its 2-sigma major axis.

And, beside the GOSPA of all those held, the false tracks, missed targets and GOSPA of the
tracks the UAV reports (:func:`gcs.reporting.reported`), as ``summary.json`` has them.

Usage: python -m bench.false_tracks [RUNS] [PROCESSES] [SCENARIO], from the project root (the
default scenario without SCENARIO). Prints a table; asserts nothing.
"""

from __future__ import annotations

import sys
from multiprocessing import Pool

import numpy as np

from bench.sampled_run import sample_instants
from mission.scenario import load_scenario
from gcs.reporting import reported
from tools.gospa import assign

SIGMA_EDGES_M = (0.0, 25.0, 50.0, 100.0, 150.0)
"""The 1-sigma major axes (m) the tracks are split by: the last edge is the filter's lost limit."""


def _job(args: tuple[str | None, int]) -> dict[str, np.ndarray]:
    path, seed = args
    scenario = load_scenario(path) if path else load_scenario()
    buckets = len(SIGMA_EDGES_M) - 1
    out = {"false": np.zeros(buckets), "held": np.zeros(buckets), "started_false": np.zeros(1),
           "within_2_sigma": np.zeros(1), "report_false": np.zeros(1), "report_missed": np.zeros(1),
           "report_gospa": np.zeros(1), "gospa": np.zeros(1), "samples": np.zeros(1)}
    for t_s, run in sample_instants(scenario, seed, "cooperative"):
        true_p, _ = run.truth.state_at(t_s)
        for uav in run.uavs:
            k = uav.tracker.tracks.knowledge()
            sigma = np.sqrt(np.linalg.eigvalsh(k.cov_ne_m2)[:, -1])
            held = np.flatnonzero(sigma <= SIGMA_EDGES_M[-1])
            a = assign(k.p_ne_m[held], true_p)
            assigned = set(a.estimate_of_truth[a.estimate_of_truth >= 0].tolist())
            out["samples"] += 1
            out["gospa"] += a.gospa.total
            for j, row in enumerate(held):
                bucket = min(int(np.searchsorted(SIGMA_EDGES_M, sigma[row], side="right")) - 1, buckets - 1)
                out["held"][bucket] += 1
                if j in assigned:
                    continue
                out["false"][bucket] += 1
                out["started_false"] += k.target_ids[row] not in run.cue.target_ids
                out["within_2_sigma"] += np.min(np.hypot(*(true_p - k.p_ne_m[row]).T)) <= 2.0 * sigma[row]
            report = np.flatnonzero(reported(k.cov_ne_m2))
            r = assign(k.p_ne_m[report], true_p)
            out["report_false"] += r.false_estimates
            out["report_missed"] += int(np.count_nonzero(r.estimate_of_truth < 0))
            out["report_gospa"] += r.gospa.total
    return out


def main(argv: list[str]) -> int:
    runs = int(argv[0]) if argv else 20
    processes = int(argv[1]) if len(argv) > 1 else 2
    path = argv[2] if len(argv) > 2 else None
    with Pool(processes) as pool:
        parts = pool.map(_job, [(path, seed) for seed in range(1, runs + 1)])
    total = {key: sum(p[key] for p in parts) for key in parts[0]}
    n = float(total["samples"][0])
    labels = [f"{lo:g}-{hi:g} m" for lo, hi in zip(SIGMA_EDGES_M, SIGMA_EDGES_M[1:])]
    print(f"{path or 'default scenario'}, Method 2, seeds 1-{runs}; per UAV and sample:")
    print("| 1-sigma major axis | " + " | ".join(labels) + " | all |")
    print("|---|" + "---|" * (len(labels) + 1))
    for key, name in (("held", "tracks held"), ("false", "false tracks among them")):
        row = total[key] / n
        print(f"| {name} | " + " | ".join(f"{v:.3f}" for v in row) + f" | {row.sum():.3f} |")
    print(f"false tracks started from detections: {total['started_false'][0] / n:.3f}; "
          f"false with a target within 2 sigma: {total['within_2_sigma'][0] / n:.3f}")
    print(f"GOSPA of every track held: {total['gospa'][0] / n:.1f} m; of the tracks reported "
          f"(gcs.reporting): {total['report_gospa'][0] / n:.1f} m, "
          f"{total['report_false'][0] / n:.3f} false tracks, {total['report_missed'][0] / n:.3f} targets missed")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
