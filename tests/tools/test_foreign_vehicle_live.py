"""``cooptrack tracker --map FILE --cue FILE`` flies a vehicle it did not write, over UDP.

The vehicle (tests/foreign_vehicle.py) speaks through stock ``pymavlink.mavutil`` in this process,
on a port the OS chose; the tracker is a real ``cooptrack tracker`` process given a hand-made
GeoJSON map, a cue file and a scenario whose only change is the origin. The vehicle runs on the
wall clock at ``SPEEDUP`` times real time, as a SITL would.
"""

import dataclasses
import json
import math
import select
import time

import numpy as np
import pytest

from mission.scenario import OriginConfig, load_scenario
from mission.scenario_text import scenario_toml
from protocol.dialect import register_with_pymavlink
from tests.foreign_vehicle import HAND_MAP, ORIGIN, ScriptedVehicle, cue_document, north_east, target_position
from tests.support import CooptrackProcess

SPEEDUP = 5.0
DURATION_S = 60.0
STEP_S = 0.1


def _briefing(folder):
    (folder / "map.geojson").write_text(json.dumps(HAND_MAP))
    (folder / "cue.json").write_text(json.dumps(cue_document()))
    scenario = dataclasses.replace(load_scenario(), origin=OriginConfig(*ORIGIN))
    (folder / "scenario.toml").write_text(scenario_toml(scenario))


def _fly(conn, vehicle, tracker):
    """Step the vehicle on the wall clock; obey what arrives. Ends at DURATION_S or when the
    tracker exits."""
    start = time.monotonic()
    while vehicle.t_s < DURATION_S and tracker.proc.poll() is None:
        next_step_wall = start + (vehicle.t_s + STEP_S) / SPEEDUP
        while (wait := next_step_wall - time.monotonic()) > 0:
            readable, _, _ = select.select([conn.port], [], [], wait)  # a command, or the next step
            if readable:
                while (msg := conn.recv_msg()) is not None:
                    for reply in vehicle.handle(msg):
                        conn.mav.send(reply)
        for msg in vehicle.step(STEP_S):
            conn.mav.send(msg)


def _estimates(mavutil, tlog):
    """(vehicle time s, north, east) of every TARGET_ESTIMATE of target 7 the tracker logged."""
    log = mavutil.mavlink_connection(str(tlog))
    rows = []
    while (msg := log.recv_match(type="TARGET_ESTIMATE")) is not None:
        if msg.get_srcSystem() == 1 and msg.target_id == 7:
            rows.append((msg.time_usec * 1e-6, *north_east(msg.lat * 1e-7, msg.lon * 1e-7)))
    log.close()
    return np.array(rows)


@pytest.mark.slow
def test_the_tracker_geolocates_and_commands_a_foreign_vehicle(tmp_path):
    mavutil = register_with_pymavlink()
    _briefing(tmp_path)
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=1, source_component=1)
    vehicle = ScriptedVehicle(mavutil.mavlink)
    port = conn.port.getsockname()[1]
    tracker = CooptrackProcess(tmp_path, "tracker", "tracker", "--sysid", "1", "--vehicle", f"127.0.0.1:{port}",
                               "--method", "independent", "--cue", str(tmp_path / "cue.json"),
                               "--map", str(tmp_path / "map.geojson"), "--scenario", str(tmp_path / "scenario.toml"),
                               "--speedup", str(SPEEDUP), "--tlog", str(tmp_path / "tracker.tlog"),
                               "--duration", str(DURATION_S + 5.0))
    try:
        _fly(conn, vehicle, tracker)
    finally:
        assert tracker.stop() is not None
        conn.close()
    assert vehicle.repositions > 0 and vehicle.mount_commands > 10, tracker.stderr()[-2000:]
    rows = _estimates(mavutil, tmp_path / "tracker.tlog")
    late = rows[rows[:, 0] > DURATION_S - 20.0]
    assert len(late) > 20, len(rows)
    errors = [math.hypot(*(np.array([n, e]) - target_position(t))) for t, n, e in late]
    assert np.mean(errors) < 15.0, errors  # measured: about 2 m (2.25 m on 2026-12-22)
