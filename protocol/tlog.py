"""Telemetry logs (tlogs) in MAVProxy's format: per packet, 8-byte big-endian time, then the frame.

The time is microseconds since the Unix epoch for live runs; in lockstep the runner passes the
simulated time. There is no length field: a reader finds the end of each record by parsing the
MAVLink header (0xFD: 10 + len + 2 [+ 13 if signed]; 0xFE: 6 + len + 2), which is what stock
``pymavlink.mavutil.mavlink_connection("x.tlog")`` does too. Register the cooptrack dialect
(:func:`protocol.dialect.register_with_pymavlink`) before opening a tlog with stock pymavlink:
its reader decodes with the dialect that is global at open time.

:class:`TlogWriter` flushes whenever the times it is given have advanced ``flush_interval_s``
since the last flush, and on close, so a crash loses at most that much of the log.
:func:`read_tlog` stops cleanly at a truncated or corrupt tail and reports how many bytes it left.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

logger = logging.getLogger(__name__)

_TIME = struct.Struct(">Q")


class TlogWriter:
    """Append ``(time, raw MAVLink frame)`` records to a tlog file.

    Args:
        path: file to create (truncated if it exists).
        flush_interval_s: flush to the OS when the record times have advanced this much.
    """

    def __init__(self, path: str | Path, flush_interval_s: float = 1.0):
        if not flush_interval_s >= 0:
            raise ValueError(f"flush_interval_s must be >= 0, got {flush_interval_s}")
        self.path = Path(path)
        self.flush_interval_us = int(flush_interval_s * 1e6)
        self.records_written = 0
        self._file: BinaryIO | None = open(self.path, "wb")
        self._last_flush_us: int | None = None

    def write(self, t_us: int, packet: bytes) -> None:
        """Record one MAVLink frame received or sent at ``t_us`` (microseconds)."""
        if self._file is None:
            raise ValueError(f"tlog {self.path} is closed")
        t_us = int(t_us)
        if not 0 <= t_us < 2**64:
            raise ValueError(f"tlog time must fit in uint64 microseconds, got {t_us}")
        self._file.write(_TIME.pack(t_us) + bytes(packet))
        self.records_written += 1
        last = self._last_flush_us
        if last is None or t_us < last or t_us - last >= self.flush_interval_us:
            self.flush()
            self._last_flush_us = t_us

    def flush(self) -> None:
        """Push buffered records to the OS."""
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        """Flush and close; safe to call twice."""
        if self._file is not None:
            self._file.flush()
            self._file.close()
            self._file = None

    @property
    def closed(self) -> bool:
        return self._file is None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def frame_length(data: bytes, offset: int) -> int | None:
    """Length of the MAVLink frame starting at ``offset``, or None if no frame header is there."""
    if offset >= len(data):
        return None
    magic = data[offset]
    if magic == 0xFD and offset + 3 <= len(data):
        signed = data[offset + 2] & 0x01
        return 10 + data[offset + 1] + 2 + (13 if signed else 0)
    if magic == 0xFE and offset + 2 <= len(data):
        return 6 + data[offset + 1] + 2
    return None


class TlogReader:
    """Iterate ``(t_us, raw_frame)`` over a tlog; see :func:`read_tlog`.

    After iteration, ``records`` is the number read and ``trailing_bytes`` how many bytes at the
    end could not be read as a complete record (0 for an intact log); a damaged tail is also logged
    as a warning unless ``warn`` is False (for a caller that reports it itself).
    """

    def __init__(self, path: str | Path, warn: bool = True):
        self.path = Path(path)
        self.warn = warn
        self.records = 0
        self.trailing_bytes = 0

    def __iter__(self) -> Iterator[tuple[int, bytes]]:
        data = self.path.read_bytes()
        offset = 0
        self.records = 0
        while offset < len(data):
            length = frame_length(data, offset + 8) if offset + 8 < len(data) else None
            end = offset + 8 + length if length is not None else None
            if end is None or end > len(data):
                break
            (t_us,) = _TIME.unpack_from(data, offset)
            self.records += 1
            yield t_us, data[offset + 8 : end]
            offset = end
        self.trailing_bytes = len(data) - offset
        if self.trailing_bytes and self.warn:
            logger.warning(
                "%s: stopped after %d records; %d bytes at the end are truncated or corrupt",
                self.path, self.records, self.trailing_bytes,
            )


def read_tlog(path: str | Path, warn: bool = True) -> TlogReader:
    """Records ``(t_us, raw_frame)`` of a tlog, in file order, tolerating a truncated tail
    (logged as a warning unless ``warn`` is False)."""
    return TlogReader(path, warn)


def read_tlog_messages(path: str | Path, codec: Any) -> Iterator[tuple[int, Any]]:
    """Decode a tlog through a :class:`protocol.codec.Codec`: yields ``(t_us, message)``.

    Each record is fed as one packet, so a damaged record cannot affect the next one; frames the
    codec rejects (bad CRC, signature, ...) are counted in ``codec.stats`` and skipped.
    """
    for t_us, raw in read_tlog(path):
        for msg in codec.feed(raw, end_of_packet=True):
            yield t_us, msg
