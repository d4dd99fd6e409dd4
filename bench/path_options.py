"""What capping Algorithm 2's shared path options at K costs: prints figures, asserts nothing.

A tracker shares its best ``min(team, MAX_SHARED_PATH_OPTIONS)`` path targets
(:func:`gcs.decisions.shared_path_options`): in one PATH_OPTIONS, or with ``path_claim_message =
"PATH_CLAIM"`` one message each, when a UAV's path claims double from 4 to 8 UAVs. This runs a
scenario's cooperative method with the cap set to CAP, 1 to 8 (a PATH_OPTIONS holds at most 8;
in this process and its workers only) and writes ``runs.csv`` and the team link per UAV, for
``cooptrack compare`` against the same seeds at the shipped cap.

Usage: python bench/path_options.py SCENARIO RUNS CAP OUT
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(argv=None) -> int:
    args = argv if argv is not None else sys.argv[1:]
    if len(args) != 4:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 2
    scenario_path, runs, cap, out = args[0], int(args[1]), int(args[2]), Path(args[3])
    if not 1 <= cap <= 8:
        print(f"CAP must be 1 to 8 (a PATH_OPTIONS holds at most 8 options), got {cap}", file=sys.stderr)
        return 2
    from gcs import decisions
    from tools.experiment import RunSpec, execute, write_runs_csv
    from tools.metrics import team_link_kbps_per_uav

    decisions.MAX_SHARED_PATH_OPTIONS = cap  # read at each decision; forked workers inherit it
    records = execute([RunSpec(scenario_path, seed, "cooperative", 100.0) for seed in range(1, runs + 1)],
                      jobs=2, scheduler=None)
    out.mkdir(parents=True, exist_ok=True)
    write_runs_csv(out / "runs.csv", records)
    link = team_link_kbps_per_uav(records)
    (out / "team_link.json").write_text(json.dumps({"cap": cap, "team_link_kbps_per_uav": link}, indent=1))
    counts = [c for r in records for c in r.path_conflicts]
    fraction = sum(c.decisions_with_conflict for c in counts) / max(1, sum(c.decisions for c in counts))
    by_message = ", ".join(f"{k} {v:.1f}" for k, v in link["by_message"].items())
    print(f"cap {cap}: team link {link['total']:.1f} kbit/s per UAV ({by_message}); path decisions with "
          f"a conflict {fraction:.3f}; runs in {out}/runs.csv")
    return 0


if __name__ == "__main__":
    sys.exit(main())
