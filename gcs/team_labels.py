"""Team-consistent labels: which of a peer's tracks is which of ours, and one name for both.

A tracker's own track ids never change (the cue's ids, and for a track it started from
detections an id of its own block, :mod:`gcs.unnamed_detections`). On the team link a track goes
by its *label*, with the sender's own number for it beside it (TARGET_ESTIMATE ``target_id`` and
``track_id``):

* a cued track's label is the cue's id, the same on every UAV: peers' estimates of it pair by
  label, as with identities known;
* a track started from detections without identity (:mod:`gcs.unnamed_detections`, ids from
  ``NEW_TRACK_ID_BASE`` up) is labelled with its own id until it is associated with a peer's
  such track, then with the lower of the two labels (the deterministic rule: a label moves down,
  and both sides of a pair settle on the same one once each has heard the other), unless that
  label is one of our own tracks' ids (then ours keeps its own, and the pair holds by number);
* a track the detector named (not in the cue) goes by its name, as a cued one: it pairs by
  label only.

Each plan, :meth:`TeamLabels.associate` pairs the peers' tracks that resolve to none of ours
with our tracks that the peer does not already send, one peer at a time (track-to-track
association, Bar-Shalom, Willett and Tian, *Tracking and Data Fusion*, 2011, section 8.3): the
cost is the Mahalanobis distance of the two positions, both predicted to now, on the sum of
their covariances (their correlation neglected); pairs beyond the gate at ``ASSOCIATE_PROBABILITY``
are not allowed; global nearest neighbour decides (:func:`gcs.association.gnn_assign`). Only
located tracks take part: neither side's estimate may be a search's (TARGET_ESTIMATE flag LOST).
A pair is remembered by (peer, peer's track number), so it holds while the peer's label moves.

A pair whose estimates stop agreeing (beyond the looser gate at ``SPLIT_PROBABILITY``) is split:
forgotten, and that estimate not fused; our track goes back to its own id as label if it had
taken that peer's.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass

import numpy as np

from gcs.association import gate_distance, gnn_assign, mahalanobis
from gcs.fusion import TrackEstimate, predict_cv
from gcs.unnamed_detections import NEW_TRACK_ID_BASE

ASSOCIATE_PROBABILITY = 0.99
"""Gate of a new pair of tracks (2-dof chi-square quantile)."""
SPLIT_PROBABILITY = 0.9999
"""Gate beyond which a pair splits: looser than the pairing's, so a pair does not flicker."""


@dataclass
class LabelCounters:
    """How often pairs formed and split, and labels moved (for logs and studies)."""

    associated: int = 0
    relabelled: int = 0
    split: int = 0


@dataclass(frozen=True)
class PeerTrack:
    """A peer's latest estimate of a track that resolved to none of ours."""

    sysid: int
    track_number: int
    label: int
    estimate: TrackEstimate
    lost: bool
    last_observed_s: float | None = None


