"""Real loopback UDP on OS-assigned ports: our links, and stock mavutil on either side."""

from __future__ import annotations

import time

import pytest

from protocol.codec import Codec, raw_bytes, sender
from protocol.dialect import mavlink_module, register_with_pymavlink
from protocol.tlog import TlogWriter, read_tlog
from protocol.udp_link import UdpLink

MOD = mavlink_module()
TIMEOUT_S = 5.0


def _det(i: int):
    return MOD.MAVLink_target_detection_message(i, i, 3, 1.5, -2.5, 0)


def _poll_until(link: UdpLink, count: int) -> list:
    """Poll (select waits for the datagram; no sleeping) until ``count`` messages or timeout."""
    got: list = []
    deadline = time.monotonic() + TIMEOUT_S
    while len(got) < count and time.monotonic() < deadline:
        got += link.poll(timeout_s=0.2)
    return got


@pytest.fixture
def pair():
    a = UdpLink(Codec(1, 1))
    b = UdpLink(Codec(2, 1))
    yield a, b
    a.close()
    b.close()


def test_os_assigned_ports(pair):
    a, b = pair
    assert a.address[0] == "127.0.0.1" and a.address[1] > 0 and a.address != b.address


def test_exchange_learns_peers_and_broadcasts(pair):
    a, b = pair
    frame = a.send(_det(1), b.address)
    ((msg, addr),) = _poll_until(b, 1)
    assert raw_bytes(msg) == frame and addr == a.address and sender(msg) == (1, 1)
    assert b.peers == [a.address]  # learned from the valid packet, like SITL
    b.broadcast(_det(2))
    ((reply, _),) = _poll_until(a, 1)
    assert reply.time_usec == 2 and sender(reply) == (2, 1)


def test_garbage_datagram_is_counted_and_the_next_one_decoded(pair):
    a, b = pair
    a.send(b"\xfd\xff\x00garbage", b.address)
    a.send(_det(7), b.address)
    ((msg, _),) = _poll_until(b, 1)
    assert msg.time_usec == 7
    assert b.codec.stats.malformed + b.codec.stats.bytes_skipped > 0
    assert b.datagrams_received == 2


def test_signed_exchange(signed_codec):
    with UdpLink(signed_codec(1)) as a, UdpLink(signed_codec(2)) as b:
        a.add_peer(b.address)
        a.broadcast(_det(3))
        ((msg, _),) = _poll_until(b, 1)
        assert msg.get_signed()
    assert a.closed and b.closed


def test_tlog_records_sent_and_received(tmp_path):
    ticks = iter(range(1_000_000, 2_000_000, 1000))
    with TlogWriter(tmp_path / "a.tlog") as tlog_a, TlogWriter(tmp_path / "b.tlog") as tlog_b:
        with UdpLink(Codec(1, 1), tlog=tlog_a, clock_us=lambda: next(ticks)) as a, \
                UdpLink(Codec(2, 1), tlog=tlog_b) as b:
            sent = a.send(_det(1), b.address)
            _poll_until(b, 1)
            b.send(_det(2), a.address)
            ((back, _),) = _poll_until(a, 1)
    records = list(read_tlog(tmp_path / "a.tlog"))
    assert [raw for _, raw in records] == [sent, raw_bytes(back)]
    assert [t for t, _ in records] == [1_000_000, 1_001_000]
    assert len(list(read_tlog(tmp_path / "b.tlog"))) == 2


def test_closed_link_refuses_io():
    link = UdpLink(Codec(1, 1))
    link.close()
    link.close()
    with pytest.raises(ValueError, match="closed"):
        link.poll(0.0)


def test_stock_mavutil_udpin_decodes_our_custom_message():
    mavutil = register_with_pymavlink()
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=250)
    try:
        port = conn.port.getsockname()[1]
        with UdpLink(Codec(7, 1)) as link:
            frame = link.send(MOD.MAVLink_target_estimate_message(5, 4, 9, 473977420, 85455940, 1.0, -1.0, [2.0] * 10, 1),
                              ("127.0.0.1", port))
            msg = conn.recv_match(type="TARGET_ESTIMATE", blocking=True, timeout=TIMEOUT_S)
    finally:
        conn.close()
    assert msg is not None and msg.target_id == 9 and msg.lat == 473977420
    assert raw_bytes(msg) == frame and msg.get_srcSystem() == 7


def test_stock_mavutil_udpout_sends_mavlink2_we_decode():
    mavutil = register_with_pymavlink()
    with UdpLink(Codec(1, 1)) as link:
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{link.address[1]}", source_system=42, source_component=1)
        try:
            conn.mav.path_claim_send(1_000_000, 3, 4, 12.5, 0, 5, 473977420, 85455940)
            conn.mav.heartbeat_send(MOD.MAV_TYPE_GCS, MOD.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            got = _poll_until(link, 2)
        finally:
            conn.close()
    assert [m.get_type() for m, _ in got] == ["PATH_CLAIM", "HEARTBEAT"]
    claim = got[0][0]
    assert (claim.epoch, claim.target_id, claim.cost, sender(claim)) == (3, 4, 12.5, (42, 1))
    assert link.codec.stats.mavlink1_dropped == 0
