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

LABELS = {"independent": "M1 (independent)", "cooperative": "M2 (cooperative)"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("results", type=Path, help="an experiment's output folder (with summary.json)")


def tables_markdown(summary: dict) -> str:
    methods = summary["methods"]
    lines = [f"Table I: mean absolute geolocation error per target (m), {summary['runs']} runs of "
             f"{summary['duration_s']:.0f} s, each UAV's own estimate", ""]
    targets = [t["target"] for t in next(iter(methods.values()))["per_target"]]
    lines.append("| | " + " | ".join(f"target {t}" for t in targets) + " |")
    lines.append("|---|" + "---|" * len(targets))
    for name, m in methods.items():
        for axis in ("north", "east"):
            values = " | ".join(f"{t[f'mean_abs_{axis}_m']:.2f}" for t in m["per_target"])
            lines.append(f"| {axis} {LABELS.get(name, name)} | {values} |")
    lines += ["", "Table II: average total error (m): the mean of the per-target means", "",
              "| | own estimate | team's best estimate | paper | difference (own) |",
              "|---|---|---|---|---|"]
    for axis_i, axis in enumerate(("north", "east")):
        for name, m in methods.items():
            paper = PAPER_TABLE_II.get(name, (float("nan"),) * 2)[axis_i]
            diff = ""
            if name == "cooperative" and "improvement_pct" in summary:
                diff = f"{summary['improvement_pct'][axis]:.1f} %"
            lines.append(f"| {axis} {LABELS.get(name, name)} | {m[f'mean_abs_{axis}_m']:.2f} | "
                         f"{m[f'team_mean_abs_{axis}_m']:.2f} | {paper:.2f} | {diff} |")
    lines += ["", "| | ANEES (95% bounds) | gimbal conflicts | path conflicts |", "|---|---|---|---|"]
    for name, m in methods.items():
        lo, hi = m["nees_bounds"]
        lines.append(f"| {LABELS.get(name, name)} | {m['anees']:.2f} [{lo:.2f}, {hi:.2f}] | "
                     f"{100 * m['gimbal_conflict_fraction']:.0f} % | {100 * m['path_conflict_fraction']:.0f} % |")
    return "\n".join(lines)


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
    """Figs. 4-7 and the NEES plot as PNG files in ``out``; returns their paths."""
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

    sample = trajectories.get("cooperative") or next((t for t in trajectories.values() if t), None)
    if sample:
        fig, ax = plt.subplots(figsize=(6, 6))
        uav, tgt = np.array(sample["uav_ne_m"]), np.array(sample["target_ne_m"])
        for k in range(tgt.shape[1]):
            ax.plot(tgt[:, k, 1], tgt[:, k, 0], "-", lw=1, label=f"target {k + 1}")
            ax.plot(tgt[0, k, 1], tgt[0, k, 0], "o", color=ax.lines[-1].get_color())
        for u in range(uav.shape[1]):
            ax.plot(uav[:, u, 1], uav[:, u, 0], "--", lw=1.2, label=f"UAV {u + 1}")
            ax.plot(uav[0, u, 1], uav[0, u, 0], "s", color=ax.lines[-1].get_color())
        ax.set(xlabel="east (m)", ylabel="north (m)", title="Fig. 4: trajectories of a sample run")
        ax.set_aspect("equal")
        ax.legend(fontsize=7, loc="best")
        save(fig, "fig4_trajectories.png")

    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, m in methods.items():
        t = m["times_s"]
        style = "-" if name == "independent" else "--"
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
        if m is None:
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
