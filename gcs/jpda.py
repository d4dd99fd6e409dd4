"""Joint probabilistic data association (JPDA) of one frame's detections without identity.

The association probabilities of Fortmann, Bar-Shalom and Scheffe, "Sonar tracking of multiple
targets using joint probabilistic data association", IEEE J. Oceanic Eng. 8(3), 1983, in the
parametric form of Bar-Shalom, Daum and Huang, "The probabilistic data association filter",
IEEE Control Systems 29(6), 2009 (section "JPDAF", Poisson clutter):

* track i and detection j are a *gated pair* when the squared Mahalanobis distance of the
  detection's fix from the track's position, on the summed covariance ``S_ij = P_i + R_j`` (2-D),
  is within the chi-square quantile of the gate probability ``P_G`` (as :mod:`gcs.association`);
* a *feasible joint event* gives each track one gated detection or none, each detection to one
  track at most (the others are clutter). Its probability is proportional to

      prod_{(i, j) paired} P_D N(z_j; x_i, S_ij) / lambda  *  prod_{i missed} (1 - P_D P_G)

  with ``P_D`` the detection probability and ``lambda`` the clutter density (per m^2);
* ``beta[i, j]`` is the summed probability of the events pairing i with j, ``beta_miss[i]``
  that of those where i takes none; each track's row sums to 1.

Tracks and detections are first split into *clusters*, the connected components of the gated
pairs: events factor over clusters, so each is enumerated alone (exactly). A cluster whose
enumeration would exceed ``max_events`` (bounded above by the product over its tracks of
1 + gated detections) is given its global nearest-neighbour assignment instead
(:func:`gcs.association.gnn_assign`, probabilities 0 or 1) and counted in ``fallbacks``.

These are the marginals of Stone Soup's ``JPDA`` over a ``PDAHypothesiser`` with the same
``P_D``, ``P_G`` and clutter density; ``tests/gcs/test_jpda.py`` checks the two agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.association import gate_distance, gnn_assign, mahalanobis

DEFAULT_MAX_EVENTS = 5000
"""Most joint events of one cluster enumerated; a larger cluster falls back to GNN."""


@dataclass(frozen=True)
class JpdaConfig:
    """JPDA's model (module docstring): ``P_D``, ``P_G``, ``lambda`` (1/m^2), the event cap."""

    detection_probability: float
    gate_probability: float
    clutter_density_per_m2: float
    max_events: int = DEFAULT_MAX_EVENTS

    def __post_init__(self) -> None:
        if not 0.0 < self.detection_probability <= 1.0:
            raise ValueError(f"detection_probability must be in (0, 1], got {self.detection_probability}")
        if not 0.0 < self.gate_probability < 1.0:
            raise ValueError(f"gate_probability must be in (0, 1), got {self.gate_probability}")
        if not self.clutter_density_per_m2 > 0.0:
            raise ValueError(f"clutter_density_per_m2 must be > 0, got {self.clutter_density_per_m2}")
        if self.max_events < 1:
            raise ValueError(f"max_events must be >= 1, got {self.max_events}")

    @property
    def gate(self) -> float:
        """The gate as a Mahalanobis distance (2 dof)."""
        return gate_distance(self.gate_probability)


@dataclass(frozen=True)
class JpdaResult:
    """``beta`` (T, D): P(track i took detection j); ``beta_miss`` (T,): P(track i took none);
    ``distance`` (T, D) the Mahalanobis distances; ``fallbacks``: clusters given GNN instead."""

    beta: np.ndarray
    beta_miss: np.ndarray
    distance: np.ndarray
    fallbacks: int = 0


def likelihood_ratios(track_p: np.ndarray, track_cov: np.ndarray, fix_p: np.ndarray, fix_cov: np.ndarray,
                      config: JpdaConfig) -> tuple[np.ndarray, np.ndarray]:
    """((T, D) ``P_D N(z_j; x_i, S_ij) / lambda``, zero outside the gate; (T, D) distances)."""
    distance = mahalanobis(track_p, track_cov, fix_p, fix_cov)
    s = track_cov[:, None, :, :] + fix_cov[None, :, :, :]
    density = np.exp(-0.5 * distance**2) / (2.0 * np.pi * np.sqrt(np.linalg.det(s)))
    ratio = config.detection_probability * density / config.clutter_density_per_m2
    return np.where(distance**2 <= config.gate**2, ratio, 0.0), distance


