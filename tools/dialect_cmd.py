"""``cooptrack dialect``: let pymavlink's own tools decode cooptrack messages.

pymavlink's ``mavlogdump.py --dialect NAME`` and MAVProxy's ``--dialect NAME`` import
``pymavlink.dialects.v20.NAME``. This command copies our generated module (and the dialect XMLs)
into that folder of the Python environment it runs in, so that afterwards, for example::

    MAVLINK20=1 mavlogdump.py --dialect cooptrack run/tracker1.tlog
    mavproxy.py --master udpin:127.0.0.1:14550 --dialect cooptrack

show TARGET_ESTIMATE, PATH_CLAIM and the other cooptrack messages by name.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tools.cli import EXIT_OK


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--target-dir",
        type=Path,
        default=None,
        help="install into this pymavlink dialects/v20 folder instead of the installed pymavlink's",
    )


def run(args: argparse.Namespace) -> int:
    from protocol.dialect import install_for_pymavlink_tools

    installed = install_for_pymavlink_tools(args.target_dir)
    print(f"installed the cooptrack dialect as {installed}")
    print("decode our logs with: MAVLINK20=1 mavlogdump.py --dialect cooptrack FILE.tlog")
    return EXIT_OK