class TeamLabels:
    """Labels of a tracker's tracks and its pairs with peers' tracks (module docstring).

    ``cued``: the cue's ids (their labels never move); ``held``: the ids of the tracks the tracker
    holds now (a callable: the bank grows); ``started``: those of them started from detections
    without identity, the only ones that pair (a callable too)."""

    def __init__(self, cued: Collection[int], held: Callable[[], Collection[int]],
                 started: Callable[[], Collection[int]] = tuple) -> None:
        self.cued = frozenset(cued)
        self._held = held
        self._started = started
        self._label: dict[int, int] = {}  # own track id -> label, where they differ
        self._track_of_label: dict[int, int] = {}  # the inverse
        self._pairs: dict[tuple[int, int], int] = {}  # (peer sysid, its track number) -> own id
        self._number_of: dict[tuple[int, int], int] = {}  # (peer sysid, its label) -> its number
        self._numbers: dict[int, int] = {}  # own track id -> own number (number_of)
        self._label_from: dict[int, int] = {}  # own track id -> the peer whose label it took
        self.associate_gate = gate_distance(ASSOCIATE_PROBABILITY)
        self.split_gate = gate_distance(SPLIT_PROBABILITY)
        self.counters = LabelCounters()

    # ------------------------------------------------------------------ names
    def label_of(self, track_id: int) -> int:
        """The label our track goes by on the team link."""
        return self._label.get(track_id, track_id)

    def number_of(self, track_id: int) -> int:
        """Our own number for a track on the team link (TARGET_ESTIMATE ``track_id``), from 1:
        the next free one when the track is first sent, and never given to another track (a
        deleted track's number stays retired)."""
        number = self._numbers.get(track_id)
        if number is None:
            number = self._numbers[track_id] = len(self._numbers) + 1
        return number

    def pairable(self, track_id: int) -> bool:
        """Whether our track may pair with a peer's: one started from detections without identity."""
        return track_id in self._started()

    def track_of(self, label: int) -> int | None:
        """Our track that goes by ``label``, or None."""
        if label in self._track_of_label:
            return self._track_of_label[label]
        return label if label not in self._label and label in self._held() else None

    def resolve(self, sysid: int, label: int, track_number: int = 0) -> int | None:
        """Our track that a peer's ``label`` (with its ``track_number``, 0: not given) stands
        for: ours by that label, or the one paired with that peer track; None if neither. A
        claim carries labels only: its label resolves through the number the peer's estimates
        gave it."""
        if track_number:
            self._number_of[(sysid, label)] = track_number
        own = self.track_of(label)
        if own is not None:
            return own
        number = track_number or self._number_of.get((sysid, label), 0)
        return self._pairs.get((sysid, number)) if number else None

    # ------------------------------------------------------------------ pairing
    def associate(self, sysid: int, unresolved: list[PeerTrack], candidates: dict[int, TrackEstimate],
                  now_s: float, sigma_accel_mps2: float) -> list[tuple[PeerTrack, int]]:
        """Pair one peer's ``unresolved`` tracks with our ``candidates`` (own id -> own estimate
        now: located tracks started from detections that this peer does not send); returns the
        pairs formed, each remembered, with our label moved down where the peer's is lower."""
        peers = [p for p in unresolved if not p.lost and p.track_number and p.label >= NEW_TRACK_ID_BASE]
        own_ids = sorted(candidates)
        if not peers or not own_ids:
            return []
        own_p = np.array([candidates[t].p_ne for t in own_ids])
        own_cov = np.array([candidates[t].cov4[:2, :2] for t in own_ids])
        predicted = [predict_cv(p.estimate, now_s, sigma_accel_mps2) for p in peers]
        peer_p = np.array([s[:2] for s, _ in predicted])
        peer_cov = np.array([cov[:2, :2] for _, cov in predicted])
        pairs = gnn_assign(mahalanobis(own_p, own_cov, peer_p, peer_cov), self.associate_gate)
        formed = []
        for i, j in pairs:
            own, peer = own_ids[i], peers[j]
            self._pairs[(sysid, peer.track_number)] = own
            self._number_of[(sysid, peer.label)] = peer.track_number
            self.counters.associated += 1
            if peer.label < self.label_of(own) and self._free(peer.label):
                self._set_label(own, peer.label)
                self._label_from[own] = sysid
            formed.append((peer, own))
        return formed

    def agrees(self, own: TrackEstimate, peer: TrackEstimate, now_s: float, sigma_accel_mps2: float) -> bool:
        """Whether a pair's two estimates still agree (within the split gate, at now)."""
        s_own, cov_own = predict_cv(own, now_s, sigma_accel_mps2)
        s_peer, cov_peer = predict_cv(peer, now_s, sigma_accel_mps2)
        d = mahalanobis(s_own[None, :2], cov_own[None, :2, :2], s_peer[None, :2], cov_peer[None, :2, :2])
        return bool(d[0, 0] <= self.split_gate)

    def split(self, sysid: int, own: int) -> None:
        """Forget every pair of this peer with our track ``own``; our track back to its own id."""
        for key in [k for k, t in self._pairs.items() if k[0] == sysid and t == own]:
            del self._pairs[key]
        if self._label_from.get(own) == sysid:
            self._set_label(own, own)
        self.counters.split += 1

    def forget_track(self, own: int) -> None:
        """Our track ``own`` was deleted: its pairs and its label go (its number stays retired)."""
        for key in [k for k, t in self._pairs.items() if t == own]:
            del self._pairs[key]
        if self.label_of(own) != own:
            self._set_label(own, own)

    def forget_peer(self, sysid: int) -> None:
        for key in [k for k in self._pairs if k[0] == sysid]:
            del self._pairs[key]
        for key in [k for k in self._number_of if k[0] == sysid]:
            del self._number_of[key]

    def _free(self, label: int) -> bool:
        """Whether a label may be taken: no track of ours goes by it or has it as its id (so a
        track given back its own id never meets another of that label)."""
        return self.track_of(label) is None and label not in self._held()

    def _set_label(self, own: int, label: int) -> None:
        self._label_from.pop(own, None)
        old = self._label.pop(own, None)
        if old is not None:
            del self._track_of_label[old]
        if label != own:
            self._label[own] = label
            self._track_of_label[label] = own
        self.counters.relabelled += 1
