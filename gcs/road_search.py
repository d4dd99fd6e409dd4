"""Road-constrained hypotheses of targets that are out of view, with negative information.

An addition to the paper. The paper's EKF (eqs. 8-10) models an unseen target as a Gaussian that
drifts with its last velocity; on a road grid, where a target turns at random at every
intersection, that Gaussian soon lies mostly over buildings, and the gimbal (eqs. 11-12) and the
path planner (eqs. 13-17) then look and fly where no target can be. Looking and *not* seeing the
target is information too, and the paper uses none of it. This module keeps, per target, a
bounded set of weighted hypotheses on the road graph while the target is unobserved (in the
spirit of road-map particle filters, e.g. Ulmke and Koch, "Road-map assisted ground moving target
tracking", IEEE T-AES 2006, and of the negative-information search of Koch, "On exploiting
'negative' sensor evidence for target tracking and sensor data fusion", Information Fusion 2007):

* **State.** Hypothesis ``h`` of target ``k``: a directed street segment ``a -> b`` (road-graph
  nodes), the distance ``s`` (m) travelled from ``a``, a speed ``u`` (m/s, constant, one of a few
  classes ``c``) and a weight ``w`` (the weights of one target sum to 1). Its position is
  ``p = n_a + (s / |n_b - n_a|) (n_b - n_a)``, its velocity ``u (n_b - n_a) / |n_b - n_a|``.
* **Seeding** (:meth:`RoadHypotheses.seed`) from a Gaussian ``N(x, P)`` of ``[pn, pe, vn, ve]``:
  candidate points every ``seed_spacing_m`` along every directed segment, each with every speed
  class ``u = f nominal``; the log weight of a candidate is the Gaussian log density of its
  ``[p, v]`` under ``P`` plus the intrinsic spread (below); ``max_hypotheses`` candidates are then
  drawn by deterministic systematic selection (duplicates merge).
* **Propagation** (:meth:`RoadHypotheses.propagate`): ``s += u dt``; a hypothesis that passes
  ``b`` continues, with the excess distance, on every segment out of ``b`` other than the one it
  came from (a U-turn only at a dead end), its weight split equally - the targets' own rule
  (``vehicle_sim.targets``: a uniform choice among the other neighbours).
* **Merging and pruning**: hypotheses of one target on the same directed segment, in the same
  ``merge_length_m`` cell and speed class become one (weights summed, ``s`` and ``u``
  weight-averaged); weights below ``min_relative_weight`` of the target's largest are dropped,
  and at most ``max_hypotheses`` of the largest are kept; weights are renormalised.
* **Negative information** (:meth:`RoadHypotheses.apply_miss`): for a frame in which a hypothesis
  lies in the camera's view (inside the image, within range, in line of sight on the known map)
  and no detection of its target arrived, ``w <- w (1 - p_D)``; the target's weights are then
  renormalised and the normaliser (the probability of having missed it, given the set) is
  accumulated in ``log_mass``. A set whose ``log_mass`` falls below ``log(min_mass)`` no longer
  explains the misses (the target left it): the caller re-seeds it wider.
* **Lost mass.** A bounded set cannot hold every branch, and the Gaussian it was seeded from may
  be wrong; without a term for that, a set that has lost its target stays confident, and a
  re-detection inherits the wrong street's velocity. So each target also has a *diffuse*
  component of probability ``lost``: the target is somewhere within reach of where the set was
  seeded, ``N([p_0, 0], diag(s_0^2 + (u_max t)^2 / 4, ..., u^2 / 2, u^2 / 2))`` after ``t`` s
  (a uniform disc of radius ``u_max t`` has variance ``r^2 / 4`` per axis; capped at the road
  network's extent, ``span^2 / 12``). ``lost`` starts at ``seed_lost_mass``; the weight that
  pruning drops moves into it, ``lost <- lost + (1 - lost) f``; and a miss, which the diffuse
  component (mostly out of view) barely explains away, moves mass into it by Bayes,
  ``lost <- lost / (lost + (1 - lost) m)`` with ``m`` the hypotheses' miss probability.
* **Moment matching** (:meth:`RoadHypotheses.moments`): the hypotheses' mean ``sum w x_h`` and
  covariance ``sum w (x_h - mean)(x_h - mean)^T + diag(sigma_p^2, sigma_p^2, sigma_v^2,
  sigma_v^2)`` of ``x_h = [p_h, v_h]`` (the intrinsic part is each hypothesis's own spread:
  street width, cell size), mixed with the diffuse component by ``lost``. This Gaussian is what
  the planner, the sensor manager and the team see.
* **What a camera sees of them, and where to aim** (the view test of negative information, the
  search aim): :mod:`gcs.search_view`.
* **The row loops** (motion, merging, pruning, misses, positions, moments) are compiled kernels:
  :mod:`gcs.road_kernels`.

Positions are north/east metres, speeds m/s, times s. Pure: no clock, no randomness.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gcs import road_kernels
from gcs.search_view import row_norms


@dataclass(frozen=True)
class RoadSearchConfig:
    """Parameters of the road-constrained hypotheses (an addition to the paper).

    Fields:
        max_hypotheses: most hypotheses kept per target.
        seed_spacing_m: spacing of the seeding candidates along each street segment, m.
        speed_factors: speed classes, as multiples of the target's nominal speed.
        merge_length_m: along-street cell in which hypotheses of one class merge, m.
        min_relative_weight: hypotheses lighter than this fraction of their target's heaviest
            are dropped.
        detection_probability: p_D, probability that a target in view is detected in a frame.
        misses_per_update: frames per :meth:`RoadHypotheses.apply_miss` call (plan period x frame
            rate); the factor applied is ``(1 - p_D) ** misses_per_update``.
        image_margin: fraction of the half image (each axis) counted as "in view" for negative
            information (< 1 keeps pose and gimbal errors from erasing a target at the edge).
        coast_s: a target unobserved for longer than this is searched for (the hypotheses take
            over from the EKF), s.
        sigma_position_m, sigma_velocity_mps: intrinsic 1-sigma spread of one hypothesis in the
            moment-matched covariance and in the seeding density, m and m/s.
        min_mass: a set whose accumulated miss probability falls below this is re-seeded.
        reseed_inflation: 1-sigma multiplier of the Gaussian a collapsed set is re-seeded from.
        seed_inflation: 1-sigma multiplier of the EKF's position covariance when a set is seeded
            (the EKF is over-confident just after a short look: pose errors, a velocity from a
            few frames).
        cluster_radius_m: radius of the cluster the UAV flies to for a searched target, m
            (about the image footprint from the loiter orbit).
        max_lead_s: longest lead of that cluster's motion when aiming the flight, s.
        seed_lost_mass: probability, when a set is seeded, that its target is not among its
            hypotheses (module docstring, lost mass). Tuned against the position NEES of the
            default scenario's 100 runs: 0.005 gives an ANEES of 1.78 (independent) and 1.64
            (cooperative), inside the 95 % band [1.63, 2.41]; 0.02 (about the share of seeds
            that had the truth outside the seeding gate, on 4 seeds) gave 1.59 and 1.60, just
            under it: the diffuse component then over-covers.
    """

    max_hypotheses: int = 128
    seed_spacing_m: float = 5.0
    speed_factors: tuple[float, ...] = (0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3)
    merge_length_m: float = 5.0
    min_relative_weight: float = 1e-4
    detection_probability: float = 0.9
    misses_per_update: float = 1.0
    image_margin: float = 0.9
    coast_s: float = 1.0
    sigma_position_m: float = 5.0
    sigma_velocity_mps: float = 0.5
    min_mass: float = 1e-3
    reseed_inflation: float = 2.0
    seed_inflation: float = 1.0
    cluster_radius_m: float = 40.0
    max_lead_s: float = 10.0
    seed_lost_mass: float = 0.005

    def __post_init__(self) -> None:
        if self.max_hypotheses < 1:
            raise ValueError(f"max_hypotheses must be >= 1, got {self.max_hypotheses}")
        if not 0.0 <= self.detection_probability < 1.0:
            raise ValueError("detection_probability must be in [0, 1)")
        for name in ("seed_spacing_m", "merge_length_m", "sigma_position_m", "sigma_velocity_mps"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"RoadSearchConfig.{name} must be > 0, got {getattr(self, name)}")
        if not self.speed_factors or min(self.speed_factors) <= 0.0:
            raise ValueError("speed_factors must be a non-empty tuple of positive multiples")
        if not 0.0 <= self.seed_lost_mass < 1.0:
            raise ValueError(f"seed_lost_mass must be in [0, 1), got {self.seed_lost_mass}")

    @property
    def miss_factor(self) -> float:
        """Weight factor of a hypothesis in view for one update: (1 - p_D) ** frames."""
        return (1.0 - self.detection_probability) ** self.misses_per_update


class RoadNetwork:
    """A road graph as arrays: node positions, padded successor table, segment lengths.

    Args:
        node_ne_m: (N, 2) north/east of each node (intersection), m.
        neighbors: ``neighbors[n]`` the nodes one segment away from node ``n``.

    Attributes: ``next_nodes`` (N, D) the successors of each node in increasing order, padded
    with -1; ``directed_edges`` (E, 2); ``length_table_m`` (N, N) and ``direction_table``
    (N, N, 2) the distance and unit direction from each node to each other (NaN direction on
    the diagonal).
    """

    def __init__(self, node_ne_m: np.ndarray, neighbors) -> None:
        self.node_ne_m = np.asarray(node_ne_m, float).reshape(-1, 2)
        n = len(self.node_ne_m)
        degree = max((len(nb) for nb in neighbors), default=0)
        table = np.full((n, max(degree, 1)), -1, dtype=np.int64)
        for k, nbrs in enumerate(neighbors):
            table[k, : len(nbrs)] = sorted(nbrs)
        self.next_nodes = table
        self.directed_edges = np.array([(a, b) for a in range(n) for b in table[a] if b >= 0],
                                       dtype=np.int64).reshape(-1, 2)
        # (N, N) length and (N, N, 2) unit direction of every node pair, looked up per segment
        delta = self.node_ne_m[None, :, :] - self.node_ne_m[:, None, :]
        self.length_table_m = row_norms(delta)
        with np.errstate(invalid="ignore", divide="ignore"):
            self.direction_table = delta / self.length_table_m[:, :, None]
        self.max_length_m = float(self.length_m(*self.directed_edges.T).max()) if n else 0.0

    @classmethod
    def from_graph(cls, graph) -> RoadNetwork:
        """From a :class:`mission.city_map.RoadGraph` (anything with node_ne_m, neighbors)."""
        return cls(graph.node_ne_m, graph.neighbors)

    def length_m(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(M,) length of segments a -> b, m."""
        return self.length_table_m[a, b]

    def point_ne(self, a: np.ndarray, b: np.ndarray, s_m: np.ndarray) -> np.ndarray:
        """(M, 2) the point ``s_m`` along segment a -> b."""
        return self.node_ne_m[a] + s_m[:, None] * self.direction_table[a, b]

    def direction(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(M, 2) unit direction of segments a -> b."""
        return self.direction_table[a, b]

    def candidates(self, spacing_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a, b, s) of points every ``spacing_m`` along every directed segment (cell centres)."""
        a_all, b_all = self.directed_edges.T
        length = self.length_m(a_all, b_all)
        count = np.maximum(1, np.floor(length / spacing_m).astype(int))
        a = np.repeat(a_all, count)
        b = np.repeat(b_all, count)
        first = np.repeat(np.cumsum(count) - count, count)
        j = np.arange(a.size) - first
        s = (j + 0.5) * np.repeat(length / count, count)
        return a, b, s


class RoadHypotheses:
    """Hypotheses of K targets on one road network (module docstring); all targets in one array.

    ``active[k]`` is True while target k is searched for. Rows of every array are hypotheses;
    ``target`` holds the target index (0..K-1) of each row.
    """

    def __init__(self, network: RoadNetwork, target_count: int, config: RoadSearchConfig) -> None:
        self.network = network
        self.config = config
        self.target_count = int(target_count)
        self.active = np.zeros(self.target_count, bool)
        self.log_mass = np.zeros(self.target_count)
        # the diffuse component of each target (module docstring, lost mass)
        self.lost = np.zeros(self.target_count)
        self.anchor_ne_m = np.zeros((self.target_count, 2))
        self.anchor_var_m2 = np.zeros(self.target_count)
        self.age_s = np.zeros(self.target_count)
        self.nominal_speed_mps = np.zeros(self.target_count)
        span = network.node_ne_m.max(axis=0) - network.node_ne_m.min(axis=0)
        self._area_var_m2 = span**2 / 12.0  # (2,) per-axis variance of a uniform spread
        self._intrinsic_cov = np.diag([config.sigma_position_m**2] * 2 + [config.sigma_velocity_mps**2] * 2)
        self._cand = network.candidates(config.seed_spacing_m)
        self._cand_p = network.point_ne(*self._cand)
        self._cand_dir = network.direction(self._cand[0], self._cand[1])
        self._merge_cell_count = int(math.ceil(network.max_length_m / config.merge_length_m)) + 1
        empty_i, empty_f = np.zeros(0, np.int64), np.zeros(0)
        self.target, self.a, self.b, self.cls = empty_i, empty_i, empty_i, empty_i
        self.s, self.u, self.w = empty_f, empty_f, empty_f
        # (M, 2) positions and velocities of the current rows, cleared when they move
        self._positions: np.ndarray | None = None
        self._velocities: np.ndarray | None = None

    def add_target(self) -> int:
        """One more target (not searched for yet); returns its index."""
        self.target_count += 1
        self.active = np.append(self.active, False)
        for name in ("log_mass", "lost", "anchor_var_m2", "age_s", "nominal_speed_mps"):
            setattr(self, name, np.append(getattr(self, name), 0.0))
        self.anchor_ne_m = np.vstack([self.anchor_ne_m, np.zeros((1, 2))])
        return self.target_count - 1

    # ---------------------------------------------------------------- accessors
    def positions(self, rows: np.ndarray | None = None) -> np.ndarray:
        """(M, 2) north/east of every hypothesis (of ``rows`` only, if given), m. Read-only.

        Computed once per state of the hypotheses: the plan step's view mask and moments, the
        gimbal's and the path's aim points all read the same positions.
        """
        positions = self._states()[0]
        return positions if rows is None else positions[rows]

    def velocities(self, rows: np.ndarray | None = None) -> np.ndarray:
        """(M, 2) north/east velocity of every hypothesis (of ``rows`` only, if given), m/s.
        Read-only; computed once per state, like :meth:`positions`."""
        velocities = self._states()[1]
        return velocities if rows is None else velocities[rows]

    def _states(self) -> tuple[np.ndarray, np.ndarray]:
        """(positions (M, 2), velocities (M, 2)) of every hypothesis, read-only; kept until the
        rows move."""
        if self._positions is None:
            net = self.network
            positions, velocities = road_kernels.road_states(self.a, self.b, self.s, self.u,
                                                             net.node_ne_m, net.direction_table)
            self._positions, self._velocities = _read_only(positions), _read_only(velocities)
        return self._positions, self._velocities

    def rows(self, k: int) -> np.ndarray:
        """Row indices of target k's hypotheses."""
        return np.flatnonzero(self.target == k)

    # ---------------------------------------------------------------- seeding
    def seed(
        self,
        k: int,
        mean4: np.ndarray,
        cov4: np.ndarray,
        nominal_speed_mps: float,
        log_weight_adjust: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        """Replace target k's hypotheses by a road-constrained sample of N(mean4, cov4).

        ``mean4`` (4,) and ``cov4`` (4, 4) are of [pn, pe, vn, ve]. ``log_weight_adjust(p (Q, 2))``
        adds to the candidates' log weights before the selection (e.g. the misses of a view).
        """
        cfg = self.config
        mean4 = np.asarray(mean4, float)
        cov = np.asarray(cov4, float) + np.diag([cfg.sigma_position_m**2] * 2
                                                + [cfg.sigma_velocity_mps**2] * 2)
        cov = 0.5 * (cov + cov.T)
        # Position gate first (chi-square 2 dof, 99.99 %), then the speed classes of the survivors.
        dp = self._cand_p - mean4[:2]
        d2_pos = np.einsum("qi,ij,qj->q", dp, np.linalg.inv(cov[:2, :2]), dp)
        gate = np.flatnonzero(d2_pos <= 18.4)
        if gate.size == 0:
            gate = np.argsort(d2_pos)[: cfg.max_hypotheses]  # nothing near: the nearest road points
        speeds = nominal_speed_mps * np.asarray(cfg.speed_factors, float)
        n_cls = speeds.size
        q = np.repeat(gate, n_cls)
        cls = np.tile(np.arange(n_cls), gate.size)
        u = speeds[cls]
        x = np.column_stack([self._cand_p[q], u[:, None] * self._cand_dir[q]]) - mean4
        log_w = -0.5 * np.einsum("qi,ij,qj->q", x, np.linalg.inv(cov), x)
        if log_weight_adjust is not None:
            log_w = log_w + log_weight_adjust(self._cand_p[q])
        w = np.exp(log_w - log_w.max())
        # Deterministic systematic selection of max_hypotheses draws (offset 1/2).
        cdf = np.cumsum(w / w.sum())
        picks = np.searchsorted(cdf, (np.arange(cfg.max_hypotheses) + 0.5) / cfg.max_hypotheses)
        picks, counts = np.unique(np.minimum(picks, q.size - 1), return_counts=True)
        self._remove(k)
        qa, qb, qs = (arr[q[picks]] for arr in self._cand)
        self._append(np.full(picks.size, k), qa, qb, qs, u[picks], cls[picks],
                     counts / counts.sum())
        self.active[k] = True
        self.log_mass[k] = 0.0
        self.lost[k] = cfg.seed_lost_mass
        self.anchor_ne_m[k] = mean4[:2]
        self.anchor_var_m2[k] = 0.5 * float(np.trace(cov[:2, :2]))
        self.age_s[k] = 0.0
        self.nominal_speed_mps[k] = nominal_speed_mps

    def deactivate(self, k: int) -> None:
        """Stop searching for target k (it is observed again: the EKF has it)."""
        self._remove(k)
        self.active[k] = False
        self.log_mass[k] = 0.0
        self.lost[k] = 0.0

    # ---------------------------------------------------------------- time update
    def propagate(self, dt_s: float) -> None:
        """Advance every hypothesis ``dt_s`` along the roads, branching at intersections, then
        merge and prune them (module docstring)."""
        if dt_s <= 0.0 or self.s.size == 0:
            return
        self.age_s[self.active] += dt_s
        net, cfg = self.network, self.config
        *rows, dropped, positions, velocities = road_kernels.propagate(
            self.target, self.a, self.b, self.cls, self.s, self.u, self.w, float(dt_s),
            net.length_table_m, net.next_nodes, self._merge_cell_count, len(cfg.speed_factors),
            float(cfg.merge_length_m), float(cfg.min_relative_weight), int(cfg.max_hypotheses),
            self.target_count, net.node_ne_m, net.direction_table)
        self.target, self.a, self.b, self.cls, self.s, self.u, self.w = rows
        self.lost += (1.0 - self.lost) * dropped
        self._positions, self._velocities = _read_only(positions), _read_only(velocities)

    # ---------------------------------------------------------------- negative information
    def apply_miss(self, in_view: np.ndarray) -> None:
        """One update without a detection: ``w *= (1 - p_D)^frames`` where ``in_view`` (M,) holds.

        The caller leaves out the hypotheses of targets that were detected. Renormalises each
        target and accumulates its miss probability in ``log_mass``.
        """
        in_view = np.asarray(in_view, bool)
        if not in_view.any():
            return
        self.w, self.log_mass, self.lost = road_kernels.miss_update(
            self.target, self.w, in_view, float(self.config.miss_factor), self.log_mass, self.lost)
        self._prune()  # the rows are already one per merge cell: only the weights changed

    def collapsed(self) -> np.ndarray:
        """Indices of active targets whose sets no longer explain the misses (re-seed them)."""
        return np.flatnonzero(self.active & (self.log_mass < math.log(self.config.min_mass)))

    # ---------------------------------------------------------------- moments
    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        """(mean (K, 4), cov (K, 4, 4)) of [pn, pe, vn, ve] per target, the hypotheses mixed with
        the diffuse component (module docstring); NaN for a target without hypotheses. ``cov``
        is exactly symmetric."""
        positions, velocities = self._states()
        diffuse_mean, diffuse_cov = self.diffuse()
        return road_kernels.mixture_moments(self.target, self.w, positions, velocities,
                                            self._intrinsic_cov, self.lost, diffuse_mean, diffuse_cov)

    def diffuse(self) -> tuple[np.ndarray, np.ndarray]:
        """(mean (K, 4), cov (K, 4, 4)) of each target's diffuse component (module docstring)."""
        return road_kernels.diffuse_components(self.anchor_ne_m, self.anchor_var_m2, self.age_s,
                                               self.nominal_speed_mps, float(max(self.config.speed_factors)),
                                               self._area_var_m2)

    # ---------------------------------------------------------------- internals
    def _prune(self) -> None:
        """Drop the rows below the relative floor, keep the heaviest ``max_hypotheses`` of each
        target, move the dropped weight into ``lost`` and renormalise (module docstring)."""
        if self.s.size == 0:
            return
        cfg = self.config
        *rows, kept, dropped = road_kernels.prune(
            self.target, self.a, self.b, self.cls, self.s, self.u, self.w, self.target_count,
            float(cfg.min_relative_weight), int(cfg.max_hypotheses))
        self.lost += (1.0 - self.lost) * dropped
        self.target, self.a, self.b, self.cls, self.s, self.u, self.w = rows
        if self._positions is not None:  # they depend on each row alone: carried along
            self._positions = _read_only(self._positions[kept])
            self._velocities = _read_only(self._velocities[kept])

    def _remove(self, k: int) -> None:
        self._select(self.target != k)

    def _append(self, target, a, b, s, u, cls, w) -> None:
        self.target = np.concatenate([self.target, np.asarray(target, np.int64)])
        self.a = np.concatenate([self.a, np.asarray(a, np.int64)])
        self.b = np.concatenate([self.b, np.asarray(b, np.int64)])
        self.cls = np.concatenate([self.cls, np.asarray(cls, np.int64)])
        self.s = np.concatenate([self.s, np.asarray(s, float)])
        self.u = np.concatenate([self.u, np.asarray(u, float)])
        self.w = np.concatenate([self.w, np.asarray(w, float)])
        self._moved()

    def _moved(self) -> None:
        """The rows changed: forget the positions and velocities computed for the old ones."""
        self._positions = self._velocities = None

    def _select(self, rows: np.ndarray) -> None:
        """Keep only ``rows`` (indices or mask), in that order; their positions and velocities
        stay valid (they depend on each row alone) and are carried along."""
        self.target, self.a, self.b, self.cls = self.target[rows], self.a[rows], self.b[rows], self.cls[rows]
        self.s, self.u, self.w = self.s[rows], self.u[rows], self.w[rows]
        if self._positions is not None:
            self._positions = _read_only(self._positions[rows])
            self._velocities = _read_only(self._velocities[rows])


def _read_only(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr

