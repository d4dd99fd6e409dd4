"""``cooptrack cue`` and ``cooptrack map export``: a simulated mission's briefing as files.

A tracker takes its cue (``--cue``, :mod:`mission.cue`) and its map (``--map``,
:mod:`mission.geojson_map`) as data; these commands write the ones a simulated run uses, for
``cooptrack tracker`` or for any other tool:

* ``cooptrack cue --scenario FILE --seed K --out cue.json``: the cue of run K (each target's true
  start plus the cue's errors, :func:`vehicle_sim.initial.mission_cue`), as the experiment uses it;
* ``cooptrack map export --scenario FILE --out city.geojson``: the scenario's city, streets as
  LineStrings with ``width_m`` and buildings as Polygons with ``height_m`` (RFC 7946, WGS-84).

Exit codes: 0 written; 2 a broken scenario or a file that cannot be written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tools.cli import EXIT_OK, EXIT_USAGE
from tools.runtime import DEFAULT_SEED, seed


def add_cue_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                        help="scenario TOML file (default: the shipped default scenario)")
    parser.add_argument("--seed", type=seed, default=DEFAULT_SEED, metavar="K",
                        help=f"run seed, 0 to 2**32 - 1 (default {DEFAULT_SEED})")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE", help="the cue file to write (JSON)")


def add_map_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="map_action", metavar="ACTION", required=True)
    export = sub.add_parser("export", help="write a scenario's city as GeoJSON", allow_abbrev=False)
    export.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                        help="scenario TOML file (default: the shipped default scenario)")
    export.add_argument("--out", type=Path, required=True, metavar="FILE", help="the GeoJSON file to write")


def run_cue(args: argparse.Namespace) -> int:
    from mission.cue import write_cue
    from tools.simulated_mission import scenario_origin
    from vehicle_sim.initial import mission_cue

    scenario = _scenario("cue", args.scenario)
    if scenario is None:
        return EXIT_USAGE
    cue = mission_cue(scenario, args.seed)
    return _write("cue", args.out, lambda: write_cue(args.out, cue, scenario_origin(scenario)),
                  f"the cue of {len(cue.targets)} targets, seed {args.seed}")


def run_map(args: argparse.Namespace) -> int:
    from mission.geojson_map import write_map
    from tools.simulated_mission import scenario_origin
    from vehicle_sim.world import City

    scenario = _scenario("map export", args.scenario)
    if scenario is None:
        return EXIT_USAGE
    city = City(scenario.city)
    return _write("map export", args.out, lambda: write_map(args.out, city, scenario_origin(scenario)),
                  f"{len(city.streets)} streets and {city.n_buildings} buildings")


def _scenario(command: str, path: Path | None):
    from mission.scenario import ScenarioError, load_scenario

    try:
        return load_scenario(path)
    except ScenarioError as exc:
        print(f"cooptrack {command}: error: {exc}", file=sys.stderr)
        return None


def _write(command: str, out: Path, write, what: str) -> int:
    try:
        write()
    except OSError as exc:
        print(f"cooptrack {command}: error: --out {out}: cannot write it: {exc.strerror}", file=sys.stderr)
        return EXIT_USAGE
    print(f"wrote {out}: {what}")
    return EXIT_OK
