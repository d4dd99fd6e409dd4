"""Codec: exact round trips, golden bytes, MAVLink 2 only, sequence numbers, bad input."""

from __future__ import annotations

import functools
import math
import operator
import struct
import types

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import protocol.codec as codec_module
from protocol.codec import MAX_FRAME_LEN, Codec, EncodeError, is_signed, raw_bytes, sender
from protocol.dialect import mavlink_module

MOD = mavlink_module()
F32_MAX = float(np.finfo(np.float32).max)
F32_TINY = float(np.finfo(np.float32).smallest_subnormal)
U64 = 2**64 - 1
U32 = 2**32 - 1
I32_MIN, I32_MAX = -(2**31), 2**31 - 1


def _detection(v):  # v = "max", "min" or "zero"
    return {
        "max": MOD.MAVLink_target_detection_message(U64, U32, 65534, F32_MAX, -F32_MAX, 255),
        "min": MOD.MAVLink_target_detection_message(1, 1, 0, -F32_TINY, math.inf, 1),
        "zero": MOD.MAVLink_target_detection_message(0, 0, 0, 0.0, -0.0, 0),
    }[v]


def _estimate(v):
    cov = {"max": [F32_MAX] * 10, "min": [-F32_MAX, F32_TINY] * 5, "zero": [0.0] * 10}[v]
    return {
        "max": MOD.MAVLink_target_estimate_message(U64, U64, 65534, I32_MAX, I32_MAX, F32_MAX, F32_MAX, cov, 255),
        "min": MOD.MAVLink_target_estimate_message(1, 1, 0, I32_MIN, I32_MIN, -F32_MAX, -math.inf, cov, 1),
        "zero": MOD.MAVLink_target_estimate_message(0, 0, 0, 0, 0, 0.0, 0.0, cov, 0),
    }[v]


def _path(v):
    return {
        "max": MOD.MAVLink_path_claim_message(U64, U32, 65535, F32_MAX, 255, 65535, I32_MAX, I32_MAX),
        "min": MOD.MAVLink_path_claim_message(1, 1, 0, -F32_MAX, 1, 0, I32_MIN, I32_MIN),
        "zero": MOD.MAVLink_path_claim_message(0, 0, 0, 0.0, 0, 0, 0, 0),
    }[v]


def _path_options(v):
    return {
        "max": MOD.MAVLink_path_options_message(U64, U32, 255, [65535] * 8, [F32_MAX] * 8, 65535, I32_MAX, I32_MAX),
        "min": MOD.MAVLink_path_options_message(1, 1, 1, [0] + [65535] * 7, [-F32_MAX] + [0.0] * 7, 0,
                                                I32_MIN, I32_MIN),
        "zero": MOD.MAVLink_path_options_message(0, 0, 0, [0] * 8, [0.0] * 8, 0, 0, 0),
    }[v]


def _gimbal(v):
    return {
        "max": MOD.MAVLink_gimbal_claim_message(U64, U32, F32_MAX, 65535, 90.0, 360.0, 16, [65534] * 16, [F32_MAX] * 16),
        "min": MOD.MAVLink_gimbal_claim_message(1, 1, -F32_MAX, 0, -90.0, -360.0, 1, [0] * 16, [F32_TINY] * 16),
        "zero": MOD.MAVLink_gimbal_claim_message(0, 0, 0.0, 0, 0.0, 0.0, 0, [0] * 16, [0.0] * 16),
    }[v]


def _status(v):
    n = {"max": U32, "min": 1, "zero": 0}[v]
    b = {"max": 255, "min": 1, "zero": 0}[v]
    h = {"max": 65535, "min": 1, "zero": 0}[v]
    t = {"max": U64, "min": 1, "zero": 0}[v]
    return MOD.MAVLink_tracker_status_message(t, b, n, n, n, n, n, n, n, h, h, b, b, n)  # with the extensions


def _truth(v):
    return {
        "max": MOD.MAVLink_target_truth_message(U64, 65534, I32_MAX, I32_MAX, F32_MAX, F32_MAX, F32_MAX, F32_MAX),
        "min": MOD.MAVLink_target_truth_message(1, 0, I32_MIN, I32_MIN, -F32_MAX, -F32_MAX, -math.inf, F32_TINY),
        "zero": MOD.MAVLink_target_truth_message(0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0),
    }[v]


