"""Lockstep runs: every vehicle and tracker in one process on a simulated clock.

The same node classes as the live run (:class:`vehicle_sim.node.VehicleNode`,
:class:`gcs.tracker.TrackerNode`), wired through in-memory buses
(:class:`protocol.bus.Bus`) that carry real encoded MAVLink 2 bytes, so the wire format, the codec
and the tlogs are exercised exactly as over UDP. Fully deterministic for a seed.

Each step of ``step_s`` (the plan period, 0.1 s): every vehicle takes the packets addressed to it
and advances its simulation to t (telemetry, detections); every tracker takes its vehicle's and
its team's packets and ticks. A packet sent at t arrives at t + latency (0 by default: the
vehicle's telemetry reaches its tracker in the same step; a command reaches the vehicle in the
next). The team bus applies the channel model given as ``team_channel`` (for example
:class:`tools.channel.RadioChannel`: loss, latency with jitter, range); a packet due between two
steps is handed over at the next step.

There is no ground station: what a tracker sends on its ground-station link
(:attr:`gcs.tracker.Link.GCS`) is dropped unencoded, so the results and tlogs are those of a
tracker without one.

At every sample instant the run measures, against the truth, each UAV's own estimate of every
target and the team's best (smallest covariance determinant), giving a
:class:`tools.metrics.RunRecord`. The id-based measures pair the cue's targets with their tracks;
the label-free ones (GOSPA, what its assignment gives, and the identity switches) take every
track the UAV reports, the cue's and those it started since: those whose report lowers the
expected GOSPA under their own covariance (:func:`gcs.reporting.reported`;
:func:`tools.metrics.assigned_sample`, :func:`tools.metrics.clear_mot_match`).
"""

from __future__ import annotations

import collections

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from gcs.config import METHOD_MODES, tracker_setup
from gcs.reporting import reported
from gcs.tracker import Link, TrackerNode
from protocol.bus import BROADCAST, Bus, ChannelModel
from protocol.codec import Codec
from protocol.dialect import mavlink_module
from protocol.tlog import TlogWriter
from protocol.units import GeoOrigin
from tools.channel import PositionOf
from tools.figure_data import city_layout
from tools.liar import LyingPeer
from tools.metrics import (SAMPLE_PERIOD_S, SEEN_WITHIN_S, ConflictCounts, RunRecord, assigned_sample,
                           clear_mot_match)
from vehicle_sim.node import VehicleNode
from mission.scenario import Scenario
from vehicle_sim.initial import mission_cue
from vehicle_sim.targets import TargetTruth
from vehicle_sim.world import City

TLOG_EPOCH_US = 1_767_225_600_000_000
"""Unix time (us) written for simulated t = 0 in lockstep tlogs: 2026-01-01 00:00 UTC, fixed so
that a lockstep tlog is byte-for-byte reproducible."""



@dataclass
class _Uav:
    vehicle: VehicleNode
    tracker: TrackerNode
    vehicle_codec: Codec  # the vehicle's end of its link
    tracker_codec: Codec  # the tracker's end of the vehicle link
    team_codec: Codec  # the tracker's end of the team link
    tlog: TlogWriter | None = None


@dataclass(frozen=True)
class Sample:
    """The trackers' knowledge at one instant against the truth; U UAVs, K targets."""

    own_abs_error_m: np.ndarray  # (U, K, 2): |north|, |east| error of each UAV's own estimate
    team_abs_error_m: np.ndarray  # (K, 2): of the team's best (smallest |P|) estimate
    own_nees: np.ndarray  # (U, K): position NEES
    own_seen: np.ndarray  # (U, K) bool: observed by the UAV itself within SEEN_WITHIN_S
    own_gospa_m: np.ndarray  # (U, 3): GOSPA of the UAV's own estimates: localisation, missed, false
    own_p_ne_m: np.ndarray  # (U, K, 2): each UAV's own estimated positions
    own_matched_track: np.ndarray  # (U, K) int: id of the track CLEAR MOT matches to target k, or NO_TRACK
    own_assigned_abs_error_m: np.ndarray  # (U, K, 2): |north|, |east| error of GOSPA's assigned track, NaN for none
    own_false_tracks: np.ndarray  # (U,) int: reported tracks GOSPA assigns to no target
    own_unreported_tracks: np.ndarray  # (U,) int: tracks held but not reported (gcs.reporting), not scored


