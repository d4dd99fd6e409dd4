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
1986; Williams et al. 2005), compiled (numba) as one loop over segments and buildings.  Grazing
contact (an overlap shorter than a micrometre) does not block.  The camera's compiled detector
(:mod:`vehicle_sim.camera`) repeats the slab test; a test checks that the two agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from vehicle_sim.scenario import CityConfig

_GRAZE_M = 1e-6
"""Segments overlapping a box for less than this length (m) are not blocked."""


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
        for arr in (self.box_min_ned_m, self.box_max_ned_m):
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
        p_from, p_to = _segment_arrays(p_from_ned_m, p_to_ned_m)
        return _segments_clear(p_from, p_to, self.box_min_ned_m, self.box_max_ned_m)


def segments_hit_boxes(
    p0: np.ndarray, p1: np.ndarray, box_min: np.ndarray, box_max: np.ndarray
) -> np.ndarray:
    """(K,) whether segment k (p0[k] -> p1[k], (K, 3)) overlaps any box ([B, 3] min/max corners)
    for more than _GRAZE_M (:func:`_box_blocks_segment`).

    ``p0`` may also be one start (3,) or (1, 3) for every segment.
    """
    p0, p1 = _segment_arrays(p0, p1)
    box_min, box_max = _as_rows(box_min), _as_rows(box_max)
    if box_min.shape != box_max.shape or box_min.shape[1:] != (3,):
        raise ValueError(f"boxes need (B, 3) min and max corners, got {box_min.shape} and {box_max.shape}")
    return ~_segments_clear(p0, p1, box_min, box_max)


def _as_rows(points: np.ndarray) -> np.ndarray:
    """One point or rows of points as a C-contiguous float64 2-D array, the layout the line-of-sight
    kernel is compiled for (copied only when needed)."""
    rows = np.asarray(points, dtype=np.float64, order="C")
    return rows.reshape(1, -1) if rows.ndim == 1 else rows


def _segment_arrays(p0: np.ndarray, p1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts (1, 3) or (K, 3) and ends (K, 3) of segments, checked, as :func:`_as_rows`."""
    p0, p1 = _as_rows(p0), _as_rows(p1)
    if p0.shape[1:] != (3,) or p1.shape[1:] != (3,) or p0.shape[0] not in (1, p1.shape[0]):
        raise ValueError(f"segments need starts (1, 3) or (K, 3) and ends (K, 3), got {p0.shape} and {p1.shape}")
    return p0, p1


@numba.njit(cache=True)
def _segments_clear(
    p0: np.ndarray, p1: np.ndarray, box_min: np.ndarray, box_max: np.ndarray
) -> np.ndarray:
    """(K,) True where segment k, p0[k] (or p0[0] for all) -> p1[k], is blocked by no box.

    p0: (1, 3) or (K, 3); p1: (K, 3); box_min, box_max: (B, 3) corners; all NED metres, shapes
    checked by the caller.  A segment with a NaN coordinate, or of zero length, is never blocked.
    """
    n_segments = p1.shape[0]
    clear = np.ones(n_segments, dtype=np.bool_)
    for k in range(n_segments):
        s = 0 if p0.shape[0] == 1 else k
        start = (p0[s, 0], p0[s, 1], p0[s, 2])
        end = (p1[k, 0], p1[k, 1], p1[k, 2])
        for b in range(box_min.shape[0]):
            lo = (box_min[b, 0], box_min[b, 1], box_min[b, 2])
            hi = (box_max[b, 0], box_max[b, 1], box_max[b, 2])
            if _box_blocks_segment(start, end, lo, hi):
                clear[k] = False
                break
    return clear


@numba.njit(cache=True)
def _box_blocks_segment(
    start: tuple[float, float, float],
    end: tuple[float, float, float],
    lo: tuple[float, float, float],
    hi: tuple[float, float, float],
) -> bool:
    """Whether the segment start -> end overlaps the box [lo, hi] for more than _GRAZE_M.

    Slab method (Kay & Kajiya 1986; Williams et al. 2005): on axis a the segment start + t d,
    d = end - start, t in [0, 1], is inside the slab [lo_a, hi_a] for t between
    t1 = (lo_a - start_a) / d_a and t2 = (hi_a - start_a) / d_a; it is inside the box for
    t in [t_enter, t_exit] = [max(0, min(t1, t2) over a), min(1, max(t1, t2) over a)] and blocked
    when (t_exit - t_enter) ||d|| > _GRAZE_M.  An axis with d_a = 0 is inside its slab for every t
    when start_a is strictly between lo_a and hi_a, else for none.

    A box strictly beyond the segment's bounding box on some axis is rejected before the
    divisions: both its t on that axis lie outside [0, 1] (rounding is monotone), so the full test
    would find no overlap either.  Points and corners are (north, east, down) in metres.
    """
    for axis in range(3):
        if lo[axis] > max(start[axis], end[axis]) or hi[axis] < min(start[axis], end[axis]):
            return False
    t_enter, t_exit = 0.0, 1.0
    for axis in range(3):
        d = end[axis] - start[axis]
        rel_lo, rel_hi = lo[axis] - start[axis], hi[axis] - start[axis]
        if d == 0.0:
            if not (rel_lo < 0.0 and rel_hi > 0.0):
                return False  # parallel to the slab and outside it
            continue
        t1, t2 = rel_lo / d, rel_hi / d
        t_enter = max(t_enter, min(t1, t2))
        t_exit = min(t_exit, max(t1, t2))
    d0, d1, d2 = end[0] - start[0], end[1] - start[1], end[2] - start[2]
    length_m = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)  # np.linalg.norm's order of additions
    return (t_exit - t_enter) * length_m > _GRAZE_M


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
