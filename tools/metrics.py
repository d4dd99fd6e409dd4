"""How we judge the tracker (docs/architecture.md#metrics): errors, NEES and conflict statistics.

One lockstep run of one method gives a :class:`RunRecord`; :func:`summarize` turns the records of
an experiment into the ``summary.json`` contract of the experiment command.

* Per target and time step, the absolute north and east error of an estimate against truth.
  Table I is the mean per target over time, UAVs and runs; Table II's "average total" is the mean
  of the per-target means.
* ``mean_abs_*`` use each UAV's own estimate (what that UAV knows, after fusion when it
  cooperates); ``team_*`` use the team's best estimate (the smallest covariance determinant among
  the UAVs' estimates at that instant).
* Consistency: the position NEES e^T P^-1 e (2 dof); ANEES is its mean over UAVs, targets, time
  steps and runs, to be compared with the 95% chi-square interval of a mean of N samples.
* Coverage: a target is *seen* by a UAV at a sample if that UAV observed it itself within the
  last :data:`SEEN_WITHIN_S` (``bench/camera_coverage.py``'s rule); the team sees it if any UAV
  does. Counted over the samples from :data:`COVERAGE_FROM_S` on.
* GOSPA (:mod:`tools.gospa`, c = 100 m, p = 1, alpha = 2) of each UAV's reported estimates
  against the true positions at each sample: label-free, in metres, split into localisation,
  missed and false.
* Through GOSPA's optimal assignment of each UAV's reported tracks (those whose report lowers
  the expected GOSPA, :mod:`gcs.reporting`; ``tools.lockstep``) to the truth at each sample
  (:func:`assigned_sample`): false tracks (tracks assigned to no
  target) per UAV, and Table II's error of each target's assigned track.
* Identity switches per target per 100 s, by CLEAR MOT's correspondence (:func:`clear_mot_match`):
  a target keeps the track it was matched to while that track stays within c of it; a switch is
  a match to another track than the target's last one, across any gap.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from tools.gospa import CUTOFF_M, assign

SAMPLE_PERIOD_S = 0.5
"""Default interval (simulated s) between two samples of a run's errors and NEES."""
SEEN_WITHIN_S = 1.0
"""A target a UAV observed within this long (simulated s) counts as seen by it."""
COVERAGE_FROM_S = 2.0
"""Coverage is counted over the samples from this time on (simulated s)."""
ERROR_WINDOW_S = 100.0
"""Length of the windows of :func:`error_windows` (simulated s)."""
FAR_OFF_M = 150.0
"""An estimate farther than this from the truth (m) says little about where a target is in the
default 750 m city; :func:`longest_far_off` measures how long estimates stay so."""
NO_TRACK = -1
"""In :attr:`RunRecord.own_matched_track`: no track matched to the target."""
PER_S = 100.0
"""Identity switches are counted per target per this long (simulated s)."""


@dataclass(frozen=True)
class ConflictCounts:
    """Conflicts met by one UAV's decisions in one run (the paper's Figs. 6 and 7)."""

    decisions: int = 0
    decisions_with_conflict: int = 0
    per_target: tuple[int, ...] | None = ()
    """Decisions in which target k (index k) was contested; None when not measured (a live run:
    TRACKER_STATUS carries each tracker's totals only)."""
    multi_target: int = 0
    """Decisions in which two or more targets were contested (Fig. 6, last column)."""


