"""Path and gimbal deconfliction across the team (paper section III, Algorithms 2 and 3).

Source: the paper's section III. Algorithm 2: when two UAVs plan to fly to the same target, the one
with the larger path value (eq. 13) keeps it and the other takes its target with the next maximum
value, repeated until all paths differ. Algorithm 3: when two gimbal poses (eq. 12) cover the same
target, the UAV closer to it keeps it (at equal distance the lower pointing cost wins) and the
other takes its next pose candidate, repeated until no target is covered twice.

**How this converges in a decentralized team.** The paper states the rules pairwise; run naively,
two trackers that each react to the other's *latest choice* can both back off at once and then both
come back (an oscillation). Here every tracker shares its *raw ranked options* (the path values of
its best first targets, as many as the team has UAVs, which is all the resolution can reach, see
:func:`gcs.decisions.shared_path_options`; every gimbal candidate with its targets and
distances), never its post-auction choice, and runs the same deterministic resolution over the
whole team's options: its own plus the fresh claims it holds. The inputs of the resolution do
not depend on its outputs, so there is no feedback; every tracker holding the same claims computes
the same conflict-free assignment, and lost or late messages only delay agreement until a fresh
claim of every peer has arrived.

The resolution is the paper's loop over the whole team, in rounds: every UAV proposes its best
option not yet lost; for each target proposed twice or more the rule picks a winner and every other
proposer *loses that target for good* and counts one conflict on it. A target once contested is
always held by its best remaining bidder, so permanent losses waste nothing in Algorithm 2. Every
round with a contest adds at least one loss and the losses are finite, so the loop ends, and it
ends only when no target is proposed twice: the result is conflict-free by construction.

* Ties (Algorithm 2, equal values) go to the **lower sysid**. Algorithm 3: the closest UAV wins;
  every UAV within ``distance_tolerance_m`` of the closest counts as equally close and among those
  the lower log cost of the current proposal wins, then the lower sysid.
* Claims older than the timeout, claims naming the own sysid and claims with non-finite numbers are
  ignored and counted (``ignored_claims``).
* Fewer targets than UAVs (Algorithm 2): a UAV whose options are all lost gets ``None``, or with
  ``SurplusPolicy.SHARE_BEST`` (default) its best-ranked target, knowingly shared (not a conflict).
* "Next pose" (Algorithm 3) when a pose covers a lost target: ``GimbalFallback.NEXT_DISJOINT``
  (default, the paper) takes the next-ranked pose that covers no lost target; when every pose
  does, it takes the pose whose cost is least after the lost targets are removed from its gain
  (``log_cost + sum of their log_gains``, exact because eq. 12 is a sum in log form) and claims only
  the targets it did not lose. ``GimbalFallback.REDUCED_GAIN`` always scores that way.

Losses are permanent within one resolution (that is what bounds the loop). In Algorithm 3 a UAV
can lose a target to one that later moves to another pose; once the loop ends, every target that a
chosen pose sees but nobody claims is handed to one UAV that sees it (same rule), which changes no
pose and so keeps the result conflict-free.

On the wire: a tracker sends its ranked first targets of each epoch (its best
:func:`gcs.decisions.shared_path_options`) in one PATH_OPTIONS, or one PATH_CLAIM each (its
``rank`` field) as trackers before it did. GIMBAL_CLAIM holds one
pose: send one per candidate with the same epoch (the receiver ranks them by cost). It has no
per-target gains, so build the own options with ``GimbalOption.from_pose(pose,
include_gains=False)`` too; every tracker then resolves from the same numbers. A peer heard with one option only is treated as having no other option.

Every tracker computes the team's conflicts, not only its own; count team statistics from one
tracker, or use the ``own_*`` properties per UAV. Everything is pure.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from gcs.claims import (
    Conflict,
    ConflictLog,
    GimbalClaim,
    GimbalOption,
    GimbalOptionLike,
    PathBid,
    PathBidLike,
    PathClaim,
    fresh_claims,
    gimbal_claim_is_valid,
    path_claim_is_valid,
)

__all__ = [
    "Conflict", "ConflictLog", "GimbalAssignment", "GimbalChoice", "GimbalClaim",
    "GimbalDeconflictionConfig", "GimbalFallback", "GimbalOption", "PathAssignment", "PathBid",
    "PathClaim", "PathDeconflictionConfig", "SurplusPolicy", "resolve_gimbals", "resolve_paths",
]


class SurplusPolicy(enum.Enum):
    """What a UAV does when every target it could fly to is held by another (Algorithm 2)."""

    SHARE_BEST = "share_best"
    """Fly to its best-ranked target anyway, sharing it."""
    NONE = "none"
    """Get no target (the node keeps its last waypoint or loiters)."""


class GimbalFallback(enum.Enum):
    """Meaning of Algorithm 3's "next gimbal pose candidate"."""

    NEXT_DISJOINT = "next_disjoint"
    """The next-ranked pose covering no lost target; if none, the best reduced-gain pose."""
    REDUCED_GAIN = "reduced_gain"
    """The pose of least cost once lost targets are removed from every pose's gain."""


