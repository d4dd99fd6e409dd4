"""``cooptrack vehicle`` over real UDP: a plain pymavlink client and MAVProxy see an ArduPlane.

The vehicle runs as a subprocess on an OS-assigned port (read from its first line of stdout);
children are always killed in ``finally``.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from protocol.codec import Codec
from protocol.dialect import register_with_pymavlink
from protocol.tlog import read_tlog_messages
from tests.support import OutputLines
from tools import cli

REPO = Path(__file__).resolve().parents[2]
MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
SYSID = 3


def _start_vehicle(*extra: str) -> tuple[subprocess.Popen, int]:
    cmd = [sys.executable, "-m", "tools.cli", "vehicle", "--sysid", str(SYSID), "--listen", "127.0.0.1:0", *extra]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    match = re.search(r"listening on 127\.0\.0\.1:(\d+)$", line.strip())
    if match is None:
        _stop(proc)
        raise AssertionError(f"unexpected first line {line!r}; stderr: {proc.stderr.read()}")
    return proc, int(match.group(1))


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    for stream in (proc.stdout, proc.stderr, proc.stdin):
        if stream is not None:
            stream.close()


@pytest.fixture
def vehicle():
    proc, port = _start_vehicle("--speedup", "5", "--duration", "600")
    try:
        yield proc, port
    finally:
        _stop(proc)


@pytest.fixture
def client(vehicle):
    mavutil = register_with_pymavlink()
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{vehicle[1]}", source_system=255, source_component=190)
    try:
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # a GCS heartbeat: the vehicle learns our address
        yield conn
    finally:
        conn.close()


def _from_vehicle(conn, kind: str, timeout_s: float = 5.0):
    return conn.recv_match(type=kind, blocking=True, timeout=timeout_s,
                           condition=f"{kind}.get_srcSystem() == {SYSID} and {kind}.get_srcComponent() == 1")


# ---------------------------------------------------------------- command line
def test_help_explains_every_option(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["vehicle", "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for option, unit in (("--sysid", "1..255"), ("--listen", "HOST:PORT"), ("--out", "HOST:PORT"),
                         ("--speedup", "simulated seconds per wall-clock second"),
                         ("--duration", "simulated seconds"), ("--truth-log", "microseconds"),
                         ("--scenario", "TOML"), ("--seed", "integer")):
        assert option in out and unit in out, option


def test_broken_scenario_is_a_clear_usage_error(tmp_path, capsys):
    from mission.scenario import default_scenario_path

    bad = tmp_path / "bad.toml"
    bad.write_text(default_scenario_path().read_text().replace("altitude_m = 100.0", "altitude_m = -5.0"))
    assert cli.main(["vehicle", "--sysid", "1", "--scenario", str(bad), "--listen", "127.0.0.1:0"]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "uavs.altitude_m" in err and "Traceback" not in err


def test_runs_for_its_duration_and_writes_the_truth_log(tmp_path):
    log = tmp_path / "truth.tlog"
    start = time.monotonic()
    proc, _ = _start_vehicle("--speedup", "20", "--duration", "4", "--truth-log", str(log))
    try:
        assert proc.wait(20) == 0
    finally:
        _stop(proc)
    assert time.monotonic() - start < 10.0
    register_with_pymavlink()
    kinds: dict[str, int] = {}
    times_us = []
    for _, msg in read_tlog_messages(log, Codec(250, 1)):
        kinds[msg.get_type()] = kinds.get(msg.get_type(), 0) + 1
        if msg.get_type() == "TARGET_TRUTH":
            times_us.append(msg.time_usec)
    instants = sorted(set(times_us))
    assert len(instants) >= 35 and instants[-1] == 4_000_000  # 10 Hz up to --duration
    assert kinds["TARGET_TRUTH"] == 5 * len(instants)
    assert kinds["SIM_STATE"] == len(instants)


def test_out_addresses_get_the_stream_unasked():
    import socket

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(10.0)
    proc, _ = _start_vehicle("--speedup", "5", "--duration", "600", "--out", f"127.0.0.1:{sink.getsockname()[1]}")
    try:
        codec = Codec(250, 1)
        kinds = set()
        while "HEARTBEAT" not in kinds:
            data, _ = sink.recvfrom(65535)
            kinds |= {m.get_type() for m in codec.feed(data, end_of_packet=True) if m.get_srcSystem() == SYSID}
    finally:
        _stop(proc)
        sink.close()


# ---------------------------------------------------------------- a plain pymavlink client
@pytest.mark.slow
def test_pymavlink_client_sees_an_arduplane(vehicle, client):
    mavutil = register_with_pymavlink()
    hb = _from_vehicle(client, "HEARTBEAT")
    assert hb is not None
    assert (hb.type, hb.autopilot, hb.custom_mode) == (1, 3, 12)
    assert mavutil.mode_string_v10(hb) == "LOITER"

    client.mav.param_request_list_send(SYSID, 1)
    params = {}
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        pv = _from_vehicle(client, "PARAM_VALUE", 1.0)
        if pv is not None:
            params[pv.param_id] = pv
            if len(params) == pv.param_count:
                break
    assert params["SYSID_THISMAV"].param_value == SYSID
    assert len(params) == params["SYSID_THISMAV"].param_count

    client.mav.command_long_send(SYSID, 1, 205, 0, -45.0, 0, 30.0, 0, 0, 0, 2)
    ack = _from_vehicle(client, "COMMAND_ACK")
    assert (ack.command, ack.result) == (205, 0)

    first = _from_vehicle(client, "GLOBAL_POSITION_INT")
    count, t0 = 0, time.monotonic()
    while time.monotonic() - t0 < 1.0:
        if _from_vehicle(client, "GLOBAL_POSITION_INT", 1.0) is not None:
            count += 1
    assert first is not None and count >= 20  # 10 Hz of simulated time at 5x speed-up: 50/s


@pytest.mark.slow
def test_sigterm_exits_cleanly(vehicle):
    proc, _ = vehicle
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(5) == 0
    assert "Traceback" not in proc.stderr.read()


# ---------------------------------------------------------------- a real ground station
@pytest.mark.slow
@pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy (test extra) is not installed")
def test_mavproxy_detects_the_vehicle_its_parameters_and_mode(tmp_path):
    proc, port = _start_vehicle("--speedup", "1", "--duration", "600")
    mavproxy = None
    try:
        mavproxy = subprocess.Popen(
            [sys.executable, str(MAVPROXY), f"--master=udpout:127.0.0.1:{port}", f"--state-basedir={tmp_path}",
             "--default-modules=link,param,mode,cmdlong,ftp,wp,fence,rally"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        out = OutputLines(mavproxy.stdout, "MAVProxy")
        out.wait_for(rf"Detected vehicle {SYSID}:1")
        out.wait_for(rf"online system {SYSID}")
        out.wait_for(r"Mode LOITER")
        out.wait_for(r"Received 14 parameters")
        mavproxy.stdin.write("mode guided\n")
        mavproxy.stdin.flush()
        out.wait_for(r"DO_SET_MODE: ACCEPTED")
        out.wait_for(r"Mode GUIDED")
        mavproxy.stdin.write("param set WP_LOITER_RAD 150\n")  # MAVProxy sends it from its idle loop
        for _ in range(10):  # read back from the vehicle until the new value is in force
            mavproxy.stdin.write("param fetch WP_LOITER_RAD\n")
            mavproxy.stdin.flush()
            if "150.0" in out.wait_for(r"WP_LOITER_RAD = ", 5.0):
                break
        else:
            raise AssertionError("WP_LOITER_RAD never read back as 150")
        for kind in ("wp", "fence", "rally"):
            mavproxy.stdin.write(f"{kind} list\n")
            mavproxy.stdin.flush()
            out.wait_for(rf"Requesting 0 {'waypoints' if kind == 'wp' else kind + ' items'}")
        assert not any(re.search(r"fence breach|ERROR|Traceback", line) for line in out.lines), out.lines
    finally:
        if mavproxy is not None:
            _stop(mavproxy)
        _stop(proc)
