"""The loss sweep of ``cooptrack experiment --loss-sweep``: the cooperative method over a lossy team
link (:class:`tools.channel.RadioChannel`) at several loss probabilities, against the independent
method on the same seeds.

Errors follow tools/metrics.py (Table II: the mean over targets of the per-target mean absolute
error over time and runs), for the team's best estimate and for each UAV's own. The paired
difference (independent - cooperative, per seed) and its standard error say whether cooperation
still helps; runs of both methods share seeds, so the pairing removes most run-to-run variance.

Outputs: ``loss_sweep.csv``, ``loss_sweep.md`` and ``fig_loss_sweep.png``; the rows also go into
``summary.json`` under ``"loss_sweep"``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tools.metrics import RunRecord, summarize_method

AXES = ("north", "east")


def _per_run_team(records: Sequence[RunRecord]) -> dict[int, np.ndarray]:
    """seed -> (2,) team mean |error| (north, east) of that run."""
    return {r.seed: r.team_abs_error_m.mean(axis=(0, 1)) for r in records}


def _lost_fraction(records: Sequence[RunRecord]) -> float | None:
    links = [r.extra.get("team_link") for r in records]
    sent = sum(link["sent"] for link in links if link)
    return sum(link["lost"] for link in links if link) / sent if sent else None


def _row(method: str, loss: float | None, records: Sequence[RunRecord], channel: dict) -> dict:
    m = summarize_method(records)
    return {
        "method": method, "loss": loss, **channel, "runs": len(records),
        "team_mean_abs_north_m": m["team_mean_abs_north_m"], "team_mean_abs_east_m": m["team_mean_abs_east_m"],
        "mean_abs_north_m": m["mean_abs_north_m"], "mean_abs_east_m": m["mean_abs_east_m"],
        "lost_fraction": _lost_fraction(records),
    }


def sweep_rows(
    independent: Sequence[RunRecord],
    cooperative_by_loss: dict[float, Sequence[RunRecord]],
    latency_s: float,
    jitter_s: float,
    range_m: float,
) -> list[dict]:
    """One row for the independent method, then one per loss (ascending) for the cooperative.

    Cooperative rows add, per axis, ``team_gain_m`` (independent - cooperative team error, m,
    positive = cooperation better), ``team_gain_sem_m`` (its standard error over paired seeds)
    and ``team_beats_independent``.
    """
    channel = {"latency_s": latency_s, "jitter_s": jitter_s,
               "range_m": range_m if math.isfinite(range_m) else None}
    rows = [_row("independent", None, independent, {"latency_s": None, "jitter_s": None, "range_m": None})]
    ind_runs = _per_run_team(independent)
    ind = rows[0]
    for loss in sorted(cooperative_by_loss):
        records = cooperative_by_loss[loss]
        row = _row("cooperative", float(loss), records, channel)
        coop_runs = _per_run_team(records)
        seeds = sorted(set(ind_runs) & set(coop_runs))
        diffs = np.array([ind_runs[s] - coop_runs[s] for s in seeds]).reshape(-1, 2)
        sem = diffs.std(axis=0, ddof=1) / math.sqrt(len(seeds)) if len(seeds) > 1 else np.full(2, math.nan)
        row["team_gain_m"] = {a: ind[f"team_mean_abs_{a}_m"] - row[f"team_mean_abs_{a}_m"] for a in AXES}
        row["team_gain_sem_m"] = {a: float(sem[i]) for i, a in enumerate(AXES)}
        row["team_beats_independent"] = {a: bool(row["team_gain_m"][a] > 0) for a in AXES}
        rows.append(row)
    return rows


def _fmt(value, spec=".2f") -> str:
    return "" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def write_csv(rows: Sequence[dict], path: Path) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "loss", "latency_s", "jitter_s", "range_m", "runs", "lost_fraction",
                         "team_mean_abs_north_m", "team_mean_abs_east_m", "mean_abs_north_m", "mean_abs_east_m",
                         "team_gain_north_m", "team_gain_east_m", "team_gain_sem_north_m", "team_gain_sem_east_m"])
        for r in rows:
            gain, sem = r.get("team_gain_m", {}), r.get("team_gain_sem_m", {})
            writer.writerow([r["method"], _fmt(r["loss"], ".3f"), _fmt(r["latency_s"], ".4f"),
                             _fmt(r["jitter_s"], ".4f"), _fmt(r["range_m"], ".1f"), r["runs"],
                             _fmt(r["lost_fraction"], ".4f"),
                             *(_fmt(r[k], ".3f") for k in ("team_mean_abs_north_m", "team_mean_abs_east_m",
                                                            "mean_abs_north_m", "mean_abs_east_m")),
                             _fmt(gain.get("north"), ".3f"), _fmt(gain.get("east"), ".3f"),
                             _fmt(sem.get("north"), ".3f"), _fmt(sem.get("east"), ".3f")])


def markdown(rows: Sequence[dict]) -> str:
    coop = [r for r in rows if r["method"] == "cooperative"]
    link = ""
    if coop:
        r = coop[0]
        link = (f" Team link: latency {r['latency_s'] * 1e3:g} ms, jitter {r['jitter_s'] * 1e3:g} ms, range "
                + (f"{r['range_m']:g} m." if r["range_m"] is not None else "unlimited."))
    lines = [
        "### Team error against team-link packet loss",
        "",
        (f"Mean absolute error (m), {rows[0]['runs']} runs per row, same seeds.{link} "
         "Gain = independent - cooperative team error (positive: cooperation better), "
         "± its standard error over the paired seeds."),
        "",
        ("| method | loss | lost (measured) | team north | team east | own north | own east "
         "| gain north | gain east |"),
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        gain, sem = r.get("team_gain_m"), r.get("team_gain_sem_m")
        g = {a: (f"{gain[a]:+.2f} ± {_fmt(sem[a])}" if gain else "") for a in AXES}
        lost = _fmt(100 * r["lost_fraction"], ".1f") + " %" if r["lost_fraction"] is not None else ""
        loss = f"{100 * r['loss']:g} %" if r["loss"] is not None else "(no link)"
        lines.append(f"| {r['method']} | {loss} | {lost} | {r['team_mean_abs_north_m']:.2f} "
                     f"| {r['team_mean_abs_east_m']:.2f} | {r['mean_abs_north_m']:.2f} | {r['mean_abs_east_m']:.2f} "
                     f"| {g['north']} | {g['east']} |")
    return "\n".join(lines) + "\n"


def write_figure(rows: Sequence[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ind = rows[0]
    coop = [r for r in rows if r["method"] == "cooperative"]
    loss_pct = [100 * r["loss"] for r in coop]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, axis in zip(axes, AXES):
        ax.errorbar(loss_pct, [r[f"team_mean_abs_{axis}_m"] for r in coop],
                    yerr=[r["team_gain_sem_m"][axis] for r in coop], marker="o", capsize=3,
                    color="C1", label="cooperative, team best")
        ax.plot(loss_pct, [r[f"mean_abs_{axis}_m"] for r in coop], marker="s", ls="--", color="C1",
                alpha=0.6, label="cooperative, own")
        ax.axhline(ind[f"team_mean_abs_{axis}_m"], color="C0", label="independent, team best")
        ax.axhline(ind[f"mean_abs_{axis}_m"], color="C0", ls="--", alpha=0.6, label="independent, own")
        ax.set_title(f"{axis} error")
        ax.set_xlabel("team-link packet loss (%)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean absolute error (m)")
    axes[1].legend(fontsize=8)
    fig.suptitle(f"Cooperation over a lossy team link ({ind['runs']} runs; error bars: s.e. of the paired gain)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_outputs(rows: Sequence[dict], out: Path, figures: bool = True) -> list[Path]:
    """Write the CSV, markdown and (unless ``figures`` is False) the PNG into ``out``."""
    out = Path(out)
    written = [out / "loss_sweep.csv", out / "loss_sweep.md"]
    write_csv(rows, written[0])
    written[1].write_text(markdown(rows))
    if figures:
        written.append(write_figure(rows, out / "fig_loss_sweep.png"))
    return written
