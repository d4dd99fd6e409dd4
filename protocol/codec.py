"""Sans-IO MAVLink 2 codec for the cooptrack dialect: bytes in, messages out; messages in, bytes out.

No sockets and no clocks: runners feed it whatever bytes arrived and send whatever
:meth:`Codec.encode` returns. With signing, the only time it uses is the
``SigningConfig.timestamp_source`` callable the runner supplies.

Encoding: always MAVLink 2 (first byte 0xFD), sequence number per codec (mod 256), signed when a
:class:`~protocol.signing.SigningConfig` is given. pymavlink's generated classes serialise the
payload; the frame (header, CRC, signature) is built here.

Decoding (:meth:`Codec.feed`) scans for a start byte and checks each candidate frame in turn::

    0xFD header -> incompat flags known? -> frame complete? -> msg id known? -> CRC (with
    CRC_EXTRA) ok? -> signature policy (verify HMAC, then replay check) -> decode payload

A candidate that fails before its CRC has been verified is not trusted to have a valid length,
so the parser skips a single byte and resynchronises on the next start byte: a corrupt or
truncated frame can never swallow a good frame behind it. Once the CRC matches, the whole frame
is consumed (and then accepted or rejected by the signing policy). Every outcome is counted in
:class:`CodecStats`; ``feed`` never raises on input. Note that counters are per *candidate*:
random garbage containing 0xFD bytes counts once per such byte (mostly as ``unknown_id``).

MAVLink 1 frames (0xFE) are never decoded: they cannot be signed, so accepting them would bypass
signing. A complete v1 frame with a valid CRC is consumed and counted as ``mavlink1_dropped``.

Received messages are the generated pymavlink ``MAVLink_*_message`` objects; use
:func:`raw_bytes`, :func:`sender` and :func:`is_signed` on them.
"""

from __future__ import annotations

import functools
import logging
import operator
import struct
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from types import ModuleType
from typing import Any

from protocol import signing as sig
from protocol.dialect import mavlink_module

logger = logging.getLogger(__name__)

MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
HEADER_LEN_V2 = 10
HEADER_LEN_V1 = 6
CRC_LEN = 2
IFLAG_SIGNED = 0x01
#: Largest possible MAVLink 2 frame: header + 255 payload + CRC + signature block.
MAX_FRAME_LEN = HEADER_LEN_V2 + 255 + CRC_LEN + sig.SIGNATURE_BLOCK_LEN
_MAGIC_V2_BYTE = bytes((MAGIC_V2,))
_HEADER_V2_AFTER_MAGIC = struct.Struct("<BBBBBBHB")
"""A MAVLink 2 header after its start byte: length, incompat and compat flags, seq, system,
component, the message id's low 16 and high 8 bits."""
_CRC = struct.Struct("<H")
_OK, _SHORT, _MALFORMED, _UNKNOWN_ID, _BAD_CRC = "ok", "short", "malformed", "unknown_id", "bad_crc"
"""The verdicts of :meth:`Codec._check_v2`."""


class EncodeError(ValueError):
    """The local caller asked to encode something that is not a valid message of this dialect."""


@dataclass
class CodecStats:
    """Counters of everything a :class:`Codec` sent, accepted and rejected."""

    packets_sent: int = 0
    packets_ok: int = 0  #: frames decoded and returned by ``feed``
    bad_crc: int = 0
    unknown_id: int = 0  #: candidate frames whose message id is not in the dialect
    malformed: int = 0  #: unknown incompat flags, truncated frames, undecodable payloads
    bytes_skipped: int = 0  #: bytes discarded while resynchronising
    mavlink1_dropped: int = 0
    rejected_signature: int = 0  #: signature did not verify (wrong key or forged)
    rejected_unsigned: int = 0  #: unsigned while signing is required
    rejected_replay: int = 0  #: timestamp not newer than the stream's last, or too old
    accepted_unsigned: int = 0  #: unsigned frames accepted (signing optional or allow-listed)
    signed_unverified: int = 0  #: signed frames accepted without a key to check them

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain dict (for logs and status messages)."""
        return asdict(self)


def raw_bytes(msg: Any) -> bytes:
    """The exact bytes of a message on the wire (received or encoded by a Codec)."""
    return bytes(msg.get_msgbuf())


def sender(msg: Any) -> tuple[int, int]:
    """``(system_id, component_id)`` of the message's sender."""
    return msg.get_srcSystem(), msg.get_srcComponent()