def _manifest(v):
    return {
        "max": MOD.MAVLink_run_manifest_message(65535, 65535, 255, [255] * 240),
        "min": MOD.MAVLink_run_manifest_message(1, 1, 1, [1] + [0] * 239),
        "zero": MOD.MAVLink_run_manifest_message(0, 0, 0, [0] * 240),
    }[v]


def _custody_bid(v):
    return {
        "max": MOD.MAVLink_custody_bid_message(U64, 16, [65534] * 16, [F32_MAX] * 16),
        "min": MOD.MAVLink_custody_bid_message(1, 1, [0] + [65535] * 15, [-F32_MAX] + [0.0] * 15),
        "zero": MOD.MAVLink_custody_bid_message(0, 0, [0] * 16, [0.0] * 16),
    }[v]


BUILDERS = {"TARGET_DETECTION": _detection, "TARGET_ESTIMATE": _estimate, "PATH_CLAIM": _path,
            "GIMBAL_CLAIM": _gimbal, "TRACKER_STATUS": _status, "TARGET_TRUTH": _truth,
            "RUN_MANIFEST": _manifest, "CUSTODY_BID": _custody_bid, "PATH_OPTIONS": _path_options}

# Wire bytes of one typical message of each type, sysid 7, compid 1, seq 0, unsigned. If one of
# these fails, a field changed type, order, name or CRC_EXTRA: that breaks every peer and log.
GOLDEN_VALUES = {
    "TARGET_DETECTION": lambda: MOD.MAVLink_target_detection_message(123456789, 42, 7, -12.5, 300.25, 1),
    "TARGET_ESTIMATE": lambda: MOD.MAVLink_target_estimate_message(
        20_000_000, 19_500_000, 3, 473977420, 85455940, 1.5, -2.25,
        [4.0, 0.5, 0.1, 0.0, 3.0, 0.0, 0.2, 1.0, 0.0, 0.75], 3),
    "PATH_CLAIM": lambda: MOD.MAVLink_path_claim_message(21_000_000, 17, 4, 123.5, 1, 9, 473987420, 85465940),
    "GIMBAL_CLAIM": lambda: MOD.MAVLink_gimbal_claim_message(
        22_000_000, 18, 0.625, 4, -45.0, 30.0, 2, [4, 9] + [65535] * 14, [250.0, 310.5] + [0.0] * 14),
    "TRACKER_STATUS": lambda: MOD.MAVLink_tracker_status_message(
        23_000_000, 1, 1000, 2, 3, 4, 500, 6, 7, 5, 4, 1),
    "TRACKER_STATUS with gimbal control": lambda: MOD.MAVLink_tracker_status_message(
        23_000_000, 1, 1000, 2, 3, 4, 500, 6, 7, 5, 4, 1, 3, 9),
    "TARGET_TRUTH": lambda: MOD.MAVLink_target_truth_message(24_000_000, 3, 473977420, 85455940, 10.5, -20.25, 1.0, -0.5),
    "RUN_MANIFEST": lambda: MOD.MAVLink_run_manifest_message(1, 3, 4, [1, 2, 3, 4] + [0] * 236),
    "CUSTODY_BID": lambda: MOD.MAVLink_custody_bid_message(
        25_000_000, 3, [1, 2, 5] + [65535] * 13, [12.5, -2.0, 0.25] + [0.0] * 13),
    "PATH_OPTIONS": lambda: MOD.MAVLink_path_options_message(
        26_000_000, 19, 3, [4, 2, 7] + [65535] * 5, [123.5, 99.0, -1.5] + [0.0] * 5, 9, 473987420, 85465940),
}
GOLDEN_HEX = {
    "TARGET_DETECTION": "fd17000000070148ee0015cd5b07000000002a000000000048c100209643070001df1e",
    "TARGET_ESTIMATE": (
        "fd4b000000070149ee00002d310100000000e08b2901000000004c52401c44f417050000c03f0000"
        "10c0000080400000003fcdcccc3d000000000000404000000000cdcc4c3e0000803f000000000000"
        "403f0300037526"
    ),
    "PATH_CLAIM": (
        "fd1d00000007014aee00406f400100000000110000000000f7425c79401c541b18050400090001c9"
        "d4"
    ),
    "GIMBAL_CLAIM": (
        "fd7b00000007014bee0080b14f0100000000120000000000203f000034c20000f04100007a430040"
        "9b430000000000000000000000000000000000000000000000000000000000000000000000000000"
        "000000000000000000000000000000000000040004000900ffffffffffffffffffffffffffffffff"
        "ffffffffffffffffffffffff026f37"
    ),
    "TRACKER_STATUS": (
        "fd2a00000007014cee00c0f35e0100000000e8030000020000000300000004000000f40100000600"
        "0000070000000500040001010d04"
    ),
    # the same with the 0.3.0 extensions gimbal_control 3 (REFUSED), gimbal_commands_refused 9: the
    # base bytes and CRC_EXTRA are those above, the payload grows by 03 09 (trailing zeros cut)
    "TRACKER_STATUS with gimbal control": (
        "fd2c00000007014cee00c0f35e0100000000e8030000020000000300000004000000f40100000600"
        "0000070000000500040001010309be82"
    ),
    "TARGET_TRUTH": (
        "fd2100000007014dee0000366e01000000004c52401c44f41705000028410000a2c10000803f0000"
        "00bf038662"
    ),
    # payload cut after its last non-zero byte (MAVLink 2): index 1, count 3, length 4, data 01020304
    "RUN_MANIFEST": "fd0900000007014eee0001000300040102030436a2",
    # time 25 s; bids 12.5, -2.0, 0.25 (floats before the uint16 ids: mavgen sorts by size); count 3
    "CUSTODY_BID": (
        "fd6900000007014fee0040787d010000000000004841000000c00000803e000000000000000000000000"
        "00000000000000000000000000000000000000000000000000000000000000000000000000000000"
        "010002000500ffffffffffffffffffffffffffffffffffffffffffffffffffff0381a8"
    ),
    # time 26 s, epoch 19; values 123.5, 99.0, -1.5, then the best option's waypoint (4-byte
    # fields in the XML's order); ids 4, 2, 7, second target 9; count 3 last
    "PATH_OPTIONS": (
        "fd47000000070150ee0080ba8c0100000000130000000000f7420000c6420000c0bf000000000000"
        "00000000000000000000000000005c79401c541b1805040002000700ffffffffffffffffffff0900"
        "034f99"
    ),
}


