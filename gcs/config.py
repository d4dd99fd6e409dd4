"""Everything a tracker node needs, built once from a scenario: :class:`TrackerSetup`.

The tracker knows what a real team would know before take-off: the scenario file's values for its
team, camera, gimbal and planner, the map (:class:`mission.city_map.CityMap`: roads, and buildings
for line of sight), its model of its sensors' errors (``[sensor_model]``, for R), and the mission cue
(:class:`mission.cue.Cue`). It never sees the truth, and it imports nothing of the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from gcs.camera_info import CameraIntrinsics
from gcs.custody import CustodyConfig
from gcs.estimation import FilterConfig
from gcs.event_sharing import EventSharingConfig
from gcs.fusion import CovarianceIntersectionFuser, Fuser, MinDetFuser
from gcs.gimbal_control import GimbalProtocol
from gcs.measurement import TUNED_BIAS_TAU_S, AngleNoise, ground_fix_covariance
from gcs.path_planner import PathPlannerConfig, TermNormalization
from gcs.peer_guard import GuardConfig
from gcs.road_search import RoadNetwork, RoadSearchConfig
from gcs.sensor_manager import CameraGeometry, GimbalLimits, SensorManagerConfig
from gcs.team import Plausibility
from gcs.tracks import angle_noise_from_model
from protocol.messages import CooptrackMode
from protocol.units import GeoOrigin
from mission.city_map import CityMap
from mission.cue import Cue
from mission.frames import focal_length_px
from mission.scenario import Scenario, TrackerConfig

METHOD_MODES: dict[str, CooptrackMode] = {
    "independent": CooptrackMode.INDEPENDENT,  # the paper's Method 1
    "cooperative": CooptrackMode.COOPERATIVE,  # the paper's Method 2
    "custody": CooptrackMode.CUSTODY,  # beyond the paper: gcs.custody
}
"""The methods by the names the command line and the results use, and the tracker mode of each."""


def method_name(mode: CooptrackMode) -> str:
    """The name of a tracker mode's method (:data:`METHOD_MODES`)."""
    return next(name for name, m in METHOD_MODES.items() if m is mode)


VELOCITY_TAU_S = 25.0
"""Correlation time of a target's velocity in the tracker's motion model, s: the time a 5 m/s
target takes to drive one 125 m block of the default city, after which it may have turned."""

PEER_ESTIMATE_MAX_AGE_S = 2.0
"""A peer's estimate older than this is not used, whatever the share rate (s)."""

EVENT_PEER_ESTIMATE_REFRESHES = 4.0
"""With event sharing, a peer's estimate is used for this many refresh periods: a target the peer
no longer sees is not sent again, and its last share, predicted, is what the peer holds too."""

PATH_CLAIM_TIMEOUT_S = 1.0
"""A peer's path claims older than this are ignored, whatever the share rate (s; Algorithm 2's
timeout, :class:`gcs.deconfliction.PathDeconflictionConfig`)."""


@dataclass(frozen=True, eq=False)
class TeamFusionConfig:
    """The plan's team stage (:mod:`gcs.team_fusion`)."""

    fuser: Fuser
    """Algorithm 1: min-det or covariance intersection (:mod:`gcs.fusion`)."""
    peer_estimate_max_age_s: float = PEER_ESTIMATE_MAX_AGE_S
    """A peer's estimate older than this is not used (:func:`tracker_setup`: at least two of the
    team's estimate share periods, so one lost share does not silence a peer)."""


@dataclass(frozen=True)
class SharingConfig:
    """What the tracker sends the team, how often (at plan instants), and how long a peer's
    claims count."""

    estimate_period_s: float = 0.0
    """TARGET_ESTIMATEs go to the team at most this often (0: every plan)."""
    path_period_s: float = 0.0
    """Path claims likewise (0: every plan)."""
    gimbal_period_s: float = math.inf
    """A gimbal decision's claims are sent when it is made and, if this is shorter than the hold,
    again this often until the next (inf: only when made)."""
    path_claim_timeout_s: float = PATH_CLAIM_TIMEOUT_S
    """A peer's path claims older than this are ignored by Algorithm 2 (at least two path share
    periods, likewise)."""
    path_options_message: bool = True
    """The ranked path targets in one PATH_OPTIONS per decision (False: one PATH_CLAIM each)."""
    events: EventSharingConfig | None = None
    """Share each estimate by events (:mod:`gcs.event_sharing`), checked every estimate period,
    instead of every estimate every period (None: the paper)."""


@dataclass(frozen=True)
class CommandConfig:
    """How the decisions become vehicle commands (:mod:`gcs.vehicle_client`)."""

    waypoint_deadband_m: float = 15.0
    """A guided waypoint is sent again when the aim point moved this far, m ..."""
    waypoint_refresh_s: float = 2.0
    """... or this long after the last one, s."""
    mount_deadband_deg: float = 2.0
    """A mount command is sent again when the pointing moved this much, deg ..."""
    mount_refresh_s: float = 0.5
    """... or this long after the last one, s; also the step of the 2-sigma ellipse sweep."""


