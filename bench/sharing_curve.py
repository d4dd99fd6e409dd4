"""The estimate-sharing trade-off as a curve: a UAV's kbit/s of TARGET_ESTIMATEs against the
error, one point per experiment folder of one scenario (the same seeds, cooperative method).

For each folder it prints the estimates' and the whole team link's kbit/s per UAV, Table II's
own error (north / east, m) and its paired difference from the baseline folder (mean and 95 %
interval over the seeds both ran, as ``cooptrack compare``); and it draws the error against the
estimates' kbit/s (log scale), each point with the 95 % interval of its paired difference as an
error bar, the baseline's error as a dotted line. Asserts nothing.

Usage: python bench/sharing_curve.py OUT.png BASELINE DIR [DIR ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

METHOD = "cooperative"
TOLERANCE_M, TOLERANCE_ANEES = 5.0, 0.35
"""``cooptrack compare``'s default equivalence margins (only the intervals are used here)."""


def point(folder: Path, baseline: dict) -> dict:
    """One folder's figures, paired with the baseline's runs."""
    from tools.compare import compare, read_runs

    summary = json.loads((folder / "summary.json").read_text())["methods"][METHOD]
    link = summary["team_link_kbps_per_uav"]
    runs = {key: value for key, value in read_runs(folder).items() if key[0] == METHOD}
    paired = {c.metric: c for c in compare(baseline, runs, TOLERANCE_M, TOLERANCE_ANEES)}
    return {"name": folder.name, "estimates_kbps": link["by_message"].get("TARGET_ESTIMATE", 0.0),
            "total_kbps": link["total"], "north": paired["mean_abs_north_m"], "east": paired["mean_abs_east_m"]}


def table(points: list[dict]) -> str:
    lines = ["| sharing | estimates per UAV (kbit/s) | team link per UAV (kbit/s) | pairs | own error N / E (m) "
             "| paired difference from the baseline, N / E (m) [95 % CI] |", "|---|---|---|---|---|---|"]
    for p in points:
        n, e = p["north"], p["east"]
        lines.append(f"| {p['name']} | {p['estimates_kbps']:.2f} | {p['total_kbps']:.1f} | {n.pairs} | "
                     f"{n.candidate_mean:.1f} / {e.candidate_mean:.1f} | "
                     f"{n.mean_difference:+.2f} [{n.ci_low:+.2f}, {n.ci_high:+.2f}] / "
                     f"{e.mean_difference:+.2f} [{e.ci_low:+.2f}, {e.ci_high:+.2f}] |")
    return "\n".join(lines)


def draw(points: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    base = points[0]
    for axis, colour in (("north", "tab:blue"), ("east", "tab:orange")):
        x = [p["estimates_kbps"] for p in points]
        y = [p[axis].candidate_mean for p in points]
        low = [p[axis].candidate_mean - (p[axis].mean_difference - p[axis].ci_low) for p in points]
        high = [p[axis].candidate_mean + (p[axis].ci_high - p[axis].mean_difference) for p in points]
        ax.errorbar(x, y, yerr=[[a - b for a, b in zip(y, low)], [b - a for a, b in zip(y, high)]],
                    fmt="o", color=colour, capsize=3, label=f"own error, {axis}")
        ax.axhline(base[axis].candidate_mean, color=colour, lw=0.8, ls=":")
    for p in points:
        ax.annotate(p["name"], (p["estimates_kbps"], p["north"].candidate_mean), textcoords="offset points",
                    xytext=(4, 6), fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("TARGET_ESTIMATEs per UAV (kbit/s)")
    ax.set_ylabel("Table II own error (m)")
    ax.set_title("error bars: 95 % paired interval of the difference from the first point")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    args = argv if argv is not None else sys.argv[1:]
    if len(args) < 3:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 2
    from tools.compare import read_runs

    out, folders = Path(args[0]), [Path(a) for a in args[1:]]
    baseline = {key: value for key, value in read_runs(folders[0]).items() if key[0] == METHOD}
    points = [point(folder, baseline) for folder in folders]
    print(table(points))
    draw(points, out)
    print(f"figure: {out}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    raise SystemExit(main())
