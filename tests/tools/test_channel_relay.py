"""The live radio relay of `cooptrack run` through a lossy channel, on real loopback sockets."""

import json
import math
import select
import socket
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from protocol.dialect import register_with_pymavlink
from tests.support import cli_status
from tools.channel import DelayLine, RadioChannel
from tools.relay import flush, forward
from tools.run_cmd import _udp_socket


@pytest.fixture
def sockets():
    relay, a, b = _udp_socket(), _udp_socket(), _udp_socket()
    yield relay, a, b
    for s in (relay, a, b):
        s.close()


def _drain(sock: socket.socket, wait_s: float = 0.2) -> list[bytes]:
    out = []
    while select.select([sock], [], [], wait_s)[0]:
        out.append(sock.recv(65535))
    return out


def _relay_until(relay, trackers, channel, delayed, now_s, offered):
    """Forward until the relay has read ``offered`` datagrams in all."""
    while (channel.offered if channel else 0) < offered:
        assert select.select([relay], [], [], 2.0)[0], "the relay heard nothing"
        forward(relay, trackers, channel, delayed, now_s)


def _join(relay, a, b) -> set:
    """Both trackers say hello through a perfect relay (b hears a's second hello)."""
    trackers: set = set()
    for sock in (a, b, a):
        sock.sendto(b"hello", relay.getsockname())
        assert select.select([relay], [], [], 2.0)[0]
        forward(relay, trackers)
    assert _drain(b) == [b"hello"] and _drain(a) == [b"hello"]
    return trackers


def test_relay_drops_packets_at_the_channel_rate(sockets):
    relay, a, b = sockets
    trackers = _join(relay, a, b)
    channel = RadioChannel(0.4, 0.0, 0.0, math.inf, np.random.default_rng([1, 5]))
    delayed, received, n = DelayLine(), [], 600
    for batch in range(0, n, 30):  # batches, so no socket buffer overflows
        for i in range(batch, batch + 30):
            a.sendto(i.to_bytes(2, "big"), relay.getsockname())
        _relay_until(relay, trackers, channel, delayed, 0.0, batch + 30)
        received += _drain(b, 0.05)
    assert channel.offered == n and len(received) == channel.delivered and len(delayed) == 0
    low, high = stats.binom.interval(0.999, n, 0.6)
    assert low <= len(received) <= high
    assert _drain(a, 0.05) == []  # nothing is echoed to the sender


def test_relay_holds_delayed_packets_until_due(sockets):
    relay, a, b = sockets
    trackers = _join(relay, a, b)
    channel = RadioChannel(0.0, 0.5, 0.0, math.inf, np.random.default_rng([2, 5]))
    delayed = DelayLine()
    a.sendto(b"late", relay.getsockname())
    _relay_until(relay, trackers, channel, delayed, 10.0, 1)
    assert _drain(b, 0.1) == [] and delayed.next_due() == pytest.approx(10.5)
    flush(relay, delayed, 10.4)
    assert _drain(b, 0.1) == []
    flush(relay, delayed, 10.5)
    assert _drain(b) == [b"late"] and len(delayed) == 0


def test_relay_with_total_loss_forwards_nothing(sockets):
    relay, a, b = sockets
    trackers = _join(relay, a, b)
    channel = RadioChannel(1.0, 0.0, 0.0, math.inf, np.random.default_rng([3, 5]))
    for _ in range(20):
        b.sendto(b"x", relay.getsockname())
    _relay_until(relay, trackers, channel, DelayLine(), 0.0, 20)
    assert _drain(a) == []


@pytest.mark.parametrize(("flag", "value", "allowed"), [
    ("--loss", "1.5", "a probability from 0 to 1"),
    ("--latency-ms", "-1", "a number from 0 to 60000 ms"),
    ("--jitter-ms", "nan", "a number from 0 to 60000 ms"),
])
def test_run_refuses_a_bad_radio_flag_by_name(tmp_path, capsys, flag, value, allowed):
    assert cli_status(["run", "--out", str(tmp_path), "--quiet", flag, value]) == 2
    assert f"argument {flag}: must be {allowed}, got '{value}'" in capsys.readouterr().err
    assert not tmp_path.joinpath("team.key").exists()


@pytest.mark.slow
def test_live_run_over_a_dead_radio_hears_no_peer(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "tools.cli", "run", "--out", str(tmp_path), "--quiet", "--duration", "12",
         "--speedup", "4", "--seed", "3", "--loss", "1", "--latency-ms", "20"],
        capture_output=True, text=True, timeout=120, check=False,
    )
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "summary.json").read_text())["runs"] == 1
    mavutil = register_with_pymavlink()
    for sysid in (1, 2):
        conn = mavutil.mavlink_connection(str(tmp_path / f"tracker{sysid}.tlog"))
        estimates_from = set()
        while (msg := conn.recv_match()) is not None:
            if msg.get_type() == "TARGET_ESTIMATE":
                estimates_from.add(msg.get_srcSystem())
        conn.close()
        assert estimates_from == {sysid}  # its own estimates only: the relay dropped every peer packet
