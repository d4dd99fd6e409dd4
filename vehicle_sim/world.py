"""The city: a grid of straight roads with one box-shaped building per block.

Geometry (local NED metres, origin at the city centre, ground at down = 0, up is negative down):

* Street centrelines run north-south at ``east = c_j`` and east-west at ``north = c_i`` with
  ``c = -size/2 + pitch * (0..n)``; ``n = size / pitch`` blocks per side.  The outermost streets
  form the city boundary.
* Block ``(i, j)`` lies between streets ``i, i+1`` (north) and ``j, j+1`` (east).  Its building is
  the box ``[c_i + w/2 + s, c_{i+1} - w/2 - s]`` x (same in east) x ``[-h, 0]`` in down, where ``w`` is
  the street width and ``s`` the setback.  Heights are uniform in ``[h_min, h_max]`` and a fraction of
  blocks is left open, all drawn from the map seed, so every process builds the same city.
* The road graph has the intersections as nodes and the street segments between neighbouring
  intersections as edges.

Line of sight is the exact slab test of a segment against every axis-aligned box (Kay & Kajiya
1986; Williams et al. 2005), vectorized over buildings and segments.  Grazing contact (an overlap
shorter than a micrometre) does not block.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vehicle_sim.scenario import CityConfig

_GRAZE_M = 1e-6
"""Segments overlapping a box for less than this length (m) are not blocked."""

_FEW_SEGMENTS = 2
"""Up to this many segments, line of sight tests every building without the bounding-box cull."""


@dataclass(frozen=True, eq=False)
class RoadGraph:
    """Intersections and street segments.

    ``node_ne_m`` is (N, 2) north/east of each intersection; ``neighbors[k]`` are the nodes one
    street segment away from node ``k`` (sorted).
    """

    node_ne_m: np.ndarray
    neighbors: tuple[tuple[int, ...], ...]

    @property
    def edges(self) -> list[tuple[int, int]]:
        """Undirected edges as (a, b) with a < b."""
        return [(a, b) for a, nbrs in enumerate(self.neighbors) for b in nbrs if a < b]


class City:
    """Roads and buildings built deterministically from a :class:`CityConfig`."""

    def __init__(self, config: CityConfig) -> None:
        self.config = config
        n_blocks = int(round(config.size_m / config.block_pitch_m))
        self.street_coords_m = -0.5 * config.size_m + config.block_pitch_m * np.arange(n_blocks + 1)
        self.street_coords_m.setflags(write=False)
        self.roads = _grid_graph(self.street_coords_m)
        self.box_min_ned_m, self.box_max_ned_m = _buildings(config, self.street_coords_m)
        self._box_corners_ned_m = np.stack((self.box_min_ned_m, self.box_max_ned_m))  # (2, B, 3)
        for arr in (self.box_min_ned_m, self.box_max_ned_m, self._box_corners_ned_m):
            arr.setflags(write=False)

    @property
    def n_buildings(self) -> int:
        return int(self.box_min_ned_m.shape[0])

    @property
    def building_heights_m(self) -> np.ndarray:
        """(B,) height of each building (m)."""
        return -self.box_min_ned_m[:, 2]

    @property
    def bounds_ne_m(self) -> tuple[float, float, float, float]:
        """(north_min, north_max, east_min, east_max) of the street centreline grid (m)."""
        lo, hi = float(self.street_coords_m[0]), float(self.street_coords_m[-1])
        return lo, hi, lo, hi

    def is_on_road(self, p_ne_m: np.ndarray) -> np.ndarray | bool:
        """Whether north/east point(s) (..., 2) (extra columns ignored) lie on a street surface."""
        p = np.asarray(p_ne_m, float)
        n, e = p[..., 0], p[..., 1]
        half_w = 0.5 * self.config.street_width_m
        lo, hi = self.street_coords_m[0] - half_w, self.street_coords_m[-1] + half_w
        inside = (n >= lo) & (n <= hi) & (e >= lo) & (e <= hi)
        near_n = np.min(np.abs(n[..., None] - self.street_coords_m), axis=-1) <= half_w
        near_e = np.min(np.abs(e[..., None] - self.street_coords_m), axis=-1) <= half_w
        out = inside & (near_n | near_e)
        return bool(out) if out.ndim == 0 else out

    def line_of_sight(self, p_from_ned_m: np.ndarray, p_to_ned_m: np.ndarray) -> bool:
        """True when the segment between two NED points passes through no building."""
        p_to = np.asarray(p_to_ned_m, float).reshape(1, 3)
        return bool(self.line_of_sight_many(p_from_ned_m, p_to)[0])

    def line_of_sight_many(self, p_from_ned_m: np.ndarray, p_to_ned_m: np.ndarray) -> np.ndarray:
        """(K,) line of sight from one point (3,) or K points (K, 3) to K points (K, 3)."""
        p_to = np.atleast_2d(np.asarray(p_to_ned_m, float))
        p_from = np.atleast_2d(np.asarray(p_from_ned_m, float))  # (1, 3): one start for all
        if 0 < p_to.shape[0] <= _FEW_SEGMENTS:  # culling would cost more than testing every box
            return ~_segments_hit_corners(p_from, p_to, self._box_corners_ned_m)
        near = self._boxes_near(p_from, p_to) if p_to.shape[0] else np.zeros(0, int)
        if near.size == 0:
            return np.ones(p_to.shape[0], dtype=bool)
        return ~_segments_hit_corners(p_from, p_to, self._box_corners_ned_m[:, near])

    def _boxes_near(self, p_from: np.ndarray, p_to: np.ndarray) -> np.ndarray:
        """Indices of the buildings that overlap the bounding box of all the segments.

        A building outside it cannot block any of them (the slab test gives it an empty
        overlap), so the exact test runs on these alone: the same answer, for a fraction of the
        map.
        """
        lo = np.minimum(p_from.min(axis=0), p_to.min(axis=0))
        hi = np.maximum(p_from.max(axis=0), p_to.max(axis=0))
        overlaps = (self.box_min_ned_m <= hi) & (self.box_max_ned_m >= lo)
        return np.flatnonzero(overlaps.all(axis=1))


def segments_hit_boxes(
    p0: np.ndarray, p1: np.ndarray, box_min: np.ndarray, box_max: np.ndarray
) -> np.ndarray:
    """(K,) whether segment k (p0[k] -> p1[k], (K, 3)) overlaps any box ([B, 3] min/max corners).

    Slab method: on each axis the segment p0 + t d, t in [0, 1], is inside the slab for
    t in [min(t1, t2), max(t1, t2)], t1,2 = (slab - p0) / d; it meets the box where the three
    intervals and [0, 1] overlap.  An axis with d = 0 is inside for all t or for none.
    ``p0`` may also be one start (3,) or (1, 3) for every segment.
    """
    p0, p1 = np.atleast_2d(p0), np.atleast_2d(p1)
    return _segments_hit_corners(p0, p1, np.stack((box_min, box_max)))


def _segments_hit_corners(p0: np.ndarray, p1: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """:func:`segments_hit_boxes` with the boxes' min and max corners stacked as (2, B, 3) and
    p0 (K, 3) or (1, 3).

    When no segment is parallel to a slab (no zero in d, the usual case) t1 and t2 come from one
    division of the stacked corners: the same numbers as the general test, in fewer array operations.
    """
    d = p1 - p0  # (K, 3)
    if not d.all():
        return _segments_hit_boxes_general(np.broadcast_to(p0, p1.shape), p1, corners[0], corners[1])
    t = (corners[:, None, :, :] - p0[None, :, None, :]) / d[None, :, None, :]  # (2, K, B, 3): t1, t2
    # the reductions over the pair and the three axes as elementwise chains: the same values
    # (min and max round nothing), at a third of the cost of reductions over such short axes
    near, far = np.minimum(t[0], t[1]), np.maximum(t[0], t[1])  # (K, B, 3)
    t_enter = np.maximum(np.maximum(np.maximum(near[..., 0], near[..., 1]), near[..., 2]), 0.0)  # (K, B)
    t_exit = np.minimum(np.minimum(np.minimum(far[..., 0], far[..., 1]), far[..., 2]), 1.0)
    length_m = np.sqrt(np.add.reduce(d * d, axis=-1))[:, None]  # = np.linalg.norm(d, axis=-1)
    return ((t_exit - t_enter) * length_m > _GRAZE_M).any(axis=-1)


def _segments_hit_boxes_general(
    p0: np.ndarray, p1: np.ndarray, box_min: np.ndarray, box_max: np.ndarray
) -> np.ndarray:
    """:func:`segments_hit_boxes` for any segments, including ones parallel to a slab (p0 (K, 3))."""
    d = p1 - p0  # (K, 3)
    rel_lo = box_min[None, :, :] - p0[:, None, :]  # (K, B, 3)
    rel_hi = box_max[None, :, :] - p0[:, None, :]
    parallel = (d == 0.0)[:, None, :]
    safe_d = np.where(d == 0.0, 1.0, d)[:, None, :]
    t1, t2 = rel_lo / safe_d, rel_hi / safe_d
    inside = (rel_lo < 0.0) & (rel_hi > 0.0)  # p0 strictly within the slab
    t_lo = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    t_hi = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    t_enter = np.maximum(t_lo.max(axis=-1), 0.0)  # (K, B)
    t_exit = np.minimum(t_hi.min(axis=-1), 1.0)
    length_m = np.sqrt(np.add.reduce(d * d, axis=-1))[:, None]  # = np.linalg.norm(d, axis=-1)
    return ((t_exit - t_enter) * length_m > _GRAZE_M).any(axis=-1)


def _grid_graph(coords_m: np.ndarray) -> RoadGraph:
    m = coords_m.size
    nodes = np.array([(coords_m[i], coords_m[j]) for i in range(m) for j in range(m)], float)
    nodes.setflags(write=False)
    neighbors = []
    for i in range(m):
        for j in range(m):
            nbrs = [
                a * m + b
                for a, b in ((i - 1, j), (i, j - 1), (i, j + 1), (i + 1, j))
                if 0 <= a < m and 0 <= b < m
            ]
            neighbors.append(tuple(sorted(nbrs)))
    return RoadGraph(node_ne_m=nodes, neighbors=tuple(neighbors))


def _buildings(config: CityConfig, coords_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(config.map_seed)
    n = coords_m.size - 1
    inset = 0.5 * config.street_width_m + config.building_setback_m
    heights = rng.uniform(config.building_height_min_m, config.building_height_max_m, (n, n))
    is_open = rng.random((n, n)) < config.open_block_fraction
    lo, hi = [], []
    for i in range(n):
        for j in range(n):
            if is_open[i, j]:
                continue
            lo.append((coords_m[i] + inset, coords_m[j] + inset, -heights[i, j]))
            hi.append((coords_m[i + 1] - inset, coords_m[j + 1] - inset, 0.0))
    return np.array(lo, float).reshape(-1, 3), np.array(hi, float).reshape(-1, 3)