@dataclass(frozen=True)
class PathDeconflictionConfig:
    """Algorithm 2 parameters: claim timeout (s) and the surplus policy."""

    claim_timeout_s: float = 1.0
    surplus: SurplusPolicy = SurplusPolicy.SHARE_BEST


@dataclass(frozen=True)
class GimbalDeconflictionConfig:
    """Algorithm 3 parameters: claim timeout (s), equal-distance tolerance (m), fallback."""

    claim_timeout_s: float = 5.0
    distance_tolerance_m: float = 1.0
    fallback: GimbalFallback = GimbalFallback.NEXT_DISJOINT


@dataclass(frozen=True)
class PathAssignment(ConflictLog):
    """Result of :func:`resolve_paths`.

    Fields (besides the conflict bookkeeping):
        targets_by_sysid: every participant's first target (None: nothing left).
        shared_sysids: UAVs that took a held target under ``SurplusPolicy.SHARE_BEST``.
    """

    targets_by_sysid: Mapping[int, int | None]
    shared_sysids: frozenset[int]

    @property
    def own_target_id(self) -> int | None:
        return self.targets_by_sysid[self.own_sysid]


@dataclass(frozen=True)
class GimbalChoice:
    """A UAV's resolved pose: index into its options, the targets it claims, its log cost."""

    option_index: int
    claimed_target_ids: frozenset[int]
    log_cost: float


@dataclass(frozen=True)
class GimbalAssignment(ConflictLog):
    """Result of :func:`resolve_gimbals`.

    Fields (besides the conflict bookkeeping):
        choices_by_sysid: every participant's resolved pose.
        initial_overlap_targets: targets in two or more UAVs' first proposals (the paper's Fig. 6:
            one target -> that target's column; two or more -> the last column).
    """

    choices_by_sysid: Mapping[int, GimbalChoice]
    initial_overlap_targets: frozenset[int]

    @property
    def own_choice(self) -> GimbalChoice:
        return self.choices_by_sysid[self.own_sysid]

    @property
    def is_multi_target_conflict(self) -> bool:
        return len(self.initial_overlap_targets) >= 2


