"""``cooptrack experiment``: the paper's section IV Monte Carlo, lockstep and deterministic.

Run i of every method uses seed ``seed + i``: the same initial positions, target routes and
sensor-noise draws for Method 1 (independent) and Method 2 (cooperative). Runs are spread over
``--jobs`` local processes, or over an existing Dask distributed cluster (``--scheduler``).
Results go to ``--out``: ``summary.json`` (the contract below), ``runs.csv`` (one row per run and
method), Tables I and II (markdown and CSV), the figures (see :mod:`tools.report`) and
``trajectories.json`` (the sample run of Fig. 4).

summary.json::

    {"scenario": str, "runs": int, "duration_s": float, "seed": int,
     "methods": {"independent": M, "cooperative": M},
     "improvement_pct": {"north": float, "east": float}}
    M = {"mean_abs_north_m", "mean_abs_east_m", "per_target": [...], "team_mean_abs_north_m",
         "team_mean_abs_east_m", "anees", "gimbal_conflict_fraction", "path_conflict_fraction", ...}
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from tools.cli import EXIT_OK, EXIT_USAGE

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunSpec:
    """One lockstep run to do: everything a worker process needs (picklable)."""

    scenario_path: str | None
    seed: int
    method: str
    duration_s: float
    record_trajectories: bool = False
    channel: tuple[float, float, float, float] | None = None  # loss, latency s, jitter s, range m


def run_spec(spec: RunSpec):
    """Worker entry point: one run, its RunRecord."""
    from tools.lockstep import run_once
    from vehicle_sim.scenario import load_scenario

    scenario = load_scenario(spec.scenario_path)
    kwargs = {}
    if spec.channel is not None:
        from tools.channel import channel_from_spec

        kwargs["team_channel"] = channel_from_spec(spec.channel, spec.seed)
    return run_once(scenario, spec.seed, spec.method, spec.duration_s,
                    record_trajectories=spec.record_trajectories, **kwargs)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=None, help="scenario TOML file (default: the built-in default)")
    parser.add_argument("--runs", type=int, default=100, help="Monte Carlo runs per method (default 100)")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds per run (default: the scenario's, 100 s)")
    parser.add_argument("--methods", default="independent,cooperative",
                        help="comma-separated methods to run (default: independent,cooperative)")
    parser.add_argument("--seed", type=int, default=1, help="seed of run 0; run i uses seed + i (default 1)")
    parser.add_argument("--jobs", type=int, default=None,
                        help="local worker processes (default: the number of CPU cores)")
    parser.add_argument("--scheduler", default=None,
                        help="address of a Dask distributed scheduler (tcp://host:port) to run on instead")
    parser.add_argument("--out", type=Path, default=Path("results/experiment"),
                        help="output folder (default results/experiment)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


def _specs(args, scenario_path, duration_s, methods) -> list[RunSpec]:
    return [
        RunSpec(scenario_path, args.seed + i, method, duration_s, record_trajectories=(i == 0))
        for i in range(args.runs) for method in methods
    ]


def execute(specs: list[RunSpec], jobs: int | None, scheduler: str | None, progress=None) -> list:
    """Run every spec; results in the order of ``specs``."""
    results: list = [None] * len(specs)
    if scheduler:
        from distributed import Client, as_completed as dask_completed

        with Client(scheduler) as client:
            futures = client.map(run_spec, specs, pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            for done, future in enumerate(dask_completed(futures), 1):
                results[index[future.key]] = future.result()
                if progress:
                    progress(done, len(specs))
        return results
    if jobs == 1:
        for i, spec in enumerate(specs):
            results[i] = run_spec(spec)
            if progress:
                progress(i + 1, len(specs))
        return results
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(run_spec, spec): i for i, spec in enumerate(specs)}
        for done, future in enumerate(as_completed(futures), 1):
            results[futures[future]] = future.result()
            if progress:
                progress(done, len(specs))
    return results


def _progress_bar(done: int, total: int, started: list[float]) -> None:
    width = 30
    filled = int(width * done / total)
    elapsed = time.monotonic() - started[0]
    eta = elapsed / done * (total - done) if done else 0.0
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} runs "
                     f"{elapsed:6.0f} s elapsed, {eta:5.0f} s left")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def write_runs_csv(path: Path, records) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "seed", "mean_abs_north_m", "mean_abs_east_m",
                         "team_mean_abs_north_m", "team_mean_abs_east_m", "anees"])
        for r in records:
            writer.writerow([r.method, r.seed,
                             f"{r.own_abs_error_m[..., 0].mean():.3f}", f"{r.own_abs_error_m[..., 1].mean():.3f}",
                             f"{r.team_abs_error_m[..., 0].mean():.3f}", f"{r.team_abs_error_m[..., 1].mean():.3f}",
                             f"{r.own_nees.mean():.3f}"])


def run(args: argparse.Namespace) -> int:
    from tools import report
    from tools.metrics import summarize
    from vehicle_sim.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
    except (ScenarioError, OSError) as exc:
        print(f"cooptrack experiment: {exc}", file=sys.stderr)
        return EXIT_USAGE
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in ("independent", "cooperative")]
    if unknown or not methods or args.runs < 1:
        print(f"cooptrack experiment: bad --methods {args.methods!r} or --runs {args.runs}", file=sys.stderr)
        return EXIT_USAGE
    duration_s = scenario.sim.duration_s if args.duration is None else args.duration
    specs = _specs(args, args.scenario, duration_s, methods)
    started = [time.monotonic()]
    records = execute(specs, args.jobs, args.scheduler, lambda d, n: _progress_bar(d, n, started))
    wall_s = time.monotonic() - started[0]
    by_method = {m: [r for r in records if r.method == m] for m in methods}
    summary = summarize(by_method, Path(scenario.source).name if scenario.source else "default",
                        duration_s, args.seed)
    summary["wall_time_s"] = wall_s
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    write_runs_csv(out / "runs.csv", records)
    sample = {m: by_method[m][0].extra.get("trajectories") for m in methods}
    (out / "trajectories.json").write_text(json.dumps(sample))
    report.write_tables(summary, out)
    if not args.no_figures:
        report.write_figures(summary, sample, out)
    print(report.tables_markdown(summary))
    print(f"{len(records)} runs in {wall_s:.1f} s; results in {out}/")
    return EXIT_OK


