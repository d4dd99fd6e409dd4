"""Tlogs: our writer, our readers, and stock pymavlink reading what we wrote."""

from __future__ import annotations

import os

import pytest

from protocol.codec import Codec, raw_bytes
from protocol.dialect import mavlink_module, register_with_pymavlink
from protocol.tlog import TlogWriter, read_tlog, read_tlog_messages

MOD = mavlink_module()
T0_US = 1_700_000_000_000_000  # a Unix time in microseconds, like a live run


def _frames(n: int = 12, codec: Codec | None = None) -> list[bytes]:
    codec = codec or Codec(3, 1)
    out = []
    for i in range(n):
        if i % 3 == 0:
            msg = codec.mav.heartbeat_encode(MOD.MAV_TYPE_FIXED_WING, 3, 0, 0, 4)
        elif i % 3 == 1:
            msg = MOD.MAVLink_target_estimate_message(i, 0, i, 473977420 + i, 85455940, 1.0, 2.0, [1.0] * 10, 1)
        else:
            msg = MOD.MAVLink_gimbal_claim_message(i, i, 0.5, 1, -30.0, 10.0, 1, [1] + [65535] * 15, [99.0] + [0.0] * 15)
        out.append(codec.encode(msg))
    return out


def _write(path, frames, t0=T0_US, step=100_000):
    times = [t0 + i * step for i in range(len(frames))]
    with TlogWriter(path) as tlog:
        for t, frame in zip(times, frames):
            tlog.write(t, frame)
    return times


def _stock_messages(path):
    mavutil = register_with_pymavlink()  # before opening: the reader uses the global dialect
    conn = mavutil.mavlink_connection(str(path))
    try:
        out = []
        while (msg := conn.recv_match(blocking=False)) is not None:
            out.append(msg)
        return out
    finally:
        conn.close()


def test_our_reader_reads_back_what_we_wrote(tmp_path):
    frames = _frames()
    times = _write(tmp_path / "a.tlog", frames)
    reader = read_tlog(tmp_path / "a.tlog")
    assert list(reader) == list(zip(times, frames))
    assert reader.records == len(frames) and reader.trailing_bytes == 0


def test_stock_pymavlink_reads_our_tlog_same_messages_order_and_times(tmp_path):
    frames = _frames()
    times = _write(tmp_path / "a.tlog", frames)
    msgs = [m for m in _stock_messages(tmp_path / "a.tlog") if m.get_type() != "BAD_DATA"]
    assert [raw_bytes(m) for m in msgs] == frames
    assert [m.get_type() for m in msgs][:3] == ["HEARTBEAT", "TARGET_ESTIMATE", "GIMBAL_CLAIM"]
    assert [m._timestamp for m in msgs] == pytest.approx([t * 1e-6 for t in times], abs=1e-6)


def test_truncated_tlog_reads_to_the_break(tmp_path):
    frames = _frames()
    _write(tmp_path / "t.tlog", frames)
    data = (tmp_path / "t.tlog").read_bytes()
    (tmp_path / "t.tlog").write_bytes(data[:-7])
    reader = read_tlog(tmp_path / "t.tlog")
    got = list(reader)
    assert [raw for _, raw in got] == frames[:-1]
    assert reader.trailing_bytes == 8 + len(frames[-1]) - 7
    stock = [m for m in _stock_messages(tmp_path / "t.tlog") if m.get_type() != "BAD_DATA"]
    assert [raw_bytes(m) for m in stock] == frames[:-1]  # and no exception


@pytest.mark.parametrize("cut", [1, 5, 8, 9, 12])
def test_reader_tolerates_any_cut_of_the_last_record(tmp_path, cut):
    frames = _frames(2)
    _write(tmp_path / "c.tlog", frames)
    data = (tmp_path / "c.tlog").read_bytes()
    first_len = 8 + len(frames[0])
    (tmp_path / "c.tlog").write_bytes(data[: first_len + cut])
    reader = read_tlog(tmp_path / "c.tlog")
    assert [raw for _, raw in reader] == frames[:1] and reader.trailing_bytes == cut


def test_corrupt_record_stops_the_reader(tmp_path):
    _write(tmp_path / "x.tlog", _frames(3))
    data = bytearray((tmp_path / "x.tlog").read_bytes())
    second = 8 + len(_frames(3)[0])
    data[second + 8] = 0x00  # not a MAVLink start byte
    (tmp_path / "x.tlog").write_bytes(bytes(data))
    reader = read_tlog(tmp_path / "x.tlog")
    assert len(list(reader)) == 1 and reader.trailing_bytes == len(data) - second


def test_decoding_reader_feeds_a_codec(tmp_path, signed_codec):
    tx = signed_codec(3)
    frames = _frames(6, tx)
    times = _write(tmp_path / "s.tlog", frames, t0=0, step=50_000)  # lockstep: simulated time
    rx = signed_codec(9)
    decoded = list(read_tlog_messages(tmp_path / "s.tlog", rx))
    assert [t for t, _ in decoded] == times
    assert [raw_bytes(m) for _, m in decoded] == frames and all(m.get_signed() for _, m in decoded)


def test_writer_flushes_by_record_time_and_on_close(tmp_path):
    path = tmp_path / "f.tlog"
    frame = _frames(1)[0]
    record = 8 + len(frame)
    tlog = TlogWriter(path, flush_interval_s=1.0)
    tlog.write(T0_US, frame)  # first record is flushed at once
    tlog.write(T0_US + 500_000, frame)
    assert os.path.getsize(path) == record
    tlog.write(T0_US + 1_000_000, frame)  # a second of record time has passed
    assert os.path.getsize(path) == 3 * record
    tlog.write(T0_US + 1_200_000, frame)
    assert os.path.getsize(path) == 3 * record
    tlog.close()
    tlog.close()
    assert os.path.getsize(path) == 4 * record and tlog.closed and tlog.records_written == 4
    with pytest.raises(ValueError, match="closed"):
        tlog.write(T0_US, frame)


def test_writer_rejects_bad_times(tmp_path):
    with TlogWriter(tmp_path / "b.tlog") as tlog, pytest.raises(ValueError):
        tlog.write(-1, b"\xfd")
