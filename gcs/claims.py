"""Claims the trackers share for deconfliction, and the record of resolved conflicts.

Source: the paper's section III (Algorithms 2 and 3). A *claim* is what one tracker tells the team
about its options for one decision: its ranked path values (eq. 13) or its candidate gimbal poses
(eq. 12), with the time it decided. :mod:`gcs.deconfliction` resolves the team's claims; the
team protocol maps these types to and from PATH_OPTIONS (or PATH_CLAIM) / GIMBAL_CLAIM messages. Shared here so that
both sides depend on plain data only. Everything is pure.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Protocol, TypeVar


class PathBidLike(Protocol):
    """A first target and its path value; :class:`gcs.path_planner.PathOption` is one."""

    @property
    def target_id(self) -> int: ...
    @property
    def value(self) -> float: ...


class GimbalOptionLike(Protocol):
    """A candidate pose; :class:`gcs.sensor_manager.GimbalPose` is one."""

    @property
    def target_ids(self) -> tuple[int, ...]: ...
    @property
    def distances_m(self) -> tuple[float, ...]: ...
    @property
    def log_gains(self) -> tuple[float, ...]: ...
    @property
    def log_cost(self) -> float: ...


@dataclass(frozen=True)
class PathBid:
    """One entry of a UAV's ranked path list: target and eq. (13) value (larger is better)."""

    target_id: int
    value: float


@dataclass(frozen=True)
class PathClaim:
    """A peer's latest path claim: its ranked bids and the time it made them, s."""

    sysid: int
    bids: tuple[PathBid, ...]
    time_s: float

    @classmethod
    def single(cls, sysid: int, target_id: int, value: float, time_s: float) -> PathClaim:
        """A claim that carries only the chosen target (the peer has no known next option)."""
        return cls(sysid, (PathBid(target_id, value),), time_s)


@dataclass(frozen=True)
class GimbalOption:
    """A candidate pose as shared: targets in view, distances (m), log cost; gains optional."""

    target_ids: tuple[int, ...]
    distances_m: tuple[float, ...]
    log_cost: float
    log_gains: tuple[float, ...] = ()
    centre_target_id: int | None = None

    @classmethod
    def from_pose(cls, pose: GimbalOptionLike, include_gains: bool = True) -> GimbalOption:
        """Copy of a pose as it goes on the wire (drop the gains if the wire has no room)."""
        return cls(tuple(pose.target_ids), tuple(pose.distances_m), float(pose.log_cost),
                   tuple(pose.log_gains) if include_gains else (),
                   getattr(pose, "centre_target_id", None))


@dataclass(frozen=True)
class GimbalClaim:
    """A peer's latest gimbal claim: its candidates, best first, and their decision time, s."""

    sysid: int
    options: tuple[GimbalOption, ...]
    time_s: float


Claim = TypeVar("Claim", PathClaim, GimbalClaim)


@dataclass(frozen=True)
class Conflict:
    """One resolved collision: ``loser`` proposed ``target_id`` too and gave it up to ``winner``."""

    target_id: int
    winner_sysid: int
    loser_sysid: int
    round_index: int


@dataclass(frozen=True)
class ConflictLog:
    """Conflicts of one resolution, with the UAVs that took part and the claims ignored."""

    own_sysid: int
    participants: tuple[int, ...]
    conflicts: tuple[Conflict, ...]
    ignored_claims: int

    @property
    def had_conflict(self) -> bool:
        return bool(self.conflicts)

    @property
    def conflicts_by_target(self) -> dict[int, int]:
        """Collisions resolved per target id, team-wide."""
        counts: dict[int, int] = {}
        for c in self.conflicts:
            counts[c.target_id] = counts.get(c.target_id, 0) + 1
        return counts

    @property
    def contested_targets(self) -> frozenset[int]:
        return frozenset(c.target_id for c in self.conflicts)

    @property
    def own_contested_targets(self) -> frozenset[int]:
        """Targets the own UAV won or lost in a collision."""
        me = self.own_sysid
        return frozenset(
            c.target_id for c in self.conflicts if me in (c.winner_sysid, c.loser_sysid)
        )


def fresh_claims(
    own_sysid: int,
    claims: Mapping[int, Claim] | Iterable[Claim],
    now_s: float,
    timeout_s: float,
    is_valid: Callable[[Claim], bool],
) -> tuple[list[Claim], int]:
    """(claims to use sorted by sysid, number ignored): drop stale, own-sysid, invalid, older."""
    items = claims.values() if isinstance(claims, Mapping) else claims
    latest: dict[int, Claim] = {}
    ignored = 0
    for claim in items:
        if claim.sysid == own_sysid or now_s - claim.time_s > timeout_s or not is_valid(claim):
            ignored += 1
        elif claim.sysid in latest and latest[claim.sysid].time_s >= claim.time_s:
            ignored += 1  # an older duplicate of a claim already held
        else:
            ignored += claim.sysid in latest
            latest[claim.sysid] = claim
    return [latest[s] for s in sorted(latest)], ignored


def gimbal_claim_is_valid(claim: GimbalClaim) -> bool:
    """Finite numbers, one distance per target, and gains (if any) one per target."""
    return all(
        math.isfinite(o.log_cost) and len(o.distances_m) == len(o.target_ids)
        and all(math.isfinite(d) for d in o.distances_m)
        and (not o.log_gains or len(o.log_gains) == len(o.target_ids))
        for o in claim.options
    )


def path_claim_is_valid(claim: PathClaim) -> bool:
    """Every value finite."""
    return all(math.isfinite(b.value) for b in claim.bids)
