"""The tracker with the gimbal protocol v2, in lockstep with its vehicle: it takes control, the
gimbal follows its PITCHYAW commands, and while a ground station holds primary control it stops
pointing (does not fight) and says so in TRACKER_STATUS; with ``mount`` nothing of that is sent."""

import math

import pytest

from gcs.gimbal_control import GimbalProtocol
from gcs.tracker import Link
from protocol.codec import Codec
from protocol.messages import GimbalControl
from tools.lockstep import LockstepRun
from vehicle_sim.gimbal_manager import NOBODY, Controller
from mission.scenario import load_scenario

MAV_CMD_DO_MOUNT_CONTROL, MAV_CMD_PITCHYAW, MAV_CMD_CONFIGURE = 205, 1000, 1001
GCS = Controller(255, 190)
STEP_S = 0.1


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


class Recorded:
    """A lockstep run whose first tracker's commands and TRACKER_STATUS are recorded, with a
    ground station on the first vehicle's link."""

    def __init__(self, scenario, protocol: GimbalProtocol) -> None:
        self.run = LockstepRun(scenario, 7, "cooperative", setup_overrides={"gimbal_protocol": protocol})
        self.uav = self.run.uavs[0]
        self.commands: list[tuple[float, int]] = []
        self.statuses: list = []
        tracker, tick = self.uav.tracker, self.uav.tracker.tick

        def recording_tick(t_s):
            out = tick(t_s)
            for o in out:
                kind = o.message.get_type()
                if o.link is Link.VEHICLE and kind == "COMMAND_LONG":
                    self.commands.append((t_s, o.message.command))
                elif kind == "TRACKER_STATUS":
                    self.statuses.append(o.message)
            return out

        tracker.tick = recording_tick
        self.run.vehicle_bus.add_endpoint("gcs")
        self.gcs_codec = Codec(GCS.sysid, GCS.compid)
        self.t_s = 0.0

    def advance(self, duration_s: float) -> None:
        for _ in range(int(round(duration_s / STEP_S))):
            self.run.step(self.t_s)
            self.t_s += STEP_S

    def gcs_configures(self, code: float) -> None:
        """The ground station sends DO_GIMBAL_MANAGER_CONFIGURE (-2 take, -3 release) to vehicle 1."""
        mav = self.uav.vehicle.m
        msg = mav.MAVLink_command_long_message(1, 1, MAV_CMD_CONFIGURE, 0, code, code, -1, -1, 0, 0, 0)
        self.run.vehicle_bus.send("gcs", "v1", self.gcs_codec.encode(msg), self.t_s)

    def pointing_since(self, t_s: float) -> list[int]:
        return [c for t, c in self.commands if t >= t_s and c in (MAV_CMD_PITCHYAW, MAV_CMD_CONFIGURE,
                                                                    MAV_CMD_DO_MOUNT_CONTROL)]


def test_v2_tracker_takes_control_and_the_gimbal_follows(scenario):
    rec = Recorded(scenario, GimbalProtocol.V2)
    rec.advance(6.0)
    vehicle, tracker = rec.uav.vehicle, rec.uav.tracker
    assert vehicle.gimbal_manager.primary == Controller(1, 191)
    assert [c for _, c in rec.commands].count(MAV_CMD_CONFIGURE) == 1  # taken once, at the start
    assert MAV_CMD_PITCHYAW in {c for _, c in rec.commands} and MAV_CMD_DO_MOUNT_CONTROL not in {c for _, c in rec.commands}
    assert tracker.client.stats.refused == 0 and vehicle.stats.commands_denied == 0
    pitch_deg, yaw_deg, _ = tracker._last_mount  # the latest pointing the tracker sent
    gimbal = vehicle.sim.gimbal
    assert (gimbal._cmd_a, gimbal._cmd_b) == pytest.approx((math.radians(pitch_deg), math.radians(yaw_deg)))
    assert rec.statuses[-1].gimbal_control == GimbalControl.IN_CONTROL
    rec.run.close()


def test_v2_tracker_stops_pointing_while_a_ground_station_holds_control(scenario, caplog):
    rec = Recorded(scenario, GimbalProtocol.V2)
    rec.advance(3.0)
    rec.gcs_configures(-2)  # the ground station takes primary control
    with caplog.at_level("WARNING", logger="gcs.gimbal_control"):
        rec.advance(0.3)  # the vehicle's announcement reaches the tracker
        taken_s = rec.t_s
        rec.advance(6.0)
    vehicle, tracker = rec.uav.vehicle, rec.uav.tracker
    assert vehicle.gimbal_manager.primary == GCS  # not taken back
    assert rec.pointing_since(taken_s) == []  # no pointing, no CONFIGURE: it does not fight
    assert rec.statuses[-1].gimbal_control == GimbalControl.REFUSED
    assert rec.statuses[-1].gimbal_commands_refused == tracker.client.gimbal.commands_refused
    assert len([r for r in caplog.records if "refuses our gimbal pointing" in r.message]) == 1
    rec.gcs_configures(-3)  # released
    released_s = rec.t_s
    rec.advance(3.0)
    assert vehicle.gimbal_manager.primary == Controller(1, 191)  # free again: taken back
    assert MAV_CMD_PITCHYAW in rec.pointing_since(released_s)
    assert rec.statuses[-1].gimbal_control == GimbalControl.IN_CONTROL
    rec.run.close()


def test_mount_tracker_sends_no_gimbal_manager_command_and_reports_mount(scenario):
    rec = Recorded(scenario, GimbalProtocol.MOUNT)
    rec.advance(4.0)
    assert {c for _, c in rec.commands} & {MAV_CMD_PITCHYAW, MAV_CMD_CONFIGURE} == set()
    assert MAV_CMD_DO_MOUNT_CONTROL in {c for _, c in rec.commands}
    assert rec.uav.vehicle.gimbal_manager.primary == NOBODY
    assert all(s.gimbal_control == GimbalControl.MOUNT and s.gimbal_commands_refused == 0 for s in rec.statuses)
    rec.run.close()