def clusters(gated: np.ndarray) -> list[tuple[list[int], list[int]]]:
    """(tracks, detections) of each connected component of a (T, D) gated-pair matrix that holds
    a pair, tracks in order; tracks and detections in no gated pair are in none."""
    gated = np.asarray(gated, bool)
    seen: set[int] = set()
    found = []
    for start in range(gated.shape[0]):
        if start in seen or not gated[start].any():
            continue
        tracks, dets, frontier = {start}, set(), [start]
        while frontier:
            new_dets = {int(j) for i in frontier for j in np.flatnonzero(gated[i])} - dets
            dets |= new_dets
            frontier = [int(i) for j in new_dets for i in np.flatnonzero(gated[:, j]) if int(i) not in tracks]
            tracks |= set(frontier)
        seen |= tracks
        found.append((sorted(tracks), sorted(dets)))
    return found


def event_marginals(ratio: np.ndarray, miss_weight: float) -> tuple[np.ndarray, np.ndarray]:
    """(beta (T, D), beta_miss (T,)) of one cluster by enumeration of its feasible joint events
    (module docstring); ``ratio`` (T, D) the likelihood ratios, 0 for a pair outside the gate."""
    n_tracks, n_dets = ratio.shape
    options = [np.flatnonzero(ratio[i] > 0.0).tolist() for i in range(n_tracks)]
    beta, beta_miss = np.zeros((n_tracks, n_dets)), np.zeros(n_tracks)
    total = 0.0
    choice = [-1] * n_tracks  # -1: track i takes none

    def visit(i: int, weight: float, used: frozenset[int]) -> None:
        nonlocal total
        if i == n_tracks:
            total += weight
            for k, j in enumerate(choice):
                if j < 0:
                    beta_miss[k] += weight
                else:
                    beta[k, j] += weight
            return
        choice[i] = -1
        visit(i + 1, weight * miss_weight, used)
        for j in options[i]:
            if j not in used:
                choice[i] = j
                visit(i + 1, weight * ratio[i, j], used | {j})
        choice[i] = -1

    visit(0, 1.0, frozenset())
    return beta / total, beta_miss / total


def jpda(track_p: np.ndarray, track_cov: np.ndarray, fix_p: np.ndarray, fix_cov: np.ndarray,
         config: JpdaConfig) -> JpdaResult:
    """JPDA's association probabilities of D fixes ((D, 2), (D, 2, 2)) to T tracks ((T, 2),
    (T, 2, 2)) (module docstring)."""
    n_tracks, n_dets = len(track_p), len(fix_p)
    beta, beta_miss = np.zeros((n_tracks, n_dets)), np.ones(n_tracks)
    if n_tracks == 0 or n_dets == 0:
        return JpdaResult(beta, beta_miss, np.zeros((n_tracks, n_dets)))
    ratio, distance = likelihood_ratios(track_p, track_cov, fix_p, fix_cov, config)
    miss_weight = 1.0 - config.detection_probability * config.gate_probability
    fallbacks = 0
    for rows, cols in clusters(ratio > 0.0):
        sub = ratio[np.ix_(rows, cols)]
        if np.prod([1.0 + np.count_nonzero(r) for r in sub]) > config.max_events:
            fallbacks += 1
            b, b_miss = np.zeros(sub.shape), np.ones(len(rows))
            for i, j in gnn_assign(distance[np.ix_(rows, cols)], config.gate):
                b[i, j], b_miss[i] = 1.0, 0.0
        else:
            b, b_miss = event_marginals(sub, miss_weight)
        beta[np.ix_(rows, cols)], beta_miss[rows] = b, b_miss
    return JpdaResult(beta, beta_miss, distance, fallbacks)
