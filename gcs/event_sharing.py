"""Event-triggered estimate sharing: a target's estimate goes to the team only when the peers'
copy of it no longer tells them what this UAV knows.

The paper shares every estimate every 0.1 s, so each UAV's load grows with the targets (87 bytes
each) and each tracker's work with the team times the targets. Here a tracker keeps, per target,
the estimate it last sent: what every peer holds of it on a perfect link, and what a peer's
fusion predicts to now with the constant-velocity model of :mod:`gcs.fusion` (the same F and Q).
At a share instant it sends a target's estimate N(x, P) when

1. it has observed the target itself since that send (an estimate that only carries what it
   fused from peers, or its own prediction, tells the peers nothing new: no echoes), and
2. the peers' prediction N(x^, P^) of the last send is off by more than ``threshold_nats`` in the
   Kullback-Leibler divergence

       D(N(x, P) || N(x^, P^)) = 1/2 [tr(P^-1 P) - n + (x^ - x)' P^-1 (x^ - x) + ln(|P^| / |P|)],

   the information the peers lack (a mean that moved, as at a turn, or a covariance the UAV's own
   fixes shrank), or the last send is older than ``refresh_s``.

Three more events send. A track whose team label changed (:mod:`gcs.team_labels`; the claims
of the team speak of it by the new label) is sent at once; so is a track that turned lost
(TARGET_ESTIMATE flag LOST: a peer pairs only located tracks; found again, it is sent by the
rules above, with its own observation). And every observed track is sent again at the first
share after a peer is heard for the first time or after :data:`PEER_SILENCE_S` of silence (a
restarted tracker, a radio back in range), at most once per refresh. A lost share is repaired by
the next event of that target, or, with ``repeats``, by the repeats that follow each event (a
link losing a fraction p of the packets then loses an event with probability p^(1 + repeats)).

This is the trigger of G. Battistelli, L. Chisci, L. Gao and D. Selvi, "Event-triggered
distributed Bayes filter", arXiv:1902.09825 (2019): a node transmits when the KL divergence between
its current posterior and the one predictable from its last transmission exceeds a threshold;
here on the shared state [pn, pe, vn, ve] (n = 4). The send-on-delta rules it generalises (a
Mahalanobis test of the mean alone) are the case P = P^.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.fusion import constant_velocity_prediction


PEER_SILENCE_S = 3.0
"""A peer not heard for this long (three of its 1 Hz TRACKER_STATUS) has missed shares, s."""


@dataclass(frozen=True)
class EventSharingConfig:
    threshold_nats: float = 1.0
    """A target's estimate is sent when the peers' prediction of the last send diverges from it
    by more than this (KL divergence, nats) ..."""
    refresh_s: float = 5.0
    """... or the last send is this old, s; either only after an own observation since."""
    repeats: int = 0
    """An event is sent again at this many following share instants (with the estimate of
    each), news or not: on a radio that loses a share of the packets, a lost event is then
    repaired at the next share instead of the next event."""


@dataclass(frozen=True)
class _Sent:
    t_s: float
    state: np.ndarray  # (4,) [pn, pe, vn, ve]
    cov4: np.ndarray  # (4, 4)
    last_observed_s: float  # the own observation it carried
    label: int
    lost: bool


def kl_divergence(state: np.ndarray, cov4: np.ndarray, ref_state: np.ndarray, ref_cov4: np.ndarray) -> float:
    """D(N(state, cov4) || N(ref_state, ref_cov4)) in nats (module docstring); inf when either
    covariance is not positive definite (Cholesky fails), NaN for NaN input: either way not
    below a threshold, so such an estimate is sent."""
    try:
        ref_chol = np.linalg.cholesky(ref_cov4)
        chol = np.linalg.cholesky(cov4)
    except np.linalg.LinAlgError:
        return float("inf")
    a = np.linalg.solve(ref_chol, chol)  # tr(P^-1 P) = |L^-1 C|_F^2
    d = np.linalg.solve(ref_chol, ref_state - state)
    log_det_ratio = 2.0 * (np.log(np.diag(ref_chol)).sum() - np.log(np.diag(chol)).sum())
    return 0.5 * (float((a * a).sum()) - state.size + float(d @ d) + float(log_det_ratio))


class EventSharing:
    """Which targets' estimates are due at a share instant (module docstring)."""

    def __init__(self, config: EventSharingConfig, sigma_accel_mps2: float) -> None:
        self.config = config
        self.sigma_accel_mps2 = sigma_accel_mps2
        self._sent: dict[int, _Sent] = {}
        self._repeats_left: dict[int, int] = {}  # target -> repeats of its last event still to send
        self._resend_due_s = math.inf  # when every observed track goes out again
        self._last_resend_s = -math.inf
        self.sends = 0
        self.skips = 0

    def begin_share(self, t_s: float) -> None:
        """A share instant begins: if a resend is due (:meth:`peer_heard`), every observed track
        counts as never sent."""
        if t_s >= self._resend_due_s:
            if self._sent:  # a resend of nothing (a team's first messages) does not count
                self._last_resend_s = t_s
            self._sent.clear()
            self._resend_due_s = math.inf

    def peer_heard(self, t_s: float, last_heard_s: float | None) -> None:
        """A team message of a peer last heard at ``last_heard_s`` (None: never): after a silence
        everything observed is resent, at most once per refresh period."""
        if last_heard_s is None or t_s - last_heard_s > PEER_SILENCE_S:
            self._resend_due_s = min(self._resend_due_s,
                                     max(t_s, self._last_resend_s + self.config.refresh_s))

    def due(self, target_id: int, t_s: float, p_ne: np.ndarray, v_ne: np.ndarray, cov4: np.ndarray,
            last_observed_s: float | None, label: int, lost: bool = False) -> bool:
        """Whether the estimate (p_ne, v_ne, cov4) of ``target_id`` at ``t_s``, last observed by
        this UAV at ``last_observed_s`` (None: never), team label ``label``, lost or not, is to
        be sent; if so it counts as sent."""
        if last_observed_s is None:
            return self._skip()  # nothing of its own to tell
        state = np.concatenate((p_ne, v_ne))
        if self._is_event(self._sent.get(target_id), t_s, state, cov4, last_observed_s, label, lost):
            self._repeats_left[target_id] = self.config.repeats
        elif self._repeats_left.get(target_id, 0) > 0:
            self._repeats_left[target_id] -= 1  # a repeat of the last event
        else:
            return self._skip()
        self._sent[target_id] = _Sent(t_s, state, np.array(cov4, dtype=float), last_observed_s, label, lost)
        self.sends += 1
        return True

    def _is_event(self, sent: _Sent | None, t_s: float, state: np.ndarray, cov4: np.ndarray,
                  last_observed_s: float, label: int, lost: bool) -> bool:
        """Whether the estimate is news to the peers (module docstring): never sent, a new label,
        turned lost, or observed since the last send and diverged from it or due a refresh. A
        track found again is news only by its own observation: found by a peer's estimate, it
        would echo what the peers sent."""
        if sent is None or sent.label != label or (lost and not sent.lost):
            return True
        if last_observed_s <= sent.last_observed_s:
            return False  # nothing of its own since the last send
        return t_s - sent.t_s >= self.config.refresh_s or self._diverged(sent, t_s, state, cov4)

    def _diverged(self, sent: _Sent, t_s: float, state: np.ndarray, cov4: np.ndarray) -> bool:
        """Whether the peers' prediction of ``sent`` to ``t_s`` is off from (state, cov4) by more
        than the threshold."""
        ref_state, ref_cov4 = constant_velocity_prediction(sent.state[:2], sent.state[2:], sent.cov4,
                                                           t_s - sent.t_s, self.sigma_accel_mps2)
        return not kl_divergence(state, cov4, ref_state, ref_cov4) <= self.config.threshold_nats

    def _skip(self) -> bool:
        self.skips += 1
        return False

    def forget(self, target_id: int) -> None:
        """A deleted track: nothing more is sent of it."""
        self._sent.pop(target_id, None)
        self._repeats_left.pop(target_id, None)
