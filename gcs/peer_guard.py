"""Defence against a peer whose estimates are confidently wrong (an addition to the paper).

Algorithm 1 takes, per target, the estimate with the smallest covariance determinant. A peer that
reports a tiny covariance (broken, or hostile) therefore wins every target at once and drags the
whole team to wherever it says. Four layers stop it:

1. a *covariance floor*: every peer covariance gets at least ``floor_m^2`` of position variance and
   ``floor_mps^2`` of velocity variance added, so no peer can claim to be better than any real
   sensor could be;
2. a *consistency gate* with strikes: when this tracker has seen the target itself recently, a peer
   estimate whose position disagrees with ours beyond the chi-square gate,
   ``d' (P_own + P_peer)^-1 d > chi2_2(gate_probability)``, *and* by more than
   ``min_disagreement_m`` is rejected and the peer gets a strike. The distance condition keeps the
   gate robust when the filters themselves are overconfident (their NEES is above its bound in
   the default scenario): two honest trackers watching the same target never disagree by tens of
   metres, a liar that matters does.
   After ``max_strikes`` strikes the peer is ignored entirely for ``ban_s`` seconds (its estimates
   of targets we are not watching are then ignored too). An honest peer fails the gate with
   probability ``1 - gate_probability`` per comparison, so it collects strikes far too slowly to be
   banned; each accepted comparison removes a strike.
   Only a peer that claims to have observed the target itself within ``recent_observation_s``
   gets a strike; a rejected *relay* (an estimate its sender has not observed lately) does not.
   An honest peer that took a liar's estimate of a target it cannot see, before the liar was
   banned, relays the lie; with strikes for relays the two honest trackers banned each other
   (seed 3 of the default scenario: at 56 s, for 30 s) and the team fell apart. The price: a
   liar that claims never to observe anything is never banned by strikes; its estimates are still
   rejected wherever we watch the target.

3. a *sensor-reach check*: one camera cannot observe, within the same second, targets farther
   apart than twice its range. A peer that claims to (as a liar that reports every target does)
   is banned at once.

4. a *view check*: a peer that claims to have just observed a target at a point our own camera
   has in view while we detect nothing there is contradicted by our camera. "In view" must hold
   for every road point within ``view_claim_radius_m`` of the claimed point (inside the image and
   in line of sight): an honest estimate can be 15 m off, and a target 15 m from a point in view
   can be behind a wall (seeds 15 and 26 of the default scenario banned an honest peer when only
   the point itself was tested). The target drives on a road, so only the road points of that
   disc matter, and ground inside a building block cannot be seen anyway. The claimed covariance
   cannot widen the disc: a liar's is tiny. A claim with no road within the radius is left to
   the other layers. A target that is there is missed with probability
   1 - p_D per frame (0.1 in the default scenario), so ``view_miss_frames`` such frames in a row
   (0.1^3) give the peer a strike. This is what catches a liar among targets close enough together to
   pass the reach check: once its estimates are adopted, this tracker looks where the liar
   says the targets are, never sees them, and so never gets to compare (layer 2). Without it,
   seed 10 of the default scenario lost 70 m of accuracy to one liar.

Pure apart from the strike bookkeeping, which the tracker node owns (one guard per tracker).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from gcs.estimation import chi2_quantile
from gcs.fusion import TrackEstimate, predict_cv


@dataclass(frozen=True)
class GuardConfig:
    """Floors (m, m/s), the gate probability, strikes before a ban, ban length (s)."""

    floor_m: float = 2.0
    floor_mps: float = 0.2
    gate_probability: float = 0.999
    min_disagreement_m: float = 40.0
    max_strikes: int = 5
    ban_s: float = 30.0
    recent_observation_s: float = 1.0
    view_miss_frames: int = 3
    view_claim_radius_m: float = 25.0
    """Radius about a claimed position whose road points must all be in our view (view check)."""
    view_margin: float = 0.9
    """Fraction of the half image (per axis) those points must lie within (attitude errors)."""
    view_road_spacing_m: float = 5.0
    """Spacing of the road points the view check tests, m."""
    sigma_accel_mps2: float = 1.0
    enabled: bool = True


class RoadPoints:
    """Points every ``spacing_m`` along the roads, for the view check (layer 4): the road points
    near a claimed position are where the target must be if the claim is honest."""

    def __init__(self, points_ne_m: np.ndarray) -> None:
        self.points_ne_m = np.asarray(points_ne_m, float).reshape(-1, 2)
        self._tree = cKDTree(self.points_ne_m)

    def near(self, claims_ne_m: np.ndarray, radius_m: float) -> list[np.ndarray]:
        """Per claimed position (rows of (n, 2)), the road points within ``radius_m`` of it."""
        found = self._tree.query_ball_point(np.asarray(claims_ne_m, float).reshape(-1, 2), radius_m)
        return [self.points_ne_m[np.sort(np.asarray(rows, dtype=np.int64))] for rows in found]


@functools.lru_cache(maxsize=16)
def _covariance_floor(floor_m: float, floor_mps: float) -> np.ndarray:
    """diag(floor_m^2, floor_m^2, floor_mps^2, floor_mps^2) (4, 4), read-only."""
    floor = np.diag([floor_m**2] * 2 + [floor_mps**2] * 2)
    floor.setflags(write=False)
    return floor


@dataclass
class PeerGuard:
    """Screens peer estimates before Algorithm 1; counts what it rejected."""

    config: GuardConfig = field(default_factory=GuardConfig)
    strikes: dict[int, int] = field(default_factory=dict)
    banned_until_s: dict[int, float] = field(default_factory=dict)
    rejected: int = 0
    view_misses: dict[tuple[int, int], int] = field(default_factory=dict)
    """Per (peer sysid, target id): frames in a row our camera contradicted the peer's claim."""

    def compares_with_own(self, own_last_observed_s: float | None, t_s: float) -> bool:
        """Whether :meth:`screen` compares the peers with the own estimate (the consistency gate,
        layer 2): the guard is enabled and this tracker observed the target itself within
        ``recent_observation_s`` of ``t_s``."""
        cfg = self.config
        return (cfg.enabled and own_last_observed_s is not None
                and t_s - own_last_observed_s <= cfg.recent_observation_s)

    def screen(
        self,
        own: TrackEstimate | None,
        own_last_observed_s: float | None,
        peers: list[TrackEstimate],
        t_s: float,
        peer_observed_s: Mapping[int, float | None] | None = None,
    ) -> list[TrackEstimate]:
        """The peer estimates Algorithm 1 may use, floored; the rest are counted in ``rejected``.

        ``own``: this tracker's estimate of the target; it may be None where
        :meth:`compares_with_own` is False (it is not read then). ``peer_observed_s``: per peer
        sysid, when it last observed the target itself (its estimate says; None: never). Without
        it every peer counts as observing the target.
        """
        cfg = self.config
        if not cfg.enabled:
            return list(peers)
        floor = _covariance_floor(cfg.floor_m, cfg.floor_mps)
        watching = self.compares_with_own(own_last_observed_s, t_s)
        if watching and own is None and peers:
            raise ValueError("screen compares the peers with the own estimate: pass it")
        gate = chi2_quantile(cfg.gate_probability, 2)
        own_predicted = None  # own at t_s, once a peer is compared with it
        accepted = []
        for peer in peers:
            sysid = peer.source_sysid
            if self.banned_until_s.get(sysid, -np.inf) > t_s:
                self.rejected += 1
                continue
            peer = peer.plus_diagonal_floor(floor)
            if watching:
                if own_predicted is None:
                    own_predicted = predict_cv(own, t_s, cfg.sigma_accel_mps2)
                if self._fails_gate(own_predicted, predict_cv(peer, t_s, cfg.sigma_accel_mps2), gate):
                    self.rejected += 1
                    if self.claims_observation(peer_observed_s, sysid, t_s):
                        self._strike(sysid, t_s)
                    # else a relay: dropped, no strike (module docstring)
                    continue
                self.strikes[sysid] = max(0, self.strikes.get(sysid, 0) - 1)
            accepted.append(peer)
        return accepted

    def _fails_gate(self, own_predicted: tuple[np.ndarray, np.ndarray],
                    peer_predicted: tuple[np.ndarray, np.ndarray], gate: float) -> bool:
        """Layer 2 (module docstring) for one peer, both estimates (s, P) predicted to now:
        the positions differ by more than ``min_disagreement_m`` and beyond the chi-square
        ``gate``, d' (P_own + P_peer)^-1 d > gate on the position block. The quadratic form is
        computed only beyond ``min_disagreement_m``, where it matters. A singular P_own + P_peer
        (a peer's covariance that no noise can explain, as a hostile peer can send) fails.
        """
        (s_own, p_own), (s_peer, p_peer) = own_predicted, peer_predicted
        d = s_peer[:2] - s_own[:2]
        if not float(np.hypot(*d.tolist())) > self.config.min_disagreement_m:
            return False
        try:
            return float(d @ np.linalg.solve(p_own[:2, :2] + p_peer[:2, :2], d)) > gate
        except np.linalg.LinAlgError:
            return True

    def claims_observation(self, peer_observed_s: Mapping[int, float | None] | None, sysid: int,
                           t_s: float) -> bool:
        """Whether peer ``sysid`` claims to have observed the target itself within
        ``recent_observation_s`` of ``t_s`` (True when ``peer_observed_s`` is None: unknown)."""
        if peer_observed_s is None:
            return True
        seen = peer_observed_s.get(sysid)
        return seen is not None and t_s - seen <= self.config.recent_observation_s

    def check_view(self, sysid: int, target_id: int, contradicted: bool, t_s: float) -> None:
        """Layer 4 (module docstring): one frame of the view check of a peer's claimed fresh
        observation; ``contradicted``: the claimed position was well in our view, and we did not
        detect the target. ``view_miss_frames`` in a row give a strike."""
        if not self.config.enabled:
            return
        key = (sysid, target_id)
        if not contradicted:
            self.view_misses.pop(key, None)
            return
        self.view_misses[key] = self.view_misses.get(key, 0) + 1
        if self.view_misses[key] >= self.config.view_miss_frames:
            self.view_misses[key] = 0
            self.rejected += 1
            self._strike(sysid, t_s)

    def _strike(self, sysid: int, t_s: float) -> None:
        self.strikes[sysid] = self.strikes.get(sysid, 0) + 1
        if self.strikes[sysid] >= self.config.max_strikes:
            self.banned_until_s[sysid] = t_s + self.config.ban_s
            self.strikes[sysid] = 0

    def check_reach(self, sysid: int, observed_p_ne: list[np.ndarray], reach_m: float, t_s: float) -> bool:
        """Ban ``sysid`` if the targets it claims to have just observed lie farther apart than
        ``reach_m`` (twice the camera range); True if it was banned."""
        if not self.config.enabled or len(observed_p_ne) < 2:
            return False
        points = np.asarray(observed_p_ne, float)
        spread = float(np.max(np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)))
        if spread <= reach_m:
            return False
        if not self.is_banned(sysid, t_s):
            self.rejected += 1
        self.banned_until_s[sysid] = t_s + self.config.ban_s
        return True

    def is_banned(self, sysid: int, t_s: float) -> bool:
        return self.banned_until_s.get(sysid, -np.inf) > t_s