def _roundtrip(msg):
    """bytes -> message -> bytes through two independent codecs with the same identity."""
    first = Codec(7, 1).encode(msg)
    rx = Codec(9, 1)
    decoded = rx.feed(first)
    assert len(decoded) == 1 and rx.stats.packets_ok == 1
    again = Codec(7, 1).encode(decoded[0])
    return first, decoded[0], again


@pytest.mark.parametrize("variant", ["max", "min", "zero"])
@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_custom_messages_round_trip_bytes_exactly(name, variant):
    msg = BUILDERS[name](variant)
    first, decoded, again = _roundtrip(msg)
    assert decoded.get_type() == name
    assert again == first
    assert raw_bytes(decoded) == first
    assert sender(decoded) == (7, 1)
    for field in msg.get_fieldnames():
        assert _same(getattr(msg, field), getattr(decoded, field)), field


def _same(sent, got) -> bool:
    """Equal after the float32 rounding of the wire (NaN-aware)."""
    sent_arr, got_arr = np.asarray(sent), np.asarray(got)
    if sent_arr.dtype.kind == "f":
        return np.array_equal(sent_arr.astype(np.float32), got_arr.astype(np.float32), equal_nan=True)
    return np.array_equal(sent_arr, got_arr)


@pytest.mark.parametrize("name", sorted(GOLDEN_VALUES))
def test_golden_bytes(name):
    frame = Codec(7, 1).encode(GOLDEN_VALUES[name]())
    assert frame.hex() == GOLDEN_HEX[name]


def test_nan_survives_the_wire_bit_for_bit():
    msg = MOD.MAVLink_target_detection_message(1, 2, 3, math.nan, 1.0, 0)
    first, decoded, again = _roundtrip(msg)
    assert math.isnan(decoded.x_px) and again == first


def test_everything_is_emitted_as_mavlink2_including_standard_messages():
    codec = Codec(1, 1)
    msgs = [codec.mav.heartbeat_encode(MOD.MAV_TYPE_FIXED_WING, MOD.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0),
            codec.mav.command_long_encode(1, 1, 205, 0, -45, 0, 30, 0, 0, 0, 2),
            codec.mav.global_position_int_encode(1, 2, 3, 4, 5, 6, 7, 8, 9)]
    msgs += [BUILDERS[n]("zero") for n in BUILDERS]
    for msg in msgs:
        frame = codec.encode(msg)
        assert frame[0] == 0xFD and frame[2] == 0  # MAVLink 2, unsigned
        assert len(frame) == 10 + frame[1] + 2


