"""Ground-target truth: vehicles driving the road grid at constant speed (paper section IV).

Each target starts at a uniformly random point of a uniformly random street segment, heading to one
of its two ends, and drives the street centrelines at ``speed_mps``.  At every intersection it turns
to a neighbour chosen uniformly at random among those other than the one it came from (a U-turn only
at a dead end).  Motion is piecewise linear with instantaneous turns.

Truth is a pure function of (city, target config, seed, t): target k's route is drawn from its own
generator ``default_rng([seed, TARGET_STREAM, k])`` and extended lazily as later times are asked
for.  The route never depends on which times were asked, so two processes agree on every target at
every time without talking, and queries may come in any order.
"""

from __future__ import annotations

import bisect

import numpy as np

from mission.scenario import TargetConfig
from vehicle_sim.world import City

TARGET_STREAM = 1
"""Seed-sequence stream id of target routes (see :mod:`vehicle_sim.initial` for the others)."""


class _Route:
    """One target's route: corner points and the times it passes them."""

    def __init__(self, city: City, speed_mps: float, rng: np.random.Generator) -> None:
        self._city = city
        self._speed_mps = speed_mps
        self._rng = rng
        edges = city.roads.edges
        a, b = edges[int(rng.integers(len(edges)))]
        if rng.random() < 0.5:
            a, b = b, a
        frac = float(rng.random())
        nodes = city.roads.node_ne_m
        start = nodes[a] + frac * (nodes[b] - nodes[a])
        self._points: list[tuple[float, float]] = [tuple(start.tolist()), tuple(nodes[b].tolist())]
        self._times_s: list[float] = [0.0, float(np.linalg.norm(nodes[b] - start)) / speed_mps]
        self._prev_node, self._node = a, b

    def _extend(self) -> None:
        nbrs = [n for n in self._city.roads.neighbors[self._node] if n != self._prev_node]
        if not nbrs:  # dead end: the only way is back
            nbrs = [self._prev_node]
        nxt = nbrs[int(self._rng.integers(len(nbrs)))]
        nodes = self._city.roads.node_ne_m
        length_m = float(np.linalg.norm(nodes[nxt] - nodes[self._node]))
        self._points.append(tuple(nodes[nxt].tolist()))
        self._times_s.append(self._times_s[-1] + length_m / self._speed_mps)
        self._prev_node, self._node = self._node, nxt

    def state_at(self, t_s: float) -> tuple[float, float, float, float]:
        """(north m, east m, north m/s, east m/s) at ``t_s``."""
        while self._times_s[-1] <= t_s:
            self._extend()
        # segment k runs from points[k] (time times[k]) to points[k+1]; at a corner take the next.
        k = bisect.bisect_right(self._times_s, t_s) - 1
        (n0, e0), (n1, e1) = self._points[k], self._points[k + 1]
        t0, t1 = self._times_s[k], self._times_s[k + 1]
        v_n, v_e = (n1 - n0) / (t1 - t0), (e1 - e0) / (t1 - t0)
        return n0 + v_n * (t_s - t0), e0 + v_e * (t_s - t0), v_n, v_e

    def corners_until(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Route corner points (M, 2) and their times (M,) covering [0, t_s]."""
        while self._times_s[-1] <= t_s:
            self._extend()
        return np.array(self._points), np.array(self._times_s)


class TargetTruth:
    """True north/east position and velocity of every target at any time t >= 0."""

    def __init__(self, city: City, config: TargetConfig, seed: int) -> None:
        self.city = city
        self.config = config
        self.seed = int(seed)
        self._routes = [
            _Route(city, config.speed_mps, np.random.default_rng([self.seed, TARGET_STREAM, k]))
            for k in range(config.count)
        ]
        self._latest: tuple[float, np.ndarray] | None = None  # (t_s, (K, 4) north, east, v_north, v_east)
        self._latest_ned: tuple[tuple, np.ndarray] | None = None  # (the _latest it was built from, (K, 3))

    @property
    def count(self) -> int:
        return len(self._routes)

    def state_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(positions (K, 2) north/east m, velocities (K, 2) north/east m/s) at time ``t_s``.

        Every vehicle's camera asks for the same frame instants, so the latest answer is kept
        and handed out again (as copies) for the same ``t_s``.
        """
        states = self._latest_state(t_s)[1]
        return states[:, :2].copy(), states[:, 2:].copy()

    def _latest_state(self, t_s: float) -> tuple[float, np.ndarray]:
        """(t_s, (K, 4) positions and velocities north/east) kept for the latest ``t_s`` (not to be
        modified)."""
        if not t_s >= 0.0:
            raise ValueError(f"target truth is defined for t >= 0 s, got {t_s}")
        t_s = float(t_s)
        if self._latest is None or self._latest[0] != t_s:
            states = np.array([route.state_at(t_s) for route in self._routes], float).reshape(self.count, 4)
            self._latest = (t_s, states)
        return self._latest

    def positions_ned_at(self, t_s: float) -> np.ndarray:
        """(K, 3) NED positions on the ground (down = 0) at ``t_s``; read-only, kept for the latest
        ``t_s`` like :meth:`state_at` (every camera asks for the same instants)."""
        latest = self._latest_state(t_s)
        if self._latest_ned is None or self._latest_ned[0] is not latest:
            positions_ned = np.zeros((self.count, 3))
            positions_ned[:, :2] = latest[1][:, :2]
            positions_ned.setflags(write=False)
            self._latest_ned = (latest, positions_ned)
        return self._latest_ned[1]

    def route_corners(self, target: int, until_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Target ``target``'s corner points (M, 2) and times (M,) covering [0, until_s] (plots)."""
        return self._routes[target].corners_until(until_s)