def resolve_paths(
    own_sysid: int,
    own_bids: Iterable[PathBidLike],
    peer_claims: Mapping[int, PathClaim] | Iterable[PathClaim],
    now_s: float,
    config: PathDeconflictionConfig = PathDeconflictionConfig(),
) -> PathAssignment:
    """Algorithm 2 over the team: conflict-free first targets from everyone's ranked values.

    Args:
        own_sysid: this UAV's MAVLink system id.
        own_bids: its (target_id, value) options, any order (e.g. ``PathPlan.ranked``).
        peer_claims: the latest claim of each peer (a mapping by sysid or an iterable).
        now_s: current time, s, for the claim timeout.
        config: timeout and surplus policy.
    """
    lists = {own_sysid: _ranked_bids(own_bids)}
    if not all(math.isfinite(b.value) for b in lists[own_sysid]):
        raise ValueError("own path values must be finite")
    fresh, ignored = fresh_claims(own_sysid, peer_claims, now_s, config.claim_timeout_s,
                                   path_claim_is_valid)
    lists.update({c.sysid: _ranked_bids(c.bids) for c in fresh})
    sysids = sorted(lists)
    pointer = dict.fromkeys(sysids, 0)
    conflicts: list[Conflict] = []
    round_index = 0
    while True:
        heads = {s: lists[s][pointer[s]] for s in sysids if pointer[s] < len(lists[s])}
        bidders_by_target: dict[int, list[int]] = {}
        for sysid, bid in heads.items():
            bidders_by_target.setdefault(bid.target_id, []).append(sysid)
        contested = {t: s for t, s in bidders_by_target.items() if len(s) > 1}
        if not contested:
            break
        for target_id in sorted(contested):
            # Algorithm 2: the larger value keeps the target; equal values: lower sysid.
            winner, *losers = sorted(contested[target_id], key=lambda s: (-heads[s].value, s))
            for loser in losers:
                conflicts.append(Conflict(target_id, winner, loser, round_index))
                pointer[loser] += 1  # "find a target with the next maximum cost value"
        round_index += 1

    targets: dict[int, int | None] = {}
    shared = set()
    for sysid in sysids:
        if pointer[sysid] < len(lists[sysid]):
            targets[sysid] = lists[sysid][pointer[sysid]].target_id
        elif config.surplus is SurplusPolicy.SHARE_BEST and lists[sysid]:
            targets[sysid] = lists[sysid][0].target_id
            shared.add(sysid)
        else:
            targets[sysid] = None
    return PathAssignment(own_sysid, tuple(sysids), tuple(conflicts), ignored,
                          targets_by_sysid=targets, shared_sysids=frozenset(shared))


def resolve_gimbals(
    own_sysid: int,
    own_options: Sequence[GimbalOptionLike],
    peer_claims: Mapping[int, GimbalClaim] | Iterable[GimbalClaim],
    now_s: float,
    config: GimbalDeconflictionConfig = GimbalDeconflictionConfig(),
) -> GimbalAssignment:
    """Algorithm 3 over the team: gimbal poses that cover no target twice.

    Args:
        own_sysid: this UAV's MAVLink system id.
        own_options: its candidate poses, best first (``GimbalDecision.ranked``). For every tracker
            to agree, pass exactly what is shared (``GimbalOption.from_pose(p, include_gains=...)``
            as it goes on the wire).
        peer_claims: the latest claim of each peer (a mapping by sysid or an iterable).
        now_s: current time, s, for the claim timeout.
        config: timeout, distance tolerance and fallback.
    """
    options = {own_sysid: tuple(own_options)}
    fresh, ignored = fresh_claims(own_sysid, peer_claims, now_s, config.claim_timeout_s,
                                  gimbal_claim_is_valid)
    options.update({c.sysid: c.options for c in fresh if c.options})
    if not options[own_sysid]:
        raise ValueError("resolve_gimbals needs at least one own candidate pose")
    lost: dict[int, set[int]] = {s: set() for s in options}
    conflicts: list[Conflict] = []
    initial_overlap: frozenset[int] = frozenset()
    round_index = 0
    while True:
        choices = {s: _choose_pose(options[s], lost[s], config.fallback) for s in sorted(options)}
        claimants: dict[int, list[int]] = {}
        for sysid, choice in choices.items():
            for target_id in choice.claimed_target_ids:
                claimants.setdefault(target_id, []).append(sysid)
        contested = {t: s for t, s in claimants.items() if len(s) > 1}
        if round_index == 0:
            initial_overlap = frozenset(contested)
        if not contested:
            break
        for target_id in sorted(contested):
            distance = {s: _distance_to(options[s][choices[s].option_index], target_id)
                        for s in contested[target_id]}
            closest_m = min(distance.values())
            # Algorithm 3: the closer UAV keeps the target; equally close: lower cost, then sysid.
            near = [s for s in contested[target_id]
                    if distance[s] <= closest_m + config.distance_tolerance_m]
            winner = min(near, key=lambda s: (choices[s].log_cost, s))
            for loser in sorted(s for s in contested[target_id] if s != winner):
                conflicts.append(Conflict(target_id, winner, loser, round_index))
                lost[loser].add(target_id)  # "find the next gimbal pose candidate"
        round_index += 1
    choices = _reclaim_orphans(options, choices, config.distance_tolerance_m)
    return GimbalAssignment(own_sysid, tuple(sorted(options)), tuple(conflicts), ignored,
                            choices_by_sysid=choices, initial_overlap_targets=initial_overlap)


