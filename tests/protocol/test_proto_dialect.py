"""Dialect access and registration with stock pymavlink."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pymavlink

from protocol import dialect

ROOT = Path(__file__).resolve().parents[2]


def test_importing_protocol_has_no_side_effects():
    code = (
        "import os, sys\n"
        "import protocol, protocol.dialect, protocol.codec, protocol.messages, protocol.units\n"
        "import protocol.signing, protocol.bus, protocol.tlog, protocol.udp_link, protocol.generate\n"
        "assert 'MAVLINK20' not in os.environ, 'env changed at import'\n"
        "assert 'pymavlink.mavutil' not in sys.modules, 'mavutil imported at import'\n"
        "assert 'pymavlink.dialects.v20.cooptrack' not in sys.modules\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, check=True)


def test_register_makes_stock_mavutil_use_cooptrack_idempotently():
    mavutil = dialect.register_with_pymavlink()
    assert os.environ["MAVLINK20"] == "1"
    assert mavutil.mavlink is dialect.mavlink_module()
    assert mavutil.current_dialect == "cooptrack"
    assert sys.modules["pymavlink.dialects.v20.cooptrack"] is dialect.mavlink_module()
    assert dialect.register_with_pymavlink() is mavutil
    assert mavutil.mavlink is dialect.mavlink_module()


def test_register_in_a_fresh_process_decodes_custom_messages():
    code = (
        "import os\n"
        "from protocol.dialect import register_with_pymavlink\n"
        "mavutil = register_with_pymavlink()\n"
        "mav = mavutil.mavlink.MAVLink(None, 1, 1)\n"
        "buf = mav.target_detection_encode(1, 2, 3, 4.0, 5.0, 0).pack(mav)\n"
        "assert buf[0] == 0xFD\n"
        "m = mav.decode(bytearray(buf))\n"
        "assert m.get_type() == 'TARGET_DETECTION', m\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, check=True)


def test_install_for_pymavlink_tools_into_a_copy(tmp_path):
    target = tmp_path / "v20"
    target.mkdir()
    (target / "common.xml").write_text("<pymavlink's own copy/>")
    installed = dialect.install_for_pymavlink_tools(target)
    assert installed == target / "cooptrack.py"
    assert installed.read_bytes() == Path(dialect.mavlink_module().__file__).read_bytes()
    assert (target / "cooptrack.xml").exists() and (target / "ardupilotmega.xml").exists()
    assert (target / "common.xml").read_text() == "<pymavlink's own copy/>"  # never replaced
    # the installed copy is importable on its own, as `--dialect cooptrack` would do
    code = f"import sys; sys.path.insert(0, {str(target)!r}); import cooptrack; assert 61001 in cooptrack.mavlink_map"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_default_install_dir_is_pymavlinks_dialect_dir():
    assert dialect.pymavlink_dialects_dir() == Path(pymavlink.__file__).resolve().parent / "dialects" / "v20"


def test_dialect_xml_files_lists_cooptrack_first():
    files = dialect.dialect_xml_files()
    assert files[0].name == "cooptrack.xml" and len(files) == 10


def test_mavlogdump_decodes_our_tlog_after_install(tmp_path):
    """End to end in a trimmed copy of pymavlink: install, then `mavlogdump.py --dialect cooptrack`."""
    import shutil

    from protocol.codec import Codec
    from protocol.tlog import TlogWriter

    def skip_dialects(directory, names):
        skipped = {n for n in names if n == "__pycache__"}
        if Path(directory).parent.name == "dialects":  # keep only the package __init__
            skipped |= {n for n in names if n != "__init__.py"}
        return skipped

    copy = tmp_path / "site" / "pymavlink"
    shutil.copytree(Path(pymavlink.__file__).parent, copy, ignore=skip_dialects)
    dialect.install_for_pymavlink_tools(copy / "dialects" / "v20")
    codec = Codec(3, 1)
    with TlogWriter(tmp_path / "x.tlog") as tlog:
        tlog.write(1_700_000_000_000_000, codec.encode(codec.mav.target_detection_encode(1, 2, 3, 4.0, 5.0, 0)))
    mavlogdump = Path(pymavlink.__file__).parent / "tools" / "mavlogdump.py"
    # MAVLINK_DIALECT only spares mavutil's import-time load of ardupilotmega, absent in the copy.
    env = {**os.environ, "PYTHONPATH": str(copy.parent), "MAVLINK_DIALECT": "cooptrack"}
    out = subprocess.run([sys.executable, str(mavlogdump), "--dialect", "cooptrack", str(tmp_path / "x.tlog")],
                         cwd=tmp_path, env=env, check=True, capture_output=True, text=True).stdout
    assert "TARGET_DETECTION {time_usec : 1, frame_number : 2, target_id : 3" in out
