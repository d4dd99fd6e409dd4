"""The scale study's table: one row per experiment folder and method, from each summary.json.

Columns: UAVs, targets, city side (m), runs, Table II's own error (north / east, m), GOSPA (m),
the share of targets the team sees (coverage), and the team link per UAV (kbit/s, in all and by
message). Prints markdown; asserts nothing.

Usage: python bench/scale_summary.py DIR [DIR ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

SHORT = {"TARGET_ESTIMATE": "est", "PATH_CLAIM": "path", "PATH_OPTIONS": "path", "GIMBAL_CLAIM": "gimbal",
         "TRACKER_STATUS": "status", "CUSTODY_BID": "bid"}


def rows(folder: Path) -> list[str]:
    from mission.scenario import load_scenario

    summary = json.loads((folder / "summary.json").read_text())
    scenario = load_scenario(folder / "scenario.toml") if (folder / "scenario.toml").exists() else None
    size = (f"{scenario.uavs.count} | {scenario.targets.count} | {scenario.city.size_m:g}"
            if scenario else "? | ? | ?")
    out = []
    for method, m in summary["methods"].items():
        link = m.get("team_link_kbps_per_uav") or {}
        if isinstance(link, dict) and link.get("by_message"):
            parts = ", ".join(f"{SHORT.get(k, k)} {v:.1f}" for k, v in sorted(link["by_message"].items(),
                                                                               key=lambda kv: -kv[1]))
            kbps = f"{link['total']:.1f} ({parts})"
        else:
            kbps = "-"
        coverage = (m.get("coverage") or {}).get("team")
        gospa = (m.get("gospa") or {}).get("mean_m")
        out.append(f"| {folder.name} | {size} | {method} | {summary['runs']} | "
                   f"{m['mean_abs_north_m']:.1f} / {m['mean_abs_east_m']:.1f} | "
                   f"{_or_dash(gospa, '.0f')} | {_or_dash(coverage, '.3f')} | {kbps} |")
    return out


def _or_dash(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def main(argv=None) -> int:
    folders = [Path(a) for a in (argv if argv is not None else sys.argv[1:])]
    if not folders:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 2
    print("| experiment | UAVs | targets | city (m) | method | runs | own error N / E (m) | GOSPA (m) | "
          "team coverage | team link per UAV (kbit/s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for folder in folders:
        for row in rows(folder):
            print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
