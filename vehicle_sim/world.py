"""The simulated city: a grid of straight roads with one box-shaped building per block.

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

The generated city is a :class:`mission.city_map.CityMap` (the map as data, with its line of
sight), so a tracker uses it as it would any map file (:mod:`mission.geojson_map`).
"""

from __future__ import annotations

import numpy as np

from mission.city_map import Building, CityMap, RoadGraph, Street
from mission.scenario import CityConfig


class City(CityMap):
    """The streets, road graph and buildings built deterministically from a :class:`CityConfig`."""

    def __init__(self, config: CityConfig) -> None:
        self.config = config
        n_blocks = int(round(config.size_m / config.block_pitch_m))
        self.street_coords_m = -0.5 * config.size_m + config.block_pitch_m * np.arange(n_blocks + 1)
        self.street_coords_m.setflags(write=False)
        super().__init__(_streets(self.street_coords_m, config.street_width_m),
                         _buildings(config, self.street_coords_m), roads=_grid_graph(self.street_coords_m))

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


def _streets(coords_m: np.ndarray, width_m: float) -> list[Street]:
    """Every grid line as one street: east-west ones (north fixed), then north-south ones."""
    lo, hi = float(coords_m[0]), float(coords_m[-1])
    east_west = [Street(np.array([[c, lo], [c, hi]]), width_m) for c in coords_m]
    north_south = [Street(np.array([[lo, c], [hi, c]]), width_m) for c in coords_m]
    return east_west + north_south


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


def _buildings(config: CityConfig, coords_m: np.ndarray) -> list[Building]:
    rng = np.random.default_rng(config.map_seed)
    n = coords_m.size - 1
    inset = 0.5 * config.street_width_m + config.building_setback_m
    heights = rng.uniform(config.building_height_min_m, config.building_height_max_m, (n, n))
    is_open = rng.random((n, n)) < config.open_block_fraction
    buildings = []
    for i in range(n):
        for j in range(n):
            if is_open[i, j]:
                continue
            n0, n1 = coords_m[i] + inset, coords_m[i + 1] - inset
            e0, e1 = coords_m[j] + inset, coords_m[j + 1] - inset
            ring = np.array([[n0, e0], [n0, e1], [n1, e1], [n1, e0]], float)
            buildings.append(Building(ring, float(heights[i, j])))
    return buildings
