"""MAVLink 2 message signing: configuration, signature computation and replay protection.

A signed MAVLink 2 frame is ``header(10) | payload | crc(2) | link_id(1) | timestamp(6) |
signature(6)`` with bit 0 of the header's ``incompat_flags`` set. The timestamp counts 10 us
ticks since 2015-01-01 00:00:00 UTC (48 bits, little endian) and::

    signature = SHA-256(secret_key(32) | header | payload | crc | link_id | timestamp)[:6]

A receiver keeps, per stream ``(sysid, compid, link_id)``, the last accepted timestamp and
rejects any frame whose timestamp is not greater (replay). Unlike pymavlink 2.4.50, which
records the stream timestamp *before* checking the signature (so one forged frame with a
far-future timestamp locks the real stream out), :class:`StreamTimestamps` only advances after
the signature has been verified. Nothing here reads a clock unless a runner calls
:func:`wall_clock_timestamp`.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import time
from dataclasses import dataclass, field
from typing import Callable

#: 2015-01-01T00:00:00Z as a Unix time, the MAVLink signing epoch.
SIGNING_EPOCH_UNIX_S = 1_420_070_400
#: Signing timestamp ticks per second (one tick = 10 us).
TICKS_PER_S = 100_000
#: Largest 48-bit signing timestamp.
MAX_TIMESTAMP = (1 << 48) - 1
#: link_id (1) + timestamp (6) + signature (6).
SIGNATURE_BLOCK_LEN = 13
SIGNATURE_LEN = 6
KEY_LEN = 32
#: A stream never seen before is accepted only if its timestamp is at most this much older than
#: the local clock (the MAVLink spec's one minute), so old captures cannot be replayed.
NEW_STREAM_WINDOW_TICKS = 60 * TICKS_PER_S

StreamKey = tuple[int, int, int]  # (sysid, compid, link_id)


def unix_to_signing_timestamp(unix_time_s: float) -> int:
    """Convert a Unix time in seconds to a signing timestamp (10 us ticks since 2015-01-01)."""
    ticks = int((unix_time_s - SIGNING_EPOCH_UNIX_S) * TICKS_PER_S)
    return min(max(ticks, 0), MAX_TIMESTAMP)


def wall_clock_timestamp() -> int:
    """Signing timestamp of the current wall clock; a ``timestamp_source`` for live runners."""
    return unix_to_signing_timestamp(time.time())


@dataclass(frozen=True)
class SigningConfig:
    """How a :class:`protocol.codec.Codec` signs and verifies.

    Attributes:
        key: the shared secret, exactly 32 bytes (``bytes``; a ``str`` is rejected).
        link_id: this codec's link id (0-255), sent in every signature block.
        timestamp_source: callable returning the current signing timestamp (10 us ticks since
            2015-01-01 UTC), e.g. :func:`wall_clock_timestamp` live or the simulated clock in
            lockstep. Outgoing timestamps are ``max(last + 1, timestamp_source())``.
        require_signed: reject unsigned incoming frames (counted as ``rejected_unsigned``).
        allow_unsigned: optional ``f(msg_id) -> bool`` that admits selected unsigned messages
            even when ``require_signed`` (e.g. RADIO_STATUS from a radio that cannot sign).
        new_stream_window_ticks: how far behind the local clock a new stream may start.
    """

    key: bytes
    link_id: int
    timestamp_source: Callable[[], int]
    require_signed: bool = True
    allow_unsigned: Callable[[int], bool] | None = None
    new_stream_window_ticks: int = NEW_STREAM_WINDOW_TICKS

    def __post_init__(self) -> None:
        if isinstance(self.key, str) or not isinstance(self.key, (bytes, bytearray)):
            raise ValueError(
                f"signing key must be {KEY_LEN} bytes, got {type(self.key).__name__}; "
                "derive it e.g. with hashlib.sha256(passphrase.encode()).digest()"
            )
        if len(self.key) != KEY_LEN:
            raise ValueError(f"signing key must be exactly {KEY_LEN} bytes, got {len(self.key)}")
        object.__setattr__(self, "key", bytes(self.key))
        if not isinstance(self.link_id, int) or not 0 <= self.link_id <= 255:
            raise ValueError(f"link_id must be an int in 0..255, got {self.link_id!r}")
        if not callable(self.timestamp_source):
            raise ValueError("timestamp_source must be a callable returning 10-us ticks")
        if self.new_stream_window_ticks < 0:
            raise ValueError("new_stream_window_ticks must be >= 0")

    def __repr__(self) -> str:  # never print the key
        return f"SigningConfig(link_id={self.link_id}, require_signed={self.require_signed})"


def compute_signature(key: bytes, signed_part: bytes) -> bytes:
    """First 48 bits of SHA-256(key | frame up to and including the timestamp)."""
    return hashlib.sha256(key + signed_part).digest()[:SIGNATURE_LEN]


def append_signature(key: bytes, frame: bytes, link_id: int, timestamp: int) -> bytes:
    """Append the 13-byte signature block to ``frame`` (header..crc with the signed flag set)."""
    block = struct.pack("<BQ", link_id, timestamp)[:7]
    signed_part = bytes(frame) + block
    return signed_part + compute_signature(key, signed_part)


def split_signature(frame: bytes) -> tuple[int, int, bytes]:
    """Return ``(link_id, timestamp, signature)`` from the last 13 bytes of a signed frame."""
    block = frame[-SIGNATURE_BLOCK_LEN:]
    timestamp = int.from_bytes(block[1:7], "little")
    return block[0], timestamp, bytes(block[7:])


def signature_valid(key: bytes, frame: bytes) -> bool:
    """True if the frame's signature matches ``key`` (constant-time comparison)."""
    expected = compute_signature(key, bytes(frame[:-SIGNATURE_LEN]))
    return hmac.compare_digest(expected, bytes(frame[-SIGNATURE_LEN:]))


@dataclass
class StreamTimestamps:
    """Last accepted signing timestamp per stream ``(sysid, compid, link_id)``.

    :meth:`is_fresh` only looks; :meth:`accept` records. The codec calls ``accept`` after the
    signature has verified, so a forged frame never moves a stream forward.
    """

    last: dict[StreamKey, int] = field(default_factory=dict)

    def is_fresh(self, key: StreamKey, timestamp: int, local_now: int, window: int) -> bool:
        """True if ``timestamp`` may be accepted for ``key`` given the local clock."""
        previous = self.last.get(key)
        if previous is not None:
            return timestamp > previous
        return timestamp + window >= local_now

    def accept(self, key: StreamKey, timestamp: int) -> None:
        """Record ``timestamp`` as the newest accepted for ``key``."""
        self.last[key] = max(timestamp, self.last.get(key, -1))
