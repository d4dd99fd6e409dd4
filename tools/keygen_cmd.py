"""``cooptrack keygen PATH``: make a MAVLink 2 signing key for ``--key-file``.

The key is 32 random bytes from the operating system (:func:`os.urandom`), stored raw (no text
encoding: the format :func:`tools.runtime.load_key_file` reads) in a file only its owner can read
or write (mode 0600). An existing file is never overwritten unless ``--force`` is given, because
replacing a team's key locks every process still holding the old one out of the link.

Exit codes: 0 the key was written; 2 the file exists (without ``--force``), or its folder is
missing or not writable.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from protocol.signing import KEY_LEN
from tools.cli import EXIT_OK, EXIT_USAGE
from tools.runtime import write_key_file


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path", type=Path, metavar="PATH",
                        help=f"file to create: {KEY_LEN} random bytes, readable by its owner only (mode 0600)")
    parser.add_argument("--force", action="store_true",
                        help="replace PATH if it exists (every process using the old key must be restarted)")


def run(args: argparse.Namespace) -> int:
    path: Path = args.path
    if path.is_dir():
        return _fail(f"{path}: is a folder; give the path of the key file to create")
    if path.exists() or path.is_symlink():
        if not args.force:
            return _fail(f"{path}: already exists; not overwriting a signing key (use --force to "
                         "replace it, then restart every process that uses it)")
        try:
            path.unlink()
        except OSError as exc:
            return _fail(f"{path}: cannot remove the old key: {exc.strerror}")
    try:
        write_key_file(path, os.urandom(KEY_LEN))
    except FileExistsError:  # created by someone else between the check and the write
        return _fail(f"{path}: already exists; not overwriting a signing key")
    except OSError as exc:
        return _fail(f"{path}: cannot write the key file: {exc.strerror}")
    print(f"wrote a {KEY_LEN}-byte signing key to {path} (mode 0600); pass it with --key-file")
    return EXIT_OK


def _fail(message: str) -> int:
    print(f"cooptrack keygen: error: {message}", file=sys.stderr)
    return EXIT_USAGE


if __name__ == "__main__":  # pragma: no cover
    from tools.cli import main

    sys.exit(main(["keygen", *sys.argv[1:]]))
