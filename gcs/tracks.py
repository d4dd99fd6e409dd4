"""The tracker's bank of target filters: cues, detections, prediction and fusion (Algorithm 1).

One :class:`gcs.estimation.TargetFilter` per target. Every filter starts from the mission cue
(:class:`mission.cue.Cue`); detections update it with the vehicle's reported pose at capture time;
:meth:`TrackBank.fuse` applies Algorithm 1 with the peers' latest estimates and *adopts* the fused
estimate into the own filter when it is not the own one, so what the planner, the sensor manager
and the team see is this UAV's current knowledge of the target (paper section III: "a combined
covariance matrix, P, representing the current knowledge about targets for the UAV is selected").
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gcs.estimation import FilterConfig, TargetFilter, UpdateOutcome
from gcs.fusion import Fuser, TrackEstimate, predict_cv
from gcs.measurement import AngleNoise, GeometryError, LosMeasurement, ground_fix, los_measurement
from gcs.pose_history import ReportedPose
from mission.cue import Cue
from protocol.messages import NO_TARGET

logger = logging.getLogger(__name__)

MAX_TRACKED_TARGETS = 64
"""Most targets a tracker tracks (beyond a larger cue): detections of further ids are counted and
dropped, so a flood of ids cannot grow the bank without bound."""

SearchPosterior = Callable[[float, np.ndarray, np.ndarray], "tuple[np.ndarray, np.ndarray] | None"]
"""(t_s, fix_ne (2,), fix_cov (2, 2)) -> posterior (mean (4,), cov (4, 4)) of a searched target or None."""

@dataclass(frozen=True)
class Knowledge:
    """What a tracker knows of all targets at ``t_s``. Shapes: K targets."""

    t_s: float
    target_ids: tuple[int, ...]
    p_ne_m: np.ndarray  # (K, 2)
    v_ne_mps: np.ndarray  # (K, 2)
    cov_pos_vel: np.ndarray  # (K, 4, 4) of [n, e, vn, ve]

    @property
    def cov_ne_m2(self) -> np.ndarray:
        return self.cov_pos_vel[:, :2, :2]


class TrackBank:
    """Filters of every target of one tracker."""

    def __init__(
        self,
        own_sysid: int,
        cue: Cue,
        f_px: float,
        noise: AngleNoise,
        filter_config: FilterConfig,
        max_range_m: float,
    ) -> None:
        self.own_sysid = own_sysid
        self.cue = cue
        self.target_ids = cue.target_ids
        """The cue's targets, then those first detected later, in the order they came."""
        self.max_targets = max(MAX_TRACKED_TARGETS, len(cue.target_ids))
        self._f_px = f_px
        self._noise = noise
        self._config = filter_config
        self._max_range_m = max_range_m
        self.filters: dict[int, TargetFilter] = {}
        self.outcomes: dict[str, int] = {}
        self.fused_ids: set[int] = set()
        """Targets whose estimate took in a peer's (Algorithm 1 adopted a fusion): information,
        once fused, stays in the estimate (TARGET_ESTIMATE's FUSED flag)."""

    def set_focal_length(self, f_px: float) -> None:
        """The camera's focal length (px) for the detections from now on (:mod:`gcs.camera_info`)."""
        self._f_px = f_px

    @property
    def started(self) -> bool:
        return bool(self.filters)

    def start(self, pose: ReportedPose) -> None:
        """Create every filter from its cue, at the first pose the vehicle reports.

        The cue describes the targets at its mission time. A tracker that starts later (a restart
        after a crash) predicts the cue from then to now, so its uncertainty has grown with the time
        elapsed and its peers' current estimates win Algorithm 1 at once.
        """
        elapsed_s = max(0.0, pose.time_s - self.cue.time_s)
        for cue in self.cue.targets:
            sigmas = [cue.sigma_pos_m**2] * 2 + [cue.sigma_vel_mps**2] * 2
            estimate = TrackEstimate(cue.target_id, cue.p_ne_m, cue.v_ne_mps, np.diag(sigmas), 0.0,
                                     self.own_sysid)
            state, cov = predict_cv(estimate, elapsed_s, self._config.sigma_accel_mps2)  # aged
            filt = TargetFilter.from_cue(
                cue.target_id, pose.time_s, state[:2], cue.sigma_pos_m,
                pose.p_ned_m, pose.v_ned_mps, self._config,
            )
            filt.adopt(state[:2], state[2:], cov, pose.p_ned_m)
            self.filters[cue.target_id] = filt

    def observe(
        self,
        target_id: int,
        x_px: float,
        y_px: float,
        pose: ReportedPose,
        search_posterior: SearchPosterior | None = None,
        restart_unexplained: bool = True,
    ) -> UpdateOutcome | None:
        """Update one filter with a detection taken at ``pose.time_s`` from ``pose``.

        ``search_posterior``, for a target being searched for, maps (t_s, fix (2,), fix cov
        (2, 2)) to the posterior of its hypotheses or None
        (:meth:`gcs.target_search.TargetSearch.redetect`); the filter then takes that posterior
        instead of an EKF update, or restarts from the fix when there is none.
        """
        filt = self.filters.get(target_id)
        if filt is None and target_id == NO_TARGET:  # a detection without identity: no track has it
            self._count("unnamed")
            return None
        if filt is None and len(self.target_ids) >= self.max_targets:
            self._count("bank_full")
            return None
        try:
            m = self._measurement(x_px, y_px, pose)
        except GeometryError:
            self._count(UpdateOutcome.DROPPED_GEOMETRY.name)
            return UpdateOutcome.DROPPED_GEOMETRY
        if filt is None:  # not in the cue: its track starts at its first detection
            try:
                self.filters[target_id] = TargetFilter.from_measurement(target_id, m, self._config)
            except GeometryError:
                self._count(UpdateOutcome.DROPPED_GEOMETRY.name)
                return UpdateOutcome.DROPPED_GEOMETRY
            self.target_ids = (*self.target_ids, int(target_id))
            self._count("STARTED")
            logger.info("target %d, not in the cue, tracked from its first detection", target_id)
            return UpdateOutcome.STARTED
        if search_posterior is not None:
            fix_ne, fix_cov = ground_fix(m, single_frame=True)
            posterior = search_posterior(m.t_s, fix_ne, fix_cov)
            if posterior is None and not restart_unexplained:  # an unnamed detection the search denies
                self._count("unexplained")
                return None
            outcome = filt.restart(m) if posterior is None else filt.redetect(m, posterior[0][:2], posterior[0][2:], posterior[1])
        else:
            filt.predict(pose.time_s, pose.p_ned_m, pose.v_ned_mps)
            outcome = filt.update(m)
        self._count(outcome.name)
        return outcome

    def delete(self, target_id: int) -> None:
        """Delete a track started from detections (not the cue's): it leaves the bank's ids and
        knowledge, and its id is not used again (:mod:`gcs.unnamed_detections`)."""
        if target_id in self.cue.target_ids:
            raise ValueError(f"target {target_id} is the cue's: its track is never deleted")
        if self.filters.pop(target_id, None) is not None:
            self.target_ids = tuple(t for t in self.target_ids if t != target_id)
            self.fused_ids.discard(target_id)
            self._count("DELETED")

    def observe_pda(self, target_id: int, pixels: Sequence[tuple[float, float]], betas: Sequence[float],
                    pose: ReportedPose) -> UpdateOutcome | None:
        """The PDA update of one track with one frame's detections (pixels ``(x_px, y_px)``,
        taken at ``pose``) and their association probabilities (:mod:`gcs.jpda`,
        :meth:`gcs.estimation.TargetFilter.update_pda`). A detection whose ray misses the
        ground counts as none of the target's; None if there is no such track."""
        filt = self.filters.get(target_id)
        if filt is None:
            return None
        ms, kept = [], []
        for (x_px, y_px), beta in zip(pixels, betas):
            try:
                ms.append(self._measurement(x_px, y_px, pose))
                kept.append(beta)
            except GeometryError:
                pass
        if not ms:
            self._count(UpdateOutcome.DROPPED_GEOMETRY.name)
            return UpdateOutcome.DROPPED_GEOMETRY
        filt.predict(pose.time_s, pose.p_ned_m, pose.v_ned_mps)
        outcome = filt.update_pda(ms, kept)
        self._count(outcome.name)
        return outcome

    def fix(self, x_px: float, y_px: float, pose: ReportedPose) -> tuple[np.ndarray, np.ndarray] | None:
        """The flat-ground fix (p (2,), cov (2, 2)) of a pixel seen from ``pose``, with the noise
        of one frame (``R_single``; None if the ray misses the ground)."""
        try:
            return ground_fix(self._measurement(x_px, y_px, pose), single_frame=True)
        except GeometryError:
            return None

    def _measurement(self, x_px: float, y_px: float, pose: ReportedPose) -> LosMeasurement:
        """The line-of-sight measurement of a pixel seen from ``pose`` (GeometryError if none)."""
        return los_measurement(pose.time_s, x_px, y_px, self._f_px, pose, self._noise,
                               max_range_m=self._max_range_m * 2.0)

    def positions_at(self, pose: ReportedPose) -> tuple[tuple[int, ...], np.ndarray, np.ndarray]:
        """(target ids, positions (K, 2), their covariances (K, 2, 2)) of every track predicted
        to ``pose.time_s`` (the filters are not changed)."""
        p, cov = [], []
        for target_id in self.target_ids:
            state, c = self.filters[target_id].predicted_pos_vel(pose.time_s, pose.p_ned_m, pose.v_ned_mps)
            p.append(state[:2])
            cov.append(c[:2, :2])
        return self.target_ids, np.array(p).reshape(-1, 2), np.array(cov).reshape(-1, 2, 2)

    def predict(self, pose: ReportedPose) -> None:
        TargetFilter.predict_all(self.filters.values(), pose.time_s, pose.p_ned_m, pose.v_ned_mps)

    def own_estimate(self, target_id: int) -> TrackEstimate:
        filt = self.filters[target_id]
        # new arrays: the estimate may keep them without copying again
        p_ne, v_ne, cov = filt.shared_estimate()
        return TrackEstimate.of_fresh_arrays(target_id, p_ne, v_ne, cov, filt.t_s, self.own_sysid)

    def fuse(self, target_id: int, peers: Sequence[TrackEstimate], fuser: Fuser, pose: ReportedPose,
             own: TrackEstimate | None = None) -> bool:
        """Algorithm 1 for one target; adopt the result if it is not the own estimate.

        ``own``: :meth:`own_estimate` of the target, if the caller already holds it (the filter
        unchanged since).
        """
        if not peers:
            return False
        if own is None:
            own = self.own_estimate(target_id)
        fused = fuser.fuse([own, *peers], t_s=pose.time_s)
        if fused.sources == (self.own_sysid,):
            return False
        self.filters[target_id].adopt(fused.p_ne, fused.v_ne, fused.cov4, pose.p_ned_m,
                                      t_s=pose.time_s, v_uav_ned=pose.v_ned_mps)
        self.fused_ids.add(target_id)
        return True

    def knowledge(self) -> Knowledge:
        filters = [self.filters[t] for t in self.target_ids]
        p_ne, v_ne, cov = TargetFilter.stacked_shared_estimates(filters)
        return Knowledge(t_s=max(f.t_s for f in filters), target_ids=self.target_ids,
                         p_ne_m=p_ne, v_ne_mps=v_ne, cov_pos_vel=cov)

    def _count(self, outcome: str) -> None:
        self.outcomes[outcome] = self.outcomes.get(outcome, 0) + 1