def test_sequence_numbers_are_per_codec_and_wrap():
    a, b = Codec(1, 1), Codec(2, 1)
    hb = a.mav.heartbeat_encode(1, 3, 0, 0, 0)
    seqs = [a.encode(hb)[4] for _ in range(300)]
    assert seqs[:3] == [0, 1, 2] and seqs[255] == 255 and seqs[256] == 0
    assert b.encode(hb)[4] == 0
    assert a.stats.packets_sent == 300


def test_encode_rejects_foreign_and_unencodable_messages():
    codec = Codec(1, 1)
    with pytest.raises(EncodeError, match="not a message"):
        codec.encode(object())
    with pytest.raises(EncodeError, match="TARGET_DETECTION"):
        codec.encode(MOD.MAVLink_target_detection_message(-1, 0, 0, 0.0, 0.0, 0))
    with pytest.raises(EncodeError):
        codec.encode(MOD.MAVLink_target_detection_message(0, 0, 70000, 0.0, 0.0, 0))


@pytest.mark.parametrize("sysid,compid", [(0, 1), (256, 1), (1, -1), (1, 256)])
def test_codec_rejects_bad_identity(sysid, compid):
    with pytest.raises(ValueError):
        Codec(sysid, compid)


def test_feed_accepts_frames_split_at_every_byte():
    tx, rx = Codec(1, 1), Codec(2, 1)
    frames = b"".join(tx.encode(BUILDERS[n]("max")) for n in sorted(BUILDERS))
    got = []
    for i in range(len(frames)):
        got += rx.feed(frames[i : i + 1])
    assert [m.get_type() for m in got] == sorted(BUILDERS)
    assert rx.buffered == 0 and rx.stats.bytes_skipped == 0


def _valid_frame(i=0):
    return Codec(3, 1).encode(MOD.MAVLink_target_detection_message(i, i, 5, 1.0, 2.0, 0))


def test_bad_crc_is_counted_and_next_frame_decoded():
    rx = Codec(2, 1)
    bad = bytearray(_valid_frame())
    bad[-1] ^= 0xFF
    got = rx.feed(bytes(bad) + _valid_frame(1))
    assert [m.time_usec for m in got] == [1]
    assert rx.stats.bad_crc == 1


def test_unknown_id_truncated_and_bad_flags_are_counted():
    rx = Codec(2, 1)
    unknown = bytearray(_valid_frame())
    unknown[7:10] = (123456).to_bytes(3, "little")
    flags = bytearray(_valid_frame())
    flags[2] = 0x80
    got = rx.feed(bytes(unknown) + bytes(flags) + _valid_frame(1) + _valid_frame(2)[:15], end_of_packet=True)
    assert [m.time_usec for m in got] == [1]
    assert rx.stats.unknown_id >= 1 and rx.stats.malformed >= 2 and rx.buffered == 0


def test_incomplete_frame_waits_for_more_data_in_stream_mode():
    rx = Codec(2, 1)
    frame = _valid_frame()
    assert rx.feed(frame[:-3]) == [] and rx.buffered == len(frame) - 3
    assert len(rx.feed(frame[-3:])) == 1


def test_oversized_length_garbage_does_not_swallow_the_next_datagram():
    rx = Codec(2, 1)
    assert rx.feed(bytes([0xFD, 0xFF, 0x00, 0x00]), end_of_packet=True) == []
    assert len(rx.feed(_valid_frame(), end_of_packet=True)) == 1


def test_mavlink1_frames_are_counted_and_dropped_never_decoded():
    mav = MOD.MAVLink(None, 5, 1)
    v1 = mav.heartbeat_encode(1, 3, 0, 0, 0).pack(mav, force_mavlink1=True)
    assert v1[0] == 0xFE
    rx = Codec(2, 1)
    got = rx.feed(v1 + _valid_frame(4))
    assert [m.get_type() for m in got] == ["TARGET_DETECTION"]
    assert rx.stats.mavlink1_dropped == 1 and rx.stats.bytes_skipped == 0


def test_received_helpers():
    msg = Codec(2, 1).feed(Codec(42, 190).encode(_detection("zero")))[0]
    assert sender(msg) == (42, 190) and not is_signed(msg)


def test_reset_drops_partial_frame():
    rx = Codec(2, 1)
    rx.feed(_valid_frame()[:5])
    rx.reset()
    assert rx.buffered == 0 and rx.stats.bytes_skipped == 5
    assert len(rx.feed(_valid_frame())) == 1


FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# Random bytes, and bytes rich in start markers and extreme lengths (hypothesis rarely draws 0xFD).
GARBAGE = st.binary(max_size=600) | st.lists(
    st.sampled_from([0xFD, 0xFE, 0x00, 0x01, 0xFF, 0x4B, 0xEE]) | st.integers(0, 255), max_size=400
).map(bytes)


@FUZZ
@given(GARBAGE, st.booleans())
def test_random_bytes_never_raise_and_a_valid_frame_after_is_decoded(garbage, end_of_packet):
    rx = Codec(2, 1)
    rx.feed(garbage, end_of_packet=end_of_packet)
    assert rx.buffered < MAX_FRAME_LEN
    rx.reset()
    assert [m.time_usec for m in rx.feed(_valid_frame(77))] == [77]


@FUZZ
@given(st.data())
def test_mutated_valid_frames_never_raise_and_resync(data):
    rx = Codec(2, 1)
    frame = bytearray(Codec(3, 1).encode(BUILDERS[data.draw(st.sampled_from(sorted(BUILDERS)))]("max")))
    for _ in range(data.draw(st.integers(1, 6))):
        op = data.draw(st.sampled_from(["flip", "cut", "insert"]))
        pos = data.draw(st.integers(0, max(0, len(frame) - 1)))
        if op == "flip" and frame:
            frame[pos] ^= data.draw(st.integers(1, 255))
        elif op == "cut":
            del frame[pos : pos + data.draw(st.integers(1, 20))]
        else:
            frame[pos:pos] = data.draw(st.binary(min_size=1, max_size=8))
    tail = _valid_frame(99)
    got = rx.feed(bytes(frame) + tail, end_of_packet=True)
    assert got and got[-1].time_usec == 99 and raw_bytes(got[-1]) == tail
    assert rx.buffered == 0


def test_payload_decode_failure_is_counted_not_raised(monkeypatch):
    rx = Codec(2, 1)

    def boom(*_args):
        raise struct.error("synthetic")

    # the codec unpacks payloads itself (protocol.codec._message_from_frame), not via mav.decode
    monkeypatch.setattr(codec_module, "_message_from_frame", boom)
    assert rx.feed(_valid_frame()) == [] and rx.stats.malformed == 1


@pytest.mark.parametrize("name", sorted(GOLDEN_VALUES))
def test_unsigned_framing_matches_pymavlinks_own_packer(name):
    mav = MOD.MAVLink(None, 7, 1)  # independent implementation of header and CRC
    assert Codec(7, 1).encode(GOLDEN_VALUES[name]()) == GOLDEN_VALUES[name]().pack(mav)


@FUZZ
@given(st.lists(GARBAGE, min_size=1, max_size=4))
def test_valid_frames_interleaved_with_garbage_are_all_decoded(garbages):
    rx = Codec(2, 1)
    tx = Codec(3, 1)
    stream = b""
    for i, garbage in enumerate(garbages):
        stream += garbage + tx.encode(_detection("max") if i % 2 else _estimate("min"))
    got = rx.feed(stream, end_of_packet=True)
    assert len(got) == len(garbages) == rx.stats.packets_ok
    assert rx.buffered == 0


def test_a_chance_mavlink1_frame_does_not_swallow_the_mavlink2_frame_inside_it():
    """Garbage ending in 0xFE whose 16-bit checksum happens to match over the head of the next
    frame (found by the fuzz test above): the MAVLink 1 frame, dropped anyway, must not hide it."""
    rx, tx = Codec(2, 1), Codec(3, 1)
    garbage = b"\xfe\x01\xff\xfd\x85"
    frame = tx.encode(_estimate("min"))
    stream = garbage + frame
    v1_len = 6 + stream[1] + 2  # header, payload, checksum
    v1_cls = MOD.mavlink_map[stream[5]]
    assert rx._crc_ok(stream[1:v1_len - 2], stream[v1_len - 2:v1_len], v1_cls.crc_extra)  # a valid MAVLink 1 frame
    got = rx.feed(stream, end_of_packet=True)
    assert [raw_bytes(m) for m in got] == [frame]
    assert rx.stats.mavlink1_dropped == 0 and rx.buffered == 0


