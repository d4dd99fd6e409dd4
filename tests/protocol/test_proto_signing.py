"""MAVLink 2 signing: round trip, rejection counters, replay, and the forged-timestamp lockout."""

from __future__ import annotations

import hashlib

import pytest

from protocol import signing
from protocol.codec import Codec, is_signed
from protocol.dialect import mavlink_module

MOD = mavlink_module()


def _det(i: int = 0):
    return MOD.MAVLink_target_detection_message(i, i, 1, 1.0, 2.0, 0)


def test_signed_round_trip(signed_codec, clock):
    tx, rx = signed_codec(1, link_id=3), signed_codec(2)
    frame = tx.encode(_det(5))
    assert frame[0] == 0xFD and frame[2] & 0x01 and len(frame) == 10 + frame[1] + 2 + 13
    link_id, ts, _ = signing.split_signature(frame)
    assert link_id == 3 and ts == clock.ticks
    (msg,) = rx.feed(frame)
    assert is_signed(msg) and msg.get_link_id() == 3 and msg.time_usec == 5
    assert rx.stats.packets_ok == 1 and rx.stats.rejected_signature == 0


def test_signature_matches_pymavlink_and_the_spec(clock, key):
    tx = Codec(1, 1, signing.SigningConfig(key, 2, clock))
    ours = tx.encode(_det(1))
    mav = MOD.MAVLink(None, 1, 1)  # pymavlink's independent signer with the same state
    mav.signing.secret_key, mav.signing.link_id = key, 2
    mav.signing.sign_outgoing, mav.signing.timestamp = True, clock.ticks
    assert ours == _det(1).pack(mav)
    expected = hashlib.sha256(key + ours[:-6]).digest()[:6]  # SHA-256(key | frame..timestamp)[:6]
    assert ours[-6:] == expected


def test_outgoing_timestamps_are_monotonic_and_track_the_clock(signed_codec, clock):
    tx = signed_codec(1)
    stamps = [signing.split_signature(tx.encode(_det()))[1] for _ in range(3)]
    assert stamps == [clock.ticks, clock.ticks + 1, clock.ticks + 2]
    clock.ticks += 1000
    assert signing.split_signature(tx.encode(_det()))[1] == clock.ticks
    clock.ticks -= 5000  # clock stepped back: still strictly increasing
    assert signing.split_signature(tx.encode(_det()))[1] == clock.ticks + 5000 + 1


def test_wrong_key_rejected_and_counted(signed_codec, other_key):
    rx = signed_codec(2)
    assert rx.feed(signed_codec(1, key=other_key).encode(_det())) == []
    assert rx.stats.rejected_signature == 1 and rx.stats.packets_ok == 0


def test_unsigned_rejected_when_required_and_accepted_when_optional(signed_codec):
    frame = Codec(1, 1).encode(_det())
    strict = signed_codec(2)
    assert strict.feed(frame) == [] and strict.stats.rejected_unsigned == 1
    lax = signed_codec(3, require_signed=False)
    (msg,) = lax.feed(frame)
    assert not is_signed(msg) and lax.stats.accepted_unsigned == 1


def test_allow_unsigned_callback_admits_selected_ids(signed_codec):
    rx = signed_codec(2, allow_unsigned=lambda msg_id: msg_id == MOD.MAVLINK_MSG_ID_RADIO_STATUS)
    plain = Codec(1, 1)
    radio = plain.encode(plain.mav.radio_status_encode(1, 2, 3, 4, 5, 6, 7))
    assert [m.get_type() for m in rx.feed(radio + plain.encode(_det()))] == ["RADIO_STATUS"]
    assert rx.stats.rejected_unsigned == 1


def test_replayed_frame_rejected(signed_codec):
    tx, rx = signed_codec(1), signed_codec(2)
    frame = tx.encode(_det())
    assert len(rx.feed(frame)) == 1
    assert rx.feed(frame) == [] and rx.stats.rejected_replay == 1
    assert len(rx.feed(tx.encode(_det()))) == 1


def test_streams_are_separate_per_sysid_compid_link(signed_codec):
    rx = signed_codec(9)
    a, b, c = signed_codec(1), signed_codec(2), signed_codec(1, link_id=1)
    frames = [a.encode(_det()), b.encode(_det()), c.encode(_det())]  # all with the same timestamp
    assert sum(len(rx.feed(f)) for f in frames) == 3


def test_new_stream_far_behind_the_local_clock_is_rejected(signed_codec, clock):
    old = signed_codec(1).encode(_det())
    clock.ticks += 2 * signing.NEW_STREAM_WINDOW_TICKS
    rx = signed_codec(2)
    assert rx.feed(old) == [] and rx.stats.rejected_replay == 1


def _forge_far_future(frame: bytes) -> bytes:
    """Same frame, timestamp pushed to the 48-bit maximum, garbage signature."""
    return frame[:-12] + signing.MAX_TIMESTAMP.to_bytes(6, "little") + b"\x00" * 6


def test_forged_far_future_timestamp_does_not_lock_out_the_real_stream(signed_codec):
    tx, rx = signed_codec(1), signed_codec(2)
    assert len(rx.feed(tx.encode(_det(1)))) == 1
    assert rx.feed(_forge_far_future(tx.encode(_det(2)))) == []
    assert rx.stats.rejected_signature == 1
    assert [m.time_usec for m in rx.feed(tx.encode(_det(3)))] == [3]  # still accepted


def test_pymavlink_itself_is_locked_out_by_the_same_forgery(signed_codec, key, clock):
    """The behaviour we avoid: pymavlink records the timestamp before checking the signature."""
    tx = signed_codec(1)
    mav = MOD.MAVLink(None, 2, 1)
    mav.signing.secret_key, mav.signing.timestamp = key, clock.ticks
    mav.robust_parsing = True
    assert mav.parse_buffer(tx.encode(_det(1)))[0].get_type() == "TARGET_DETECTION"
    assert mav.parse_buffer(_forge_far_future(tx.encode(_det(2))))[0].get_type() == "BAD_DATA"
    after = mav.parse_buffer(tx.encode(_det(3)))
    assert after[0].get_type() == "BAD_DATA"  # the genuine frame is now refused as "old"


def test_signed_frames_without_a_key_are_accepted_unverified(signed_codec):
    rx = Codec(2, 1)
    (msg,) = rx.feed(signed_codec(1).encode(_det()))
    assert not is_signed(msg) and rx.stats.signed_unverified == 1


@pytest.mark.parametrize("bad", ["a" * 32, b"short", bytes(33), 12345])
def test_key_must_be_exactly_32_bytes(bad, clock):
    with pytest.raises(ValueError, match="32 bytes"):
        signing.SigningConfig(bad, 0, clock)


@pytest.mark.parametrize("link_id", [-1, 256])
def test_link_id_range(link_id, clock, key):
    with pytest.raises(ValueError, match="link_id"):
        signing.SigningConfig(key, link_id, clock)


def test_repr_hides_the_key(key, clock):
    assert key.hex() not in repr(signing.SigningConfig(key, 0, clock))


def test_wall_clock_timestamp():
    assert signing.unix_to_signing_timestamp(signing.SIGNING_EPOCH_UNIX_S + 1.5) == 150_000
    assert signing.unix_to_signing_timestamp(0) == 0
    now = signing.wall_clock_timestamp()
    assert 10 * 365 * 86400 * signing.TICKS_PER_S < now < signing.MAX_TIMESTAMP
