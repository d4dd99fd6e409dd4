"""Signing with real processes on OS-assigned UDP ports: ``cooptrack keygen``, a keyed tracker's
team link (unsigned, wrongly signed, replayed and far-future forged packets), a restarted peer, and
a keyed vehicle that obeys only signed commands.

The tracker needs a vehicle for its clock to run (its time is the vehicle's telemetry time), so the
tracker tests start a keyed ``cooptrack vehicle`` too. The test process is the tracker's fake team
peer (our codec) and its monitor (``--monitor``), where TRACKER_STATUS is read.
"""

from __future__ import annotations

import math
import re
import select
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from protocol.codec import Codec
from protocol.dialect import mavlink_module
from protocol.signing import MAX_TIMESTAMP, SigningConfig, wall_clock_timestamp
from tools import cli
from tests.support import REPO, CooptrackProcess, cue_file

pytestmark = pytest.mark.slow
SPEEDUP = "4"
PEER = (2, 191)  # the fake team peer speaks as tracker 2


# ---------------------------------------------------------------- helpers
Process = CooptrackProcess


class Peer:
    """A UDP socket with its own codec: a fake team peer, a monitor or a ground station."""

    def __init__(self, codec: Codec) -> None:
        self.codec = codec
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.address = self.sock.getsockname()

    def send(self, frame: bytes, port: int) -> None:
        self.sock.sendto(frame, ("127.0.0.1", port))

    def wait_for(self, predicate, timeout_s: float = 20.0):
        """The first message received for which ``predicate`` holds (AssertionError on timeout)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.sock], [], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                break
            data, _ = self.sock.recvfrom(65535)
            for msg in self.codec.feed(data, end_of_packet=True):
                if predicate(msg):
                    return msg
        raise AssertionError("expected message not received")

    def close(self) -> None:
        self.sock.close()


def _signed(sysid: int, compid: int, key: bytes, link_id: int, clock=wall_clock_timestamp, **kw) -> Codec:
    return Codec(sysid, compid, SigningConfig(key=key, link_id=link_id, timestamp_source=clock, **kw))


def _status_from(sysid: int):
    return lambda m: m.get_type() == "TRACKER_STATUS" and m.get_srcSystem() == sysid


@pytest.fixture
def key_file(tmp_path) -> Path:
    path = tmp_path / "team.key"
    assert cli.main(["keygen", str(path)]) == 0
    return path


@pytest.fixture
def other_key_file(tmp_path) -> Path:
    path = tmp_path / "other.key"
    assert cli.main(["keygen", str(path)]) == 0
    return path


# ---------------------------------------------------------------- keygen
def test_keygen_writes_a_private_random_key(tmp_path, capsys):
    a, b = tmp_path / "a.key", tmp_path / "b.key"
    assert cli.main(["keygen", str(a)]) == 0 and cli.main(["keygen", str(b)]) == 0
    assert "32-byte" in capsys.readouterr().out
    assert len(a.read_bytes()) == 32 and a.read_bytes() != b.read_bytes()
    assert stat.S_IMODE(a.stat().st_mode) == 0o600


def test_keygen_refuses_to_overwrite_without_force(tmp_path, capsys):
    path = tmp_path / "team.key"
    assert cli.main(["keygen", str(path)]) == 0
    first = path.read_bytes()
    assert cli.main(["keygen", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "already exists" in err and "--force" in err and "Traceback" not in err
    assert path.read_bytes() == first
    assert cli.main(["keygen", "--force", str(path)]) == 0
    assert path.read_bytes() != first and stat.S_IMODE(path.stat().st_mode) == 0o600


@pytest.mark.parametrize("where", ["missing/dir/team.key", "."])
def test_keygen_bad_path_is_a_clear_error(tmp_path, capsys, where):
    path = tmp_path / where
    assert cli.main(["keygen", str(path)]) == 2
    err = capsys.readouterr().err
    assert "cooptrack keygen: error:" in err and str(path) in err and "Traceback" not in err


def test_keygen_key_is_what_the_runners_load(key_file):
    from tools.runtime import load_key_file

    assert len(load_key_file(key_file)) == 32


# ---------------------------------------------------------------- the tracker's signed team link
@pytest.fixture
def keyed_team(tmp_path, key_file):
    """A keyed vehicle and its keyed tracker (``--vehicle-signed``); the test is monitor and peer."""
    key = key_file.read_bytes()
    monitor = Peer(Codec(250, 1))  # unkeyed: takes the tracker's signed frames unverified
    peer_rx = Peer(_signed(*PEER, key, 1, require_signed=True))
    procs = []
    try:
        vehicle = Process(tmp_path, "vehicle", "vehicle", "--sysid", "1", "--listen", "127.0.0.1:0",
                          "--speedup", SPEEDUP, "--key-file", str(key_file))
        procs.append(vehicle)

        def start_tracker(name="tracker"):
            tracker = Process(tmp_path, name, "-v", "tracker", "--sysid", "1",
                              "--vehicle", f"127.0.0.1:{vehicle.port}", "--speedup", SPEEDUP,
                              "--key-file", str(key_file), "--vehicle-signed",
                              "--team-peer", f"127.0.0.1:{peer_rx.address[1]}",
                              "--monitor", f"127.0.0.1:{monitor.address[1]}", "--cue", str(cue_file(tmp_path)))
            procs.append(tracker)
            return tracker

        yield key_file, start_tracker, monitor, peer_rx
    finally:
        for p in reversed(procs):
            p.stop()
        monitor.close()
        peer_rx.close()


def test_signed_team_link_rejects_and_counts_bad_packets(keyed_team, other_key_file):
    key_file, start_tracker, monitor, peer_rx = keyed_team
    key = key_file.read_bytes()
    tracker = start_tracker()
    first = monitor.wait_for(lambda m: _status_from(1)(m) and m.vehicle_ok == 1)
    assert first.rejected_signature == 0
    mav = mavlink_module()

    def heartbeat():
        return mav.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)

    attacker = Peer(Codec(*PEER))
    try:
        unsigned = Codec(*PEER)
        wrong = _signed(*PEER, other_key_file.read_bytes(), 1)
        # a forged frame for the legitimate peer's stream with a far-future timestamp
        forged = _signed(*PEER, other_key_file.read_bytes(), 1, clock=lambda: MAX_TIMESTAMP - 1000)
        for codec, n in ((unsigned, 3), (wrong, 4), (forged, 1)):
            for _ in range(n):
                attacker.send(codec.encode(heartbeat()), tracker.port)
        legit = _signed(*PEER, key, 1)
        sent = [legit.encode(heartbeat()) for _ in range(5)]
        for frame in sent:
            attacker.send(frame, tracker.port)
        for frame in sent:  # replayed captures
            attacker.send(frame, tracker.port)
        status = monitor.wait_for(lambda m: _status_from(1)(m) and m.rejected_signature >= 13)
        assert status.rejected_signature == 3 + 4 + 1 + 5
        assert status.packets_received == 5  # the forged frame did not lock the real stream out

        # a restarted peer: a new process with the same key, its timestamps from the wall clock
        script = ("import socket,sys\n"
                  "from protocol.codec import Codec\n"
                  "from protocol.signing import SigningConfig, wall_clock_timestamp\n"
                  "c = Codec(2, 191, SigningConfig(open(sys.argv[1], 'rb').read(), 1, wall_clock_timestamp))\n"
                  "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
                  "for _ in range(4): s.sendto(c.encode(c.mav.heartbeat_encode(18, 8, 0, 0, 4, 3)), "
                  "('127.0.0.1', int(sys.argv[2])))\n")
        subprocess.run([sys.executable, "-c", script, str(key_file), str(tracker.port)],
                       cwd=REPO, check=True, timeout=30)
        status = monitor.wait_for(lambda m: _status_from(1)(m) and m.packets_received >= 9)
        assert status.packets_received == 9 and status.rejected_signature == 13
    finally:
        attacker.close()
    # the tracker's own team traffic is signed with the key (the peer requires it)
    assert _status_from(1)(peer_rx.wait_for(_status_from(1)))
    assert peer_rx.codec.stats.rejected_signature == 0 and peer_rx.codec.stats.rejected_unsigned == 0
    assert tracker.stop() == 0


def test_restarted_tracker_is_accepted_by_its_peer(keyed_team):
    _, start_tracker, _, peer_rx = keyed_team
    first = start_tracker("tracker_a")
    peer_rx.wait_for(_status_from(1))
    assert first.stop() == 0
    second = start_tracker("tracker_b")  # new process, same key, same sysid and link id
    accepted_before = peer_rx.codec.stats.packets_ok
    peer_rx.wait_for(_status_from(1))
    assert peer_rx.codec.stats.packets_ok > accepted_before
    assert peer_rx.codec.stats.rejected_replay == 0 and peer_rx.codec.stats.rejected_signature == 0
    assert second.proc.poll() is None


def test_vehicle_signed_tracker_ignores_an_unkeyed_vehicle(tmp_path, key_file):
    monitor = Peer(Codec(250, 1))
    vehicle = Process(tmp_path, "vehicle", "vehicle", "--sysid", "1", "--listen", "127.0.0.1:0",
                      "--speedup", SPEEDUP)  # no key: unsigned telemetry
    try:
        tracker = Process(tmp_path, "tracker", "-v", "tracker", "--sysid", "1",
                          "--vehicle", f"127.0.0.1:{vehicle.port}", "--speedup", SPEEDUP,
                          "--key-file", str(key_file), "--vehicle-signed", "--duration", "1",
                          "--monitor", f"127.0.0.1:{monitor.address[1]}", "--cue", str(cue_file(tmp_path)))
        try:
            status = monitor.wait_for(_status_from(1))
            assert status.vehicle_ok == 0
            time.sleep(1.5)
        finally:
            tracker.stop()
        assert re.search(r"vehicle codec \{[^}]*'rejected_unsigned': [1-9]", tracker.stderr())
    finally:
        vehicle.stop()
        monitor.close()


def test_vehicle_signed_needs_a_key(capsys, tmp_path):
    assert cli.main(["tracker", "--sysid", "1", "--vehicle", "127.0.0.1:9", "--vehicle-signed",
                     "--cue", str(cue_file(tmp_path))]) == 2
    assert "--vehicle-signed needs --key-file" in capsys.readouterr().err


# ---------------------------------------------------------------- a keyed vehicle
def test_keyed_vehicle_obeys_only_signed_commands(tmp_path, key_file, other_key_file):
    key = key_file.read_bytes()
    mav = mavlink_module()
    vehicle = Process(tmp_path, "vehicle", "-v", "vehicle", "--sysid", "3", "--listen", "127.0.0.1:0",
                      "--speedup", SPEEDUP, "--key-file", str(key_file))
    # the ground station verifies that everything the vehicle sends is signed with the key
    gcs = Peer(_signed(255, 190, key, 0, require_signed=True))
    unsigned, wrong, signed = Codec(255, 190), _signed(255, 190, other_key_file.read_bytes(), 0), gcs.codec
    from_vehicle = lambda kind: lambda m: m.get_type() == kind and m.get_srcSystem() == 3
    try:
        gcs.send(unsigned.encode(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)), vehicle.port)
        assert gcs.wait_for(from_vehicle("HEARTBEAT")).custom_mode == 12  # watched without the key
        lat, lon = 407608000 + 20000, -1118910000  # 220 m north of the scenario origin
        reposition = lambda: mav.MAVLink_command_int_message(
            3, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_DO_REPOSITION, 0, 0, -1.0,
            float(mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE), 80.0, math.nan, lat, lon, 100.0)
        gcs.send(unsigned.encode(reposition()), vehicle.port)
        assert gcs.wait_for(from_vehicle("COMMAND_ACK")).result == mav.MAV_RESULT_DENIED
        assert "refused" in gcs.wait_for(from_vehicle("STATUSTEXT")).text
        gcs.send(wrong.encode(reposition()), vehicle.port)
        hb = gcs.wait_for(lambda m: from_vehicle("SYS_STATUS")(m) and m.errors_comm >= 2)
        assert hb.errors_comm == 2  # one refused unsigned, one bad signature
        assert gcs.wait_for(from_vehicle("HEARTBEAT")).custom_mode == 12  # still LOITER
        gcs.send(signed.encode(reposition()), vehicle.port)
        assert gcs.wait_for(from_vehicle("COMMAND_ACK")).result == mav.MAV_RESULT_ACCEPTED
        assert gcs.wait_for(from_vehicle("HEARTBEAT")).custom_mode == 15  # GUIDED
        assert gcs.codec.stats.rejected_unsigned == 0 and gcs.codec.stats.rejected_signature == 0
    finally:
        assert vehicle.stop() == 0
        gcs.close()
    log = vehicle.stderr()
    assert "'unsigned_refused': 1" in log and "'rejected_signature': 1" in log
    assert "'commands_accepted': 1" in log