def _random_frame(cls, rng, trailing_zeros: int, extra: int = 0) -> bytes:
    """A valid unsigned frame of ``cls`` around random payload bytes (its last bytes zero, then
    ``extra`` bytes past the fields we know, as a newer dialect's extensions would be)."""
    payload = bytearray(rng.integers(0, 256, cls.unpacker.size, dtype=np.uint8).tobytes())
    payload[len(payload) - min(trailing_zeros, len(payload)) :] = bytes(min(trailing_zeros, len(payload)))
    payload = bytes(payload).rstrip(b"\0") or payload[:1]  # MAVLink 2 truncates trailing zeros
    extra = min(extra, 255 - cls.unpacker.size)  # a MAVLink 2 payload has at most 255 bytes
    if extra:
        payload = payload.ljust(cls.unpacker.size, b"\0") + bytes(range(1, extra + 1))
    msg_id = cls.id
    header = bytes([0xFD, len(payload), 0, 0, 17, 7, 1, msg_id & 255, (msg_id >> 8) & 255, msg_id >> 16])
    crc = MOD.x25crc(header[1:] + payload)
    crc.accumulate(bytes([cls.crc_extra]))
    return header + payload + struct.pack("<H", crc.crc)


@pytest.mark.parametrize("trailing_zeros, extra", [(0, 0), (5, 0), (0, 3)])
def test_decoded_messages_match_pymavlinks_decoder_for_every_message(trailing_zeros, extra):
    """The codec's own payload decoding (``_constructor_arguments``: a reordering for classes of
    plain numbers, the general layout otherwise; a payload shorter or longer than the fields)
    builds what pymavlink's ``decode`` builds."""
    rng = np.random.default_rng(trailing_zeros + 10 * extra)
    reference = MOD.MAVLink(None)
    for cls in MOD.mavlink_map.values():
        frame = _random_frame(cls, rng, trailing_zeros, extra)
        try:
            expected = reference.decode(bytearray(frame))
        except MOD.MAVError:  # random bytes a generated constructor refuses
            continue
        (got,) = Codec(9, 1).feed(frame, end_of_packet=True)
        assert type(got) is type(expected)
        assert repr([getattr(got, n) for n in cls.fieldnames]) == repr([getattr(expected, n) for n in cls.fieldnames])
        assert (got.get_payload(), got.get_crc(), raw_bytes(got)) == (expected.get_payload(), expected.get_crc(), frame)
        assert vars(got.get_header()) == vars(expected.get_header())


def test_plain_and_general_argument_layouts_agree():
    """The itemgetter fast path of plain-number classes equals the general layout's result."""
    plain = [cls for cls in MOD.mavlink_map.values()
             if isinstance(codec_module._constructor_arguments(cls), operator.itemgetter)]
    assert MOD.MAVLink_target_estimate_message not in plain  # it has an array
    assert {MOD.MAVLink_path_claim_message, MOD.MAVLink_global_position_int_message} <= set(plain)
    for cls in plain:
        values = tuple(range(len(cls.unpacker.unpack(bytes(cls.unpacker.size)))))
        layout = codec_module._field_layout(cls)
        assert list(codec_module._constructor_arguments(cls)(values)) == \
            codec_module._arguments_by_layout(layout, values)


@pytest.mark.parametrize("trailing_zeros", [0, 5, 1000])
def test_encoded_frames_match_pymavlinks_pack_for_every_message(trailing_zeros):
    """The codec's own frame building (``_payload_values`` and ``Codec._frame``) gives the bytes,
    header, payload and CRC of pymavlink's generated ``pack``, for every message of the dialect
    (the messages are decoded from random frames; all-zero payloads included)."""
    rng = np.random.default_rng(trailing_zeros)
    reference = MOD.MAVLink(None, srcSystem=9, srcComponent=1)
    tx = Codec(9, 1)
    fast = 0
    for seq, cls in enumerate(MOD.mavlink_map.values()):
        try:
            msg = MOD.MAVLink(None).decode(bytearray(_random_frame(cls, rng, trailing_zeros)))
        except MOD.MAVError:  # random bytes a generated constructor refuses
            continue
        reference.seq = seq % 256
        expected = msg.pack(reference)
        state = (vars(msg.get_header()).copy(), msg.get_payload(), msg.get_crc())
        tx._seq = seq % 256
        assert tx.encode(msg) == expected, cls.msgname
        assert (vars(msg.get_header()), msg.get_payload(), msg.get_crc()) == state
        fast += codec_module._payload_values(cls) is not None
    assert fast > 250  # all but the classes with char fields take the codec's own path