def _reclaim_orphans(
    options: Mapping[int, Sequence[GimbalOptionLike]],
    choices: Mapping[int, GimbalChoice],
    distance_tolerance_m: float,
) -> dict[int, GimbalChoice]:
    """Give each target that a chosen pose sees but nobody claims to one UAV that sees it.

    A target lost to a UAV that later moved to another pose would otherwise be seen but counted by
    nobody. Poses do not change, and each orphan goes to exactly one UAV (the same rule: closest,
    then lower cost, then lower sysid), so the result stays conflict-free.
    """
    result = dict(choices)
    claimed = set().union(*(c.claimed_target_ids for c in choices.values()))
    seen_by: dict[int, list[int]] = {}
    for sysid, choice in sorted(choices.items()):
        for target_id in options[sysid][choice.option_index].target_ids:
            if target_id not in claimed:
                seen_by.setdefault(target_id, []).append(sysid)
    for target_id in sorted(seen_by):
        distance = {s: _distance_to(options[s][result[s].option_index], target_id)
                    for s in seen_by[target_id]}
        closest_m = min(distance.values())
        near = [s for s in seen_by[target_id] if distance[s] <= closest_m + distance_tolerance_m]
        owner = min(near, key=lambda s: (result[s].log_cost, s))
        option = options[owner][result[owner].option_index]
        gains = option.log_gains or (0.0,) * len(option.target_ids)
        gain = gains[list(option.target_ids).index(target_id)]
        result[owner] = GimbalChoice(result[owner].option_index,
                                     result[owner].claimed_target_ids | {target_id},
                                     result[owner].log_cost - gain)
    return result


def _ranked_bids(bids: Iterable[PathBidLike]) -> tuple[PathBid, ...]:
    """Best value first (ties: lower target id), one entry per target."""
    ordered = sorted(map(_as_path_bid, bids), key=lambda b: (-b.value, b.target_id))
    seen: set[int] = set()
    return tuple(b for b in ordered if not (b.target_id in seen or seen.add(b.target_id)))


def _as_path_bid(bid: PathBidLike) -> PathBid:
    """``PathBid(int(target_id), float(value))``: ``bid`` itself when it is one already."""
    if type(bid) is PathBid and type(bid.target_id) is int and type(bid.value) is float:
        return bid
    return PathBid(int(bid.target_id), float(bid.value))


def _distance_to(option: GimbalOptionLike, target_id: int) -> float:
    return option.distances_m[list(option.target_ids).index(target_id)]


def _choose_pose(
    options: Sequence[GimbalOptionLike], lost: set[int], fallback: GimbalFallback
) -> GimbalChoice:
    """The pose a UAV proposes given the targets it has lost so far."""
    if fallback is GimbalFallback.NEXT_DISJOINT:
        for index, option in enumerate(options):
            if lost.isdisjoint(option.target_ids):
                return GimbalChoice(index, frozenset(option.target_ids), float(option.log_cost))

    def reduced_cost(option: GimbalOptionLike) -> float:
        # eq. (12) in log form: a lost target's a_i drops to 0, adding its gain back.
        gains = option.log_gains or (0.0,) * len(option.target_ids)
        return float(option.log_cost) + sum(
            g for t, g in zip(option.target_ids, gains) if t in lost
        )

    index = min(range(len(options)), key=lambda i: (reduced_cost(options[i]), i))
    kept = frozenset(options[index].target_ids) - lost
    return GimbalChoice(index, kept, reduced_cost(options[index]))
