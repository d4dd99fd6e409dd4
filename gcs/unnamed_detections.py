"""Names for detections that carry none: each camera frame's unnamed detections (TARGET_DETECTION
id 65535) given to the tracker's tracks by global nearest neighbour (:mod:`gcs.association`), and
new tracks from those no track explains, once confirmed 3 frames of 4 (2 of 3 let pairs of false
alarms through: 2 false tracks from 78 unassigned detections on the foreign vehicle's test); a
confirmed candidate within the gate of a searched track re-acquires it instead.

With ``association = "jpda"`` (``[sensor_model]``), each open track instead takes the PDA
update (:meth:`gcs.estimation.TargetFilter.update_pda`) with every detection in its gate, weighted
by JPDA's association probabilities (:mod:`gcs.jpda`), here in :meth:`DetectionNamer.name`; the
tracks so updated are in ``updated``. The candidates for new tracks are the same in both: the
detections global nearest neighbour leaves unassigned (a detection near a track that another
explains better may be a new target; JPDA would share it among the tracks and start none).

A track started here is deleted once neither this UAV nor a peer has observed it for
``DELETE_UNSEEN_S`` (:meth:`DetectionNamer.stale`; the tracker deletes it from the bank, the
search and the team state): a false alarm's track is seen for a few frames, then never. The
cue's tracks are never deleted: their targets exist.

A confirmed new track takes the next id of this tracker's own block, ``NEW_TRACK_ID_BASE +
NEW_TRACK_IDS_PER_UAV * sysid`` upward, so two trackers never name two tracks alike (the team's
agreement on which of a peer's tracks is which of ours is not made here).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Collection, Sequence

import numpy as np

from gcs.association import TentativeTracks, gate_distance, gnn_assign, mahalanobis
from gcs.estimation import UpdateOutcome
from gcs.jpda import JpdaConfig, jpda
from gcs.pose_history import ReportedPose
from gcs.tracks import TrackBank
from protocol import messages

logger = logging.getLogger(__name__)

NEW_TRACK_ID_BASE = 20000
NEW_TRACK_IDS_PER_UAV = 100

GATE_PROBABILITY = 0.99
"""The association gate of a detection without identity (2-dof chi-square quantile): tighter
than the filters' own (0.9999), as a false alarm inside it would be taken for the target."""

DELETE_UNSEEN_S = 10.0
"""A track started from detections that no UAV has observed for this long is deleted (s): 100
camera frames at 10 Hz, so a real target's track has been searched for (from 1 s unseen,
``RoadSearchConfig.coast_s``) well before it goes (the study in docs/results/association.md)."""

DETECTION_PROBABILITY = 0.9
"""JPDA's P_D: the scenarios' [camera] detection_probability (occlusion not counted)."""

CLUTTER_DENSITY_PER_M2 = 2e-5
"""JPDA's clutter density lambda, 1/m^2: the association study's 0.1 false alarm per frame over a
footprint of about 5000 m^2 (the 40 x 30.6 deg image seen from 100 m at the 68 deg depression of
the 40 m loiter: about 80 m x 65 m)."""

ASSOCIATIONS = ("gnn", "jpda")
OBSERVED = (UpdateOutcome.ACCEPTED, UpdateOutcome.REINITIALISED)
"""The outcomes of a PDA update that count as an observation of the track (``updated``)."""