@dataclass(frozen=True)
class RunRecord:
    """What one run of one method measured. Shapes: U UAVs, T samples, K targets."""

    method: str
    seed: int
    times_s: np.ndarray  # (T,)
    own_abs_error_m: np.ndarray  # (U, T, K, 2): |north error|, |east error| of each UAV's estimate
    team_abs_error_m: np.ndarray  # (T, K, 2): the team's best estimate
    own_nees: np.ndarray  # (U, T, K): position NEES of each UAV's estimate
    gimbal_conflicts: tuple[ConflictCounts, ...] = ()  # one per UAV
    path_conflicts: tuple[ConflictCounts, ...] = ()  # one per UAV
    own_seen: np.ndarray | None = None  # (U, T, K) bool: the UAV observed the target within SEEN_WITHIN_S
    own_gospa_m: np.ndarray | None = None  # (U, T, 3): GOSPA's localisation, missed and false parts
    # each UAV's reported tracks against the truth, not by id (assigned_sample, clear_mot_match):
    own_matched_track: np.ndarray | None = None  # (U, T, K) int: id of the track CLEAR MOT matches to target k, or NO_TRACK
    own_assigned_abs_error_m: np.ndarray | None = None  # (U, T, K, 2): |north|, |east| error of GOSPA's assigned track, NaN for none
    own_false_tracks: np.ndarray | None = None  # (U, T) int: tracks GOSPA assigns to no target
    own_unreported_tracks: np.ndarray | None = None  # (U, T) int: tracks held but not reported (gcs.reporting), not scored
    extra: dict = field(default_factory=dict)

    @property
    def target_count(self) -> int:
        return int(self.own_abs_error_m.shape[2])


@dataclass(frozen=True, eq=False)
class AssignedSample:
    """One UAV's tracks at one instant through GOSPA's optimal assignment to the K true targets."""

    gospa_parts: tuple[float, float, float]  # localisation, missed, false (m)
    abs_error_m: np.ndarray  # (K, 2): |north|, |east| error of the track assigned to target k, NaN for none
    false_tracks: int  # tracks assigned to no target


def assigned_sample(p_est_ne_m: np.ndarray, p_true_ne_m: np.ndarray) -> AssignedSample:
    """The (N, 2) estimated positions against the (K, 2) true ones, paired by GOSPA's optimal
    assignment (:func:`tools.gospa.assign`, within c), not by id."""
    a = assign(p_est_ne_m, p_true_ne_m)
    row = a.estimate_of_truth
    has = row >= 0
    p_est, p_true = np.asarray(p_est_ne_m, float).reshape(-1, 2), np.asarray(p_true_ne_m, float).reshape(-1, 2)
    error = np.full((row.size, 2), np.nan)
    error[has] = np.abs(p_est[row[has]] - p_true[has])
    g = a.gospa
    return AssignedSample((g.localisation, g.missed, g.false), error, a.false_estimates)


def clear_mot_match(p_est_ne_m: np.ndarray, track_ids: Sequence[int], p_true_ne_m: np.ndarray,
                    previous: np.ndarray | None = None) -> np.ndarray:
    """CLEAR MOT's correspondence of tracks to the K targets at one instant (Bernardin and
    Stiefelhagen, "Evaluating multiple object tracking performance: the CLEAR MOT metrics", EURASIP
    J. Image Video Process., 2008, Sec. 2.1.1): a target keeps ``previous`` (K,) track id, its
    match at the sample before, while that track is still reported and within c of it; the other
    targets and tracks are paired by GOSPA's optimal assignment (within c). Returns (K,) track
    ids, NO_TRACK where none is matched."""
    p_est, p_true = np.asarray(p_est_ne_m, float).reshape(-1, 2), np.asarray(p_true_ne_m, float).reshape(-1, 2)
    ids = [int(t) for t in track_ids]
    match = np.full(len(p_true), NO_TRACK, dtype=np.int64)
    row_of = {t: i for i, t in enumerate(ids)}
    before = match.copy() if previous is None else np.asarray(previous, dtype=np.int64)
    kept = set()
    for k, t in enumerate(before):
        i = row_of.get(int(t))
        if i is not None and np.hypot(*(p_est[i] - p_true[k])) < CUTOFF_M:
            match[k] = t
            kept.add(i)
    rows = [i for i in range(len(ids)) if i not in kept]
    cols = np.flatnonzero(match == NO_TRACK)
    rest = assign(p_est[rows], p_true[cols]).estimate_of_truth
    for col, row in zip(cols, rest):
        if row >= 0:
            match[col] = ids[rows[row]]
    return match


