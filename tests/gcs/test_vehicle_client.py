"""The tracker's vehicle client: ACKs, retries, heartbeat loss, gimbal protocol v2 and arbitration."""

import math
from types import SimpleNamespace

import pytest

from gcs import vehicle_client as vc
from gcs.gimbal_control import GimbalProtocol
from protocol.messages import GimbalControl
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


# ---------------------------------------------------------------- gimbal protocol v2 and arbitration
TRACKER = (2, 191)  # the client's own identity: its vehicle's sysid, the onboard-computer component
GCS = (255, 190)


def _v2_client():
    client = vc.VehicleClient(mavlink_module(), vehicle_sysid=2, origin=ORIGIN,
                              gimbal_protocol=GimbalProtocol.V2)
    client.on_heartbeat(0.0)
    return client


def _status(primary=(0, 0), secondary=(0, 0), device=1):
    return SimpleNamespace(primary_control_sysid=primary[0], primary_control_compid=primary[1],
                           secondary_control_sysid=secondary[0], secondary_control_compid=secondary[1],
                           gimbal_device_id=device)


def _ack(command, result, target=TRACKER):
    return SimpleNamespace(command=command, result=result, target_system=target[0], target_component=target[1])


def _commands(messages):
    return [m.command for m in messages]


def test_v2_waits_for_the_gimbal_managers_status():
    client = _v2_client()
    assert client.point_mount(0.1, -60.0, 15.0) == []
    assert client.gimbal.state() is GimbalControl.WAITING


def test_v2_takes_free_control_then_points_with_pitchyaw():
    client = _v2_client()
    client.on_gimbal_manager_status(_status(device=1))
    configure, pitchyaw = client.point_mount(0.1, -60.0, 15.0)
    assert configure.command == vc.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE
    assert (configure.param1, configure.param2, configure.param3, configure.param4, configure.param7) == (
        -2.0, -2.0, -1.0, -1.0, 1.0)  # primary: ourselves; secondary unchanged; device 1
    assert pitchyaw.command == vc.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW
    assert (pitchyaw.param1, pitchyaw.param2, pitchyaw.param5, pitchyaw.param7) == (
        -60.0, 15.0, float(vc.GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME), 1.0)
    assert math.isnan(pitchyaw.param3) and math.isnan(pitchyaw.param4)  # rates unset
    assert (pitchyaw.target_system, pitchyaw.target_component) == (2, 1)
    assert _commands(client.point_mount(0.2, -50.0, 10.0)) == [vc.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW]  # configure in flight
    client.on_gimbal_manager_status(_status(primary=TRACKER))
    assert client.gimbal.state() is GimbalControl.IN_CONTROL
    assert _commands(client.point_mount(0.3, -50.0, 10.0)) == [vc.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW]


@pytest.mark.parametrize("protocol", [GimbalProtocol.MOUNT, GimbalProtocol.V2])
def test_another_primary_controller_stops_the_pointing_until_control_is_free(protocol, caplog):
    client = vc.VehicleClient(mavlink_module(), vehicle_sysid=2, origin=ORIGIN, gimbal_protocol=protocol)
    client.on_heartbeat(0.0)
    client.on_gimbal_manager_status(_status(primary=TRACKER))
    assert client.point_mount(0.1, -60.0, 0.0) != []
    with caplog.at_level("WARNING", logger="gcs.gimbal_control"):
        for t in (1.0, 2.0, 3.0):  # the status keeps coming: logged once
            client.on_heartbeat(t)
            client.on_gimbal_manager_status(_status(primary=GCS))
            assert client.point_mount(t, -60.0, 0.0) == []
    assert client.gimbal.state() is GimbalControl.REFUSED
    assert len(caplog.records) == 1 and "255/190" in caplog.text
    client.on_gimbal_manager_status(_status())  # released
    resumed = client.point_mount(3.5, -60.0, 0.0)
    expected = ([vc.MAV_CMD_DO_MOUNT_CONTROL] if protocol is GimbalProtocol.MOUNT
                else [vc.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, vc.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW])
    assert _commands(resumed) == expected


def test_a_denied_pointing_is_counted_and_stops_the_pointing_until_the_next_status():
    client = _v2_client()
    client.on_gimbal_manager_status(_status(primary=TRACKER))
    client.point_mount(0.1, -60.0, 0.0)
    client.on_command_ack(_ack(vc.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, vc.MAV_RESULT_DENIED))
    assert client.gimbal.commands_refused == 1 and client.stats.refused == 1
    assert client.gimbal.state() is GimbalControl.REFUSED
    assert client.point_mount(0.5, -60.0, 0.0) == [] and client.tick(1.0) == []  # nothing resent
    client.on_gimbal_manager_status(_status(primary=GCS))
    assert client.point_mount(1.5, -60.0, 0.0) == []
    client.on_gimbal_manager_status(_status(primary=TRACKER))
    assert _commands(client.point_mount(2.0, -60.0, 0.0)) == [vc.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW]


def test_the_secondary_controller_points_while_another_is_primary():
    client = _v2_client()
    client.on_gimbal_manager_status(_status(primary=GCS, secondary=TRACKER))
    assert _commands(client.point_mount(0.1, -60.0, 0.0)) == [vc.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW]


def test_mount_points_before_any_status_as_it_always_did():
    client = _client()
    assert _commands(client.point_mount(0.1, -60.0, 0.0)) == [vc.MAV_CMD_DO_MOUNT_CONTROL]
    assert client.gimbal.state() is GimbalControl.MOUNT


def test_an_ack_for_another_component_is_not_ours():
    client = _client()
    client.point_mount(0.0, -60.0, 0.0)
    client.on_command_ack(_ack(vc.MAV_CMD_DO_MOUNT_CONTROL, vc.MAV_RESULT_DENIED, target=GCS))
    assert client.stats.refused == 0 and client.gimbal.commands_refused == 0
    assert client.tick(0.6) != []  # still waiting for its own ACK: resent
