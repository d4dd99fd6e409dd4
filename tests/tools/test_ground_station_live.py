"""A ground station over real UDP, on OS-assigned ports: what ``cooptrack tracker --gcs-out`` and
``cooptrack vehicle --truth-out`` send it, and MAVProxy loading the ``cooptrack_targets`` module.

The test process is the ground station: a socket of its own, or the far end of MAVProxy's
``udpout`` link (MAVProxy sends its heartbeat from the port it receives on, so no port is fixed).
"""

from __future__ import annotations

import os
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from protocol import messages
from protocol.codec import Codec, sender
from protocol.units import GeoOrigin
from tests.support import REPO, CooptrackProcess, OutputLines, cue_file
from tools.mavproxy_targets import CameraView, TargetPicture
from mission.scenario import load_scenario

pytestmark = pytest.mark.slow
MAVPROXY = Path(sys.executable).parent / "mavproxy.py"


def _receive(sock: socket.socket, until, timeout_s: float = 30.0) -> list[bytes]:
    """Datagrams received until ``until(datagrams)`` holds (AssertionError on timeout)."""
    datagrams: list[bytes] = []
    deadline = time.monotonic() + timeout_s
    while not until(datagrams):
        ready, _, _ = select.select([sock], [], [], max(0.0, deadline - time.monotonic()))
        if not ready:
            raise AssertionError(f"timed out after {len(datagrams)} datagrams")
        datagrams.append(sock.recvfrom(65535)[0])
    return datagrams


def test_the_ground_station_gets_the_telemetry_the_tracks_and_the_truth(tmp_path):
    station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    station.bind(("127.0.0.1", 0))
    address = f"127.0.0.1:{station.getsockname()[1]}"
    codec, kinds = Codec(255, 190), set()

    def complete(datagrams) -> bool:
        for msg in codec.feed(datagrams[-1], end_of_packet=True) if datagrams else []:
            kinds.add((*sender(msg), msg.get_type()))
        return {(1, 191, "ADSB_VEHICLE"), (1, 191, "TARGET_ESTIMATE"), (1, 1, "GLOBAL_POSITION_INT"),
                (1, 1, "GIMBAL_DEVICE_ATTITUDE_STATUS"), (1, 1, "TARGET_TRUTH")} <= kinds

    vehicle = CooptrackProcess(tmp_path, "vehicle", "vehicle", "--sysid", "1", "--listen", "127.0.0.1:0",
                               "--speedup", "4", "--truth-out", address)
    try:
        tracker = CooptrackProcess(tmp_path, "tracker", "tracker", "--sysid", "1", "--speedup", "4",
                                   "--vehicle", f"127.0.0.1:{vehicle.port}", "--gcs-out", address,
                                   "--cue", str(cue_file(tmp_path)))
        try:
            datagrams = _receive(station, complete)
        finally:
            tracker.stop()
    finally:
        vehicle.stop()
        station.close()
    assert not [k for k in kinds if k[2] == "COMMAND_ACK"]  # the vehicle's answers stay with the tracker
    picture = TargetPicture(CameraView.of_scenario(load_scenario()))
    for datagram in datagrams:
        picture.on_frame(datagram, 1.0)
    keys = {shape.key for shape in picture.shapes(1.0)}
    assert picture.dropped == 0
    assert {"cooptrack:footprint:1", "cooptrack:ellipse:1:1", "cooptrack:truth:1"} <= keys


def _team_frames() -> list[bytes]:
    """A vehicle's heartbeat and pose, and its tracker's estimate of target 2, as on --gcs-out."""
    from protocol.dialect import mavlink_module
    from mission.frames import euler_to_quaternion

    mav, o = mavlink_module(), load_scenario().origin
    origin = GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m)
    lat, lon = origin.ne_to_e7(np.zeros(2))
    vehicle, tracker = Codec(1, 1), Codec(1, 191)
    estimate = messages.TargetEstimate(1.0, 2, np.array([40.0, 10.0]), np.zeros(2), np.eye(4) * 25.0, 1.0)
    return [
        vehicle.encode(mav.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)),
        vehicle.encode(mav.MAVLink_global_position_int_message(1000, lat, lon, round((o.alt_m + 100) * 1e3),
                                                               100_000, 0, 0, 0, 0)),
        vehicle.encode(mav.MAVLink_attitude_message(1000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
        vehicle.encode(mav.MAVLink_gimbal_device_attitude_status_message(
            0, 0, 1000, mav.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME, list(euler_to_quaternion(0.0, -1.0, 0.0)),
            0.0, 0.0, 0.0, 0, 0.0, 0.0, 0)),
        tracker.encode(estimate.to_mavlink(origin)),
    ]


@pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy (test extra) is not installed")
def test_mavproxy_loads_the_module_and_takes_the_cooptrack_messages_undecoded(tmp_path):
    station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    station.bind(("127.0.0.1", 0))
    env = {**os.environ, "PYTHONUNBUFFERED": "1",
           "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    mavproxy = subprocess.Popen(  # its default dialect: TARGET_ESTIMATE arrives as UNKNOWN_61001
        [sys.executable, str(MAVPROXY), f"--master=udpout:127.0.0.1:{station.getsockname()[1]}",
         f"--state-basedir={tmp_path}", "--default-modules=link"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path, env=env)
    try:
        out = OutputLines(mavproxy.stdout, "MAVProxy")
        mavproxy.stdin.write("module load cooptrack_targets\n")
        mavproxy.stdin.flush()
        out.wait_for(r"Loaded module cooptrack_targets")
        _, mavproxy_address = station.recvfrom(65535)  # its heartbeat, from the port it listens on
        for frame in _team_frames():
            station.sendto(frame, mavproxy_address)
        out.wait_for(r"Detected vehicle 1:1")
        deadline = time.monotonic() + 30.0  # MAVProxy takes the frames in its own time: ask until it has
        while True:
            mavproxy.stdin.write("cooptrack_targets status\n")
            mavproxy.stdin.flush()
            line = out.wait_for(r"cooptrack_targets: \d+ UAVs")
            if "1 UAVs, 1 estimates" in line or time.monotonic() > deadline:
                break
            time.sleep(0.1)  # a polling interval: MAVProxy announces nothing when it has taken a frame
        assert "1 UAVs, 1 estimates (tracker, target), 0 true targets, 0 frames dropped" in line
        assert not any("Traceback" in line for line in out.lines), out.lines
    finally:
        mavproxy.kill()
        mavproxy.wait(10)
        mavproxy.stdout.close()
        mavproxy.stdin.close()
        station.close()