def nees_bounds(dof: int, samples: int, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided chi-square interval for the mean of ``samples`` NEES values of ``dof`` each."""
    tail = 0.5 * (1.0 - confidence)
    lower, upper = stats.chi2.ppf([tail, 1.0 - tail], dof * samples) / samples
    return float(lower), float(upper)


def improvement_pct(baseline: float, improved: float) -> float:
    """Percentage by which ``improved`` is below ``baseline`` (the paper's "Difference (%)")."""
    return 100.0 * (baseline - improved) / baseline if baseline > 0 else 0.0


def _conflict_fraction(counts: Iterable[ConflictCounts]) -> float:
    counts = list(counts)
    decisions = sum(c.decisions for c in counts)
    with_conflict = sum(c.decisions_with_conflict for c in counts)
    return with_conflict / decisions if decisions else 0.0


def _conflict_histogram(counts: Iterable[ConflictCounts], target_count: int) -> dict | None:
    """Figs. 6-7: conflicts per target over the runs and UAVs; None if they were not measured."""
    counts = list(counts)
    if counts and all(c.per_target is None for c in counts):
        return None
    per_target = np.zeros(target_count, dtype=int)
    multi = 0
    for c in counts:
        if c.per_target:
            per_target[: len(c.per_target)] += np.asarray(c.per_target, dtype=int)
        multi += c.multi_target
    return {"per_target": per_target.tolist(), "multi_target": int(multi)}


def summarize_method(records: Sequence[RunRecord]) -> dict:
    """The ``M`` object of summary.json for the runs of one method."""
    if not records:
        raise ValueError("no runs to summarize")
    own = np.stack([r.own_abs_error_m for r in records])  # (R, U, T, K, 2)
    team = np.stack([r.team_abs_error_m for r in records])  # (R, T, K, 2)
    nees = np.stack([r.own_nees for r in records])  # (R, U, T, K)
    own_per_target = own.mean(axis=(0, 1, 2))  # (K, 2)   Table I
    team_per_target = team.mean(axis=(0, 1))  # (K, 2)
    per_target = [
        {
            "target": k + 1,
            "mean_abs_north_m": float(own_per_target[k, 0]),
            "mean_abs_east_m": float(own_per_target[k, 1]),
            "team_mean_abs_north_m": float(team_per_target[k, 0]),
            "team_mean_abs_east_m": float(team_per_target[k, 1]),
        }
        for k in range(own_per_target.shape[0])
    ]
    finite_nees = nees[np.isfinite(nees)]
    gimbal = [c for r in records for c in r.gimbal_conflicts]
    path = [c for r in records for c in r.path_conflicts]
    target_count = records[0].target_count
    # NEES averaged over runs at each (UAV, time, target), compared with the bounds for R runs.
    lower, upper = nees_bounds(2, len(records))
    run_mean_nees = nees.mean(axis=0)
    return {
        # Table II: the mean of the per-target means.
        "mean_abs_north_m": float(own_per_target[:, 0].mean()),
        "mean_abs_east_m": float(own_per_target[:, 1].mean()),
        "per_target": per_target,
        "team_mean_abs_north_m": float(team_per_target[:, 0].mean()),
        "team_mean_abs_east_m": float(team_per_target[:, 1].mean()),
        "anees": float(finite_nees.mean()) if finite_nees.size else float("nan"),
        "nees_bounds": [lower, upper],
        "nees_fraction_in_bounds": float(
            np.mean((run_mean_nees >= lower) & (run_mean_nees <= upper))
        ),
        "gimbal_conflict_fraction": _conflict_fraction(gimbal),
        "path_conflict_fraction": _conflict_fraction(path),
        "gimbal_conflict_histogram": _conflict_histogram(gimbal, target_count),
        "path_conflict_histogram": _conflict_histogram(path, target_count),
        "times_s": np.asarray(records[0].times_s, float).tolist(),
        # Fig. 5: the sum over targets of the absolute error, averaged over runs and UAVs.
        "summed_error_vs_time_m": {
            "north": own.sum(axis=3)[..., 0].mean(axis=(0, 1)).tolist(),
            "east": own.sum(axis=3)[..., 1].mean(axis=(0, 1)).tolist(),
        },
        "error_windows": error_windows(records),
        "longest_far_off": longest_far_off(records),
        "coverage": coverage_summary(records),
        "gospa": gospa_summary(records),
        "assignment": assignment_summary(records),
        "nees_vs_time": nees.mean(axis=(0, 1, 3)).tolist(),
        "tracker_events_per_uav_run": tracker_events_per_uav_run(records),
        "team_link_kbps_per_uav": team_link_kbps_per_uav(records),
        "nees_vs_time_bounds": list(nees_bounds(2, nees.shape[0] * nees.shape[1] * nees.shape[3])),
    }


def error_windows(records: Sequence[RunRecord], window_s: float = ERROR_WINDOW_S) -> list[dict]:
    """Table II's own-estimate error over consecutive windows of ``window_s`` (the first 100 s,
    the next 100 s, ...): whether a long mission keeps its targets or slowly loses them. A last
    window shorter than half a window (a live run's few samples past its planned end) joins the
    one before it, so the last window is never a sliver."""
    times = np.asarray(records[0].times_s, float)
    own = np.stack([r.own_abs_error_m for r in records])  # (R, U, T, K, 2)
    end = float(times[-1]) if times.size else 0.0
    starts = list(np.arange(0.0, end, window_s))
    if len(starts) > 1 and end - starts[-1] < 0.5 * window_s:
        starts.pop()
    out = []
    for i, start in enumerate(starts):
        stop = starts[i + 1] if i + 1 < len(starts) else end
        inside = (times > start) & (times <= stop)
        if inside.any():
            mean = own[:, :, inside].mean(axis=(0, 1, 2))  # per target (K, 2), then their mean
            out.append({"from_s": float(start), "to_s": float(stop),
                        "mean_abs_north_m": float(mean[:, 0].mean()),
                        "mean_abs_east_m": float(mean[:, 1].mean())})
    return out


def longest_far_off(records: Sequence[RunRecord], far_m: float = FAR_OFF_M) -> dict:
    """How long an estimate stays far off: for every (run, UAV, target), the longest stretch of
    consecutive samples whose own-estimate position error exceeds ``far_m``, in seconds (samples
    times the sample interval). ``max_s`` is the worst of them, ``mean_s`` their mean."""
    longest = []
    for r in records:
        times = np.asarray(r.times_s, float)
        step_s = float(np.median(np.diff(times))) if times.size > 1 else 0.0
        far = np.hypot(r.own_abs_error_m[..., 0], r.own_abs_error_m[..., 1]) > far_m  # (U, T, K)
        for u in range(far.shape[0]):
            for k in range(far.shape[2]):
                longest.append(_longest_true_run(far[u, :, k]) * step_s)
    return {"far_m": far_m, "max_s": float(max(longest, default=0.0)),
            "mean_s": float(np.mean(longest)) if longest else 0.0}


def _longest_true_run(flags: np.ndarray) -> int:
    """Length of the longest run of consecutive True values."""
    best = current = 0
    for flag in flags:
        current = current + 1 if flag else 0
        best = max(best, current)
    return best


def team_link_kbps_per_uav(records: Sequence[RunRecord]) -> dict | None:
    """The mean load each UAV put on the team link, kbit/s of MAVLink frames sent (one broadcast
    counts once, as on a shared radio channel): ``total`` and ``by_message``, over the runs that
    counted it (lockstep); None if none did."""
    loads: list[dict[str, float]] = []
    for r in records:
        sent = r.extra.get("team_link", {}).get("bytes_sent")
        span_s = float(r.times_s[-1]) if len(r.times_s) else 0.0
        if sent is not None and span_s > 0.0:
            loads.append({name: 8e-3 * b / span_s / r.own_abs_error_m.shape[0] for name, b in sent.items()})
    if not loads:
        return None
    names = sorted({name for load in loads for name in load})
    by_message = {name: float(np.mean([load.get(name, 0.0) for load in loads])) for name in names}
    return {"total": float(sum(by_message.values())), "by_message": by_message}


def coverage_summary(records: Sequence[RunRecord]) -> dict | None:
    """Shares of the targets seen, over the samples from COVERAGE_FROM_S: by the team (any UAV),
    by each UAV, and how often the team holds 0, 1, 2 or 3+ targets at once. None if not measured."""
    if any(r.own_seen is None for r in records):
        return None
    seen = np.concatenate([np.asarray(r.own_seen, bool)[:, np.asarray(r.times_s) >= COVERAGE_FROM_S]
                           for r in records], axis=1)  # (U, samples of every run, K)
    team = seen.any(axis=0)  # (samples, K)
    if team.shape[0] == 0:  # a run shorter than COVERAGE_FROM_S
        return None
    held = np.bincount(np.minimum(team.sum(axis=1), 3), minlength=4) / max(1, team.shape[0])
    return {"team": float(team.mean()), "per_uav": seen.mean(axis=(1, 2)).tolist(),
            "team_holds_0_1_2_3plus": held.tolist()}


def gospa_summary(records: Sequence[RunRecord]) -> dict | None:
    """Mean GOSPA of the UAVs' own estimates (m) and its parts, and its mean against time."""
    if any(r.own_gospa_m is None for r in records):
        return None
    parts = np.stack([np.asarray(r.own_gospa_m, float) for r in records])  # (R, U, T, 3)
    total = parts.sum(axis=-1)  # p = 1: the parts add up
    return {"mean_m": float(total.mean()), "localisation_m": float(parts[..., 0].mean()),
            "missed_m": float(parts[..., 1].mean()), "false_m": float(parts[..., 2].mean()),
            "vs_time_m": total.mean(axis=(0, 1)).tolist()}


def assignment_summary(records: Sequence[RunRecord]) -> dict | None:
    """What the reported tracks say against the truth, not by id (module docstring): identity
    switches per target per 100 s (mean over runs, UAVs and targets), false and unreported tracks per
    UAV (mean over runs, UAVs and samples), and Table II's own error through the assignment: per
    target the mean absolute north and east error of its assigned tracks over the samples at which
    one is assigned (``assigned_fraction`` of them), and the mean of those per-target means. None
    if not measured."""
    if any(r.own_matched_track is None for r in records):
        return None
    rates = [identity_switches(r.own_matched_track) * PER_S / _sampled_span_s(r.times_s) for r in records]
    false = np.concatenate([np.asarray(r.own_false_tracks, float).reshape(-1) for r in records])
    unreported = [np.asarray(r.own_unreported_tracks, float).reshape(-1) for r in records if r.own_unreported_tracks is not None]
    errors = np.concatenate([np.asarray(r.own_assigned_abs_error_m, float) for r in records], axis=1)  # (U, T*, K, 2)
    assigned = ~np.isnan(errors[..., 0])  # (U, T*, K)
    per_target = []
    for k in range(errors.shape[2]):
        cell = errors[:, :, k][assigned[:, :, k]]  # (n, 2)
        mean = cell.mean(axis=0) if cell.size else (None, None)
        per_target.append({"target": k + 1, "mean_abs_north_m": _float_or_none(mean[0]),
                           "mean_abs_east_m": _float_or_none(mean[1]),
                           "assigned_fraction": float(assigned[:, :, k].mean())})
    return {
        "identity_switches_per_target_per_100s": float(np.concatenate(rates).mean()),
        "false_tracks_per_uav": float(false.mean()) if false.size else 0.0,
        "unreported_tracks_per_uav": float(np.concatenate(unreported).mean()) if unreported else None,
        "mean_abs_north_m": _mean_of_known([t["mean_abs_north_m"] for t in per_target]),
        "mean_abs_east_m": _mean_of_known([t["mean_abs_east_m"] for t in per_target]),
        "per_target": per_target,
    }


def identity_switches(matched_track: np.ndarray) -> np.ndarray:
    """Switches per (UAV, target) of a (U, T, K) matched-track array (CLEAR MOT's mismatches): a
    sample whose matched track is another than the last one matched to that target before it,
    however many samples without a match lie between. Returns (U * K,) counts."""
    track = np.asarray(matched_track)
    last = np.full(track.shape[::2], NO_TRACK, dtype=track.dtype)  # (U, K): the last match so far
    switches = np.zeros(track.shape[::2], dtype=np.int64)
    for t in range(track.shape[1]):
        now = track[:, t]
        matched = now != NO_TRACK
        switches += matched & (last != NO_TRACK) & (now != last)
        last = np.where(matched, now, last)
    return switches.reshape(-1)


def _sampled_span_s(times_s: np.ndarray) -> float:
    """The time a run's samples stand for: their count times their interval (100 s for 200 samples
    every 0.5 s)."""
    times = np.asarray(times_s, float)
    step_s = float(np.median(np.diff(times))) if times.size > 1 else 0.0
    return times.size * step_s if step_s > 0 else float("inf")


def _float_or_none(value) -> float | None:
    return None if value is None else float(value)


def _mean_of_known(values: Sequence[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return float(np.mean(known)) if known else None


def tracker_events_per_uav_run(records: Sequence[RunRecord]) -> dict[str, float]:
    """Mean count per UAV and run of what the trackers did: each filter update outcome
    (``filter.accepted``, ``filter.redetected``, ...), each start of the road search
    (``search.seeded``, ``search.reseeded``) and, with event sharing, the estimates it sent and
    held back (``event_share.sent``, ``event_share.skipped``). Runs recorded without them are
    left out."""
    totals: dict[str, float] = {}
    uav_runs = 0
    for record in records:
        outcomes = record.extra.get("filter_outcomes", [])
        starts = record.extra.get("search_starts", [{}] * len(outcomes))
        shares = record.extra.get("event_shares", [{}] * len(outcomes))
        for filter_counts, search_counts, share_counts in zip(outcomes, starts, shares):
            uav_runs += 1
            for prefix, counts in (("filter", filter_counts), ("search", search_counts),
                                   ("event_share", share_counts)):
                for name, count in counts.items():
                    key = f"{prefix}.{name.lower()}"  # filter outcomes are counted by enum name
                    totals[key] = totals.get(key, 0.0) + count
    return {key: value / uav_runs for key, value in sorted(totals.items())} if uav_runs else {}


def summarize(
    records_by_method: dict[str, Sequence[RunRecord]],
    scenario_name: str,
    duration_s: float,
    seed: int,
) -> dict:
    """The whole ``summary.json`` of an experiment (keys are a contract; see tools/experiment.py)."""
    methods = {name: summarize_method(recs) for name, recs in records_by_method.items()}
    runs = {len(recs) for recs in records_by_method.values()}
    summary = {
        "scenario": scenario_name,
        "runs": int(max(runs)) if runs else 0,
        "duration_s": float(duration_s),
        "seed": int(seed),
        "methods": methods,
    }
    if "independent" in methods and "cooperative" in methods:
        ind, coop = methods["independent"], methods["cooperative"]
        summary["improvement_pct"] = {
            "north": improvement_pct(ind["mean_abs_north_m"], coop["mean_abs_north_m"]),
            "east": improvement_pct(ind["mean_abs_east_m"], coop["mean_abs_east_m"]),
        }
        summary["team_improvement_pct"] = {
            "north": improvement_pct(ind["team_mean_abs_north_m"], coop["team_mean_abs_north_m"]),
            "east": improvement_pct(ind["team_mean_abs_east_m"], coop["team_mean_abs_east_m"]),
        }
    others = [name for name in methods if name not in ("independent", "cooperative")]
    if "independent" in methods and others:
        ind = methods["independent"]
        summary["gain_over_independent_pct"] = {
            name: {axis: improvement_pct(ind[f"mean_abs_{axis}_m"], methods[name][f"mean_abs_{axis}_m"])
                   for axis in ("north", "east")}
            for name in [n for n in methods if n != "independent"]
        }
    return summary
