"""Two experiments on the same seeds, compared run by run; ``cooptrack compare BASELINE CANDIDATE``.

The acceptance test for a change that is meant not to change the results (an optimisation that
sums in a different order, a refactor) or to change them by a known amount (a new setting). It
reads each folder's ``runs.csv`` (written by ``cooptrack experiment``), pairs the runs by method
and seed, and for every method and metric gives the mean of the candidate-minus-baseline
differences with its 95 % confidence interval (Student's t over the pairs). The pairing removes
what the seed fixes (initial positions, target paths); a change in the last bits still makes two
runs of one seed diverge, so the interval, not a single run, is what to read.

Verdict per metric, with ``tolerance`` the size of difference that does not matter:

* ``identical``: every pair equal (to the 3 decimals runs.csv keeps);
* ``equivalent``: the interval lies within +-tolerance (two one-sided tests at 2.5 % each);
* ``different``: the interval excludes 0 and reaches beyond the tolerance;
* ``inconclusive``: neither; more runs would tell.

The defaults (5 m, 0.35 of ANEES) are what 100 runs can resolve: when a change makes each seed's
runs diverge, the paired differences scatter like two independent runs, and the interval's half
width is about 1.98 sqrt(2) sd / sqrt(100), with the default experiment's per-run sd of 13-16 m
of error and 0.9-1.1 of ANEES: 3.7-4.5 m and 0.26-0.31. A tighter tolerance needs more runs.
That is the worst case: a change in the last bits mostly stays there. Making the process noise
one unit in the last place larger left every sampled error of seeds 1 and 2 (both methods, 100 s)
within 6e-14 m of the original; only a seed where some discrete decision (a gate, a choice of
target) flips diverges, and the pairs of the others are equal to the 3 decimals compared here.

``--methods BASE:CAND`` pairs the baseline's runs of method BASE with the candidate's runs of
method CAND on the same seeds (the two folders may be one): how a new method is judged against
an old one, e.g. ``cooptrack compare DIR DIR --methods cooperative:custody``: a "different"
verdict whose interval lies below zero is the new method's gain (the exit status still says only
whether the two are identical or equivalent).

Exit status: 0 when every metric is identical or equivalent, 1 otherwise, 2 for unreadable input.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass
from pathlib import Path

from scipy import stats

from tools.cli import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from tools.runtime import METHOD_NAMES, positive_float

ERROR_METRICS = ("mean_abs_north_m", "mean_abs_east_m", "team_mean_abs_north_m", "team_mean_abs_east_m")
METRICS = ERROR_METRICS + ("anees",)
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Comparison:
    """One metric of one method over the paired runs."""

    method: str
    metric: str
    pairs: int
    baseline_mean: float
    candidate_mean: float
    mean_difference: float
    ci_low: float
    ci_high: float
    verdict: str


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("baseline", type=Path, help="an experiment's output folder (with runs.csv)")
    parser.add_argument("candidate", type=Path, help="the folder to compare with it, same seeds")
    parser.add_argument("--tolerance-m", type=positive_float, default=5.0,
                        help="error difference (m) that does not matter (default 5.0: what 100 runs resolve)")
    parser.add_argument("--tolerance-anees", type=positive_float, default=0.35,
                        help="ANEES difference that does not matter (default 0.35)")
    parser.add_argument("--methods", type=method_pair, default=None, metavar="BASE:CAND",
                        help="pair the baseline's method BASE with the candidate's method CAND, seed by "
                             "seed (e.g. cooperative:custody; the folders may be the same)")


def method_pair(text: str) -> tuple[str, str]:
    """argparse type for ``--methods``: two method names joined by a colon."""
    base, sep, cand = text.partition(":")
    if not sep or base not in METHOD_NAMES or cand not in METHOD_NAMES:
        raise argparse.ArgumentTypeError(
            f"must be BASE:CAND with each one of {', '.join(METHOD_NAMES)}, got {text!r}")
    return base, cand


def select_methods(baseline: dict, candidate: dict, pair: tuple[str, str]) -> tuple[dict, dict]:
    """The baseline's runs of ``pair[0]`` and the candidate's of ``pair[1]``, both keyed by the
    label "BASE vs CAND" so that :func:`compare` pairs them by seed."""
    label = f"{pair[0]} vs {pair[1]}"
    return ({(label, seed): v for (m, seed), v in baseline.items() if m == pair[0]},
            {(label, seed): v for (m, seed), v in candidate.items() if m == pair[1]})


def read_runs(folder: Path) -> dict[tuple[str, int], dict[str, float]]:
    """``runs.csv`` of an experiment folder as {(method, seed): {metric: value}}.

    Raises ValueError (with the file and line) for a missing column, a value that is not a
    finite number, or a (method, seed) listed twice; OSError if the file cannot be read.
    """
    path = Path(folder) / "runs.csv"
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = {"method", "seed", *METRICS} - set(reader.fieldnames or ())
        if missing:
            raise ValueError(f"{path}: missing columns {sorted(missing)}")
        runs: dict[tuple[str, int], dict[str, float]] = {}
        for line, row in enumerate(reader, start=2):
            try:
                key = (row["method"], int(row["seed"]))
                values = {m: float(row[m]) for m in METRICS}
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{path}:{line}: {exc}") from exc
            if not all(map(math.isfinite, values.values())):
                raise ValueError(f"{path}:{line}: a value is not finite")
            if key in runs:
                raise ValueError(f"{path}:{line}: {key[0]} seed {key[1]} listed twice")
            runs[key] = values
    return runs


def compare(baseline: dict, candidate: dict, tolerance_m: float, tolerance_anees: float) -> list[Comparison]:
    """Every (method, metric) of the runs present in both, in the baseline's method order."""
    methods = list(dict.fromkeys(method for method, _ in baseline))
    out = []
    for method in methods:
        seeds = sorted(seed for m, seed in baseline if m == method and (m, seed) in candidate)
        if not seeds:
            continue
        for metric in METRICS:
            a = [baseline[(method, s)][metric] for s in seeds]
            b = [candidate[(method, s)][metric] for s in seeds]
            tolerance = tolerance_anees if metric == "anees" else tolerance_m
            out.append(_compare_pairs(method, metric, a, b, tolerance))
    return out