def _tlog_time_us(t_s: float) -> int:
    """The tlog timestamp (Unix us) of simulated time ``t_s``."""
    return TLOG_EPOCH_US + int(round(t_s * 1e6))


def _search_starts(tracker: TrackerNode) -> dict[str, int]:
    """How often the tracker's road search started on a target: seeded when the target went
    unobserved, re-seeded when its hypotheses no longer explained the misses."""
    search = tracker.search
    return {"seeded": search.seeds, "reseeded": search.reseeds} if search.active else {}


def _event_shares(tracker) -> dict[str, int]:
    """How many estimates a tracker's event sharing sent and held back ({} without it)."""
    events = tracker.event_sharing
    return {} if events is None else {"sent": events.sends, "skipped": events.skips}


TeamChannel = ChannelModel | Callable[[PositionOf], ChannelModel]
"""A channel for the team bus, or a factory that builds one from ``position_of(endpoint, t_s)``
(the true NED position of UAV N for endpoint ``"tN"``), for channels that need the geometry."""


class LockstepRun:
    """One run of one method; :meth:`run` returns its :class:`RunRecord`.

    ``team_channel``: a :class:`protocol.bus.ChannelModel` (anything with ``transmit``) for the
    team bus, or a factory called once with :meth:`position_of` that returns one; None = perfect.
    ``liars``: hostile peers on the team link (:class:`tools.liar.LyingPeer`; the methods with a team link).
    ``setup_overrides``: fields of every tracker's :class:`gcs.config.TrackerSetup` to replace
    (for experiments such as switching the peer guard off).
    """

    def __init__(
        self,
        scenario: Scenario,
        seed: int,
        method: str,
        *,
        team_channel: TeamChannel | None = None,
        liars: int = 0,
        setup_overrides: dict | None = None,
        tlog_dir: Path | None = None,
        truth_log: Path | None = None,
    ) -> None:
        if method not in METHOD_MODES:
            raise ValueError(f"method must be one of {sorted(METHOD_MODES)}, got {method!r}")
        self.scenario, self.seed, self.method = scenario, int(seed), method
        mav = mavlink_module()
        self.city = City(scenario.city)
        self.truth = TargetTruth(self.city, scenario.targets, seed)
        self.cue = mission_cue(scenario, seed, self.city)
        if team_channel is not None and not hasattr(team_channel, "transmit"):
            team_channel = team_channel(self.position_of)
        self.vehicle_bus, self.team_bus = Bus(), Bus(team_channel)
        self.team_bytes_sent: collections.Counter[str] = collections.Counter()
        """Bytes of the frames the trackers broadcast on the team link, by message (liars' not counted)."""
        self.uavs: list[_Uav] = []
        self._matched: list[np.ndarray | None] = [None] * scenario.uavs.count  # CLEAR MOT's last sample
        for sysid in range(1, scenario.uavs.count + 1):
            setup = tracker_setup(scenario, self.cue, self.city, sysid, METHOD_MODES[method], mav)
            if setup_overrides:
                setup = replace(setup, **setup_overrides)
            uav = _Uav(
                vehicle=VehicleNode(sysid, scenario, seed, mav, self.city, self.truth),
                tracker=TrackerNode(setup),
                vehicle_codec=Codec(sysid, 1),
                tracker_codec=Codec(sysid, 191),
                team_codec=Codec(sysid, 191),
            )
            if tlog_dir is not None:
                uav.tlog = TlogWriter(Path(tlog_dir) / f"tracker{sysid}.tlog")
                self._write_manifest(uav.tlog, sysid, tuple(sorted(setup_overrides or ())))
            self.vehicle_bus.add_endpoint(f"v{sysid}")
            self.vehicle_bus.add_endpoint(f"t{sysid}")
            self.team_bus.add_endpoint(f"t{sysid}")
            self.uavs.append(uav)
        self._truth_tlog = TlogWriter(truth_log) if truth_log is not None else None
        self.liars: list[tuple[LyingPeer, Codec]] = []
        if liars and method == "independent":
            raise ValueError("lying peers need a team link; Method 1 (independent) has none")
        for j in range(liars):
            sysid = scenario.uavs.count + 1 + j
            self.team_bus.add_endpoint(f"t{sysid}")
            o = scenario.origin
            self.liars.append((LyingPeer(sysid, self.truth, GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m)),
                               Codec(sysid, 191)))
        self._truth_codec = Codec(1, 1)  # its own sequence numbers: the truth log is not on the wire

    def _write_manifest(self, tlog: TlogWriter, sysid: int, overrides: tuple[str, ...]) -> None:
        """The run's manifest first in a tracker's tlog (:mod:`tools.run_manifest`)."""
        from tools.run_manifest import TrackerRun, cooptrack_version

        run = TrackerRun(sysid=sysid, seed=self.seed, method=self.method, scenario=self.scenario,
                         signed=False, runner="lockstep", version=cooptrack_version(),
                         tracker_overrides=overrides, cue=self.cue)
        for frame in run.frames(Codec(sysid, 191)):  # its own codec: not on a link, no sequence numbers taken
            tlog.write(_tlog_time_us(0.0), frame)

    def position_of(self, endpoint: str, t_s: float) -> np.ndarray | None:
        """True NED position (m) of the UAV behind team endpoint ``"tN"`` (its state at the last
        step, which is ``t_s`` during a step), or None for an unknown endpoint."""
        if endpoint.startswith("t") and endpoint[1:].isdigit() and 1 <= int(endpoint[1:]) <= len(self.uavs):
            return np.array(self.uavs[int(endpoint[1:]) - 1].vehicle.sim.state.p_ned_m, dtype=float)
        return None

    # ------------------------------------------------------------------ stepping
    def step(self, t_s: float) -> None:
        for uav in self.uavs:
            self._step_vehicle(uav, t_s)
        for uav in self.uavs:
            self._step_tracker(uav, t_s)
        for liar, codec in self.liars:
            for msg in liar.messages(t_s):
                self.team_bus.send(f"t{liar.sysid}", BROADCAST, codec.encode(msg), t_s)

    def _step_vehicle(self, uav: _Uav, t_s: float) -> None:
        name = f"v{uav.vehicle.sysid}"
        replies = []
        for delivery in self.vehicle_bus.receive(name, t_s):
            for msg in uav.vehicle_codec.feed(delivery.packet, end_of_packet=True):
                replies += uav.vehicle.handle(msg, t_s)
        tracker_name, encode, send = f"t{uav.vehicle.sysid}", uav.vehicle_codec.encode, self.vehicle_bus.send
        for msg in replies + uav.vehicle.step(t_s):
            send(name, tracker_name, encode(msg), t_s)
        if self._truth_tlog is not None and uav is self.uavs[0]:
            for msg in uav.vehicle.truth_messages(t_s):
                self._truth_tlog.write(_tlog_time_us(t_s), self._truth_codec.encode(msg))

    def _step_tracker(self, uav: _Uav, t_s: float) -> None:
        tracker, tlog = uav.tracker, uav.tlog
        name = f"t{tracker.sysid}"
        time_us = _tlog_time_us(t_s)
        for bus, codec, link in ((self.vehicle_bus, uav.tracker_codec, Link.VEHICLE),
                                 (self.team_bus, uav.team_codec, Link.TEAM)):
            for delivery in bus.receive(name, t_s):
                packet = delivery.packet
                if tlog is not None:
                    tlog.write(time_us, packet)
                for msg in codec.feed(packet, end_of_packet=True):
                    tracker.handle(msg, link, t_s)
        for out in tracker.tick(t_s):
            link = out.link
            if link is Link.GCS:
                continue  # no ground station in lockstep: never encoded, so the tlogs are as without it
            if link is Link.VEHICLE:
                packet = uav.tracker_codec.encode(out.message)
                self.vehicle_bus.send(name, f"v{tracker.sysid}", packet, t_s)
            else:
                packet = uav.team_codec.encode(out.message)
                if link is Link.TEAM:
                    self.team_bus.send(name, BROADCAST, packet, t_s)
                    self.team_bytes_sent[out.message.get_type()] += len(packet)
            if tlog is not None:
                tlog.write(time_us, packet)

    # ------------------------------------------------------------------ measuring
    def sample(self, t_s: float) -> Sample:
        """What the trackers know at ``t_s``, against the truth (see :class:`Sample`)."""
        true_p, _ = self.truth.state_at(t_s)
        errors, nees, logdets, seen, positions, assigned, unreported = [], [], [], [], [], [], []
        cued = len(self.cue.target_ids)
        for uav in self.uavs:
            tracks = uav.tracker.tracks
            if not tracks.started:
                raise RuntimeError(f"tracker {uav.tracker.sysid} has no telemetry at {t_s:.1f} s")
            k = tracks.knowledge()
            if k.target_ids[:cued] != self.cue.target_ids:  # the id-based metrics pair by row
                raise RuntimeError(f"tracker {uav.tracker.sysid} tracks {k.target_ids}, not the cue's targets first")
            p_ne = k.p_ne_m[:cued]
            err = p_ne - true_p
            errors.append(np.abs(err))
            nees.append(np.einsum("ki,kij,kj->k", err, np.linalg.inv(k.cov_ne_m2[:cued]), err))
            logdets.append(np.linalg.slogdet(k.cov_pos_vel[:cued])[1])
            last = [tracks.filters[t].last_observed_s for t in self.cue.target_ids]
            seen.append([s is not None and t_s - s <= SEEN_WITHIN_S for s in last])
            shown = np.flatnonzero(reported(k.cov_ne_m2))
            ids = [k.target_ids[i] for i in shown]
            assigned.append(assigned_sample(k.p_ne_m[shown], true_p))  # label-free
            self._matched[uav.tracker.sysid - 1] = clear_mot_match(k.p_ne_m[shown], ids, true_p,
                                                                   self._matched[uav.tracker.sysid - 1])
            unreported.append(len(k.target_ids) - shown.size)
            positions.append(p_ne)
        errors_a, logdets_a = np.array(errors), np.array(logdets)
        best = np.argmin(logdets_a, axis=0)  # per target: the UAV with the smallest |P|
        team = errors_a[best, np.arange(errors_a.shape[1])]
        return Sample(errors_a, team, np.array(nees), np.array(seen, bool),
                      np.array([a.gospa_parts for a in assigned]), np.array(positions),
                      np.array(self._matched), np.array([a.abs_error_m for a in assigned]),
                      np.array([a.false_tracks for a in assigned]), np.array(unreported))

    def run(self, duration_s: float, sample_period_s: float = SAMPLE_PERIOD_S,
            record_trajectories: bool = False) -> RunRecord:
        step_s = self.scenario.tracker.plan_period_s
        n_steps = int(round(duration_s / step_s)) if math.isfinite(duration_s) else 0
        sample_every = _steps_per_sample(sample_period_s, step_s)
        times, samples, uav_ne, target_ne, estimate_ne = [], [], [], [], []
        try:
            if n_steps < sample_every:
                raise ValueError(f"a run of {duration_s} s is shorter than one sample period "
                                 f"({sample_every * step_s:g} s): it would have no error samples")
            for i in range(n_steps + 1):
                t_s = i * step_s
                self.step(t_s)
                if i % sample_every == 0 and i > 0:
                    times.append(t_s)
                    samples.append(self.sample(t_s))
                    if record_trajectories:
                        uav_ne.append([u.vehicle.sim.state.p_ned_m[:2].tolist() for u in self.uavs])
                        target_ne.append(self.truth.state_at(t_s)[0].tolist())
                        estimate_ne.append(samples[-1].own_p_ne_m[0].tolist())
        finally:
            self.close()
        extra = {"filter_outcomes": [dict(u.tracker.tracks.outcomes) for u in self.uavs],
                 "search_starts": [_search_starts(u.tracker) for u in self.uavs],
                 "event_shares": [_event_shares(u.tracker) for u in self.uavs],
                 "commands": [vars(u.tracker.client.stats).copy() for u in self.uavs],
                 "team_link": {"sent": self.team_bus.sent, "lost": self.team_bus.lost,
                               "delivered": self.team_bus.delivered, "bytes_sent": dict(self.team_bytes_sent)}}
        if record_trajectories:
            extra["trajectories"] = {"times_s": times, "uav_ne_m": uav_ne, "target_ne_m": target_ne,
                                     "estimate_ne_m": estimate_ne, "city": city_layout(self.city)}
        return RunRecord(
            method=self.method,
            seed=self.seed,
            times_s=np.array(times),
            own_abs_error_m=np.stack([s.own_abs_error_m for s in samples], axis=1),
            team_abs_error_m=np.array([s.team_abs_error_m for s in samples]),
            own_nees=np.stack([s.own_nees for s in samples], axis=1),
            own_seen=np.stack([s.own_seen for s in samples], axis=1),
            own_gospa_m=np.stack([s.own_gospa_m for s in samples], axis=1),
            own_matched_track=np.stack([s.own_matched_track for s in samples], axis=1),
            own_assigned_abs_error_m=np.stack([s.own_assigned_abs_error_m for s in samples], axis=1),
            own_false_tracks=np.stack([s.own_false_tracks for s in samples], axis=1),
            own_unreported_tracks=np.stack([s.own_unreported_tracks for s in samples], axis=1),
            gimbal_conflicts=tuple(self._counts(u.tracker.gimbal_tally) for u in self.uavs),
            path_conflicts=tuple(self._counts(u.tracker.path_tally) for u in self.uavs),
            extra=extra,
        )

    def _counts(self, tally) -> ConflictCounts:
        k = self.scenario.targets.count
        return ConflictCounts(
            tally.decisions, tally.decisions_with_conflict,
            tuple(tally.per_target.get(t, 0) for t in range(1, k + 1)), tally.multi_target,
        )

    def close(self) -> None:
        for uav in self.uavs:
            if uav.tlog is not None:
                with contextlib.suppress(Exception):
                    uav.tlog.close()
        if self._truth_tlog is not None:
            self._truth_tlog.close()


def _steps_per_sample(sample_period_s: float, step_s: float) -> int:
    return max(1, int(round(sample_period_s / step_s)))


def shortest_run_s(plan_period_s: float, sample_period_s: float = SAMPLE_PERIOD_S) -> float:
    """The shortest run (s) with an error sample: one sample period, in whole plan periods."""
    return _steps_per_sample(sample_period_s, plan_period_s) * plan_period_s


def run_once(
    scenario: Scenario,
    seed: int,
    method: str,
    duration_s: float,
    *,
    sample_period_s: float = SAMPLE_PERIOD_S,
    record_trajectories: bool = False,
    **kwargs,
) -> RunRecord:
    """One lockstep run (see :class:`LockstepRun`; ``kwargs`` go to its constructor)."""
    run = LockstepRun(scenario, seed, method, **kwargs)
    return run.run(duration_s, sample_period_s, record_trajectories)
