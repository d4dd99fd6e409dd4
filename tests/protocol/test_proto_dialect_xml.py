"""The dialect XML: schema-valid, ids private and collision-free, every field documented."""

from __future__ import annotations

import filecmp
from importlib.metadata import version
from pathlib import Path

import pymavlink
import pytest
from lxml import etree
from pymavlink.generator import mavgen

PROTOCOL_DIR = Path(__file__).resolve().parents[2] / "protocol"
DIALECT = PROTOCOL_DIR / "cooptrack.xml"
UPSTREAM = Path(pymavlink.__file__).parent / "dialects" / "v20"
VENDORED = ["ardupilotmega", "common", "standard", "minimal", "uAvionix", "icarous",
            "loweheiser", "cubepilot", "csAirLink"]
EXPECTED_IDS = {
    "TARGET_DETECTION": 61000, "TARGET_ESTIMATE": 61001, "PATH_CLAIM": 61002,
    "GIMBAL_CLAIM": 61003, "TRACKER_STATUS": 61004, "TARGET_TRUTH": 61005, "RUN_MANIFEST": 61006,
    "CUSTODY_BID": 61007, "PATH_OPTIONS": 61008,
}


PINNED = version("pymavlink") == "2.4.50"


def _schema(strict_units: bool) -> etree.XMLSchema:
    root = etree.parse(mavgen.schemaFile)
    if not strict_units:  # what mavgen itself does without --strict-units
        for elem in root.iterfind('xs:attribute[@name="units"]', root.getroot().nsmap):
            elem.set("type", "xs:string")
    return etree.XMLSchema(root)


def _includes(path: Path) -> set[str]:
    """Every XML reachable from ``path`` through <include>, recursively (file names)."""
    seen: set[str] = set()
    todo = [path]
    while todo:
        current = todo.pop()
        for inc in etree.parse(str(current)).findall("include"):
            if inc.text not in seen:
                seen.add(inc.text)
                todo.append(current.parent / inc.text)
    return seen


def _message_ids(path: Path) -> dict[str, int]:
    return {m.get("name"): int(m.get("id")) for m in etree.parse(str(path)).iter("message")}


def test_dialect_validates_against_mavgen_schema_with_strict_units():
    _schema(strict_units=True).assertValid(etree.parse(str(DIALECT)))


@pytest.mark.parametrize("name", VENDORED)
def test_vendored_xml_validates_and_matches_pinned_pymavlink(name):
    _schema(strict_units=False).assertValid(etree.parse(str(PROTOCOL_DIR / f"{name}.xml")))
    if not PINNED:
        pytest.skip(f"vendored XMLs are from pymavlink 2.4.50, installed is {version('pymavlink')}")
    assert filecmp.cmp(PROTOCOL_DIR / f"{name}.xml", UPSTREAM / f"{name}.xml", shallow=False)


def test_every_include_is_vendored():
    assert _includes(DIALECT) == {f"{n}.xml" for n in VENDORED}
    assert all((PROTOCOL_DIR / f"{n}.xml").exists() for n in VENDORED)


def test_message_ids_are_private_and_as_specified():
    ids = _message_ids(DIALECT)
    assert ids == EXPECTED_IDS
    assert all(61000 <= i <= 61999 for i in ids.values())


def test_ids_and_names_do_not_collide_with_included_dialects():
    ours = _message_ids(DIALECT)
    theirs: dict[str, int] = {}
    for inc in _includes(DIALECT):
        theirs.update(_message_ids(PROTOCOL_DIR / inc))
    assert not set(ours.values()) & set(theirs.values())
    assert not set(ours) & set(theirs)
    # and none of mavlink's all.xml (every public dialect) uses them either
    assert not set(ours.values()) & set(_message_ids(UPSTREAM / "all.xml").values())


def test_every_field_has_a_description_and_physical_fields_have_units():
    for msg in etree.parse(str(DIALECT)).iter("message"):
        assert msg.findtext("description").strip()
        for fld in msg.iter("field"):
            text = (fld.text or "").strip()
            assert len(text) > 10, f"{msg.get('name')}.{fld.get('name')} needs a description"
            if fld.get("units") is None:  # dimensionless or mixed units: say so in the text
                assert "dimensionless" in text or "Units" in text or "bitmask" in text or "1 if" in text, (
                    f"{msg.get('name')}.{fld.get('name')}: no units attribute and no unit note"
                )
