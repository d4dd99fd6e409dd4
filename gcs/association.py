"""Measurement-to-track association for detections without identity: global nearest neighbour.

A camera frame's detections that carry no target id (TARGET_DETECTION id 65535) are given to the
tracker's tracks jointly (Blackman and Popoli, *Design and Analysis of Modern Tracking Systems*,
1999, section 6.4):

* the cost of pairing track i with detection j is the Mahalanobis distance between the
  detection's flat-ground fix and the track's predicted position,
  ``d = sqrt((z_j - x_i)' (P_i + R_j)^-1 (z_j - x_i))`` (2 dof);
* a pair farther than the gate (the square root of the chi-square quantile at
  ``gate_probability``) is not allowed;
* the assignment minimises the summed distance, each track taking one detection or its miss at
  the cost of the gate, each detection taken by one track at most (an unassigned detection costs
  nothing): a detection goes to a track only if it is within the gate, and a contested one to the
  pairing best for the frame as a whole (:func:`scipy.optimize.linear_sum_assignment` on the
  tracks x (detections + misses) matrix). That is Stone Soup's ``GNNWith2DAssignment`` over a
  ``DistanceHypothesiser`` with a Mahalanobis measure and ``missed_distance`` the gate;
  ``tests/gcs/test_association.py`` checks the two agree.

Unassigned detections are candidates for new tracks (:class:`TentativeTracks`): M of N frames
(2 of 3 by default) within the gate of each other confirm one; a candidate that misses its
frames is dropped, so a false alarm, which does not repeat where it was, never becomes a track.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

DEFAULT_GATE_PROBABILITY = 0.9999


def gate_distance(probability: float = DEFAULT_GATE_PROBABILITY) -> float:
    """The gate of a 2-dof Mahalanobis distance at ``probability`` (sqrt of the chi-square quantile)."""
    return float(np.sqrt(chi2.ppf(probability, 2)))


def mahalanobis(track_p: np.ndarray, track_cov: np.ndarray, fix_p: np.ndarray,
                fix_cov: np.ndarray) -> np.ndarray:
    """(T, D) Mahalanobis distances of D fixes ((D, 2), (D, 2, 2)) from T track positions
    ((T, 2), (T, 2, 2)), on the sum of the two covariances."""
    diff = fix_p[None, :, :] - track_p[:, None, :]  # (T, D, 2)
    s = track_cov[:, None, :, :] + fix_cov[None, :, :, :]
    return np.sqrt(np.einsum("tdi,tdij,tdj->td", diff, np.linalg.inv(s), diff))


def gnn_assign(distance: np.ndarray, gate: float) -> list[tuple[int, int]]:
    """(track, detection) pairs of the global nearest-neighbour assignment of a (T, D) distance
    matrix (module docstring), in track order."""
    distance = np.asarray(distance, float)
    if distance.ndim != 2 or 0 in distance.shape:
        return []
    n_tracks, n_dets = distance.shape
    forbidden = gate * (n_tracks + 1) + 1.0  # dearer than every track missing
    pairs = np.where(distance <= gate, distance, forbidden)
    misses = np.where(np.eye(n_tracks, dtype=bool), gate, forbidden)  # track i's own miss
    rows, cols = linear_sum_assignment(np.hstack([pairs, misses]))
    return [(int(r), int(c)) for r, c in zip(rows, cols) if c < n_dets and distance[r, c] <= gate]


@dataclass
class _Candidate:
    p_ne: np.ndarray
    cov: np.ndarray
    hits: int = 1
    frames: int = 1


@dataclass
class TentativeTracks:
    """Candidates for new tracks from unassigned detections, confirmed M of N (module docstring).

    ``offer`` takes one frame's unassigned fixes and returns the indices of those that confirm a
    candidate (a new track to start from that detection); the others update or start
    candidates, and candidates that can no longer reach M hits within N frames are dropped
    (``dropped`` counts them).
    """

    hits_to_confirm: int = 2
    within_frames: int = 3
    gate: float = field(default_factory=gate_distance)
    candidates: list[_Candidate] = field(default_factory=list)
    dropped: int = 0

    def offer(self, fixes: list[tuple[np.ndarray, np.ndarray]]) -> list[int]:
        confirmed, matched = [], {}
        if self.candidates and fixes:
            cost = mahalanobis(np.array([c.p_ne for c in self.candidates]),
                                  np.array([c.cov for c in self.candidates]),
                                  np.array([p for p, _ in fixes]), np.array([cov for _, cov in fixes]))
            for i, j in gnn_assign(cost, self.gate):
                candidate, (p, cov) = self.candidates[i], fixes[j]
                candidate.p_ne, candidate.cov = p, cov
                candidate.hits += 1
                matched[i] = j
        for candidate in self.candidates:
            candidate.frames += 1
        keep = []
        for i, candidate in enumerate(self.candidates):
            if candidate.hits >= self.hits_to_confirm:
                confirmed.append(matched[i])
            elif candidate.hits + (self.within_frames - candidate.frames) >= self.hits_to_confirm:
                keep.append(candidate)
            else:
                self.dropped += 1
        taken = set(matched.values())
        self.candidates = keep + [_Candidate(p, cov) for j, (p, cov) in enumerate(fixes) if j not in taken]
        return confirmed