@dataclass(frozen=True, eq=False)
class TrackerSetup:
    """A tracker's fixed configuration. Units in the names; see :func:`tracker_setup`."""

    sysid: int
    mode: CooptrackMode
    mavlink: Any
    origin: GeoOrigin
    team_size: int
    cue: Cue
    f_px: float
    angle_noise: AngleNoise
    filter_config: FilterConfig
    team_fusion: TeamFusionConfig
    planner: PathPlannerConfig
    sensor_manager: SensorManagerConfig
    camera: CameraGeometry
    gimbal_limits: GimbalLimits
    line_of_sight: Callable[[np.ndarray, np.ndarray], bool]
    measurement_information: Callable[[np.ndarray, np.ndarray], np.ndarray]
    gps_sigma_ne_m: float
    plausibility: Plausibility
    plan_period_s: float
    gimbal_hold_s: float
    status_rate_hz: float
    altitude_m: float
    loiter_radius_m: float
    sharing: SharingConfig = SharingConfig()
    commands: CommandConfig = CommandConfig()
    path_commitment: float = 0.2
    search_uncertain_targets: bool = True
    peer_guard: GuardConfig = GuardConfig()
    """Defence against an overconfident peer (:mod:`gcs.peer_guard`, an addition to the paper)."""
    road_search: RoadSearchConfig | None = None
    """Road-constrained hypotheses with negative information for unobserved targets
    (:mod:`gcs.road_search`, an addition to the paper); None: the paper's EKF alone."""
    road_network: RoadNetwork | None = None
    line_of_sight_many: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    custody: CustodyConfig | None = None
    """The custody planner (:mod:`gcs.custody`, beyond the paper) in place of the paper's path and
    gimbal decisions; None: the paper's."""
    detector_names: bool = True
    """Whether the vehicle's detector names the targets (``[sensor_model] detector_names``)."""
    association: str = "gnn"
    """How unnamed detections update the tracks, "gnn" or "jpda" (``[sensor_model] association``,
    :mod:`gcs.unnamed_detections`)."""
    peer_observation_lag_s: float = 0.0
    """How late a peer's observation of a track may reach this tracker on a working link, s
    (:func:`peer_observation_lag_s`): the deletion of unseen tracks waits that much longer for
    a peer's."""
    gimbal_protocol: GimbalProtocol = GimbalProtocol.MOUNT
    """How the gimbal is pointed: DO_MOUNT_CONTROL, or the gimbal protocol v2 (:mod:`gcs.gimbal_control`)."""
    ground_station_period_s: float = 1.0
    """Every track goes to the ground-station link (:attr:`gcs.tracker.Link.GCS`) this often, s:
    its ADSB_VEHICLE (:mod:`gcs.adsb_tracks`) and its TARGET_ESTIMATE."""

    @property
    def target_ids(self) -> tuple[int, ...]:
        """The targets the tracker tracks: the cue's."""
        return self.cue.target_ids


