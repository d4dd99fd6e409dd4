"""The tracker node: one per vehicle, sans-IO (paper Fig. 2, docs/architecture.md#nodes-and-runners).

``handle(msg, link, t_s)`` takes one decoded MAVLink message from the vehicle link or the team
link; ``tick(t_s)`` runs whatever is due. Both return :class:`Outgoing` messages for the runner to
encode and send; the node never reads a clock or touches a socket. ``t_s`` is the vehicle's
simulated time (the runner extrapolates it from the telemetry while the vehicle is silent).

Each tick:

1. detections whose capture time the telemetry now covers update the filters with the pose
   reported at that instant (:mod:`gcs.pose_history`, :mod:`gcs.tracks`);
2. every plan period (0.1 s): all filters are predicted to now; in cooperative mode each target's
   estimate is fused with the peers' (Algorithm 1); the path is planned and deconflicted
   (eqs. 13-17, Algorithm 2) and a guided waypoint is sent when it changes; the estimates and
   the ranked path options go to the team at their share rates (the paper's, and the default:
   every plan; :mod:`gcs.cadence`);
3. every hold period (2 s, staggered by system id so the team decides in turn): the gimbal pose is
   chosen, deconflicted (eqs. 11-12, Algorithm 3), shared and held (with a gimbal share rate
   above one per hold, its claims are sent again in between); in between the mount is re-aimed
   at the pose's centre target as the UAV moves, sweeping the target's 2-sigma ellipse when it is
   wider than the image (a search; an addition to the paper, see ``_aim_mount``);
   with ``setup.road_search`` (an addition to the paper, :mod:`gcs.target_search`), a target out
   of view is instead represented by road-constrained hypotheses that learn from every frame in
   which it is not seen, and the gimbal looks at their heaviest reachable cluster;
4. once a second: TRACKER_STATUS (with whether the vehicle lets the tracker point its gimbal,
   :mod:`gcs.gimbal_control`);
5. every ``setup.ground_station_period_s`` (1 s): every track for a ground station's map, as
   ADSB_VEHICLE (:mod:`gcs.adsb_tracks`) and TARGET_ESTIMATE (for its covariance), on the
   ``GCS`` link, which a runner sends to a ground station or drops.

Method 1 (independent) is the same node with the team link off: nothing is sent to or taken from
the team. The custody method (``setup.custody``, :mod:`gcs.custody_planner`) replaces step 2's
path (eqs. 13-17, Algorithm 2) with the team's allocation of targets and a viewpoint over the
UAV's own group, and sends CUSTODY_BIDs once a second instead of path claims. The tracker speaks
as its vehicle's sysid with component 191 (onboard computer).
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from gcs import decisions
from gcs import deconfliction as dc
from gcs.adsb_tracks import TrackReport, adsb_vehicle
from gcs.cadence import SCHEDULE_TOLERANCE_S, Cadence
from gcs.camera_info import MAVLINK_MSG_ID_CAMERA_INFORMATION, CameraIntrinsics, CameraQuery
from gcs.config import TrackerSetup, with_camera
from gcs.custody import position_sigma_m
from gcs.custody_planner import CustodyPlanner, CustodyView, ViewGeometry, viewpoint_candidates
from gcs.event_sharing import EventSharing
from gcs.kernel_warmup import warm_up
from gcs.peer_guard import PeerGuard
from gcs.pose_history import PoseHistory, ReportedPose
from gcs.sensor_manager import footprint_half_size_m, search_aim_point
from gcs.target_search import NullSearch, TargetSearch
from gcs.team_fusion import NoTeam, TeamFusion, track_is_lost
from gcs.team_labels import TeamLabels
from gcs.team import TeamCounters, TeamState
from gcs.tracks import TrackBank
from gcs.unnamed_detections import DetectionNamer
from gcs.vehicle_client import VehicleClient
from protocol import messages
from mission.frames import wrap_pi
from mission.gimbal_attitude import attitude_frame, checked_quaternion

logger = logging.getLogger(__name__)

MAV_COMP_ID_ONBOARD_COMPUTER = 191
MAV_COMP_ID_AUTOPILOT1 = 1
_GIMBAL_COMPONENTS = (154, 171, 172, 173, 174, 175)  # MAV_COMP_ID_GIMBAL, _GIMBAL2 .. _GIMBAL6
_CAMERA_COMPONENTS = range(100, 106)  # MAV_COMP_ID_CAMERA .. _CAMERA6
DEVICE_MESSAGES: dict[int, tuple[str, ...]] = {
    **{c: ("GIMBAL_DEVICE_ATTITUDE_STATUS",) for c in _GIMBAL_COMPONENTS},
    **{c: ("CAMERA_INFORMATION", "TARGET_DETECTION") for c in _CAMERA_COMPONENTS},
}
"""What the tracker takes from its vehicle's components other than the autopilot (component 1,
whose every message it reads): a gimbal device's attitude, a camera's description and its
detections. Liveness (HEARTBEAT) and command answers are the autopilot's."""
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
LOG_ESTIMATE_RATE_HZ = 2.0
"""Rate (Hz) of the estimates Method 1 writes to its tlog and monitor (it has no team link)."""
MAX_TELEMETRY_LEAD_S = 30.0
"""Telemetry stamped further than this ahead of the vehicle clock is refused (a hostile or corrupt
timestamp would otherwise freeze the pose history in the future)."""
MAX_ALTITUDE_M = 5000.0
UNCUED_SPEED_MPS = 5.0
"""The briefed speed of a target first detected with no cue to take one from, m/s."""
OWN_OBSERVATION_FLAG = messages.EstimateFlags.OWN_OBSERVATION.value
FUSED_FLAG = messages.EstimateFlags.FUSED.value
COASTING_FLAG = messages.EstimateFlags.COASTING.value
LOST_FLAG = messages.EstimateFlags.LOST.value
"""The bits of a TARGET_ESTIMATE's flags (messages.EstimateFlags), as ints."""



