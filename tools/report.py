"""Tables I-II and Figs. 4-7 (plus NEES) from an experiment's saved results; ``cooptrack report``.

Everything here reads ``summary.json`` and ``trajectories.json`` only, so ``cooptrack report DIR``
re-renders a finished experiment without re-running it. Figures use matplotlib's Agg backend.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from tools.cli import EXIT_OK, EXIT_USAGE

PAPER_TABLE_I = {
    "independent": {"north": [50.53, 84.56, 55.13, 33.68, 31.24], "east": [116.7, 84.13, 60.47, 20.44, 34.02]},
    "cooperative": {"north": [9.98, 3.26, 17.38, 15.49, 12.65], "east": [11.94, 6.78, 16.55, 16.43, 12.22]},
}
PAPER_TABLE_II = {"independent": (51.02, 63.01), "cooperative": (11.75, 12.78)}
"""Table II of the paper; Method 2's north value is the mean of its Table I (11.75 m): the
printed 12.65 m is a typo (docs/architecture.md#metrics)."""

LABELS = {"independent": "M1 (independent)", "cooperative": "M2 (cooperative)", "custody": "custody"}
LINE_STYLES = {"independent": "-", "cooperative": "--", "custody": ":"}
GIMBAL_DECONFLICTING = ("cooperative", "custody")
PATH_DECONFLICTING = ("cooperative",)
"""The methods that run Algorithm 3 (the gimbal) and Algorithm 2 (the path), and so have
conflicts of each kind to count."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("results", type=Path, help="an experiment's output folder (with summary.json)")


def runs_phrase(summary: dict) -> str:
    """"100 runs of 100 s", "1 run of 19 s (interrupted: 100 s planned)"."""
    runs = summary["runs"]
    text = f"{runs} run{'' if runs == 1 else 's'} of {summary['duration_s']:.0f} s"
    if summary.get("interrupted"):
        text += f" (interrupted: {summary.get('planned_duration_s', float('nan')):.0f} s planned)"
    return text


def tables_markdown(summary: dict) -> str:
    methods = summary["methods"]
    lines = [f"Table I: mean absolute geolocation error per target (m), {runs_phrase(summary)}, "
             f"each UAV's own estimate", ""]
    targets = [t["target"] for t in next(iter(methods.values()))["per_target"]]
    lines.append("| | " + " | ".join(f"target {t}" for t in targets) + " |")
    lines.append("|---|" + "---|" * len(targets))
    for name, m in methods.items():
        for axis in ("north", "east"):
            values = " | ".join(f"{t[f'mean_abs_{axis}_m']:.2f}" for t in m["per_target"])
            lines.append(f"| {axis} {LABELS.get(name, name)} | {values} |")
    lines += ["", "Table II: average total error (m): the mean of the per-target means", ""]
    lines += _table_ii(summary)
    lines += ["", "Consistency, conflicts (share of decisions), coverage, GOSPA and the longest time an "
              "estimate stayed more than 150 m off", "",
              "| | ANEES (95% bounds) | gimbal conflicts | path conflicts | team sees (coverage) "
                  "| GOSPA, own estimates (m) | longest far off (s) |", "|---|---|---|---|---|---|---|"]
    for name, m in methods.items():
        lo, hi = m["nees_bounds"]
        coverage, g = m.get("coverage"), m.get("gospa")
        seen = "-" if coverage is None else f"{100 * coverage['team']:.1f} %"
        gospa = "-" if g is None else f"{g['mean_m']:.1f}"
        far = m.get("longest_far_off")
        far_off = "-" if far is None else f"{far['max_s']:.1f}"
        gimbal = f"{100 * m['gimbal_conflict_fraction']:.0f} %" if name in GIMBAL_DECONFLICTING else "-"
        path = f"{100 * m['path_conflict_fraction']:.0f} %" if name in PATH_DECONFLICTING else "-"
        conflicts = f"{gimbal} | {path}"
        lines.append(f"| {LABELS.get(name, name)} | {m['anees']:.2f} [{lo:.2f}, {hi:.2f}] | {conflicts} | "
                     f"{seen} | {gospa} | {far_off} |")
    lines += _assignment_table(methods)
    lines += _windows_table(methods)
    if _conflicts_per_target_missing(summary):
        lines += ["", NO_CONFLICT_FIGURES]
    return "\n".join(lines)


NO_CONFLICT_FIGURES = ("Figs. 6-7 (conflicts per target) are not drawn for a live run: each tracker's "
                       "TRACKER_STATUS carries its conflict totals only (the table above); "
                       "`cooptrack experiment` measures and draws the split per target.")


def _conflicts_per_target_missing(summary: dict) -> bool:
    coop = summary["methods"].get("cooperative")
    return coop is not None and coop.get("gimbal_conflict_histogram", {}) is None


def _assignment_table(methods: dict) -> list[str]:
    """Identity switches, false tracks and Table II's error through GOSPA's optimal assignment;
    nothing for results without them (a live run, or a summary written before they existed)."""
    measured = {name: m["assignment"] for name, m in methods.items() if m.get("assignment")}
    if not measured:
        return []
    lines = ["", "Through GOSPA's optimal assignment (c = 100 m) of each UAV's tracks to the truth at "
             "each sample, not by id", "",
             "| | identity switches per target per 100 s | false tracks per UAV "
             "| own error through the assignment (m, north / east) | samples with a track assigned |",
             "|---|---|---|---|---|"]
    for name, a in measured.items():
        error = "-" if a["mean_abs_north_m"] is None else f"{a['mean_abs_north_m']:.2f} / {a['mean_abs_east_m']:.2f}"
        fractions = [t["assigned_fraction"] for t in a["per_target"]]
        assigned = f"{100 * sum(fractions) / len(fractions):.1f} %" if fractions else "-"
        lines.append(f"| {LABELS.get(name, name)} | {a['identity_switches_per_target_per_100s']:.2f} | "
                     f"{a['false_tracks_per_uav']:.2f} | {error} | {assigned} |")
    return lines


def _windows_table(methods: dict) -> list[str]:
    """Own-estimate error per 100 s window, for runs longer than one window."""
    windows = {name: m.get("error_windows") or [] for name, m in methods.items()}
    if max(map(len, windows.values()), default=0) < 2:
        return []
    spans = [f"{w['from_s']:.0f}-{w['to_s']:.0f} s" for w in max(windows.values(), key=len)]
    lines = ["", "Own-estimate error by window (m, north / east)", "",
             "| | " + " | ".join(spans) + " | last / first |", "|---|" + "---|" * (len(spans) + 1)]
    for name, rows in windows.items():
        cells = [f"{w['mean_abs_north_m']:.1f} / {w['mean_abs_east_m']:.1f}" for w in rows]
        first, last = rows[0], rows[-1]
        ratio = (f"{last['mean_abs_north_m'] / first['mean_abs_north_m']:.2f} / "
                 f"{last['mean_abs_east_m'] / first['mean_abs_east_m']:.2f}")
        lines.append(f"| {LABELS.get(name, name)} | " + " | ".join(cells) + f" | {ratio} |")
    return lines


def _table_ii(summary: dict) -> list[str]:
    """Table II's rows; the difference from Method 1 only when it ran with another method."""
    gains = summary.get("gain_over_independent_pct") or (
        {"cooperative": summary["improvement_pct"]} if "improvement_pct" in summary else {})
    with_difference = bool(gains)
    lines = ["| | own estimate | team's best estimate | paper (100 runs of 100 s) |"
             + (" difference (own) |" if with_difference else ""),
             "|---|---|---|---|" + ("---|" if with_difference else "")]
    for axis_i, axis in enumerate(("north", "east")):
        for name, m in summary["methods"].items():
            paper = f"{PAPER_TABLE_II[name][axis_i]:.2f}" if name in PAPER_TABLE_II else "-"  # not the paper's
            row = (f"| {axis} {LABELS.get(name, name)} | {m[f'mean_abs_{axis}_m']:.2f} | "
                   f"{m[f'team_mean_abs_{axis}_m']:.2f} | {paper} |")
            if with_difference:
                diff = f"{gains[name][axis]:.1f} %" if name in gains else "-"
                row += f" {diff} |"
            lines.append(row)
    return lines


def headline(summary: dict) -> list[str]:
    """One line per method: Table II's figures, for the end of a run."""
    lines = []
    for name, m in summary["methods"].items():
        lines.append(f"{LABELS.get(name, name)}, {runs_phrase(summary)}: own error {m['mean_abs_north_m']:.1f} m "
                     f"north, {m['mean_abs_east_m']:.1f} m east; team's best {m['team_mean_abs_north_m']:.1f} / "
                     f"{m['team_mean_abs_east_m']:.1f} m; ANEES {m['anees']:.2f}")
    if "improvement_pct" in summary:
        pct = summary["improvement_pct"]
        lines.append(f"cooperation's gain (own estimate): {pct['north']:.1f} % north, {pct['east']:.1f} % east")
    custody = (summary.get("gain_over_independent_pct") or {}).get("custody")
    if custody is not None:
        lines.append(f"the custody method's gain over M1 (own estimate): {custody['north']:.1f} % north, "
                     f"{custody['east']:.1f} % east")
    return lines


def write_tables(summary: dict, out: Path) -> None:
    out = Path(out)
    (out / "tables.md").write_text(tables_markdown(summary) + "\n")
    with open(out / "table1.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "target", "mean_abs_north_m", "mean_abs_east_m",
                         "team_mean_abs_north_m", "team_mean_abs_east_m"])
        for name, m in summary["methods"].items():
            for t in m["per_target"]:
                writer.writerow([name, t["target"], t["mean_abs_north_m"], t["mean_abs_east_m"],
                                 t["team_mean_abs_north_m"], t["team_mean_abs_east_m"]])
    with open(out / "table2.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "mean_abs_north_m", "mean_abs_east_m", "team_mean_abs_north_m",
                         "team_mean_abs_east_m", "anees"])
        for name, m in summary["methods"].items():
            writer.writerow([name, m["mean_abs_north_m"], m["mean_abs_east_m"],
                             m["team_mean_abs_north_m"], m["team_mean_abs_east_m"], m["anees"]])


