"""One simulated vehicle, pure: airframe + guidance, gimbal, camera and navigation errors.

:class:`VehicleSim` owns no clock.  ``step(t_s)`` advances the vehicle on a fixed time grid that is
the union of the physics steps (k * physics_step_s), the camera frames (n / frame_rate_hz) and the
telemetry samples (m / telemetry_rate_hz), up to the last grid instant <= t_s, and returns what
happened: telemetry samples and camera frames.  Because the grid does not depend on how ``step`` is
called, the trajectory and every random draw are the same whether the runner steps by 1 ms or 1 s.

Random numbers come from one generator per vehicle (:func:`vehicle_sim.initial.vehicle_rng`), split
into a navigation-error stream, a detector stream and a false-alarm stream (``rng.spawn(3)``: the
first two children are those ``rng.spawn(2)`` gave before the third existed); the first two draw a
fixed count per grid instant or frame, so Method 1 and Method 2 runs with the same seed see the same
sensor errors, and the third draws only when the scenario asks for false alarms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission import frames
from vehicle_sim import physics
from vehicle_sim.airframe import Airframe, AirframeState, GuidanceMode
from vehicle_sim.camera import Camera, Detection
from mission.frames import wrap_pi
from vehicle_sim.gimbal import Gimbal
from vehicle_sim.navigation import NavErrors
from vehicle_sim.pose import Pose
from mission.scenario import Scenario
from vehicle_sim.targets import TargetTruth
from vehicle_sim.world import City

_EPS_S = physics.GRID_EPS_S


@dataclass(frozen=True, eq=False)
class TelemetrySample:
    """time_s; true_pose / reported_pose; true / reported NED velocity (m/s); airspeed_mps; mode."""

    time_s: float
    true_pose: Pose
    reported_pose: Pose
    true_velocity_ned_mps: np.ndarray
    reported_velocity_ned_mps: np.ndarray
    airspeed_mps: float
    mode: GuidanceMode


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One camera frame: capture_time_s, frame_number, the true and the reported pose at capture
    (like ArduPilot's CAMERA_FEEDBACK), and its detections (possibly none; targets first, in
    index order, then false alarms)."""

    capture_time_s: float
    frame_number: int
    true_pose: Pose
    reported_pose: Pose
    detections: tuple[Detection, ...]


@dataclass(frozen=True, eq=False)
class StepEvents:
    telemetry: tuple[TelemetrySample, ...]
    frames: tuple[CameraFrame, ...]