def is_signed(msg: Any) -> bool:
    """True if the message carried a signature that this codec verified (or that it signed)."""
    return bool(msg.get_signed())


def _message_from_frame(module: ModuleType, cls: type, frame: bytearray, signed: bool = False,
                        link_id: int | None = None) -> Any:
    """The pymavlink message of a MAVLink 2 frame whose length, CRC and signature the codec has
    checked: what the generated ``MAVLink.decode`` builds (same fields, same ``_header``,
    ``_msgbuf``, ``_payload`` and ``_crc``), with ``_signed`` and ``_link_id`` as given, without
    checking the frame a second time."""
    payload_len, incompat, compat, seq, sysid, compid, id_low, id_middle, id_high = frame[1:HEADER_LEN_V2]
    crc_end = HEADER_LEN_V2 + payload_len
    unpacker, arguments = _unpacking(cls)
    if payload_len >= unpacker.size:
        values = unpacker.unpack_from(frame, HEADER_LEN_V2)
    else:  # MAVLink 2 drops the payload's trailing zeros: put them back
        values = unpacker.unpack(bytes(frame[HEADER_LEN_V2:crc_end]).ljust(unpacker.size, b"\0"))
    msg = cls(*arguments(values))
    msg._signed = signed
    msg._link_id = link_id
    msg._msgbuf = frame
    msg._payload = frame[6:crc_end]
    msg._crc = frame[crc_end] | (frame[crc_end + 1] << 8)
    msg_id = id_low | (id_middle << 8) | (id_high << 16)
    msg._header = module.MAVLink_header(msg_id, incompat, compat, payload_len, seq, sysid, compid)
    return msg


@functools.lru_cache(maxsize=None)
def _unpacking(cls: type) -> tuple[struct.Struct, Callable[[tuple], Sequence[Any]]]:
    """``cls.unpacker`` and :func:`_constructor_arguments` of a generated message class."""
    return cls.unpacker, _constructor_arguments(cls)


@functools.lru_cache(maxsize=None)
def checksum_function(module: ModuleType) -> Callable[[bytes | bytearray, int], int]:
    """``checksum(covered, crc_extra)``: the X.25 CRC (CRC-16/MCRF4XX) of ``covered`` closed by
    the message's CRC_EXTRA byte, i.e. ``module.x25crc(covered + bytes((crc_extra,))).crc``.

    Two calls of the generated module's C primitive (``mcrf4xx``, from fastcrc) when it has
    one; its pure-Python ``x25crc`` otherwise.
    """
    mcrf4xx = getattr(module, "mcrf4xx", None)
    extra_bytes = tuple(bytes((extra,)) for extra in range(256))
    if mcrf4xx is None:
        def checksum(covered: bytes | bytearray, crc_extra: int) -> int:
            return module.x25crc(bytes(covered) + extra_bytes[crc_extra]).crc
    else:
        def checksum(covered: bytes | bytearray, crc_extra: int) -> int:
            return mcrf4xx(extra_bytes[crc_extra], mcrf4xx(covered, 0xFFFF))
    return checksum


@functools.lru_cache(maxsize=None)
def _has_char_fields(cls: type) -> bool:
    """Whether a generated class has char fields (its ``__init__`` and ``pack`` convert them)."""
    return any(c in cls.unpacker.format for c in "cs")


@functools.lru_cache(maxsize=None)
def _field_layout(cls: type) -> tuple[tuple[int, int], ...]:
    """Per constructor argument of a generated message class, (index of its first unpacked
    value, its array length): the wire order is sorted by type size, ``orders`` maps back."""
    lengths = cls.lengths
    return tuple((sum(lengths[:order]), lengths[order]) for order in cls.orders)


@functools.lru_cache(maxsize=None)
def _constructor_arguments(cls: type) -> Callable[[tuple], Sequence[Any]]:
    """A function from the unpacked payload values of ``cls`` to its constructor's arguments.

    A class of plain numbers (no arrays, no chars: most messages, all of the hot ones) only
    needs its values reordered, which one ``itemgetter`` does; a class of numbers and number
    arrays takes its arrays as slices in the same ``itemgetter`` (:func:`_arguments_with_arrays`);
    every other class goes through :func:`_arguments_by_layout`.
    ``tests/protocol/test_proto_codec.py`` checks all three against pymavlink's own decoder for
    every message of the dialect.
    """
    layout = _field_layout(cls)
    if _has_char_fields(cls) or len(layout) < 2:
        return functools.partial(_arguments_by_layout, layout)
    arrays = tuple(i for i, (_, length) in enumerate(layout) if length != 1)
    pick = operator.itemgetter(*(tip if length == 1 else slice(tip, tip + length) for tip, length in layout))
    return functools.partial(_arguments_with_arrays, pick, arrays) if arrays else pick