def tracker_setup(
    scenario: Scenario,
    cue: Cue,
    city: CityMap,
    sysid: int,
    mode: CooptrackMode,
    mavlink: Any,
    gimbal_protocol: GimbalProtocol = GimbalProtocol.MOUNT,
) -> TrackerSetup:
    """The tracker of UAV ``sysid`` (1-based) of a team flying ``scenario`` over the map ``city``,
    briefed with ``cue``."""
    tr, cam, model = scenario.tracker, scenario.camera, scenario.sensor_model
    f_px = focal_length_px(cam.image_width_px, math.radians(cam.fov_deg))
    noise = angle_noise_from_model(model, 1.0 / cam.frame_rate_hz, TUNED_BIAS_TAU_S)
    sigma_gps = math.hypot(model.gps_white_ne_m, model.gps_bias_ne_m)
    filter_config = FilterConfig(sigma_accel_mps2=tr.process_accel_sigma_mps2,
                                 velocity_tau_s=VELOCITY_TAU_S)
    event_sharing = (EventSharingConfig(tr.event_share_threshold_nats, tr.event_share_refresh_s,
                                        tr.event_share_repeats)
                     if tr.shares_by_events(scenario.uavs.count) else None)
    fuser: Fuser = (
        CovarianceIntersectionFuser(tr.process_accel_sigma_mps2)
        if tr.fusion == "covariance_intersection"
        else MinDetFuser(tr.process_accel_sigma_mps2)
    )
    g = scenario.gimbal
    road_search = RoadSearchConfig(
        detection_probability=cam.detection_probability,
        misses_per_update=tr.plan_period_s * cam.frame_rate_hz,
    )
    return TrackerSetup(
        sysid=sysid,
        mode=mode,
        mavlink=mavlink,
        origin=GeoOrigin(scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m),
        team_size=scenario.uavs.count,
        cue=cue,
        f_px=f_px,
        angle_noise=noise,
        filter_config=filter_config,
        team_fusion=TeamFusionConfig(fuser, peer_estimate_max_age_s=_peer_estimate_max_age_s(tr, event_sharing)),
        planner=PathPlannerConfig(
            w_uncertainty=tr.w1, w_proximity=tr.w2, w_growth=tr.w3, beta_per_s=tr.beta_per_s,
            cruise_speed_mps=scenario.uavs.airspeed_mps, airspeed_mps=scenario.uavs.airspeed_mps,
            normalization=TermNormalization.MAX,
        ),
        sensor_manager=SensorManagerConfig(
            candidate_count=tr.gimbal_candidates, hold_s=tr.gimbal_hold_s,
        ),
        camera=CameraGeometry(math.radians(cam.fov_deg), cam.image_width_px, cam.image_height_px,
                              cam.range_m),
        gimbal_limits=GimbalLimits(math.radians(g.az_min_deg), math.radians(g.az_max_deg),
                                   math.radians(g.el_min_deg), math.radians(g.el_max_deg)),
        line_of_sight=city.line_of_sight,
        measurement_information=one_frame_information(noise, f_px, sigma_gps),
        gps_sigma_ne_m=sigma_gps,
        plausibility=Plausibility(map_half_size_m=city.half_size_m),
        plan_period_s=tr.plan_period_s,
        gimbal_hold_s=tr.gimbal_hold_s,
        status_rate_hz=tr.status_rate_hz,
        sharing=SharingConfig(
            estimate_period_s=1.0 / tr.estimate_share_rate_hz, path_period_s=1.0 / tr.path_share_rate_hz,
            gimbal_period_s=1.0 / tr.gimbal_share_rate_hz,
            path_claim_timeout_s=max(PATH_CLAIM_TIMEOUT_S, 2.0 / tr.path_share_rate_hz),
            path_options_message=tr.path_claim_message == "PATH_OPTIONS", events=event_sharing),
        altitude_m=scenario.uavs.altitude_m,
        loiter_radius_m=scenario.uavs.loiter_radius_m,
        road_search=road_search,
        road_network=RoadNetwork.from_graph(city.roads),
        line_of_sight_many=city.line_of_sight_many,
        custody=CustodyConfig() if mode is CooptrackMode.CUSTODY else None,
        gimbal_protocol=gimbal_protocol,
        detector_names=model.detector_names,
        association=model.association,
        peer_observation_lag_s=peer_observation_lag_s(event_sharing),
    )


def peer_observation_lag_s(events: EventSharingConfig | None) -> float:
    """How late a peer's latest observation of a track may reach us, s: with event sharing two
    refreshes (a peer that keeps observing a track sends it at least once a refresh, so what we
    hold lags by up to one refresh, and by two when one send is lost); with periodic sharing,
    nothing to speak of (0). Without it, one lost send would delete a track a peer still watches
    (:meth:`gcs.unnamed_detections.DetectionNamer.stale`)."""
    return 0.0 if events is None else 2.0 * events.refresh_s


def _peer_estimate_max_age_s(tr: TrackerConfig, events: EventSharingConfig | None) -> float:
    """How old a peer's estimate may be and still be used: two share periods (one lost share
    does not silence a peer); with event sharing, a peer's last share is its news until its
    next, so :data:`EVENT_PEER_ESTIMATE_REFRESHES` refreshes."""
    periodic = max(PEER_ESTIMATE_MAX_AGE_S, 2.0 / tr.estimate_share_rate_hz)
    return periodic if events is None else max(periodic, EVENT_PEER_ESTIMATE_REFRESHES * events.refresh_s)


def one_frame_information(noise: AngleNoise, f_px: float,
                          gps_sigma_ne_m: float) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """``(p_target_ne (2,), p_uav_ned (3,)) -> (2, 2)``: the information (1/m^2) of one frame's
    ground fix of a target, for the sensor manager's eq. (12)."""
    sigma_theta = noise.sigma_theta_rad(f_px)

    def information(p_target_ne: np.ndarray, p_uav_ned: np.ndarray) -> np.ndarray:
        p_target = np.array([p_target_ne[0], p_target_ne[1], 0.0])
        return np.linalg.inv(ground_fix_covariance(p_target, p_uav_ned, sigma_theta, gps_sigma_ne_m))

    return information


def with_camera(setup: TrackerSetup, camera: CameraIntrinsics) -> TrackerSetup:
    """The setup with the vehicle's camera (:mod:`gcs.camera_info`) in place of the configured
    one: its image, its focal length and what follows from them; the detection range stays."""
    geometry = CameraGeometry(camera.fov_horizontal_rad, camera.image_width_px, camera.image_height_px,
                              setup.camera.max_range_m)
    return replace(setup, f_px=camera.f_px, camera=geometry,
                   measurement_information=one_frame_information(setup.angle_noise, camera.f_px,
                                                                 setup.gps_sigma_ne_m))
