"""Generated module: committed copy matches a fresh mavgen run; bad XML is reported."""

from __future__ import annotations

import filecmp
from importlib.metadata import version

import pytest

from protocol import generate
from protocol.dialect import mavlink_module


@pytest.mark.skipif(version("pymavlink") != "2.4.50", reason="committed module is mavgen 2.4.50 output")
def test_committed_module_matches_fresh_generation(tmp_path):
    out = generate.generate(generate.DIALECT_XML, tmp_path / "cooptrack.py")
    assert filecmp.cmp(out, generate.GENERATED_PY, shallow=False), (
        "protocol/_generated/cooptrack.py is stale: run `python -m protocol.generate`"
    )


def test_generated_module_is_mavlink2_with_our_messages():
    mod = mavlink_module()
    assert mod.WIRE_PROTOCOL_VERSION == "2.0"
    assert mod.DIALECT == "cooptrack"
    for msg_id in range(61000, 61006):
        assert msg_id in mod.mavlink_map
    assert mod.COOPTRACK_MODE_COOPERATIVE == 1 and mod.COOPTRACK_MODE_INDEPENDENT == 0
    assert mod.MAVLINK_MSG_ID_HEARTBEAT in mod.mavlink_map  # ardupilotmega + common included


def test_invalid_xml_raises_generation_error(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text('<?xml version="1.0"?><mavlink><messages><message id="61000" name="X">'
                   '<field type="float" name="a">no description element</field>'
                   "</message></messages></mavlink>")
    with pytest.raises(generate.GenerationError, match="mavgen"):
        generate.generate(bad, tmp_path / "bad.py")
    assert not (tmp_path / "bad.py").exists()


@pytest.mark.skipif(version("pymavlink") != "2.4.50", reason="committed module is mavgen 2.4.50 output")
def test_main_writes_the_output(tmp_path):
    with pytest.raises(SystemExit) as exc:
        generate.main(["--output", str(tmp_path / "cooptrack.py")])
    assert exc.value.code == 0
    assert filecmp.cmp(tmp_path / "cooptrack.py", generate.GENERATED_PY, shallow=False)