def angle_noise_from_model(model, frame_interval_s: float, tau_s: float) -> AngleNoise:
    """The EKF's noise model from the tracker's sensor model (the scenario's [sensor_model],
    :class:`mission.scenario.SensorModelConfig`): attitude is the RMS over roll, pitch and yaw."""
    attitude_bias = math.sqrt(
        (2 * model.attitude_bias_deg**2 + model.heading_bias_deg**2) / 3.0
    )
    attitude_white = math.sqrt(
        (2 * model.attitude_white_deg**2 + model.heading_white_deg**2) / 3.0
    )
    return AngleNoise.for_correlation_time(
        tau_s,
        frame_interval_s,
        sigma_px=model.pixel_px,
        sigma_attitude_white_rad=math.radians(attitude_white),
        sigma_attitude_bias_rad=math.radians(attitude_bias),
        sigma_gimbal_white_rad=math.radians(model.gimbal_white_deg),
        sigma_gimbal_bias_rad=math.radians(model.gimbal_bias_deg),
        sigma_gps_white_ne_m=model.gps_white_ne_m,
        sigma_gps_white_d_m=model.gps_white_d_m,
        sigma_gps_bias_ne_m=model.gps_bias_ne_m,
        sigma_gps_bias_d_m=model.gps_bias_d_m,
    )
