"""The ``cooptrack`` command line: one sub-command per module in :mod:`tools`.

Each sub-command module exposes ``add_arguments(parser)`` and ``run(args) -> int``; this file only
wires them into argparse.  ``main(argv) -> int`` is what the console script and the tests call.

Exit codes: 0 success, 1 the job ran but failed (a check did not pass, a child process died),
2 bad usage or bad input (a broken scenario, a missing key file, a corrupt tlog).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2

# sub-command name -> (module, one-line help). Modules are imported only when their command runs.
_COMMANDS: dict[str, tuple[str, str]] = {
    "vehicle": ("tools.vehicle_cmd", "run one simulated ArduPlane (MAVLink over UDP, like SITL)"),
    "run": ("tools.run_cmd", "run the whole team live over UDP on localhost, with a status table"),
    "tracker": ("tools.tracker_cmd", "run the tracker of one UAV live over UDP (ground-station style)"),
    "selfcheck": ("tools.selfcheck", "encode and decode every cooptrack message (codec round trip)"),
    "dialect": ("tools.dialect_cmd", "install the cooptrack dialect where pymavlink tools look for it"),
    "experiment": ("tools.experiment", "lockstep Monte Carlo of the paper's section IV (Tables I-II, Figs. 4-7)"),
    "replay": ("tools.replay", "re-run a tracker's tlog into a fresh tracker, or stream it over UDP"),
    "report": ("tools.report", "re-render the tables and figures of a finished experiment"),
    "compare": ("tools.compare", "compare two experiments run by run (same seeds): identical, equivalent or not"),
    "cue": ("tools.cue_cmd", "write a simulated run's mission cue (JSON) for cooptrack tracker --cue"),
    "map": ("tools.map_cmd", "write a scenario's city as a GeoJSON map (map export) for cooptrack tracker --map"),
    "keygen": ("tools.keygen_cmd", "write a random 32-byte MAVLink 2 signing key for --key-file (mode 0600)"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cooptrack",
        description="Cooperative multi-UAV target tracking over MAVLink.",
        allow_abbrev=False,
    )
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more log output (-v info, -vv debug)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in _COMMANDS.items():
        # no abbreviations: "--run 1" must not quietly mean "--runs 1"
        command_parser = sub.add_parser(name, help=help_text, description=help_text, allow_abbrev=False)
        command_parser.set_defaults(_module=module_name)
        importlib.import_module(module_name).add_arguments(command_parser)
    return parser


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(actions[0].choices) if actions else {}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # said by the sub-command's own parser, with its own usage line
        command_parser = _subparsers(parser).get(args.command, parser)
        command_parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    module = importlib.import_module(args._module)
    return int(module.run(args))


if __name__ == "__main__":
    sys.exit(main())
