"""Crash and restart: kill -9 one tracker of a live team, start it again, watch it recover.

Real processes on OS-assigned ports: two vehicles, two trackers peering directly on a signed team
link. Tracker 1 is killed at about t = 20 s; its vehicle falls back to LOITER once it has had no
command for its failsafe time; a new tracker 1 (same key) rejoins, and its estimates of every
target its peer is watching match the peer's within seconds (Algorithm 1 adopts the peer's
better estimates). Both of
tracker 1's tlogs read back to their last complete record.
"""

import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from protocol.codec import Codec
from protocol.dialect import mavlink_module
from protocol.messages import TargetEstimate
from protocol.tlog import read_tlog
from protocol.units import GeoOrigin
from mission.scenario import load_scenario
from tests.support import cue_file

pytestmark = pytest.mark.slow

SPEEDUP = 2.0
MAV = mavlink_module()
ARDUPLANE_GUIDED, ARDUPLANE_LOITER = 15, 12


def _spawn(tmp: Path, name: str, *argv: str, stdin=None) -> tuple[subprocess.Popen, int]:
    err = open(tmp / f"{name}.err", "w")
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", *argv], stdout=subprocess.PIPE,
                            stderr=err, stdin=stdin, text=True)
    err.close()
    ready, _, _ = select.select([proc.stdout], [], [], 30.0)
    line = proc.stdout.readline() if ready else ""
    assert "listening on" in line, (name, line, (tmp / f"{name}.err").read_text())
    return proc, int(line.strip().rsplit(":", 1)[1])


class Listener:
    """A UDP socket that decodes (without verifying) what it receives."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.codec = Codec(255, 190)

    def drain(self, seconds: float):
        deadline, out = time.monotonic() + seconds, []
        while (left := deadline - time.monotonic()) > 0:
            ready, _, _ = select.select([self.sock], [], [], left)
            if ready:
                data, _ = self.sock.recvfrom(65535)
                out += self.codec.feed(data, end_of_packet=True)
        return out


def _latest_estimates(msgs, origin):
    latest: dict[tuple[int, int], TargetEstimate] = {}
    for m in msgs:
        if m.get_type() == "TARGET_ESTIMATE":
            latest[(m.get_srcSystem(), m.target_id)] = TargetEstimate.from_mavlink(m, origin)
    return latest


def test_killed_tracker_rejoins_and_recovers(tmp_path):
    scenario = load_scenario()
    o = scenario.origin
    origin = GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m)
    key = tmp_path / "team.key"
    key.write_bytes(os.urandom(32))
    common = ["--seed", "3", "--speedup", str(SPEEDUP)]
    procs: list[subprocess.Popen] = []
    monitor, gcs = Listener(), Listener()
    try:
        vehicles = []
        for sysid in (1, 2):
            proc, port = _spawn(tmp_path, f"vehicle{sysid}", "vehicle", "--sysid", str(sysid), "--listen",
                                "127.0.0.1:0", "--duration", "90", "--start-on-stdin", *common,
                                stdin=subprocess.PIPE)
            procs.append(proc)
            vehicles.append((proc, port))

        def tracker(sysid: int, tlog: str, peer: int | None):
            argv = ["tracker", "--sysid", str(sysid), "--vehicle", f"127.0.0.1:{vehicles[sysid - 1][1]}",
                    "--tlog", str(tmp_path / tlog), "--key-file", str(key),
                    "--monitor", f"127.0.0.1:{monitor.port}", "--cue", str(cue_file(tmp_path, 3)),
                    "--speedup", str(SPEEDUP)]
            if peer is not None:
                argv += ["--team-peer", f"127.0.0.1:{peer}"]
            proc, port = _spawn(tmp_path, tlog, *argv)
            procs.append(proc)
            return proc, port

        _, team2 = tracker(2, "tracker2.tlog", None)
        first1, _ = tracker(1, "tracker1-first.tlog", team2)
        start = time.time() + 0.3
        for proc, _ in vehicles:
            proc.stdin.write(f"{start!r}\n")
            proc.stdin.close()
        # a ground station listening to vehicle 1: one heartbeat registers it for the stream
        gcs.sock.sendto(Codec(255, 190).encode(MAV.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)),
                        ("127.0.0.1", vehicles[0][1]))
        before = monitor.drain(20.0 / SPEEDUP)
        assert {(1, 1), (2, 1)} <= set(_latest_estimates(before, origin))

        os.kill(first1.pid, signal.SIGKILL)
        first1.wait()
        modes = [m.custom_mode for m in gcs.drain(10.0 / SPEEDUP)
                 if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
        assert modes and modes[-1] == ARDUPLANE_LOITER  # no commands: the vehicle loiters

        spawned_at = time.monotonic()
        tracker(1, "tracker1-second.tlog", team2)
        # timed from when the new tracker listens: its process start (the interpreter, numba's
        # import and the kernel cache) depends on the host's load, not on the tracker
        restarted_at = time.monotonic()
        start_s = (restarted_at - spawned_at) * SPEEDUP
        recovered_after_s = None
        msgs: list = []
        while time.monotonic() - restarted_at < 30.0 / SPEEDUP:
            msgs += monitor.drain(0.25)
            latest = _latest_estimates(msgs, origin)
            mine = {t: e for (s, t), e in latest.items() if s == 1 and e.time_s > 0}
            # what the peer knows from its own camera (seen in the last 2 s), target by target
            theirs = {t: e for (s, t), e in latest.items() if s == 2 and e.last_observed_s is not None
                      and e.time_s - e.last_observed_s < 2.0}
            if len(mine) == scenario.targets.count and theirs and all(
                np.hypot(*(mine[t].p_ne_m - theirs[t].p_ne_m)) < 10.0 for t in theirs
            ):
                recovered_after_s = (time.monotonic() - restarted_at) * SPEEDUP
                break
        status = [m for m in msgs if m.get_type() == "TRACKER_STATUS" and m.get_srcSystem() == 1]
        assert recovered_after_s is not None, (
            "the restarted tracker never matched its peer's estimates: "
            + str({t: round(float(np.hypot(*(mine[t].p_ne_m - theirs[t].p_ne_m))), 1) for t in theirs if t in mine})
            + f" status {status[-1] if status else None}")
        assert recovered_after_s < 8.0  # simulated seconds after it listens
        modes = [m.custom_mode for m in gcs.drain(4.0 / SPEEDUP)
                 if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
        assert modes and modes[-1] == ARDUPLANE_GUIDED  # commanded again
        print(f"\nrestarted tracker matched its peer on the {len(theirs)} target(s) the peer watches "
              f"{recovered_after_s:.1f} s (simulated) after it listened; its start took {start_s:.1f} s")
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        monitor.sock.close()
        gcs.sock.close()
    for name in ("tracker1-first.tlog", "tracker1-second.tlog"):
        reader = read_tlog(tmp_path / name)
        records = list(reader)
        codec = Codec(255, 190)
        decoded = sum(len(codec.feed(raw, end_of_packet=True)) for _, raw in records)
        assert records and decoded == len(records), name  # every complete record is a valid frame
        assert codec.stats.bad_crc == 0