def write_figures(summary: dict, trajectories: dict, out: Path) -> list[Path]:
    """Figs. 4-7 and the NEES plot as PNG files in ``out``; returns their paths. Fig. 4 is Method 2's
    sample run (another method's when Method 2 did not run); a method beyond the paper's two gets
    its own, ``fig4_trajectories_METHOD.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out = Path(out)
    written = []
    methods = summary["methods"]

    def save(fig, name):
        path = out / name
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    method = "cooperative" if trajectories.get("cooperative") else next((m for m, t in trajectories.items() if t), None)
    beyond = [m for m, t in trajectories.items() if t and m not in ("independent", "cooperative") and m != method]
    for name, file in [(method, "fig4_trajectories.png")] + [(m, f"fig4_trajectories_{m}.png") for m in beyond]:
        if name is None:
            continue
        fig, ax = plt.subplots(figsize=(8.5, 6.5))
        _draw_trajectories(ax, trajectories[name])
        ax.set_title(f"Fig. 4: a sample run ({LABELS.get(name, name)}, seed {summary['seed']})")
        save(fig, file)

    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, m in methods.items():
        t = m["times_s"]
        style = LINE_STYLES.get(name, "-.")
        for ax, axis in zip(axes, ("north", "east")):
            ax.plot(t, m["summed_error_vs_time_m"][axis], style, label=LABELS.get(name, name))
            ax.set_ylabel(f"summed {axis} error (m)")
    axes[0].set_title("Fig. 5: sum over targets of |error|, mean over runs and UAVs")
    axes[1].set_xlabel("time (s)")
    axes[0].legend()
    save(fig, "fig5_error_vs_time.png")

    for key, title, name in (("gimbal_conflict_histogram", "Fig. 6: gimbal pose conflicts", "fig6_gimbal_conflicts.png"),
                             ("path_conflict_histogram", "Fig. 7: path conflicts", "fig7_path_conflicts.png")):
        m = methods.get("cooperative")
        if m is None or m[key] is None:  # not measured (a live run): see NO_CONFLICT_FIGURES
            (out / name).unlink(missing_ok=True)  # an earlier experiment's, in the same folder
            continue
        hist = m[key]
        counts = list(hist["per_target"]) + ([hist["multi_target"]] if key.startswith("gimbal") else [])
        labels = [str(i + 1) for i in range(len(hist["per_target"]))] + (["2+"] if key.startswith("gimbal") else [])
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.bar(labels, np.array(counts) / max(1, summary["runs"]))
        ax.set(xlabel="target", ylabel="conflicts per run", title=title + " (Method 2)")
        save(fig, name)

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, m in methods.items():
        ax.plot(m["times_s"], m["nees_vs_time"], label=LABELS.get(name, name))
        lo, hi = m["nees_vs_time_bounds"]
        ax.axhspan(lo, hi, alpha=0.15)
    ax.set(xlabel="time (s)", ylabel="mean position NEES", yscale="log",
           title="Position NEES (2 dof) and its 95% band")
    ax.legend()
    save(fig, "nees.png")
    return written


def _draw_trajectories(ax, sample: dict) -> None:
    """Fig. 4: the city, the true tracks (circle: a target's start, square: a UAV's), and the first
    UAV's own estimates (dots)."""
    import numpy as np
    from matplotlib.patches import Rectangle

    city = sample.get("city")
    if city:
        coords, width = city["street_coords_m"], city["street_width_m"]
        lo, hi = coords[0] - width / 2, coords[-1] + width / 2
        for c in coords:  # streets: pale bands both ways (x east, y north)
            ax.add_patch(Rectangle((lo, c - width / 2), hi - lo, width, color="0.93", lw=0, zorder=0))
            ax.add_patch(Rectangle((c - width / 2, lo), width, hi - lo, color="0.93", lw=0, zorder=0))
        top = max((b[4] for b in city["buildings"]), default=1.0) or 1.0
        for n0, e0, n1, e1, height in city["buildings"]:
            shade = str(round(0.82 - 0.32 * height / top, 2))  # taller is darker
            ax.add_patch(Rectangle((e0, n0), e1 - e0, n1 - n0, color=shade, lw=0, zorder=0))
    uav, tgt = np.array(sample["uav_ne_m"]), np.array(sample["target_ne_m"])
    if city:  # the whole city, and the UAVs' tracks where they leave it
        lo, hi = min(lo, uav.min() - 10.0), max(hi, uav.max() + 10.0)
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
    estimates = np.array(sample.get("estimate_ne_m") or [])
    for k in range(tgt.shape[1]):
        line, = ax.plot(tgt[:, k, 1], tgt[:, k, 0], "-", lw=1.2, label=f"target {k + 1}")
        ax.plot(tgt[0, k, 1], tgt[0, k, 0], "o", color=line.get_color())
        if estimates.size:
            ax.plot(estimates[:, k, 1], estimates[:, k, 0], "x", ms=3, mew=0.7, alpha=0.55,
                    color=line.get_color())
    for u in range(uav.shape[1]):
        line, = ax.plot(uav[:, u, 1], uav[:, u, 0], "--", lw=1.0, color="k" if u == 0 else "0.35",
                        label=f"UAV {u + 1}")
        ax.plot(uav[0, u, 1], uav[0, u, 0], "s", color=line.get_color())
    ax.plot([], [], "o", color="0.4", label="start of a target")
    ax.plot([], [], "s", color="0.4", label="start of a UAV")
    if estimates.size:
        ax.plot([], [], "x", color="0.4", label="UAV 1's own estimates")
    if city:
        ax.add_patch(Rectangle((0, 0), 0, 0, color="0.6", label="buildings (darker: taller)"))
        ax.add_patch(Rectangle((0, 0), 0, 0, facecolor="white", edgecolor="0.7", label="open blocks"))
        ax.add_patch(Rectangle((0, 0), 0, 0, color="0.93", label="streets"))
    ax.set(xlabel="east (m)", ylabel="north (m)", title="Fig. 4: trajectories of a sample run")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def run(args: argparse.Namespace) -> int:
    folder = Path(args.results)
    try:
        summary = json.loads((folder / "summary.json").read_text())
        trajectories_path = folder / "trajectories.json"
        trajectories = json.loads(trajectories_path.read_text()) if trajectories_path.exists() else {}
    except (OSError, json.JSONDecodeError) as exc:
        print(f"cooptrack report: cannot read results in {folder}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    try:
        write_tables(summary, folder)
        paths = write_figures(summary, trajectories, folder)
    except (KeyError, TypeError, ValueError) as exc:
        print(f"cooptrack report: {folder / 'summary.json'} is not an experiment summary: {exc}",
              file=sys.stderr)
        return EXIT_USAGE
    print(tables_markdown(summary))
    print(f"wrote tables.md, table1.csv, table2.csv and {len(paths)} figures in {folder}/")
    return EXIT_OK
