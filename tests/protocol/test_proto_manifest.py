"""Run manifests: a JSON document through RUN_MANIFEST chunks and back, and damaged chunk sets."""

from __future__ import annotations

import random

import pytest

from protocol.codec import Codec
from protocol.dialect import mavlink_module
from protocol.manifest import CHUNK_BYTES, ManifestAssembler, ManifestError, manifest_messages

MOD = mavlink_module()


def _through_the_wire(msgs):
    tx, rx = Codec(4, 191), Codec(9, 190)
    return [rx.feed(tx.encode(m), end_of_packet=True)[0] for m in msgs]


def _assemble(msgs):
    assembler = ManifestAssembler()
    for msg in msgs:
        assert assembler.feed(msg)
    return assembler.document()


@pytest.mark.parametrize("size", [0, 10, 5000])
def test_a_document_survives_the_wire(size):
    rng = random.Random(size)
    # incompressible text, so a large document really needs many chunks
    document = {"seed": 7, "text": "".join(rng.choice("abcdefghij0123456789") for _ in range(size)),
                "nested": {"ok": True, "x": [1.5, None]}}
    msgs = manifest_messages(document, MOD)
    assert all(m.chunk_count == len(msgs) for m in msgs)
    assert len(msgs) >= size // (2 * CHUNK_BYTES)
    assert _assemble(_through_the_wire(msgs)) == document


def test_chunks_may_arrive_in_any_order():
    msgs = manifest_messages({"text": "x" * 3000, "y": list(range(400))}, MOD)
    assert len(msgs) > 2
    assert _assemble(_through_the_wire(msgs[::-1])) == {"text": "x" * 3000, "y": list(range(400))}


def test_other_messages_are_left_alone():
    assembler = ManifestAssembler()
    assert not assembler.feed(MOD.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3))
    assert not assembler.feed(None)
    assert assembler.document() is None


def _chunks():
    return _through_the_wire(manifest_messages({"payload": list(range(300))}, MOD))


@pytest.mark.parametrize("damage, why", [
    (lambda c: c[:-1], "incomplete run manifest"),
    (lambda c: c + c[:1], "appears twice"),
    (lambda c: [MOD.MAVLink_run_manifest_message(0, 1, 3, [1, 2, 3] + [0] * 237)], "damaged run manifest"),
    (lambda c: c[:1] + [MOD.MAVLink_run_manifest_message(1, 9, 3, [0] * 240)], "disagree on the chunk count"),
    (lambda c: [MOD.MAVLink_run_manifest_message(0, 1, 0, [0] * 240)], "invalid index or length"),
    (lambda c: [MOD.MAVLink_run_manifest_message(5, 2, 10, [0] * 240)], "invalid index or length"),
])
def test_damaged_manifests_raise_a_clear_error(damage, why):
    chunks = _chunks()
    assert len(chunks) >= 2
    with pytest.raises(ManifestError, match=why):
        _assemble(damage(chunks))


def test_a_manifest_that_is_not_a_json_object_is_refused():
    with pytest.raises(ManifestError, match="not a JSON object"):
        _assemble(_through_the_wire(manifest_messages([1, 2, 3], MOD)))  # type: ignore[arg-type]


def test_a_compression_bomb_is_refused():
    import zlib

    packed = zlib.compress(b"[" + b"0," * 3_000_000 + b"0]", 9)
    chunks = [packed[i:i + CHUNK_BYTES] for i in range(0, len(packed), CHUNK_BYTES)]
    msgs = [MOD.MAVLink_run_manifest_message(i, len(chunks), len(c), list(c.ljust(CHUNK_BYTES, b"\0")))
            for i, c in enumerate(chunks)]
    with pytest.raises(ManifestError, match="too large"):
        _assemble(msgs)