class VehicleSim:
    """A whole simulated vehicle; see the module docstring."""

    def __init__(
        self,
        scenario: Scenario,
        city: City,
        truth: TargetTruth,
        initial: AirframeState,
        rng: np.random.Generator,
    ) -> None:
        self.scenario = scenario
        self.city = city
        self.truth = truth
        self.airframe = Airframe(scenario.uavs, initial)
        self.gimbal = Gimbal(scenario.gimbal)
        self.camera = Camera(scenario.camera)
        self._nav_rng, self._camera_rng, self._clutter_rng = rng.spawn(3)
        self.nav = NavErrors(scenario.navigation, self._nav_rng)
        self.t_s = 0.0
        self._k_phys = self._n_frame = self._m_tel = 0  # next grid indices
        self._load_compiled_code()

    def _load_compiled_code(self) -> None:
        """Run the compiled (numba) paths once, on the start pose: loading them from numba's cache
        and binding scipy's BLAS takes a few tenths of a second, which a wall-clock runner must not
        spend inside its first step (it starts its clock after building the vehicle).  The vehicle's
        generators draw nothing (the detector draws from a throwaway one) and no state changes."""
        pose = self.true_pose()
        p_targets = self.truth.positions_ned_at(0.0)
        self.camera.detect(pose, p_targets, self.city, np.random.default_rng(0), 0.0, 0)
        frames.body_to_mount_angles(pose.gimbal_az_rad, pose.gimbal_el_rad, pose.roll_rad, pose.pitch_rad)
        pose.rot_vehicle_from_gimbal()
        nav = self.nav
        physics.advance(  # a limit before the start: returns at once, nothing drawn or changed
            self.airframe.to_vector(), self.gimbal.to_vector(), nav.bias, nav.time_constant_s,
            nav.bias_sigma, np.zeros((0, 1)), 0, self._k_phys, self.scenario.sim.physics_step_s, self.t_s,
            0.0, -1.0,
        )

    # ---- commands (take effect from the next grid instant) ----
    def command_waypoint(self, p_ned_m: np.ndarray, loiter_radius_m: float | None = None) -> None:
        self.airframe.command_waypoint(p_ned_m, loiter_radius_m)

    def command_mount(self, pitch_rad: float, yaw_rad: float) -> None:
        """Earth-frame pitch, body-frame yaw (MAV_CMD_DO_MOUNT_CONTROL semantics)."""
        self.gimbal.command_mount(pitch_rad, yaw_rad)

    # ---- state ----
    @property
    def state(self) -> AirframeState:
        return self.airframe.state

    def true_pose(self) -> Pose:
        a = self.airframe
        g = self.gimbal
        return Pose(a.position_ned_m(), a.roll_rad, a.pitch_rad, a.yaw_rad, g.az_rad, g.el_rad, g.kind)

    # ---- time ----
    def step(self, t_s: float) -> StepEvents:
        """Advance to the last grid instant <= ``t_s``; return the telemetry and frames on the way.

        The physics between two frame or telemetry instants runs in one compiled call
        (:func:`vehicle_sim.physics.advance`) on the vectors of the airframe and the gimbal.
        """
        telemetry: list[TelemetrySample] = []
        camera_frames: list[CameraFrame] = []
        t_limit = t_s + _EPS_S
        physics_step_s = self.scenario.sim.physics_step_s
        vectors: tuple[np.ndarray, np.ndarray] | None = None
        nav = self.nav
        while True:
            t_frame = self.camera.frame_time_s(self._n_frame)
            t_tel = self._m_tel / self.scenario.sim.telemetry_rate_hz
            t_event = min(t_frame, t_tel)
            if min(self._k_phys * physics_step_s, t_event) > t_limit:
                break  # the next grid instant is past the limit: advance() would stop before it
            if vectors is None:
                vectors = self.airframe.to_vector(), self.gimbal.to_vector()
            airframe_vector, gimbal_vector = vectors
            normals, row = nav.drawn_normals()
            status, row, self._k_phys, self.t_s, t_next = physics.advance(
                airframe_vector, gimbal_vector, nav.bias, nav.time_constant_s, nav.bias_sigma, normals,
                row, self._k_phys, physics_step_s, self.t_s, t_event, t_limit,
            )
            nav.rows_used(row)
            if status == physics.NEED_NORMALS:
                continue
            self.airframe.from_vector(airframe_vector)
            self.gimbal.from_vector(gimbal_vector)
            if status == physics.PAST_LIMIT:
                break
            is_frame, is_sample = t_frame <= t_next + _EPS_S, t_tel <= t_next + _EPS_S
            # a frame and a sample at the same instant share the (immutable) poses
            pose = self.true_pose()
            reported = self.nav.reported_pose(pose)
            if is_frame:
                camera_frames.append(self._capture(t_next, pose, reported))
                self._n_frame += 1
            if is_sample:
                telemetry.append(self._sample(t_next, pose, reported))
                self._m_tel += 1
        return StepEvents(tuple(telemetry), tuple(camera_frames))

    def _capture(self, t_s: float, pose: Pose, reported_pose: Pose) -> CameraFrame:
        """The frame's target detections, then its false alarms."""
        detections = self.camera.detect(
            pose, self.truth.positions_ned_at(t_s), self.city, self._camera_rng, t_s, self._n_frame
        ) + self.camera.false_alarms(self._clutter_rng, t_s, self._n_frame)
        return CameraFrame(t_s, self._n_frame, pose, reported_pose, detections)

    def _sample(self, t_s: float, pose: Pose, reported_pose: Pose) -> TelemetrySample:
        a = self.airframe
        v = a.velocity_ned_mps()
        return TelemetrySample(
            time_s=t_s,
            true_pose=pose,
            reported_pose=reported_pose,
            true_velocity_ned_mps=v,
            reported_velocity_ned_mps=self.nav.reported_velocity_ned_mps(v),
            airspeed_mps=a.airspeed_mps,
            mode=a.mode,
        )


def mount_angles_for_point(state: AirframeState, p_ned_m: np.ndarray) -> tuple[float, float]:
    """Earth-frame pitch and body-frame yaw (rad) that point the camera at a NED point."""
    rel = np.asarray(p_ned_m, float) - state.p_ned_m
    pitch = math.atan2(-rel[2], math.hypot(rel[0], rel[1]))
    yaw = math.atan2(rel[1], rel[0]) - state.yaw_rad
    return pitch, wrap_pi(yaw)
