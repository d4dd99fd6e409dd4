"""The tracker with its sensor model mis-set: every value of ``[sensor_model]`` times 0.5, 1, 2.

The simulator's errors stay as they are (``[camera] pixel_noise_px``, ``[navigation]``); only what
the trackers assume of them (the measurement noise R, docs/architecture.md#measurement-noise)
changes. A tracker that believes its sensors twice as good as they are should grow overconfident
(ANEES above its band) and a little less accurate; one that believes them twice as bad should be
underconfident and weigh detections less. Neither may diverge. Default scenario, 100 s runs,
seeds 1..RUNS, paired.

Usage: python -m bench.sensor_model_mismatch [RUNS] [PROCESSES] [METHOD], from the project root.
Prints a table; asserts nothing (tests/tools/test_sensor_model.py holds the bars).
"""

from __future__ import annotations

import dataclasses
import sys
from multiprocessing import Pool

import numpy as np

from bench.sampled_run import runs_processes_method
from mission.scenario import Scenario, load_scenario
from tools.lockstep import run_once

SCALES = (0.5, 1.0, 2.0)


def scaled_sensor_model(scenario: Scenario, scale: float) -> Scenario:
    """The scenario with every noise level of its sensor model times ``scale`` (its other
    fields, the detector's and the association's, as they are)."""
    model = scenario.sensor_model
    values = {f.name: getattr(model, f.name) * scale for f in dataclasses.fields(model)
              if isinstance(getattr(model, f.name), float)}
    return dataclasses.replace(scenario, sensor_model=dataclasses.replace(model, **values))


def mismatch_run(scale: float, seed: int, method: str, duration_s: float | None = None) -> tuple[float, float]:
    """(own mean absolute error per axis (m), ANEES) of one run with the model times ``scale``."""
    scenario = scaled_sensor_model(load_scenario(), scale)
    record = run_once(scenario, seed, method, duration_s or scenario.sim.duration_s)
    return float(record.own_abs_error_m.mean()), float(record.own_nees.mean())


def _job(args: tuple[float, int, str]) -> tuple[float, float]:
    return mismatch_run(*args)


def main(argv: list[str]) -> int:
    runs, processes, method = runs_processes_method(argv, 20)
    jobs = [(scale, seed, method) for scale in SCALES for seed in range(1, runs + 1)]
    with Pool(processes) as pool:
        results = np.array(pool.map(_job, jobs)).reshape(len(SCALES), runs, 2)
    nominal = results[SCALES.index(1.0), :, 0]
    print(f"{method}, seeds 1-{runs}, 100 s: the tracker's [sensor_model] times a scale")
    print("| model scale | own error per axis (m) | paired change (m) | ANEES (2 dof) |")
    print("|---|---|---|---|")
    for scale, rows in zip(SCALES, results):
        diff = rows[:, 0] - nominal
        half = 1.96 * diff.std(ddof=1) / np.sqrt(runs) if runs > 1 else float("nan")
        print(f"| {scale:g} | {rows[:, 0].mean():.2f} | {diff.mean():+.2f} +- {half:.2f} | {rows[:, 1].mean():.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