class DetectionNamer:
    """Names one frame's unnamed detections at a time (module docstring)."""

    def __init__(self, sysid: int, gate: float | None = None, association: str = "gnn") -> None:
        if association not in ASSOCIATIONS:
            raise ValueError(f"association must be one of {ASSOCIATIONS}, got {association!r}")
        self.gate = gate_distance(GATE_PROBABILITY) if gate is None else gate
        self.jpda = (JpdaConfig(DETECTION_PROBABILITY, GATE_PROBABILITY, CLUTTER_DENSITY_PER_M2)
                     if association == "jpda" else None)
        self.updated: list[int] = []  # the tracks the latest frame's PDA updates observed (jpda)
        self.fallbacks = 0  # clusters JPDA gave GNN instead (gcs.jpda)
        self.tentative = TentativeTracks(hits_to_confirm=3, within_frames=4, gate=self.gate)
        self._next_id = NEW_TRACK_ID_BASE + NEW_TRACK_IDS_PER_UAV * int(sysid)
        self._last_id = self._next_id + NEW_TRACK_IDS_PER_UAV - 1
        self.assigned = self.unassigned = self.reacquired = 0
        self.started: list[int] = []  # the ids of the tracks started here
        self.refused = 0  # confirmed candidates that started no track: this tracker's ids ran out

    def name(self, detections: Sequence[messages.TargetDetection], pose: ReportedPose,
             tracks: TrackBank, closed: Collection[int] = (),
             searched: Collection[int] = ()) -> list[tuple[int, messages.TargetDetection]]:
        """(track id, detection) for each of one frame's detections (taken at ``pose``) that a
        track explains or that confirms a new track; the others are left out. The ``closed``
        tracks take none (the tracker closes the named ones once its detector names targets:
        what such a detector leaves unnamed is something it does not know). A ``searched``
        track (its estimate the road search's, wide) takes no single detection either: a false
        alarm on a road would be explained by its hypotheses. It is re-acquired by a candidate
        that confirms (M of N) within its gate, as a new track would be started."""
        self.updated = []
        fixes = [(det, tracks.fix(det.x_px, det.y_px, pose)) for det in detections]
        fixes = [(det, fix) for det, fix in fixes if fix is not None]
        if not fixes:
            return []
        ids, track_p, track_cov = tracks.positions_at(pose)
        lost = [k for k, t in enumerate(ids) if t in searched and t not in closed]
        lost_ids, lost_p, lost_cov = tuple(ids[k] for k in lost), track_p[lost], track_cov[lost]
        open_rows = [k for k, t in enumerate(ids) if t not in closed and t not in searched]
        ids, track_p, track_cov = tuple(ids[k] for k in open_rows), track_p[open_rows], track_cov[open_rows]
        fix_p = np.array([fix[0] for _, fix in fixes])
        fix_cov = np.array([fix[1] for _, fix in fixes])
        pairs = gnn_assign(mahalanobis(track_p, track_cov, fix_p, fix_cov), self.gate) if ids else []
        named = [(ids[i], fixes[j][0]) for i, j in pairs] if self.jpda is None else []
        if self.jpda is not None and ids:
            self.updated = self._pda_updates(ids, track_p, track_cov, fixes, pose, tracks)
        taken = {j for _, j in pairs}
        left = [k for k in range(len(fixes)) if k not in taken]
        self.assigned += len(pairs)
        self.unassigned += len(left)
        for k in self.tentative.offer([fixes[j][1] for j in left]):
            det, (p, cov) = fixes[left[k]]
            found = self._lost_track(p, cov, lost_ids, lost_p, lost_cov)
            if found is not None:
                named.append((found, det))
                self.reacquired += 1
            elif self._next_id <= self._last_id:
                named.append((self._next_id, det))
                self.started.append(self._next_id)
                self._next_id += 1
            else:
                self._out_of_ids(det)
        return named

    def _out_of_ids(self, det: messages.TargetDetection) -> None:
        """A confirmed candidate with no id left for it (ids are not reused: a deleted track's
        label and number may still be in a peer's hands): counted, and logged the first time."""
        self.refused += 1
        if self.refused == 1:
            logger.warning("no track id left of the %d of this tracker: a new track at %.1f s not started "
                           "(counted in DetectionNamer.refused)", NEW_TRACK_IDS_PER_UAV, det.time_s)

    def stale(self, held: Collection[int], last_observed_s: Callable[[int], float], now_s: float) -> list[int]:
        """The tracks started here, still ``held``, that no one has observed (``last_observed_s``
        of a track: the latest own or peer observation, -inf for never) for ``DELETE_UNSEEN_S``."""
        return [t for t in self.started if t in held and now_s - last_observed_s(t) > DELETE_UNSEEN_S]

    def _pda_updates(self, ids: tuple[int, ...], track_p: np.ndarray, track_cov: np.ndarray, fixes: list,
                     pose: ReportedPose, tracks: TrackBank) -> list[int]:
        """The PDA update of each of the tracks ``ids`` (positions at ``pose``) with the
        detections in its gate and JPDA's probabilities; the ids of those updated."""
        result = jpda(track_p, track_cov, np.array([fix[0] for _, fix in fixes]),
                      np.array([fix[1] for _, fix in fixes]), self.jpda)
        self.fallbacks += result.fallbacks
        updated = []
        for i, target_id in enumerate(ids):
            gated = np.flatnonzero(result.beta[i] > 0.0)
            if gated.size and tracks.observe_pda(target_id, [(fixes[j][0].x_px, fixes[j][0].y_px) for j in gated],
                                                 result.beta[i, gated], pose) in OBSERVED:
                updated.append(target_id)
        return updated

    def _lost_track(self, p: np.ndarray, cov: np.ndarray, ids: tuple[int, ...], track_p: np.ndarray,
                    track_cov: np.ndarray) -> int | None:
        """The searched track nearest a confirmed candidate, within the gate, or None."""
        if not ids:
            return None
        distance = mahalanobis(track_p, track_cov, p[None, :], cov[None, :, :])[:, 0]
        k = int(np.argmin(distance))
        return ids[k] if distance[k] <= self.gate else None
