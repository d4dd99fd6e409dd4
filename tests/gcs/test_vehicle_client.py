"""The tracker's vehicle client: ACKs, retries, heartbeat loss."""

from types import SimpleNamespace

import pytest

from gcs import vehicle_client as vc
from protocol.dialect import mavlink_module
from protocol.units import GeoOrigin

ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)


def _client():
    client = vc.VehicleClient(mavlink_module(), vehicle_sysid=2, origin=ORIGIN)
    client.on_heartbeat(0.0)
    return client


def test_reposition_is_a_guided_command_int():
    (msg,) = _client().reposition(0.1, [100.0, -50.0, -100.0], 100.0, 80.0)
    assert msg.get_type() == "COMMAND_INT" and msg.command == vc.MAV_CMD_DO_REPOSITION
    assert msg.target_system == 2 and msg.target_component == 1
    assert msg.frame == vc.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert int(msg.param2) & vc.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    assert msg.param3 == 80.0 and msg.z == 100.0
    back = ORIGIN.to_ned(msg.x / 1e7, msg.y / 1e7)
    assert back[:2] == pytest.approx([100.0, -50.0], abs=0.02)


def test_mount_control_fields():
    (msg,) = _client().point_mount(0.1, -60.0, 15.0)
    assert msg.command == vc.MAV_CMD_DO_MOUNT_CONTROL
    assert (msg.param1, msg.param2, msg.param3, msg.param7) == (-60.0, 0.0, 15.0, 2.0)


def test_lost_command_is_retried_then_given_up():
    client = _client()
    client.point_mount(0.0, -60.0, 0.0)
    assert client.tick(0.2) == []
    client.on_heartbeat(0.5)
    resent = client.tick(0.6)
    assert len(resent) == 1 and resent[0].confirmation == 1
    for t in (1.2, 1.8, 2.4):
        client.on_heartbeat(t)
        client.tick(t)
    assert client.stats.retries == 3 and client.stats.timed_out == 1
    assert client.tick(3.0) == []


def test_ack_stops_retries_and_refusal_is_counted():
    client = _client()
    client.point_mount(0.0, -60.0, 0.0)
    client.reposition(0.0, [0, 0, -100], 100.0, 80.0)
    client.on_command_ack(SimpleNamespace(command=vc.MAV_CMD_DO_MOUNT_CONTROL, result=0))
    client.on_command_ack(SimpleNamespace(command=vc.MAV_CMD_DO_REPOSITION, result=2))  # DENIED
    assert client.tick(1.0) == []
    assert client.stats.accepted == 1 and client.stats.refused == 1


def test_silent_vehicle_is_reported_and_not_commanded(caplog):
    client = _client()
    assert client.vehicle_alive(2.0)
    with caplog.at_level("ERROR"):
        client.tick(3.5)
    assert not client.vehicle_alive(3.5)
    assert "lost" in caplog.text
    assert client.point_mount(3.6, -60.0, 0.0) == []
    client.on_heartbeat(4.0)
    assert client.point_mount(4.0, -60.0, 0.0) != []


def test_no_heartbeat_yet_means_no_commands():
    client = vc.VehicleClient(mavlink_module(), vehicle_sysid=2, origin=ORIGIN)
    assert client.reposition(0.0, [0, 0, 0], 100.0, 80.0) == []
