"""What ``cooptrack run`` watches: the trackers' shared messages, scored against the truth.

Trackers send a copy of what they share (``--monitor``) to the run's parent process. The monitor
keeps each UAV's latest estimate of every target, its status and gimbal claim; it scores each
estimate against the truth *at the estimate's own time* (target truth is a pure function of the
scenario and seed, :class:`vehicle_sim.targets.TargetTruth`), renders the live status table and
turns the samples into a :class:`tools.metrics.RunRecord` at the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from protocol import messages
from protocol.units import GeoOrigin
from gcs.reporting import reported
from tools.gospa import gospa
from tools.metrics import SEEN_WITHIN_S, ConflictCounts, RunRecord
from vehicle_sim.targets import TargetTruth


@dataclass
class UavView:
    estimates: dict[int, messages.TargetEstimate] = field(default_factory=dict)
    status: messages.TrackerStatus | None = None
    gimbal_targets: tuple[int, ...] = ()
    gimbal_epoch: int = -1


class LiveMonitor:
    """Latest shared state of every tracker, and error samples against the truth."""

    def __init__(self, truth: TargetTruth, origin: GeoOrigin, uav_count: int, target_count: int,
                 method: str) -> None:
        self.truth, self.origin, self.method = truth, origin, method
        self.uav_ids = tuple(range(1, uav_count + 1))
        self.target_ids = tuple(range(1, target_count + 1))
        self.views = {u: UavView() for u in self.uav_ids}
        self.dropped = 0
        self._times: list[float] = []
        self._own: list[np.ndarray] = []
        self._team: list[np.ndarray] = []
        self._nees: list[np.ndarray] = []
        self._first_uav_estimates: list[list[list[float]]] = []
        self._seen: list[list[list[bool]]] = []
        self._gospa: list[list[tuple[float, float, float]]] = []

    def on_message(self, msg) -> None:
        sysid = msg.get_srcSystem()
        view = self.views.get(sysid)
        if view is None:
            self.dropped += 1
            return
        try:
            typed = messages.from_mavlink(msg, self.origin)
        except messages.MessageError:
            self.dropped += 1
            return
        if isinstance(typed, messages.TargetEstimate) and typed.target_id in self.target_ids:
            view.estimates[typed.target_id] = typed
        elif isinstance(typed, messages.TrackerStatus):
            view.status = typed
        elif isinstance(typed, messages.GimbalClaim):
            # One claim per candidate, best (lowest cost) first on the wire: keep the epoch's first.
            if typed.epoch != view.gimbal_epoch:
                view.gimbal_epoch, view.gimbal_targets = typed.epoch, typed.target_ids

    def ready(self) -> bool:
        return all(len(v.estimates) == len(self.target_ids) for v in self.views.values())

    def errors(self, positions: dict | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(|error| (U, K, 2), position NEES (U, K), log det P (U, K)) of the latest estimates;
        ``positions``: :meth:`_positions` of every UAV, if the caller holds them."""
        positions = positions or {u: self._positions(u) for u in self.uav_ids}
        U, K = len(self.uav_ids), len(self.target_ids)
        err, nees, logdet = np.zeros((U, K, 2)), np.zeros((U, K)), np.zeros((U, K))
        for i, u in enumerate(self.uav_ids):
            p_est, p_true = positions[u]
            for k, t in enumerate(self.target_ids):
                est = self.views[u].estimates[t]
                e = p_est[k] - p_true[k]
                err[i, k] = np.abs(e)
                nees[i, k] = float(e @ np.linalg.solve(est.cov[:2, :2], e))
                logdet[i, k] = np.linalg.slogdet(est.cov)[1]
        return err, nees, logdet

    def _reported(self, uav: int) -> np.ndarray:
        """(K,) bool: which of the UAV's latest estimates it reports (:mod:`gcs.reporting`), the
        ones GOSPA scores as in lockstep."""
        return reported(np.array([self.views[uav].estimates[t].cov[:2, :2] for t in self.target_ids]))

    def _positions(self, uav: int) -> tuple[np.ndarray, np.ndarray]:
        """(K, 2) the UAV's latest estimated positions and the truth at each estimate's own time."""
        estimates = [self.views[uav].estimates[t] for t in self.target_ids]
        p_est = np.array([est.p_ne_m for est in estimates])
        p_true = np.array([self.truth.state_at(est.time_s)[0][k] for k, est in enumerate(estimates)])
        return p_est, p_true

    def sample(self, t_s: float) -> None:
        if not self.ready():
            return
        positions = {u: self._positions(u) for u in self.uav_ids}
        err, nees, logdet = self.errors(positions)
        best = np.argmin(logdet, axis=0)
        self._times.append(t_s)
        self._own.append(err)
        self._team.append(err[best, np.arange(err.shape[1])])
        self._nees.append(nees)
        self._seen.append([[self._observed_within(u, t, t_s, SEEN_WITHIN_S) for t in self.target_ids]
                           for u in self.uav_ids])
        self._gospa.append([_gospa_parts(positions[u][0][self._reported(u)], positions[u][1]) for u in self.uav_ids])
        self._first_uav_estimates.append(positions[self.uav_ids[0]][0].tolist())

    def first_uav_estimates(self) -> dict:
        """The first UAV's own estimates at each sample (for Fig. 4): times and (T, K, 2) north/east."""
        return {"times_s": list(self._times), "estimate_ne_m": list(self._first_uav_estimates)}

    def status_table(self, t_s: float) -> str:
        lines = [f"cooptrack run: {self.method}, t = {t_s:6.1f} s"]
        if not self.ready():
            return lines[0] + "  (waiting for every tracker's estimates)"
        err, _, logdet = self.errors()
        best = np.argmin(logdet, axis=0)
        lines.append("target | team-best error (m) | best UAV | seen by")
        for k, t in enumerate(self.target_ids):
            watchers = [str(u) for u in self.uav_ids if self._watching(u, t, t_s)]
            e = err[best[k], k]
            lines.append(f"{t:6d} | {math.hypot(*e):19.1f} | {self.uav_ids[best[k]]:8d} | "
                         f"{','.join(watchers) or '-'}")
        lines.append("UAV | path target | gimbal targets | vehicle ok | rejected (sig/malf/impl)")
        for u in self.uav_ids:
            s = self.views[u].status
            path = "-" if s is None or s.path_target_id == messages.NO_TARGET else str(s.path_target_id)
            ok = "?" if s is None else ("yes" if s.vehicle_ok else "NO")
            rej = "-" if s is None else f"{s.rejected_signature}/{s.rejected_malformed}/{s.rejected_implausible}"
            gimbal = ",".join(map(str, self.views[u].gimbal_targets)) or "-"
            lines.append(f"{u:3d} | {path:11s} | {gimbal:14s} | {ok:10s} | {rej}")
        return "\n".join(lines)

    def _watching(self, uav: int, target: int, t_s: float) -> bool:
        return self._observed_within(uav, target, t_s, 2.0)

    def _observed_within(self, uav: int, target: int, t_s: float, within_s: float) -> bool:
        """Did ``uav`` say it observed ``target`` itself within ``within_s`` before ``t_s``?"""
        est = self.views[uav].estimates.get(target)
        return est is not None and est.last_observed_s is not None and t_s - est.last_observed_s <= within_s

    def record(self, seed: int, plan_period_s: float, gimbal_hold_s: float) -> RunRecord | None:
        """The run's samples. Conflicts come from each tracker's last TRACKER_STATUS counters
        (decisions with a conflict) over the number of decisions its periods imply; the
        per-target split is not on the wire, so it is not measured (lockstep has it)."""
        if not self._times:
            return None
        end = self._times[-1]

        def counts(attr: str, period_s: float) -> tuple[ConflictCounts, ...]:
            out = []
            for u in self.uav_ids:
                status = self.views[u].status
                conflicts = getattr(status, attr) if status is not None else 0
                out.append(ConflictCounts(max(conflicts, int(end / period_s)), conflicts, None, 0))
            return tuple(out)

        return RunRecord(
            method=self.method, seed=seed, times_s=np.array(self._times),
            own_abs_error_m=np.transpose(np.array(self._own), (1, 0, 2, 3)),
            team_abs_error_m=np.array(self._team),
            own_nees=np.transpose(np.array(self._nees), (1, 0, 2)),
            own_seen=np.transpose(np.array(self._seen, bool), (1, 0, 2)),
            own_gospa_m=np.transpose(np.array(self._gospa, float), (1, 0, 2)),
            gimbal_conflicts=counts("gimbal_conflicts", gimbal_hold_s),
            path_conflicts=counts("path_conflicts", plan_period_s),
        )


def _gospa_parts(p_est: np.ndarray, p_true: np.ndarray) -> tuple[float, float, float]:
    g = gospa(p_est, p_true)
    return g.localisation, g.missed, g.false
