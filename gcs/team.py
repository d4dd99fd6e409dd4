"""What a tracker knows of its peers: their latest estimates and claims, checked on arrival.

The team link carries TARGET_ESTIMATE (Algorithm 1), PATH_OPTIONS (Algorithm 2; PATH_CLAIM from
trackers before it), GIMBAL_CLAIM (Algorithm 3) and TRACKER_STATUS. :class:`TeamState` turns
received messages into the plain types of :mod:`gcs.fusion` and :mod:`gcs.claims`, and drops -
counting them - messages that are implausible: non-finite values, a covariance that is not
symmetric positive definite (both refused by :mod:`protocol.messages`), an unknown target, a
position far outside the map, a time far from ours, or a message that claims to come from our
own system id.

Claims are shared *whole*: a tracker sends its ranked path targets (its best, as many as the team
has UAVs: :func:`gcs.decisions.shared_path_options`) in one PATH_OPTIONS, or one PATH_CLAIM each
(``[tracker] path_claim_message``), and one GIMBAL_CLAIM per candidate pose, all with the same
decision ``epoch``. A receiver groups them by (sender, epoch); a newer epoch replaces the older
one. Every tracker then runs the same deterministic resolution over the same ranked lists (see
:mod:`gcs.deconfliction`), which is what makes the outcome agree across the team. On the wire,
GIMBAL_CLAIM's ``cost`` is the natural log of the eq. (12) cost (the product of traces overflows a
float for a few dozen targets).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.claims import GimbalClaim, GimbalOption, PathBid, PathClaim
from gcs.fusion import TrackEstimate
from gcs.team_labels import PeerTrack, TeamLabels
from protocol import messages
from protocol.units import GeoOrigin

logger = logging.getLogger(__name__)


@dataclass
class TeamCounters:
    """The TRACKER_STATUS counters that concern the team link."""

    packets_received: int = 0
    rejected_signature: int = 0
    rejected_malformed: int = 0
    rejected_implausible: int = 0
    estimates_fused: int = 0
    path_conflicts: int = 0
    gimbal_conflicts: int = 0
    untracked_entries: int = 0
    """Peers' estimates, claims and bids of targets this tracker does not track (yet): a target
    a peer started from its first detection (gcs.tracks). Dropped, not held implausible; not on
    the wire."""


@dataclass(frozen=True)
class Plausibility:
    """Limits on received content. Distances in metres about the scenario origin, times in s."""

    map_half_size_m: float
    map_margin_m: float = 1000.0
    max_time_offset_s: float = 10.0
    max_speed_mps: float = 60.0


def exceeds_speed(v_ne_mps: np.ndarray, limit_mps: float) -> bool:
    """Whether the speed ``np.hypot(vn, ve)`` of a (2,) velocity exceeds ``limit_mps``.

    A speed whose square vn^2 + ve^2 is under (0.999999 limit)^2 is decided without the ufunc
    (about a microsecond on two floats): the square's rounding, a few units in the last place,
    cannot bridge a relative margin of 1e-6, so the answer is np.hypot's. Everything else,
    including a non-positive limit, is np.hypot's comparison itself.
    """
    vn, ve = v_ne_mps.tolist()
    bound = 0.999999 * limit_mps
    if limit_mps > 0.0 and vn * vn + ve * ve < bound * bound:
        return False
    return bool(np.hypot(vn, ve) > limit_mps)


class TeamState:
    """Latest estimates and claims of every peer, with the counters of what was dropped."""

    def __init__(
        self,
        own_sysid: int,
        origin: GeoOrigin,
        target_ids: tuple[int, ...],
        plausibility: Plausibility,
        counters: TeamCounters | None = None,
        labels: TeamLabels | None = None,
    ) -> None:
        """``labels``: the team's labels (:mod:`gcs.team_labels`), through which peers' labels
        resolve to our tracks; without them a label is our track of that id in ``target_ids``."""
        self.own_sysid = own_sysid
        self.labels = labels
        self.origin = origin
        self.target_ids = frozenset(target_ids)
        self.limits = plausibility
        self.counters = counters or TeamCounters()
        self._estimates: dict[tuple[int, int], TrackEstimate] = {}
        self._estimates_of_target: dict[int, dict[int, TrackEstimate]] = {}  # target -> sysid -> est
        self._last_observed_s: dict[tuple[int, int], float | None] = {}
        self._unresolved: dict[tuple[int, int], PeerTrack] = {}  # (sysid, its track number) -> latest
        self._path: dict[int, tuple[int, float, list[PathBid]]] = {}  # sysid -> (epoch, t, bids)
        self._gimbal: dict[int, tuple[int, float, list[GimbalOption]]] = {}
        # sysid -> target -> (sender's time, our time of receipt, bid)
        self._custody: dict[int, dict[int, tuple[float, float, float]]] = {}
        self.peer_status: dict[int, messages.TrackerStatus] = {}
        self.peer_last_heard_s: dict[int, float] = {}

    # ------------------------------------------------------------------ receiving
    def on_message(self, msg: Any, sysid: int, now_s: float) -> None:
        """Take one decoded team message from ``sysid``; implausible ones are counted and dropped."""
        self.counters.packets_received += 1
        if sysid == self.own_sysid:
            self._reject(f"a message claiming our own system id {sysid}")
            return
        try:
            typed = messages.from_mavlink(msg, self.origin)
        except messages.MessageError as exc:  # RemoteMessageError included
            self._reject(f"{msg.get_type()} from {sysid}: {exc}")
            return
        if typed is None or isinstance(typed, (messages.TargetDetection, messages.TargetTruth)):
            return  # a standard message, or one that has no business on the team link
        if abs(typed.time_s - now_s) > self.limits.max_time_offset_s:
            self._reject(f"{msg.get_type()} from {sysid}: time {typed.time_s:.1f} s, ours {now_s:.1f} s")
            return
        self.peer_last_heard_s[sysid] = now_s
        if isinstance(typed, messages.TargetEstimate):
            self._on_estimate(typed, sysid)
        elif isinstance(typed, messages.PathOptions):
            self._on_path_options(typed, sysid)
        elif isinstance(typed, messages.PathClaim):
            self._on_path_claim(typed, sysid)
        elif isinstance(typed, messages.GimbalClaim):
            self._on_gimbal_claim(typed, sysid)
        elif isinstance(typed, messages.TrackerStatus):
            self.peer_status[sysid] = typed
        elif isinstance(typed, messages.CustodyBid):
            self._on_custody_bid(typed, sysid, now_s)

    def _reject(self, why: str) -> None:
        self.counters.rejected_implausible += 1
        logger.info("dropped implausible team message: %s", why)

    def _untracked(self, count: int = 1) -> None:
        self.counters.untracked_entries += count

    def _resolve(self, sysid: int, label: int, track_number: int = 0) -> int | None:
        """Our track a peer's label stands for, or None (module docstring of gcs.team_labels)."""
        if self.labels is None:
            return label if label in self.target_ids else None
        return self.labels.resolve(sysid, label, track_number)

    def _on_estimate(self, est: messages.TargetEstimate, sysid: int) -> None:
        limit = self.limits.map_half_size_m + self.limits.map_margin_m
        own = self._resolve(sysid, est.target_id, est.track_id)
        if own is None and (self.labels is None or not est.track_id):
            self._untracked()
        elif max(map(abs, est.p_ne_m.tolist())) > limit:
            self._reject(f"TARGET_ESTIMATE from {sysid}: position {est.p_ne_m} outside the map")
        elif exceeds_speed(est.v_ne_mps, self.limits.max_speed_mps):
            self._reject(f"TARGET_ESTIMATE from {sysid}: speed {np.hypot(*est.v_ne_mps):.0f} m/s")
        else:
            try:
                track = TrackEstimate.from_message(est, sysid, own)
            except ValueError as exc:
                self._reject(f"TARGET_ESTIMATE from {sysid}: {exc}")
                return
            if own is None:  # a track of the peer's that is none of ours (yet): for the pairing
                self._untracked()
                lost = bool(est.flags & messages.EstimateFlags.LOST)
                self._unresolved[(sysid, est.track_id)] = PeerTrack(sysid, est.track_id, est.target_id, track, lost,
                                                                    est.last_observed_s)
                return
            self._unresolved.pop((sysid, est.track_id), None)
            self._keep_estimate(sysid, own, track, est.last_observed_s)

    def _keep_estimate(self, sysid: int, own: int, track: TrackEstimate, last_observed_s: float | None) -> None:
        previous = self._estimates.get((sysid, own))
        if previous is None or previous.t_s <= track.t_s:
            self._estimates[(sysid, own)] = track
            self._estimates_of_target.setdefault(own, {})[sysid] = track
            self._last_observed_s[(sysid, own)] = last_observed_s

    def _on_path_claim(self, claim: messages.PathClaim, sysid: int) -> None:
        if claim.target_id != messages.NO_TARGET:
            self._hold_path_bid(sysid, claim.epoch, claim.time_s, claim.target_id, claim.cost)

    def _on_path_options(self, options: messages.PathOptions, sysid: int) -> None:
        """A peer's ranked path targets: held as that many PATH_CLAIMs of its epoch would be."""
        for label, value in zip(options.target_ids, options.values):
            self._hold_path_bid(sysid, options.epoch, options.time_s, label, value)

    def _hold_path_bid(self, sysid: int, epoch: int, time_s: float, label: int, value: float) -> None:
        """One of a peer's ranked path targets (its team label) with its value, into the peer's
        list of that epoch; a target this tracker does not track is counted and left out."""
        own = self._resolve(sysid, label)
        if own is None:
            self._untracked()
        else:
            self._group(self._path, sysid, epoch, time_s, PathBid(own, value))

    def _on_gimbal_claim(self, claim: messages.GimbalClaim, sysid: int) -> None:
        """A peer's gimbal option; the targets this tracker does not track are left out of it."""
        own = [self._resolve(sysid, t) for t in claim.target_ids]
        known = [k for k, t in enumerate(own) if t is not None]
        self._untracked(len(claim.target_ids) - len(known))
        target_ids = tuple(own[k] for k in known)
        distances_m = tuple(claim.distances_m[k] for k in known)
        centre = claim.centre_target_id
        centre = None if centre == messages.NO_TARGET else self._resolve(sysid, centre)
        option = GimbalOption(target_ids, distances_m, claim.cost, (), centre)
        self._group(self._gimbal, sysid, claim.epoch, claim.time_s, option)

    def _on_custody_bid(self, bid: messages.CustodyBid, sysid: int, now_s: float) -> None:
        """Keep each target's latest bid by the sender's time, with when we received it (our
        clock: a bid's age is ours to judge, whatever the offset of the sender's clock)."""
        held = self._custody.setdefault(sysid, {})
        for label, value in zip(bid.target_ids, bid.bids_s):
            target_id = self._resolve(sysid, label)
            if target_id is None:
                self._untracked()
                continue
            previous = held.get(target_id)
            if previous is None or previous[0] <= bid.time_s:
                held[target_id] = (bid.time_s, now_s, value)

    @staticmethod
    def _group(store: dict, sysid: int, epoch: int, time_s: float, item: Any) -> None:
        held = store.get(sysid)
        if held is None or epoch > held[0] or time_s > held[1] + 60.0:  # newer epoch or a restart
            store[sysid] = (epoch, time_s, [item])
        elif epoch == held[0] and item not in held[2]:
            held[2].append(item)

    # ------------------------------------------------------------------ queries
    def peer_estimates(self, target_id: int, now_s: float, max_age_s: float) -> list[TrackEstimate]:
        """Peers' latest estimates of one target, at most ``max_age_s`` old, by sysid."""
        of_target = self._estimates_of_target.get(target_id, {})
        return [of_target[sysid] for sysid in sorted(of_target) if now_s - of_target[sysid].t_s <= max_age_s]

    def claimed_observations(self, now_s: float, within_s: float) -> dict[int, list[np.ndarray]]:
        """Per peer, the positions of the targets it says it observed itself in the last
        ``within_s`` seconds (for the sensor-reach check of :mod:`gcs.peer_guard`)."""
        out: dict[int, list[np.ndarray]] = {}
        for (sysid, target_id), est in self._estimates.items():
            seen = self._last_observed_s.get((sysid, target_id))
            if seen is not None and now_s - seen <= within_s:
                out.setdefault(sysid, []).append(est.p_ne)
        return out

    def peer_last_observed_s(self, sysid: int, target_id: int) -> float | None:
        """When peer ``sysid`` last observed the target itself (its latest estimate says), s."""
        return self._last_observed_s.get((sysid, target_id))

    def peer_observations(self, target_id: int) -> dict[int, float]:
        """When each peer says it last observed the target itself, s (the peers that never have
        are left out)."""
        held = ((sysid, self._last_observed_s.get((sysid, target_id)))
                for sysid in self._estimates_of_target.get(target_id, {}))
        return {sysid: t for sysid, t in held if t is not None}

    def unresolved_tracks(self, now_s: float, max_age_s: float) -> dict[int, list[PeerTrack]]:
        """Per peer, its tracks younger than ``max_age_s`` that resolve to none of ours; older
        ones are forgotten (a peer that sends ever new track numbers grows nothing)."""
        out: dict[int, list[PeerTrack]] = {}
        for key in sorted(self._unresolved):
            track = self._unresolved[key]
            if now_s - track.estimate.t_s <= max_age_s:
                out.setdefault(track.sysid, []).append(track)
            else:
                del self._unresolved[key]
        return out

    def adopt_unresolved(self, track: PeerTrack, own: int) -> None:
        """A peer track newly paired with our track ``own``: its estimate is of ``own`` now."""
        self._unresolved.pop((track.sysid, track.track_number), None)
        self._keep_estimate(track.sysid, own, dataclasses.replace(track.estimate, target_id=own),
                            track.last_observed_s)

    def drop_estimate(self, sysid: int, own: int) -> None:
        """Forget a peer's estimate of our track ``own`` (a pair that split)."""
        if self._estimates.pop((sysid, own), None) is not None:
            del self._estimates_of_target[own][sysid]
        self._last_observed_s.pop((sysid, own), None)

    def path_claims(self) -> dict[int, PathClaim]:
        return {s: PathClaim(s, tuple(bids), t) for s, (_, t, bids) in self._path.items()}

    def gimbal_claims(self) -> dict[int, GimbalClaim]:
        # Candidates arrive in any order; rank them by cost, best first, as the sender did.
        return {
            s: GimbalClaim(s, tuple(sorted(opts, key=lambda o: o.log_cost)), t)
            for s, (_, t, opts) in self._gimbal.items()
        }

    def custody_bids(self, now_s: float, timeout_s: float) -> dict[int, dict[int, float]]:
        """Each peer's latest custody bid per target id (s), for the bids received within
        ``timeout_s`` of ``now_s``; a peer with no such bid is left out."""
        fresh = {sysid: {t: value for t, (_, received_s, value) in held.items() if now_s - received_s <= timeout_s}
                 for sysid, held in self._custody.items()}
        return {sysid: bids for sysid, bids in fresh.items() if bids}

    def forget_track(self, own: int) -> None:
        """Our track ``own`` was deleted: the peers' estimates of it go, and a peer's label that
        stood for it stands for nothing (until paired anew)."""
        self.target_ids = self.target_ids - {own}
        for sysid in list(self._estimates_of_target.pop(own, {})):
            del self._estimates[(sysid, own)]
            self._last_observed_s.pop((sysid, own), None)
        if self.labels is not None:
            self.labels.forget_track(own)

    def forget_peer(self, sysid: int) -> None:
        """Drop everything heard from a peer (e.g. after its vehicle was reported lost)."""
        self._path.pop(sysid, None)
        self._gimbal.pop(sysid, None)
        self._custody.pop(sysid, None)
        for key in [k for k in self._estimates if k[0] == sysid]:
            del self._estimates[key]
            del self._estimates_of_target[key[1]][sysid]
            self._last_observed_s.pop(key, None)
        for key in [k for k in self._unresolved if k[0] == sysid]:
            del self._unresolved[key]
        if self.labels is not None:
            self.labels.forget_peer(sysid)