def _arguments_with_arrays(pick: operator.itemgetter, arrays: tuple[int, ...], values: tuple) -> list[Any]:
    """The constructor arguments from the unpacked values of a class of numbers and number
    arrays: ``pick`` reorders them (an array as a tuple slice), the arguments at ``arrays`` then
    become lists, as :func:`_arguments_by_layout` makes them."""
    arguments = list(pick(values))
    for i in arrays:
        arguments[i] = list(arguments[i])
    return arguments


@functools.lru_cache(maxsize=None)
def _payload_values(cls: type) -> Callable[[Any], Sequence[Any]] | None:
    """A function from a message of ``cls`` to the values its generated ``pack`` gives
    ``cls.unpacker``: the fields in wire order, an array element by element (``[0]`` to
    ``[n - 1]``, so a short array raises IndexError as there). None for a class with char fields,
    which ``pack`` encodes itself. ``tests/protocol/test_proto_codec.py`` checks the frames
    against pymavlink's ``pack`` for every message of the dialect."""
    if _has_char_fields(cls):
        return None
    names, lengths = tuple(cls.ordered_fieldnames), tuple(cls.lengths)
    fields = operator.attrgetter(*names) if len(names) > 1 else (lambda msg: (getattr(msg, names[0]),))
    arrays = [(i, n) for i, n in enumerate(lengths) if n != 1][::-1]  # the last first: indices hold
    if not arrays:
        return fields

    def values(msg: Any) -> list[Any]:
        out = list(fields(msg))
        for i, n in arrays:
            array = out[i]
            if len(array) < n:
                raise IndexError(f"{names[i]} has {len(array)} elements, the wire has {n}")
            out[i : i + 1] = array[:n]
        return out

    return values


@dataclass(frozen=True)
class _Packer:
    """What :meth:`Codec.encode` needs of a message class: its ``unpacker``'s ``pack`` and
    :func:`_payload_values` (None for a class with char fields)."""

    pack: Callable[..., bytes]
    payload_values: Callable[[Any], Sequence[Any]] | None

    @classmethod
    def of(cls, message_class: type) -> _Packer:
        return cls(message_class.unpacker.pack, _payload_values(message_class))


def _arguments_by_layout(layout: tuple[tuple[int, int], ...], values: tuple) -> list[Any]:
    """The constructor arguments from the unpacked values, for any generated class: arrays
    become lists, char fields lose their zero padding."""
    fields = []
    for tip, length in layout:
        value = values[tip]
        if length != 1 and not isinstance(value, bytes):
            value = list(values[tip : tip + length])
        fields.append(value.rstrip(b"\0") if isinstance(value, bytes) else value)
    return fields


