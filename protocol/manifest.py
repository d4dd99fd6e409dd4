"""Run manifests: a JSON document carried in a tlog as RUN_MANIFEST chunks.

A tracker writes its manifest (what a re-run needs: seed, scenario, method, ...) at the start of
its tlog, so the tlog says how to reproduce it. On the wire (see ``protocol/cooptrack.xml``) the
document is UTF-8 JSON with sorted keys, compressed with zlib and cut into chunks of
:data:`CHUNK_BYTES`; each chunk is one RUN_MANIFEST message::

    msgs = manifest_messages({"seed": 7}, mav)        # encode each with a Codec, write to the tlog
    assembler = ManifestAssembler()
    for msg in decoded_messages:
        assembler.feed(msg)                           # ignores every other message type
    document = assembler.document()                   # None if the tlog had no manifest

Sans-IO and pure; the contents of the document belong to the caller (``tools.run_manifest``).
A damaged manifest (missing, repeated or inconsistent chunks, bytes that do not inflate to a JSON
object) raises :class:`ManifestError` from :meth:`ManifestAssembler.document`.
"""

from __future__ import annotations

import json
import zlib
from typing import Any

MSG_ID = 61006
MSG_TYPE = "RUN_MANIFEST"
CHUNK_BYTES = 240
"""Payload bytes per RUN_MANIFEST (the message's ``data`` array)."""
MAX_CHUNKS = 65535
MAX_DOCUMENT_BYTES = 1 << 20
"""The largest manifest accepted when reading: a hostile tlog cannot make us inflate gigabytes."""


class ManifestError(ValueError):
    """A run manifest that cannot be read back (damaged or incomplete chunks)."""


def manifest_messages(document: dict[str, Any], mav: Any) -> list[Any]:
    """The RUN_MANIFEST messages (pymavlink, from module ``mav``) that carry ``document``."""
    text = json.dumps(document, sort_keys=True, separators=(",", ":"), allow_nan=False)
    packed = zlib.compress(text.encode("utf-8"), 9)
    chunks = [packed[i:i + CHUNK_BYTES] for i in range(0, len(packed), CHUNK_BYTES)]
    if len(chunks) > MAX_CHUNKS:
        raise ValueError(f"a run manifest of {len(packed)} compressed bytes does not fit in "
                         f"{MAX_CHUNKS} chunks")
    return [mav.MAVLink_run_manifest_message(index, len(chunks), len(chunk),
                                             list(chunk.ljust(CHUNK_BYTES, b"\0")))
            for index, chunk in enumerate(chunks)]


class ManifestAssembler:
    """Collects RUN_MANIFEST chunks from a stream of decoded messages."""

    def __init__(self) -> None:
        self._chunks: dict[int, bytes] = {}
        self._count: int | None = None
        self._problem: str | None = None

    def feed(self, msg: Any) -> bool:
        """Take ``msg`` if it is a RUN_MANIFEST chunk (True), else leave it (False)."""
        if msg is None or msg.get_type() != MSG_TYPE:
            return False
        if self._problem is None:
            self._problem = self._add(msg)
        return True

    def _add(self, msg: Any) -> str | None:
        count, index, length = int(msg.chunk_count), int(msg.chunk_index), int(msg.length)
        if self._count is None:
            self._count = count
        if count != self._count:
            return f"chunks disagree on the chunk count ({self._count} and {count})"
        if not (1 <= length <= CHUNK_BYTES and 0 <= index < count):
            return f"chunk {index} of {count} has an invalid index or length ({length} bytes)"
        if index in self._chunks:
            return f"chunk {index} of {count} appears twice"
        self._chunks[index] = bytes(msg.data[:length])
        return None

    def document(self) -> dict[str, Any] | None:
        """The manifest, or None if no chunk was seen; raises ManifestError if it is damaged."""
        if self._problem is not None:
            raise ManifestError(f"damaged run manifest: {self._problem}")
        if self._count is None:
            return None
        if len(self._chunks) != self._count:
            raise ManifestError(f"incomplete run manifest: {len(self._chunks)} of {self._count} chunks")
        packed = b"".join(self._chunks[i] for i in range(self._count))
        try:
            inflater = zlib.decompressobj()
            raw = inflater.decompress(packed, MAX_DOCUMENT_BYTES)
            if inflater.unconsumed_tail or not inflater.eof:
                raise ManifestError("damaged run manifest: its compressed data is cut short or too large")
            document = json.loads(raw.decode("utf-8"))
        except (zlib.error, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ManifestError(f"damaged run manifest: {exc}") from None
        if not isinstance(document, dict):
            raise ManifestError("damaged run manifest: not a JSON object")
        return document