class Link(enum.Enum):
    VEHICLE = "vehicle"
    TEAM = "team"
    LOG = "log"  # recorded in the tracker's tlog only
    GCS = "gcs"  # for a ground station's map; neither recorded nor needed by any tracker


@dataclass(frozen=True)
class Outgoing:
    link: Link
    message: Any


@dataclass
class ConflictTally:
    """Decisions and conflicts of one kind (Fig. 6 gimbal, Fig. 7 path)."""

    decisions: int = 0
    decisions_with_conflict: int = 0
    per_target: dict[int, int] = field(default_factory=dict)
    multi_target: int = 0

    def add(self, contested: frozenset[int]) -> None:
        self.decisions += 1
        if contested:
            self.decisions_with_conflict += 1
            for t in contested:
                self.per_target[t] = self.per_target.get(t, 0) + 1
            self.multi_target += len(contested) >= 2


class TrackerNode:
    """The cooperative tracker of one UAV; see the module docstring."""

    def __init__(self, setup: TrackerSetup) -> None:
        warm_up()  # the compiled kernels, ready before any real-time loop (gcs.kernel_warmup)
        self.setup = setup
        self.sysid = setup.sysid
        # the custody method shares and fuses as Method 2 does
        self.cooperative = setup.mode is not messages.CooptrackMode.INDEPENDENT
        self.mav = setup.mavlink
        self.poses = PoseHistory()
        self.client = VehicleClient(self.mav, self.sysid, setup.origin, gimbal_protocol=setup.gimbal_protocol,
                                    own_compid=MAV_COMP_ID_ONBOARD_COMPUTER)
        self.counters = TeamCounters()
        self.guard = PeerGuard(setup.peer_guard)
        self.labels = TeamLabels(setup.target_ids, lambda: self.tracks.target_ids, lambda: self.namer.started)
        self.team = TeamState(self.sysid, setup.origin, setup.target_ids, setup.plausibility,
                              self.counters, self.labels)
        self.tracks = TrackBank(self.sysid, setup.cue, setup.f_px, setup.angle_noise, setup.filter_config,
                                setup.camera.max_range_m)
        self.path_tally = ConflictTally()
        self.gimbal_tally = ConflictTally()
        self.path_target_id: int | None = None
        self.gimbal_pose = None
        self._pending_detections: list[messages.TargetDetection] = []
        self._dropped_detections = 0
        self._plan_schedule = Cadence(setup.plan_period_s, first_s=0.0)
        self._next_gimbal_s = setup.gimbal_hold_s * (self.sysid - 1) / max(1, setup.team_size)
        self._next_status_s = 0.0
        self._next_log_estimates_s = 0.0
        self._next_ground_station_s = 0.0
        self.ground_station_dropped = 0
        """Tracks not sent to the ground station: not representable in its messages."""
        self._next_heartbeat_s = 0.0
        self.camera_query = CameraQuery()
        self.namer = DetectionNamer(self.sysid, association=setup.association)
        self._epoch = 0
        self._estimate_share = Cadence(setup.sharing.estimate_period_s)
        self.event_sharing = (EventSharing(setup.sharing.events, setup.filter_config.sigma_accel_mps2)
                              if setup.sharing.events is not None else None)
        """Which estimates are news to the peers, with event sharing (None: all, periodically)."""
        self._path_share = Cadence(setup.sharing.path_period_s)
        # between two gimbal decisions, the held claims again (only when shared more often)
        self._gimbal_resend = (Cadence(setup.sharing.gimbal_period_s)
                               if setup.sharing.gimbal_period_s < setup.gimbal_hold_s - SCHEDULE_TOLERANCE_S else None)
        self._gimbal_claims: list[Outgoing] = []
        self._path_deconfliction = dc.PathDeconflictionConfig(claim_timeout_s=setup.sharing.path_claim_timeout_s)
        self._last_waypoint: tuple[np.ndarray, float] | None = None  # (aim point, time sent)
        self._last_mount: tuple[float, float, float] | None = None  # (pitch, yaw, time)
        self.now_s = 0.0
        self.search: TargetSearch | NullSearch = NullSearch(setup.camera)
        if setup.road_search is not None and setup.road_network is not None:
            self.search = TargetSearch(
                setup.target_ids, np.hypot(*setup.cue.v_ne_mps.T),
                setup.road_network, setup.road_search, setup.camera, setup.line_of_sight_many,
            )
        self._detected_since_plan: set[int] = set()
        # the custody planner (gcs.custody), when the setup asks for it
        self.custody: CustodyPlanner | None = None
        if setup.custody is not None:
            self.custody = CustodyPlanner(
                self.sysid, setup.custody,
                ViewGeometry(setup.altitude_m, setup.loiter_radius_m, setup.camera.max_range_m),
                viewpoint_candidates(setup.road_network), setup.planner.cruise_speed_mps,
                setup.line_of_sight_many)
            self._bid_share = Cadence(setup.custody.bid_period_s)
            self._viewpoint_schedule = Cadence(setup.custody.viewpoint_period_s)
        self.team_fusion: TeamFusion | NoTeam = (
            TeamFusion(setup, self.team, self.guard, self.tracks, self.search, self.counters)
            if self.cooperative else NoTeam())

    # ------------------------------------------------------------------ input
    def handle(self, msg: Any, link: Link, t_s: float) -> list[Outgoing]:
        """Take one decoded message. Never raises on bad content: it is counted and dropped."""
        if t_s > self.now_s:  # max(now, t_s)
            self.now_s = t_s
        if link is Link.TEAM:
            if self.cooperative:
                sysid = msg.get_srcSystem()
                if self.event_sharing is not None and sysid != self.sysid:
                    self.event_sharing.peer_heard(self.now_s, self.team.peer_last_heard_s.get(sysid))
                self.team.on_message(msg, sysid, self.now_s)
            return []
        if msg.get_srcSystem() != self.sysid:
            return []  # another system on the vehicle link (a ground station, another vehicle)
        component = msg.get_srcComponent()
        if component != MAV_COMP_ID_AUTOPILOT1 and msg.get_type() not in DEVICE_MESSAGES.get(component, ()):
            return []  # the vehicle's other components speak for themselves only
        try:
            self._on_vehicle_message(msg)
        except (ValueError, messages.MessageError) as exc:
            self.counters.rejected_implausible += 1
            logger.info("dropped %s from the vehicle: %s", msg.get_type(), exc)
        return []

    def _on_vehicle_message(self, msg: Any) -> None:
        """Vehicle telemetry into the pose history, detections into the queue; implausible values
        (non-finite, out of range, a time far ahead of the vehicle's clock) raise ValueError."""
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.client.on_heartbeat(self.now_s)
        elif kind == "GLOBAL_POSITION_INT":
            t_s = self._telemetry_time(msg.time_boot_ms)
            p = self.setup.origin.to_ned(msg.lat * 1e-7, msg.lon * 1e-7,
                                         self.setup.origin.alt_m + msg.relative_alt * 1e-3)
            v = (msg.vx * 1e-2, msg.vy * 1e-2, msg.vz * 1e-2)  # cm/s, ints
            limit = self.setup.plausibility.map_half_size_m + self.setup.plausibility.map_margin_m
            north_m, east_m, down_m = p_m = p.tolist()
            if max(abs(north_m), abs(east_m)) > limit or not -MAX_ALTITUDE_M <= down_m <= 0.0:
                raise ValueError(f"vehicle position {p} is outside the mission area")
            self.poses.add_position(t_s, p_m, v)
        elif kind == "ATTITUDE":
            t_s = self._telemetry_time(msg.time_boot_ms)
            angles = (msg.roll, msg.pitch, msg.yaw)
            if not all(math.isfinite(a) and abs(a) <= 2.0 * math.pi for a in angles):
                raise ValueError(f"attitude {angles} is not a set of angles")
            self.poses.add_attitude(t_s, *angles)
        elif kind == "GIMBAL_DEVICE_ATTITUDE_STATUS":
            # the camera's full attitude, in the frame the flags name (mission.gimbal_attitude)
            t_s = self._telemetry_time(msg.time_boot_ms)
            frame = attitude_frame(msg.flags)  # AttitudeFrameError (a ValueError): both frames
            self.poses.add_camera_attitude(t_s, checked_quaternion(msg.q), frame)
        elif kind == "TARGET_DETECTION":
            det = messages.TargetDetection.from_mavlink(msg)
            self._telemetry_time(round(det.time_s * 1e3))
            cam = self.setup.camera
            if abs(det.x_px) > cam.image_width_px or abs(det.y_px) > cam.image_height_px:
                raise ValueError(f"detection at ({det.x_px}, {det.y_px}) px is outside the image")
            self._pending_detections.append(det)
        elif kind == "CAMERA_INFORMATION":
            self._adopt_camera(CameraIntrinsics.from_mavlink(msg))
        elif kind == "COMMAND_ACK":
            self.client.on_command_ack(msg)
        elif kind == "GIMBAL_MANAGER_STATUS":
            self.client.on_gimbal_manager_status(msg)

    def _adopt_camera(self, camera: CameraIntrinsics) -> None:
        """The vehicle's CAMERA_INFORMATION replaces the configured camera (:mod:`gcs.camera_info`)."""
        if camera == self.camera_query.camera:
            return
        self.camera_query.camera = camera
        self.setup = with_camera(self.setup, camera)
        self.tracks.set_focal_length(camera.f_px)
        self.search.camera = self.setup.camera
        if isinstance(self.team_fusion, TeamFusion):
            self.team_fusion.setup = self.setup
        logger.info("vehicle %d's camera: %d x %d px, f = %.1f px (%.1f deg wide)", self.sysid,
                    camera.image_width_px, camera.image_height_px, camera.f_px,
                    math.degrees(camera.fov_horizontal_rad))

    def _telemetry_time(self, time_boot_ms: int) -> float:
        """A telemetry timestamp in seconds, refused when it jumps far ahead of the vehicle clock."""
        t_s = time_boot_ms * 1e-3
        latest = self.poses.latest_time_s
        reference = max(self.now_s, latest if latest is not None else 0.0)
        if t_s > reference + MAX_TELEMETRY_LEAD_S:
            raise ValueError(f"telemetry time {t_s:.1f} s is far ahead of the vehicle clock {reference:.1f} s")
        return t_s

    # ------------------------------------------------------------------ time
    def tick(self, t_s: float) -> list[Outgoing]:
        """Run what is due at ``t_s``; return the messages to send."""
        self.now_s = max(self.now_s, t_s)
        out: list[Outgoing] = [Outgoing(Link.VEHICLE, m) for m in self.client.tick(self.now_s)]
        if self.client.vehicle_alive(self.now_s) and self.camera_query.due(self.now_s):
            out += [Outgoing(Link.VEHICLE, m) for m in
                    self.client.request_message(self.now_s, MAVLINK_MSG_ID_CAMERA_INFORMATION)]
        elif self.camera_query.given_up(self.now_s):
            logger.warning("vehicle %d has not described its camera: the configured one stays", self.sysid)
        if self.now_s >= self._next_heartbeat_s:
            self._next_heartbeat_s = self.now_s + 1.0
            out.append(Outgoing(Link.VEHICLE, self.mav.MAVLink_heartbeat_message(
                MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)))
        pose = self.poses.latest()
        if pose is not None and not self.tracks.started:
            self.tracks.start(pose)
        if self.tracks.started:
            self._process_detections()
        # this plan's scheduled instant; ticks a rounding error early count as on time
        instant_s = self._plan_schedule.scheduled(self.now_s) if pose is not None else None
        if instant_s is not None and self.client.vehicle_alive(self.now_s):
            out += self._plan(pose, instant_s)
        if not self.cooperative and self.tracks.started and self.now_s >= self._next_log_estimates_s:
            # Method 1 shares nothing, but its tlog (and a monitor) still shows what it knows.
            self._next_log_estimates_s = self.now_s + 1.0 / LOG_ESTIMATE_RATE_HZ
            out += [Outgoing(Link.LOG, self._estimate_message(t)) for t in self.tracks.target_ids]
        if self.now_s >= self._next_status_s:
            self._next_status_s = self.now_s + 1.0 / self.setup.status_rate_hz
            out.append(Outgoing(Link.TEAM if self.cooperative else Link.LOG, self._status()))
        if self.tracks.started and self.now_s >= self._next_ground_station_s:
            self._next_ground_station_s = self.now_s + self.setup.ground_station_period_s
            out += self._ground_station_tracks()
        return out

    def _process_detections(self) -> None:
        covered = self.poses.latest_time_s
        keep = []
        unnamed: dict[float, list[messages.TargetDetection]] = {}  # by capture time: one frame each
        for det in sorted(self._pending_detections, key=lambda d: d.time_s):
            if covered is not None and det.time_s <= covered + 1e-6:
                pose = self.poses.pose_at(det.time_s)
                if pose is None:
                    self._dropped_detections += 1
                elif det.target_id == messages.NO_TARGET:
                    unnamed.setdefault(det.time_s, []).append(det)
                else:
                    self._observe(det.target_id, det, pose)
            elif covered is None or det.time_s - covered < 1.0:
                keep.append(det)  # the telemetry of that instant has not arrived yet
            else:
                self._dropped_detections += 1
        self._pending_detections = keep
        for time_s, frame in sorted(unnamed.items()):  # named by association (gcs.unnamed_detections)
            pose = self.poses.pose_at(time_s)
            # a detector that names targets leaves unnamed only what it does not know: then no
            # track but those started from unnamed detections may take those
            closed = ([t for t in self.tracks.target_ids if t not in self.namer.started]
                      if self.setup.detector_names else ())
            searched = [t for t in self.tracks.target_ids if self.search.is_searching(t)]
            for target_id, det in self.namer.name(frame, pose, self.tracks, closed, searched):
                self._observe(target_id, det, pose, named=False)
            self._detected_since_plan.update(self.namer.updated)  # by PDA updates (association "jpda")
        for target_id in [t for t in self.tracks.target_ids if t not in self.team.target_ids]:
            self._add_target(target_id)

    def _observe(self, target_id: int, det: messages.TargetDetection, pose: ReportedPose,
                 named: bool = True) -> None:
        """One detection of a track into the bank (a searched one through its hypotheses). A
        detection named by association that the hypotheses do not explain does not restart the
        track: it may be a false alarm."""
        searched = self.search.is_searching(target_id)
        outcome = self.tracks.observe(target_id, det.x_px, det.y_px, pose,
                                      partial(self.search.redetect, target_id) if searched else None,
                                      restart_unexplained=named)
        if named or outcome is not None:
            self._detected_since_plan.add(target_id)

    def _add_target(self, target_id: int) -> None:
        """A target the track bank started from its first detection (not in the cue): the team
        state takes the peers' estimates of it from now on, and the road search searches for it
        at the cue's typical speed."""
        self.team.target_ids = self.team.target_ids | {target_id}
        speeds = np.hypot(*self.setup.cue.v_ne_mps.T)
        self.search.add_target(target_id, float(np.median(speeds)) if speeds.size else UNCUED_SPEED_MPS)

    def _delete_unseen_tracks(self, now_s: float) -> None:
        """Delete the tracks started from detections that neither this UAV nor a peer has
        observed for ``DELETE_UNSEEN_S`` (:mod:`gcs.unnamed_detections`; a peer's observation
        for ``peer_observation_lag_s`` longer, the time its news may take to reach us): a false
        alarm's track or a lost target's duplicate, not to be reported, shared or planned for any
        longer."""
        last_observed_s = partial(self._team_last_observed_s, peer_grace_s=self.setup.peer_observation_lag_s)
        for target_id in self.namer.stale(self.tracks.target_ids, last_observed_s, now_s):
            self.tracks.delete(target_id)
            self.search.drop_target(target_id)
            self.team.forget_track(target_id)
            if self.event_sharing is not None:
                self.event_sharing.forget(target_id)
            if self.path_target_id == target_id:
                self.path_target_id = None
            if self.gimbal_pose is not None and target_id in (*self.gimbal_pose.pose.target_ids,
                                                              self.gimbal_pose.pose.centre_target_id):
                self.gimbal_pose = None

    # ------------------------------------------------------------------ decisions
    def _plan(self, pose: ReportedPose, instant_s: float) -> list[Outgoing]:
        """One plan, a pipeline of stages; ``instant_s``: its scheduled instant, for the share
        cadences. ``pose`` is the latest frame's reported pose."""
        now = self.now_s
        pose_now = self._pose_now(pose)
        self.tracks.predict(pose_now)  # 1. every filter to now
        self._delete_unseen_tracks(now)
        self.team_fusion.step(now, pose, pose_now, self._detected_since_plan)  # 2. peers screened, fused
        self.search.step(now, pose, pose_now, self.tracks, self._detected_since_plan,  # 3. road search
                         self.team_fusion.peer_observed_s)
        self._detected_since_plan = set()
        knowledge = self.tracks.knowledge()
        self._epoch += 1
        if self.custody is not None:  # 4. path and gimbal
            out = self._custody_decisions(pose, knowledge, instant_s)
        else:
            out = self._paper_decisions(pose, knowledge, instant_s)
        return out + self._share_estimates(knowledge, instant_s)  # 5. the estimates to the team

    def _share_estimates(self, knowledge, instant_s: float) -> list[Outgoing]:
        """The estimates to the team at the estimate share rate (cooperating trackers): every
        one, or with event sharing those that are news to the peers (:mod:`gcs.event_sharing`)."""
        if not (self.cooperative and self._estimate_share.due(instant_s)):
            return []
        # the filters are as the knowledge read them: its rows are their estimates
        rows = [(target_id, (knowledge.p_ne_m[k], knowledge.v_ne_mps[k], knowledge.cov_pos_vel[k]))
                for k, target_id in enumerate(knowledge.target_ids)]
        events = self.event_sharing
        if events is not None:
            events.begin_share(instant_s)
            filters, label_of = self.tracks.filters, self.labels.label_of
            rows = [(t, est) for t, est in rows
                    if events.due(t, filters[t].t_s, *est, filters[t].last_observed_s, label_of(t),
                                  track_is_lost(self.search, self.tracks, t))]
        return [Outgoing(Link.TEAM, self._estimate_message(target_id, est)) for target_id, est in rows]

    def _paper_decisions(self, pose: ReportedPose, knowledge, instant_s: float) -> list[Outgoing]:
        """The paper's path (eqs. 13-17, Algorithm 2) and gimbal (eqs. 11-12, Algorithm 3)."""
        setup, now = self.setup, self.now_s
        out: list[Outgoing] = []
        peer_paths = self.team.path_claims() if self.cooperative else None
        path = decisions.decide_path(
            self.sysid, pose.p_ned_m[:2], knowledge, setup.filter_config.sigma_accel_mps2**2,
            setup.planner, peer_paths, now,
            self._path_deconfliction,
            current_target_id=self.path_target_id, commitment=setup.path_commitment,
            # the team, and any other peer heard claiming: who may take part in Algorithm 2
            participants=max(setup.team_size, 1 + len(peer_paths or ())),
        )
        if path is not None:
            if self.cooperative:
                self.path_tally.add(path.contested_targets)
                self.counters.path_conflicts += bool(path.contested_targets)
                if self._path_share.due(instant_s):
                    out += self._path_claims(path)
            self.path_target_id = path.option.target_id
            aim = path.option.aim_point_ne_m
            if self.search.is_searching(path.option.target_id):
                # fly to where the target most probably is, not to the mean of its hypotheses
                aim = self.search.believed_position(path.option.target_id, path.option.arrival_time_s)
            out += self._steer(aim)
        return out + self._gimbal_decisions(pose, knowledge, instant_s)

    def _gimbal_decisions(self, pose: ReportedPose, knowledge, instant_s: float) -> list[Outgoing]:
        """The gimbal (eqs. 11-12, Algorithm 3) every hold period, its claims shared, and the
        mount re-aimed in between."""
        out: list[Outgoing] = []
        if self.now_s >= self._next_gimbal_s:
            self._next_gimbal_s += self.setup.gimbal_hold_s
            self._gimbal_claims = self._choose_gimbal(pose, knowledge)
            out += self._gimbal_claims
            if self._gimbal_resend is not None:
                self._gimbal_resend.restart(instant_s)
        elif self._gimbal_claims and self._gimbal_resend is not None and self._gimbal_resend.due(instant_s):
            out += self._gimbal_claims
        return out + self._aim_mount(pose, knowledge)

    def _custody_decisions(self, pose: ReportedPose, knowledge, instant_s: float) -> list[Outgoing]:
        """The custody method (:mod:`gcs.custody_planner`): bid, allocate and fly to the group's
        viewpoint; the gimbal is the paper's (eqs. 11-12, Algorithm 3), as in Method 2."""
        rebid = self._bid_share.due(instant_s)
        decision = self.custody.decide(
            pose.p_ned_m[:2], self._custody_view(pose, knowledge),
            self.team.custody_bids(self.now_s, self.setup.custody.bid_timeout_s),
            rebid=rebid, reconsider=self._viewpoint_schedule.due(instant_s))
        out = self._bid_messages() if rebid else []
        self.path_target_id = decision.path_target_id
        out += self._steer(decision.viewpoint_ne_m)
        return out + self._gimbal_decisions(pose, knowledge, instant_s)

    def _custody_view(self, pose: ReportedPose, knowledge) -> CustodyView:
        """What the custody planner reads of this tracker's knowledge (:class:`CustodyView`)."""
        now, ids = self.now_s, knowledge.target_ids
        where = self._believed_positions(knowledge)
        lead = np.minimum(np.hypot(*(where - pose.p_ned_m[:2]).T) / self.setup.planner.cruise_speed_mps,
                          self.setup.custody.max_lead_s)
        team_seen = [self._team_last_observed_s(t) for t in ids]
        return CustodyView(
            target_ids=ids, where_ne_m=where, ahead_ne_m=where + lead[:, None] * knowledge.v_ne_mps,
            sigma_m=position_sigma_m(knowledge.cov_ne_m2),
            since_seen_s=np.minimum(now - np.array(team_seen), now),  # never seen: since the start
        )

    def _team_last_observed_s(self, target_id: int, peer_grace_s: float = 0.0) -> float:
        """When this UAV or a peer the guard does not ban last observed the target itself, s
        (-inf: never); a peer's claim is taken no later than now, and ``peer_grace_s`` later
        (the deletion's allowance for its news to reach us)."""
        now = self.now_s
        own = self.tracks.filters[target_id].last_observed_s
        times = [min(t, now) + peer_grace_s for sysid, t in self.team.peer_observations(target_id).items()
                 if not self.guard.is_banned(sysid, now)]
        return max(times + ([own] if own is not None else []), default=-math.inf)

    def _believed_positions(self, knowledge) -> np.ndarray:
        """(K, 2) where each target most probably is: its estimate, or for a searched target its
        heaviest cluster of hypotheses (:meth:`TargetSearch.path_aim_point`)."""
        where = knowledge.p_ne_m.copy()
        for k, t in enumerate(knowledge.target_ids):
            if self.search.is_searching(t):
                where[k] = self.search.believed_position(t)
        return where

    def _pose_now(self, pose: ReportedPose) -> ReportedPose:
        if pose.time_s >= self.now_s:
            return pose
        dt = self.now_s - pose.time_s  # extrapolate the last report at constant velocity
        return ReportedPose(self.now_s, pose.p_ned_m + dt * pose.v_ned_mps, pose.v_ned_mps,
                            pose.roll_rad, pose.pitch_rad, pose.yaw_rad, pose.rot_ned_from_camera)

    def _steer(self, aim_ne_m: np.ndarray) -> list[Outgoing]:
        setup = self.setup
        last = self._last_waypoint
        moved = last is None or np.hypot(*(aim_ne_m - last[0])) > setup.commands.waypoint_deadband_m
        if not moved and self.now_s - last[1] < setup.commands.waypoint_refresh_s:
            return []
        self._last_waypoint = (np.array(aim_ne_m, float), self.now_s)
        msgs = self.client.reposition(self.now_s, [aim_ne_m[0], aim_ne_m[1], 0.0],
                                      setup.altitude_m, setup.loiter_radius_m)
        return [Outgoing(Link.VEHICLE, m) for m in msgs]

    def _choose_gimbal(self, pose: ReportedPose, knowledge) -> list[Outgoing]:
        setup = self.setup
        # searched targets are looked for where their hypotheses are (gcs.target_search)
        knowledge, detection_probability = self.search.gimbal_view(knowledge, pose.p_ned_m)
        result = decisions.decide_gimbal(
            self.sysid, pose.p_ned_m, (pose.roll_rad, pose.pitch_rad, pose.yaw_rad), knowledge,
            setup.camera, setup.gimbal_limits, setup.line_of_sight, setup.measurement_information,
            setup.sensor_manager, self.team.gimbal_claims() if self.cooperative else None, self.now_s,
            detection_probability=detection_probability,
        )
        if result is None:
            return []
        self.gimbal_pose = result
        self._last_mount = None  # aim at the new pose now
        out = []
        if self.cooperative:
            self.gimbal_tally.add(result.overlap_targets)
            self.counters.gimbal_conflicts += bool(result.overlap_targets)
            for option in result.shared_options:
                wire = decisions.wire_gimbal_option(option)
                centre = option.centre_target_id
                claim = messages.GimbalClaim(
                    self.now_s, self._epoch, wire.log_cost, centre if centre is None else self.labels.label_of(centre),
                    float(np.clip(math.degrees(option.mount_pitch_rad), -90, 90)),
                    math.degrees(wrap_pi(option.mount_yaw_rad)), tuple(map(self.labels.label_of, wire.target_ids)),
                    wire.distances_m,
                )
                out.append(Outgoing(Link.TEAM, claim.to_mavlink(setup.origin)))
        return out

    def _aim_mount(self, pose: ReportedPose, knowledge) -> list[Outgoing]:
        """Keep the held pose's centre target in the middle of the image as the UAV moves.

        When that target's uncertainty is wider than the image, the aim point instead sweeps its
        2-sigma ellipse, one point per ``mount_refresh_s`` (:func:`gcs.sensor_manager.search_aim_point`).
        """
        if self.gimbal_pose is None:
            return []
        pose_held = self.gimbal_pose.pose
        centre = pose_held.centre_target_id
        if not pose_held.target_ids and self.path_target_id is not None:
            centre = self.path_target_id  # nothing reachable: look at the target the flight is for
        k = knowledge.target_ids.index(centre)
        p_ne = knowledge.p_ne_m[k]
        road_aim = self.search.aim_point(centre, pose.p_ned_m) if self.search.is_searching(centre) else None
        if road_aim is not None:
            p_ne = road_aim
        elif self.setup.search_uncertain_targets:
            # search the 2-sigma ellipse when it is wider than the image (sensor_manager docstring)
            slant_m = float(np.linalg.norm(np.array([p_ne[0], p_ne[1], 0.0]) - pose.p_ned_m))
            half_m = footprint_half_size_m(slant_m, self.setup.camera)
            step = int(self.now_s / self.setup.commands.mount_refresh_s + 1e-6)
            p_ne = search_aim_point(p_ne, knowledge.cov_ne_m2[k], half_m, step)
        target = np.array([p_ne[0], p_ne[1], 0.0])
        rel = target - pose.p_ned_m
        pitch = math.degrees(math.atan2(-rel[2], math.hypot(rel[0], rel[1])))
        yaw = math.degrees(wrap_pi(math.atan2(rel[1], rel[0]) - pose.yaw_rad))
        last = self._last_mount
        if last is not None and (
            self.now_s - last[2] < self.setup.commands.mount_refresh_s
            and abs(pitch - last[0]) < self.setup.commands.mount_deadband_deg
            and abs(wrap_pi(math.radians(yaw - last[1]))) < math.radians(self.setup.commands.mount_deadband_deg)
        ):
            return []
        self._last_mount = (pitch, yaw, self.now_s)
        return [Outgoing(Link.VEHICLE, m) for m in self.client.point_mount(self.now_s, pitch, yaw)]

    # ------------------------------------------------------------------ team messages
    def _path_claims(self, path: decisions.PathDecision) -> list[Outgoing]:
        """The decision's shared options, best first: one PATH_OPTIONS, or one PATH_CLAIM each."""
        label_of, origin, options = self.labels.label_of, self.setup.origin, path.shared_options

        def second_of(option) -> int:
            return messages.NO_TARGET if option.second_target_id is None else label_of(option.second_target_id)

        if self.setup.sharing.path_options_message:
            best = options[0]
            return [Outgoing(Link.TEAM, messages.PathOptions(
                self.now_s, self._epoch, tuple(label_of(o.target_id) for o in options),
                tuple(float(o.value) for o in options), second_of(best), best.aim_point_ne_m).to_mavlink(origin))]
        return [Outgoing(Link.TEAM, messages.PathClaim(self.now_s, self._epoch, label_of(o.target_id), float(o.value),
                                                       rank, second_of(o), o.aim_point_ne_m).to_mavlink(origin))
                for rank, o in enumerate(options)]

    def _bid_messages(self) -> list[Outgoing]:
        """The custody bids as CUSTODY_BIDs, 16 targets to a message."""
        items = list(self.custody.bids.items())
        size = messages.MAX_BID_TARGETS
        return [Outgoing(Link.TEAM, messages.CustodyBid(
                    self.now_s, tuple(self.labels.label_of(t) for t, _ in items[i:i + size]),
                    tuple(b for _, b in items[i:i + size])).to_mavlink(self.setup.origin))
                for i in range(0, len(items), size)]

    def _estimate_message(self, target_id: int,
                          shared: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> Any:
        """TARGET_ESTIMATE of the own filter of a target. ``shared``: the filter's shared estimate
        (p, v, cov), if the caller holds it (:meth:`TrackBank.knowledge`'s rows, the filter
        unchanged since)."""
        filt = self.tracks.filters[target_id]
        flags = 0  # the bits of messages.EstimateFlags, as an int: IntFlag arithmetic is slow
        if filt.last_observed_s is not None:
            flags |= OWN_OBSERVATION_FLAG
        if target_id in self.tracks.fused_ids:
            flags |= FUSED_FLAG
        if filt.last_observed_s is None or self.now_s - filt.last_observed_s > 1.0:
            flags |= COASTING_FLAG
        if track_is_lost(self.search, self.tracks, target_id):
            flags |= LOST_FLAG
        # the own estimate (TrackBank.own_estimate), checked once: by the message itself
        p_ne, v_ne, cov = filt.shared_estimate() if shared is None else shared
        typed = messages.TargetEstimate(filt.t_s, self.labels.label_of(target_id), p_ne, v_ne, cov,
                                        filt.last_observed_s, flags, self.labels.number_of(target_id))
        return typed.to_mavlink(self.setup.origin)

    def _ground_station_tracks(self) -> list[Outgoing]:
        """Every track for a ground station's map: its ADSB_VEHICLE (:mod:`gcs.adsb_tracks`), then
        its TARGET_ESTIMATE, which carries the covariance ADSB_VEHICLE has no field for. A track
        the messages cannot carry is counted in ``ground_station_dropped`` and skipped."""
        out = []
        for target_id in self.tracks.target_ids:
            shared = self.tracks.filters[target_id].shared_estimate()
            seen_s = self._team_last_observed_s(target_id)
            report = TrackReport(self.labels.label_of(target_id), shared[0], shared[1],
                                 self.now_s - seen_s if math.isfinite(seen_s) else None)
            try:
                pair = [adsb_vehicle(self.mav, self.setup.origin, report),
                        self._estimate_message(target_id, shared)]
            except (ValueError, messages.MessageError) as exc:
                self.ground_station_dropped += 1
                logger.debug("track %d not sent to the ground station: %s", target_id, exc)
                continue
            out += [Outgoing(Link.GCS, m) for m in pair]
        return out

    def _status(self) -> Any:
        c = self.counters
        mode = self.setup.mode
        path_target = messages.NO_TARGET if self.path_target_id is None else self.labels.label_of(self.path_target_id)
        status = messages.TrackerStatus(
            self.now_s, mode, c.packets_received, c.rejected_signature, c.rejected_malformed,
            c.rejected_implausible + self.guard.rejected, c.estimates_fused, c.path_conflicts, c.gimbal_conflicts,
            len(self.tracks.filters), path_target, int(self.client.vehicle_alive(self.now_s)),
            self.client.gimbal.state(), self.client.gimbal.commands_refused,
        )
        return status.to_mavlink(self.setup.origin)