def test_a_short_array_field_is_an_encode_error():
    """As with pymavlink's ``pack``: an array shorter than its wire length cannot be encoded."""
    msg = _estimate("zero")
    msg.covariance = [0.0] * 9
    with pytest.raises(EncodeError, match="TARGET_ESTIMATE"):
        Codec(1, 1).encode(msg)


def _reference_message_from_frame(cls, frame: bytearray, signed: bool, link_id):
    """The decoder the codec had before its constructor-argument fast paths: every class
    through the general layout, the attributes set one by one after construction."""
    payload_len, incompat, compat, seq, sysid, compid = frame[1:7]
    crc_end = 10 + payload_len
    values = cls.unpacker.unpack(bytes(frame[10:crc_end]).ljust(cls.unpacker.size, b"\0")[: cls.unpacker.size])
    msg = cls(*codec_module._arguments_by_layout(codec_module._field_layout(cls), values))
    msg._signed = False
    msg._msgbuf = frame
    msg._payload = frame[6:crc_end]
    msg._crc = frame[crc_end] | (frame[crc_end + 1] << 8)
    msg_id = frame[7] | (frame[8] << 8) | (frame[9] << 16)
    msg._header = MOD.MAVLink_header(msg_id, incompat, compat, payload_len, seq, sysid, compid)
    msg._signed = signed
    msg._link_id = link_id
    return msg


@pytest.mark.parametrize("trailing_zeros", [0, 5, 1000])
def test_decoded_messages_hold_the_reference_decoders_attributes_in_its_order(trailing_zeros):
    """Every attribute of every decoded message (fields, header, buffers, signing state), in
    the order the reference decoder leaves them, with the same types and values."""
    rng = np.random.default_rng(100 + trailing_zeros)
    for cls in MOD.mavlink_map.values():
        frame = bytearray(_random_frame(cls, rng, trailing_zeros))
        for signed, link_id in ((False, None), (True, 7)):
            try:
                expected = _reference_message_from_frame(cls, bytearray(frame), signed, link_id)
            except MOD.MAVError:  # random bytes a generated constructor refuses
                break
            got = codec_module._message_from_frame(MOD, cls, bytearray(frame), signed, link_id)
            assert [(k, type(v), repr(v)) for k, v in vars(got).items() if k != "_header"] == \
                [(k, type(v), repr(v)) for k, v in vars(expected).items() if k != "_header"], cls.msgname
            assert list(vars(got.get_header()).items()) == list(vars(expected.get_header()).items())


def test_array_argument_layouts_agree_with_the_general_layout():
    """The slicing itemgetter of number classes with arrays equals the general layout's result
    (arrays as lists, the same element values and order)."""
    with_arrays = [cls for cls in MOD.mavlink_map.values()
                   if isinstance(codec_module._constructor_arguments(cls), functools.partial)
                   and codec_module._constructor_arguments(cls).func is codec_module._arguments_with_arrays]
    assert MOD.MAVLink_target_estimate_message in with_arrays
    for cls in with_arrays:
        values = tuple(range(len(cls.unpacker.unpack(bytes(cls.unpacker.size)))))
        got = codec_module._constructor_arguments(cls)(values)
        expected = codec_module._arguments_by_layout(codec_module._field_layout(cls), values)
        assert [(type(a), a) for a in got] == [(type(a), a) for a in expected], cls.msgname


@pytest.mark.parametrize("with_fastcrc", [True, False])
def test_checksum_function_is_x25crc_closed_by_crc_extra(with_fastcrc):
    """The codec's checksum (fastcrc's mcrf4xx when the generated module has it, x25crc
    otherwise) equals ``x25crc(covered + bytes((crc_extra,))).crc`` on random and edge inputs."""
    module = types.ModuleType("dialect_without_fastcrc")
    module.x25crc, module.mcrf4xx = MOD.x25crc, None
    checksum = codec_module.checksum_function(MOD if with_fastcrc else module)
    assert MOD.mcrf4xx is not None  # pymavlink depends on fastcrc: the fast variant is the one used
    rng = np.random.default_rng(5)
    samples = [b"", b"\0", b"\xff" * 300] + [rng.integers(0, 256, rng.integers(1, 300), dtype=np.uint8).tobytes()
                                            for _ in range(200)]
    for i, covered in enumerate(samples):
        crc_extra = (i * 37) % 256
        expected = MOD.x25crc(covered + bytes((crc_extra,))).crc
        assert checksum(covered, crc_extra) == checksum(bytearray(covered), crc_extra) == expected