def _compare_pairs(method: str, metric: str, a: list[float], b: list[float], tolerance: float) -> Comparison:
    n = len(a)
    diffs = [y - x for x, y in zip(a, b)]
    mean = sum(diffs) / n
    if n > 1:
        sd = math.sqrt(sum((d - mean) ** 2 for d in diffs) / (n - 1))
        half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * sd / math.sqrt(n)
    else:
        half = 0.0 if diffs[0] == 0.0 else math.inf  # one differing pair says nothing
    low, high = mean - half, mean + half
    if all(d == 0.0 for d in diffs):
        verdict = "identical"
    elif -tolerance < low and high < tolerance:
        verdict = "equivalent"
    elif (low > 0.0 or high < 0.0) and (high > tolerance or low < -tolerance):
        verdict = "different"
    else:
        verdict = "inconclusive"
    return Comparison(method, metric, n, sum(a) / n, sum(b) / n, mean, low, high, verdict)


def format_table(rows: list[Comparison]) -> str:
    lines = ["| method | metric | pairs | baseline | candidate | difference [95 % CI] | verdict |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.method} | {r.metric} | {r.pairs} | {r.baseline_mean:.2f} | {r.candidate_mean:.2f} "
                     f"| {r.mean_difference:+.2f} [{r.ci_low:+.2f}, {r.ci_high:+.2f}] | {r.verdict} |")
    return "\n".join(lines)


def _summaries(baseline: Path, candidate: Path) -> tuple[dict, dict] | None:
    import json

    try:
        return tuple(json.loads((Path(f) / "summary.json").read_text()) for f in (baseline, candidate))
    except (OSError, ValueError):
        return None  # folders without a readable summary.json are not checked


def experiment_mismatch(baseline: Path, candidate: Path) -> str | None:
    """Why two experiment folders cannot be paired run by run (runs of another length), or None."""
    summaries = _summaries(baseline, candidate)
    if summaries is not None and summaries[0].get("duration_s") != summaries[1].get("duration_s"):
        a, b = (s.get("duration_s") for s in summaries)
        return (f"{baseline} and {candidate} are not the same experiment: runs of {a} s against runs of "
                f"{b} s; pair runs of the same length")
    return None


def scenario_note(baseline: Path, candidate: Path) -> str | None:
    """A note when the two experiments ran different scenarios (then the comparison measures the
    scenario's effect, which may be the point), or None."""
    summaries = _summaries(baseline, candidate)
    if summaries is not None and summaries[0].get("scenario") != summaries[1].get("scenario"):
        a, b = (s.get("scenario") for s in summaries)
        return f"note: the scenarios differ ({a} against {b}): the differences include the scenario's effect"
    return None


def run(args: argparse.Namespace) -> int:
    for folder in (args.baseline, args.candidate):
        if not (Path(folder) / "runs.csv").is_file():
            print(f"cooptrack compare: error: {folder} has no runs.csv: give the output folder of a "
                  f"'cooptrack experiment' (a live run's folder holds one run, nothing to pair)", file=sys.stderr)
            return EXIT_USAGE
    if (mismatch := experiment_mismatch(args.baseline, args.candidate)) is not None:
        print(f"cooptrack compare: error: {mismatch}", file=sys.stderr)
        return EXIT_USAGE
    try:
        baseline, candidate = read_runs(args.baseline), read_runs(args.candidate)
    except (OSError, ValueError) as exc:
        print(f"cooptrack compare: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.methods is not None:
        baseline, candidate = select_methods(baseline, candidate, args.methods)
    if (note := scenario_note(args.baseline, args.candidate)) is not None:
        print(note)
    rows = compare(baseline, candidate, args.tolerance_m, args.tolerance_anees)
    if not rows:
        print("cooptrack compare: the two experiments have no (method, seed) in common", file=sys.stderr)
        return EXIT_USAGE
    unpaired = len(set(baseline) ^ set(candidate))
    print(format_table(rows))
    if unpaired:
        print(f"{unpaired} runs are in one folder only and were left out")
    accepted = all(r.verdict in ("identical", "equivalent") for r in rows)
    print("accepted: every metric identical or equivalent" if accepted
          else "not accepted: " + ", ".join(f"{r.method} {r.metric} {r.verdict}" for r in rows
                                            if r.verdict not in ("identical", "equivalent")))
    return EXIT_OK if accepted else EXIT_FAILED