class Codec:
    """Encode and decode MAVLink 2 frames for one local MAVLink component.

    Args:
        system_id: our MAVLink system id (1-255) put in every encoded header.
        component_id: our component id (0-255).
        signing: sign outgoing frames and verify incoming ones; ``None`` disables signing
            (signed incoming frames are then accepted unverified, as ``signed_unverified``).
    """

    def __init__(self, system_id: int, component_id: int, signing: sig.SigningConfig | None = None):
        if not 1 <= int(system_id) <= 255:
            raise ValueError(f"system_id must be in 1..255, got {system_id}")
        if not 0 <= int(component_id) <= 255:
            raise ValueError(f"component_id must be in 0..255, got {component_id}")
        self.system_id = int(system_id)
        self.component_id = int(component_id)
        self.signing = signing
        self.stats = CodecStats()
        self.module: ModuleType = mavlink_module()
        #: pymavlink MAVLink object: use its ``*_encode`` builders, e.g.
        #: ``codec.encode(codec.mav.heartbeat_encode(...))``. Never used for I/O.
        self.mav = self.module.MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
        self._seq = 0
        self._last_tx_timestamp = -1
        self._streams = sig.StreamTimestamps()
        self._buf = bytearray()
        self._classes: dict[int, type] = self.module.mavlink_map
        self._checksum = checksum_function(self.module)
        self._header_class: type = self.module.MAVLink_header
        self._packers: dict[type, _Packer] = {}

    # ------------------------------------------------------------------ encoding
    def encode(self, msg: Any) -> bytes:
        """Serialise ``msg`` as one MAVLink 2 frame (signed if configured); advances ``seq``.

        Raises :class:`EncodeError` if the message is not part of this dialect or a field does
        not fit its wire type.
        """
        # get_msgId(), not msg.id: STATUSTEXT, BATTERY_STATUS, ... have a payload field named "id"
        # that shadows the class's message id on the instance.
        get_id = getattr(msg, "get_msgId", None)
        msg_id = get_id() if callable(get_id) else None
        cls = self._classes.get(msg_id) if isinstance(msg_id, int) else None
        if cls is None or getattr(msg, "crc_extra", None) != cls.crc_extra:
            raise EncodeError(f"{type(msg).__name__} is not a message of the cooptrack dialect")
        packer = self._packers.get(cls)
        if packer is None:
            packer = self._packers[cls] = _Packer.of(cls)
        self.mav.seq = self._seq
        try:
            if packer.payload_values is None:  # a class with char fields: its generated pack
                packet = msg.pack(self.mav)
            else:
                payload = packer.pack(*packer.payload_values(msg))
                packet = self._frame(msg, msg_id, cls.crc_extra, payload)
        except (struct.error, TypeError, ValueError, IndexError, OverflowError) as exc:
            raise EncodeError(f"cannot encode {msg.get_type()}: {exc}") from exc
        if self.signing is not None:
            packet = self._sign(bytearray(packet), cls.crc_extra)
            msg._signed = True
            msg._link_id = self.signing.link_id
        msg._msgbuf = bytearray(packet)
        self._seq = (self._seq + 1) % 256
        self.stats.packets_sent += 1
        return packet

    def _frame(self, msg: Any, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
        """The unsigned MAVLink 2 frame of a serialised payload, as the generated ``pack`` builds
        it (trailing zeros dropped, one byte kept; CRC closed by CRC_EXTRA), and the message's
        ``_header``, ``_payload`` and ``_crc`` set as ``pack`` sets them."""
        payload = payload.rstrip(b"\0") or payload[:1]
        length, seq = len(payload), self._seq
        covered = _HEADER_V2_AFTER_MAGIC.pack(length, 0, 0, seq, self.system_id, self.component_id,
                                              msg_id & 0xFFFF, msg_id >> 16) + payload
        crc = self._checksum(covered, crc_extra)
        msg._header = self._header_class(msg_id, 0, 0, length, seq, self.system_id, self.component_id)
        msg._payload = payload
        msg._crc = crc
        return _MAGIC_V2_BYTE + covered + _CRC.pack(crc)

    def _sign(self, frame: bytearray, crc_extra: int) -> bytes:
        """Set the signed flag, recompute the CRC and append the signature block."""
        assert self.signing is not None
        frame[2] |= IFLAG_SIGNED
        frame[-CRC_LEN:] = struct.pack("<H", self._checksum(frame[1:-CRC_LEN], crc_extra))
        timestamp = max(self._last_tx_timestamp + 1, int(self.signing.timestamp_source()))
        timestamp = min(timestamp, sig.MAX_TIMESTAMP)
        self._last_tx_timestamp = timestamp
        return sig.append_signature(self.signing.key, bytes(frame), self.signing.link_id, timestamp)

    # ------------------------------------------------------------------ decoding
    def feed(self, data: bytes, *, end_of_packet: bool = False) -> list[Any]:
        """Parse ``data`` (appended to any partial frame kept from earlier calls).

        Returns the messages decoded, in order. Never raises on bad input. With
        ``end_of_packet=True`` the data ends at a packet boundary (a UDP datagram, a tlog
        record, a bus packet): an incomplete frame at the end is counted as malformed and
        skipped instead of awaited, so the internal buffer is empty afterwards.
        """
        if end_of_packet and not self._buf and self.signing is None:
            single = self._single_frame(data)
            if single is not None:
                return single
        buf = self._buf + data if self._buf else bytes(data)
        out: list[Any] = []
        pos = 0
        while pos < len(buf):
            start = self._find_start(buf, pos)
            if start < 0:
                self.stats.bytes_skipped += len(buf) - pos
                pos = len(buf)
                break
            self.stats.bytes_skipped += start - pos
            pos = start
            result = self._try_frame(buf, pos, end_of_packet)
            if result is None:  # wait for more data
                break
            consumed, msg = result
            if consumed == 0:  # not a frame here: resynchronise one byte on
                self.stats.bytes_skipped += 1
                pos += 1
                continue
            pos += consumed
            if msg is not None:
                out.append(msg)
        self._buf = bytearray(buf[pos:])
        return out

    def _single_frame(self, packet: bytes) -> list[Any] | None:
        """The outcome of feeding a whole packet that is exactly one unsigned MAVLink 2 frame of
        a known message with a good checksum (the bus's and a UDP link's usual packet), to a
        codec without signing and without buffered bytes: what the general loop of :meth:`feed`
        would return and count. None, having counted nothing, for any other packet."""
        length = len(packet)
        if length < HEADER_LEN_V2 + CRC_LEN or packet[0] != MAGIC_V2 or packet[2] != 0:
            return None
        crc_end = HEADER_LEN_V2 + packet[1]
        if length != crc_end + CRC_LEN:
            return None
        cls = self._classes.get(packet[7] | (packet[8] << 8) | (packet[9] << 16))
        if cls is None or self._checksum(packet[1:crc_end], cls.crc_extra) != packet[crc_end] | (packet[crc_end + 1] << 8):
            return None
        stats = self.stats
        stats.accepted_unsigned += 1
        try:
            msg = _message_from_frame(self.module, cls, bytearray(packet))
        except Exception as exc:  # as in _decode
            self._undecodable(exc)
            return []
        stats.packets_ok += 1
        return [msg]

    @staticmethod
    def _find_start(buf: bytes | bytearray, pos: int) -> int:
        if buf[pos] == MAGIC_V2 or buf[pos] == MAGIC_V1:  # the usual case: a frame starts here
            return pos
        v2 = buf.find(MAGIC_V2, pos)
        v1 = buf.find(MAGIC_V1, pos)
        if v1 < 0 or (0 <= v2 < v1):
            return v2
        return v1

    def _try_frame(self, buf: bytes | bytearray, pos: int, final: bool) -> tuple[int, Any] | None:
        """Examine the candidate frame at ``pos``.

        Returns ``None`` to wait for more bytes, ``(0, None)`` if there is no valid frame here,
        ``(n, None)`` to consume a valid but rejected frame and ``(n, msg)`` to deliver one.
        """
        if buf[pos] == MAGIC_V1:
            return self._try_v1(buf, pos, final)
        verdict, length, cls = self._check_v2(buf, pos)
        if verdict is not _OK:
            if verdict is _SHORT:
                return self._incomplete(final)
            if verdict is _MALFORMED:
                self.stats.malformed += 1
            elif verdict is _UNKNOWN_ID:
                self.stats.unknown_id += 1
            else:
                self.stats.bad_crc += 1
            return 0, None
        frame = bytearray(buf[pos : pos + length])
        signed = bool(frame[2] & IFLAG_SIGNED)
        if signed or self.signing is not None:
            msg_id = frame[7] | (frame[8] << 8) | (frame[9] << 16)
            verified = self._admit(bytes(frame), signed, msg_id, frame[5], frame[6])
            if verified is None:
                return length, None
        else:  # what _admit decides for an unsigned frame without a signing configuration
            self.stats.accepted_unsigned += 1
            verified = False
        msg = self._decode(frame, cls, verified)
        if msg is None:
            return length, None
        self.stats.packets_ok += 1
        return length, msg

    def _check_v2(self, buf: bytes | bytearray, pos: int) -> tuple[str, int, Any]:
        """(verdict, length, class) of the MAVLink 2 candidate frame at ``pos``, counting nothing.

        Verdicts: ``"short"`` (the buffer ends first), ``"malformed"`` (unknown incompatibility
        flags), ``"unknown_id"``, ``"bad_crc"`` or ``"ok"`` (a complete frame of a known message
        with a good checksum; the signature is not checked here). They are the module's
        constants (``_OK``, ...), so callers may compare with ``is``.
        """
        available = len(buf) - pos
        if available < HEADER_LEN_V2:
            return _SHORT, 0, None
        payload_len, incompat = buf[pos + 1], buf[pos + 2]
        if incompat & ~IFLAG_SIGNED:
            return _MALFORMED, 0, None
        length = HEADER_LEN_V2 + payload_len + CRC_LEN + (sig.SIGNATURE_BLOCK_LEN if incompat else 0)
        if available < length:
            return _SHORT, length, None
        cls = self._classes.get(buf[pos + 7] | (buf[pos + 8] << 8) | (buf[pos + 9] << 16))
        if cls is None:
            return _UNKNOWN_ID, length, None
        crc_end = pos + HEADER_LEN_V2 + payload_len
        if self._checksum(buf[pos + 1 : crc_end], cls.crc_extra) != buf[crc_end] | (buf[crc_end + 1] << 8):
            return _BAD_CRC, length, cls
        return _OK, length, cls

    def _incomplete(self, final: bool) -> tuple[int, Any] | None:
        if not final:
            return None
        self.stats.malformed += 1
        return 0, None

    def _try_v1(self, buf: bytearray, pos: int, final: bool) -> tuple[int, Any] | None:
        """Consume and count a valid MAVLink 1 frame; never decode it."""
        available = len(buf) - pos
        if available < HEADER_LEN_V1:
            return self._incomplete(final)
        length = HEADER_LEN_V1 + buf[pos + 1] + CRC_LEN
        if available < length:
            return self._incomplete(final)
        cls = self.module.mavlink_map.get(buf[pos + 5])
        crc_end = length - CRC_LEN
        if cls is None or not self._crc_ok(
            bytes(buf[pos + 1 : pos + crc_end]), bytes(buf[pos + crc_end : pos + length]), cls.crc_extra
        ):
            return 0, None
        # A 16-bit checksum matches by chance once in 65536 candidates: garbage ending in 0xFE
        # can pass for a MAVLink 1 frame that swallows the head of a real MAVLink 2 frame. We
        # drop MAVLink 1 anyway, so a valid MAVLink 2 frame starting inside it wins.
        inner = buf.find(MAGIC_V2, pos + 1, pos + length)
        while inner >= 0:
            if self._check_v2(buf, inner)[0] == "ok":
                return 0, None  # not a frame here: the feed loop resynchronises onto it
            inner = buf.find(MAGIC_V2, inner + 1, pos + length)
        self.stats.mavlink1_dropped += 1
        logger.debug("dropped a MAVLink 1 frame (msg id %d)", buf[pos + 5])
        return length, None

    def _crc_ok(self, covered: bytes | bytearray, crc_bytes: bytes | bytearray, crc_extra: int) -> bool:
        return self._checksum(covered, crc_extra) == int.from_bytes(crc_bytes, "little")

    def _admit(self, frame: bytes, signed: bool, msg_id: int, sysid: int, compid: int) -> bool | None:
        """Apply the signing policy. Returns None to reject, else whether it was verified."""
        config = self.signing
        if not signed:
            if config is not None and config.require_signed:
                if config.allow_unsigned is None or not config.allow_unsigned(msg_id):
                    self.stats.rejected_unsigned += 1
                    return None
            self.stats.accepted_unsigned += 1
            return False
        if config is None:
            self.stats.signed_unverified += 1
            return False
        # Verify the signature first; only then look at (and advance) the stream timestamp.
        if not sig.signature_valid(config.key, frame):
            self.stats.rejected_signature += 1
            return None
        link_id, timestamp, _ = sig.split_signature(frame)
        stream = (sysid, compid, link_id)
        local_now = int(config.timestamp_source())
        if not self._streams.is_fresh(stream, timestamp, local_now, config.new_stream_window_ticks):
            self.stats.rejected_replay += 1
            return None
        self._streams.accept(stream, timestamp)
        return True

    def _decode(self, frame: bytearray, cls: type, verified: bool) -> Any | None:
        """Unpack the payload with pymavlink's generated class ``cls`` (length, CRC and signature
        already handled: :func:`_message_from_frame`); ``verified``: its signature was checked."""
        link_id = frame[-sig.SIGNATURE_BLOCK_LEN] if verified else None
        try:
            return _message_from_frame(self.module, cls, frame, verified, link_id)
        except Exception as exc:  # struct.error, a generated constructor's TypeError, ...
            self._undecodable(exc)
            return None

    def _undecodable(self, exc: Exception) -> None:
        """Count a frame whose payload the generated class could not take."""
        self.stats.malformed += 1
        logger.debug("undecodable frame: %s", exc)

    def reset(self) -> None:
        """Drop any partial frame held from earlier ``feed`` calls (counted as skipped bytes)."""
        self.stats.bytes_skipped += len(self._buf)
        self._buf.clear()

    @property
    def buffered(self) -> int:
        """Bytes currently held waiting for the rest of a frame."""
        return len(self._buf)