def test_feed_takes_bytes_bytearray_and_memoryview_alike():
    frames = b"".join(_valid_frame(i) for i in range(3))
    for data in (frames, bytearray(frames), memoryview(frames)):
        rx = Codec(2, 1)
        got = rx.feed(data[:25]) + rx.feed(data[25:], end_of_packet=True)
        assert [raw_bytes(m) for m in got] == [_valid_frame(i) for i in range(3)] and rx.buffered == 0


def test_whole_packet_fast_path_returns_and_counts_what_the_general_loop_does(monkeypatch):
    """Packets of one frame (every message), and packets that only look like one: bad CRC,
    unknown id, truncated, one byte too many, signed, unknown flags, MAVLink 1, garbage, empty."""
    rng = np.random.default_rng(8)
    packets = []
    for cls in MOD.mavlink_map.values():
        frame = _random_frame(cls, rng, int(rng.integers(0, 3)))
        packets += [frame, frame[:-1], frame + b"\0", frame[:-2] + bytes([frame[-2] ^ 1, frame[-1]])]
    base = _valid_frame(3)
    packets += [base[:2] + b"\x01" + base[3:], base[:2] + b"\x02" + base[3:], base[:7] + b"\xff\xff\xff" + base[10:],
                b"", b"\xfd", b"\xfe" + base[1:], rng.integers(0, 256, 40, dtype=np.uint8).tobytes(), base + base]
    fast, general = Codec(2, 1), Codec(2, 1)
    monkeypatch.setattr(general, "_single_frame", lambda packet: None)
    for packet in packets:
        got, expected = fast.feed(packet, end_of_packet=True), general.feed(packet, end_of_packet=True)
        assert [repr(sorted((k, repr(v)) for k, v in vars(m).items() if k != "_header")) for m in got] == \
            [repr(sorted((k, repr(v)) for k, v in vars(m).items() if k != "_header")) for m in expected]
        assert [vars(m.get_header()) for m in got] == [vars(m.get_header()) for m in expected]
        assert fast.stats == general.stats and fast.buffered == general.buffered == 0
    assert fast.stats.packets_ok > 250 and fast.stats.bad_crc > 250


def test_a_detection_without_a_target_id_is_the_golden_frame_with_ffff():
    """TARGET_DETECTION's target_id 65535 (a detector without identities, or a false alarm): the
    golden frame above with its uint16 id 07 00 become ff ff, and its CRC: the layout is unchanged."""
    from protocol import messages as M

    typed = M.TargetDetection(123.456789, 42, M.NO_TARGET, -12.5, 300.25, camera_id=1)
    frame = Codec(7, 1).encode(typed.to_mavlink()).hex()
    assert frame == "fd17000000070148ee0015cd5b07000000002a000000000048c100209643ffff01df4a"
    golden = GOLDEN_HEX["TARGET_DETECTION"]
    id_at = len(golden) - 10  # the id's 2 bytes, before camera_id (1 byte) and the CRC (2)
    assert golden[id_at:id_at + 4] == "0700"
    assert frame[:id_at] + "0700" + frame[id_at + 4:-4] == golden[:-4]


def test_an_estimate_with_a_track_id_is_the_golden_frame_and_its_two_bytes():
    """TARGET_ESTIMATE's extension track_id (0x1234) and the LOST flag (8): the golden frame with
    two more payload bytes (length 0x4b becomes 0x4d), its flags 03 become 0b, then 34 12 and the
    CRC. A track id of 0 is the golden frame itself (MAVLink 2 trims trailing zeros), so a sender
    before 0.3 and one that gives no track id look alike."""
    def estimate(flags, track_id):
        return MOD.MAVLink_target_estimate_message(
            20_000_000, 19_500_000, 3, 473977420, 85455940, 1.5, -2.25,
            [4.0, 0.5, 0.1, 0.0, 3.0, 0.0, 0.2, 1.0, 0.0, 0.75], flags, track_id)

    golden = GOLDEN_HEX["TARGET_ESTIMATE"]
    frame = Codec(7, 1).encode(estimate(11, 0x1234)).hex()
    assert frame == golden[:2] + "4d" + golden[4:-6] + "0b" + "3412" + "bbaa"
    assert Codec(7, 1).encode(estimate(3, 0)).hex() == golden
    first, decoded, again = _roundtrip(estimate(11, 0x1234))
    assert (decoded.track_id, decoded.flags) == (0x1234, 11) and again == first
