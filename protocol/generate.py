"""Generate the Python module for the cooptrack dialect with pymavlink's mavgen.

Run ``python -m protocol.generate`` after editing ``protocol/cooptrack.xml``. It validates the XML
against mavgen's XSD (needs lxml), generates for the MAVLink 2.0 wire protocol (the 1.0 default
silently drops every message with id > 255) and writes ``protocol/_generated/cooptrack.py``, which
is committed so a fresh clone works without this step. ``tests/protocol/test_generate.py``
regenerates into a temporary directory and fails if the committed module has drifted.

Everything needed is local: the included XMLs are vendored beside ``cooptrack.xml``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import logging
import os
import tempfile
from pathlib import Path

logger = logging.getLogger(__name__)

PROTOCOL_DIR = Path(__file__).resolve().parent
DIALECT_XML = PROTOCOL_DIR / "cooptrack.xml"
GENERATED_PY = PROTOCOL_DIR / "_generated" / "cooptrack.py"

#: mavgen's language name for the Python 3 generator in pymavlink 2.4.x ("Python" is an alias).
MAVGEN_LANGUAGE = "Python3"


class GenerationError(RuntimeError):
    """mavgen rejected the dialect XML; the message carries mavgen's own output."""


def generate(xml_path: Path = DIALECT_XML, output_path: Path = GENERATED_PY) -> Path:
    """Validate ``xml_path`` and generate the MAVLink 2 Python module at ``output_path``.

    mavgen prints progress and calls ``sys.exit`` on invalid XML; both are captured here and
    turned into a :class:`GenerationError`. The output is written atomically (temporary file in
    the same directory, then rename), so a failed run never leaves a half-written module.
    """
    from pymavlink.generator import mavgen, mavparse

    xml_path = Path(xml_path).resolve()
    output_path = Path(output_path)
    output_path.parent.mkdir(parents=True, exist_ok=True)
    # mavgen derives the module's DIALECT name from the output file name, so name it properly.
    tmp_dir = Path(tempfile.mkdtemp(dir=output_path.parent))
    tmp_out = tmp_dir / output_path.name
    opts = mavgen.Opts(
        output=str(tmp_out),
        wire_protocol=mavparse.PROTOCOL_2_0,
        language=MAVGEN_LANGUAGE,
        validate=True,
        strict_units=False,  # the vendored upstream XMLs use units outside the strict list
    )
    captured = io.StringIO()
    try:
        with contextlib.redirect_stdout(captured), contextlib.redirect_stderr(captured):
            try:
                ok = mavgen.mavgen(opts, [str(xml_path)])
            except SystemExit as exc:  # mavgen exits on validation errors
                ok = False
                captured.write(f"\nmavgen exited: {exc}\n")
        if not ok or not tmp_out.exists():
            raise GenerationError(f"mavgen failed on {xml_path}:\n{captured.getvalue()}")
        os.replace(tmp_out, output_path)
    finally:
        if tmp_out.exists():
            tmp_out.unlink()
        tmp_dir.rmdir()
    logger.debug("mavgen output:\n%s", captured.getvalue())
    logger.info("generated %s from %s", output_path, xml_path)
    return output_path


def main(argv: list[str] | None = None) -> int:
    """Command line entry point; returns 0 on success, 1 if mavgen rejected the XML."""
    parser = argparse.ArgumentParser(
        prog="python -m protocol.generate",
        description="Generate protocol/_generated/cooptrack.py from protocol/cooptrack.xml.",
    )
    parser.add_argument("--xml", type=Path, default=DIALECT_XML, help="dialect XML file")
    parser.add_argument("--output", type=Path, default=GENERATED_PY, help="generated .py path")
    args = parser.parse_args(argv)
    try:
        path = generate(args.xml, args.output)
    except GenerationError as exc:
        parser.exit(1, f"error: {exc}\n")
    parser.exit(0, f"wrote {path}\n")
    return 0  # pragma: no cover - parser.exit never returns


if __name__ == "__main__":
    raise SystemExit(main())
