"""The clairvoyant team planner behind ``bench/coverage_bound.py``: where each UAV loiters, where
its camera looks, knowing where every target will be.

A yardstick, not a method: it reads the true target paths (:class:`vehicle_sim.targets.TargetTruth`)
and the true city, and it lives in ``bench/``, never in ``gcs/``. Its pieces are pure functions:

* **Candidate axes.** For the unit directions d_1..d_K from the camera to the targets, the axes that
  can be the centre of the smallest cone holding a subset: each d_k, each pair's bisector
  (d_a + d_b) / |d_a + d_b|, and each triple's circumcentre n = (d_b - d_a) x (d_c - d_a) / |.|
  (sign: n . d_a > 0), the point of the sphere equidistant from the three.
* **Holds.** From a UAV position, target k is *holdable* when its slant range is at most the
  camera's range and the segment to it is clear of the buildings; an axis *holds* the holdable
  targets within ``cone_half_angle`` of it (default: half the vertical field of view, the largest
  cone inside the image whatever its roll about the axis). Holds are bit masks, bit k = target k.
* **Loiter centres.** Each candidate centre c is judged by flying the scenario's own guidance
  (:func:`vehicle_sim.physics.airframe_step`: the B&M eq. (10.13) orbit field, bank limit, roll
  lag) from the UAV's present state towards c for the horizon, and counting at each horizon sample
  t the targets the best axis holds that the other UAV does not:
  J(c) = sum_t max_a |M(c, t, a) & ~H_other(t)| - epsilon d(c), where d(c) is the distance from the
  rollout's end to the nearest target not held by the other UAV (a tie-break that sends an idle UAV
  towards work). The two UAVs choose in turn, each given the other's choice, a few times over
  (coordinate ascent on the team's union of holds).
* **Gimbal.** Every plan period, each candidate axis is tried on the camera itself
  (:meth:`vehicle_sim.camera.Camera.visibility` of the pose the gimbal would reach: the real
  rectangle, its roll, range and line of sight); the axis with the most targets the other UAV does
  not see wins, then the one with the most targets, then the shortest slew. A camera that can see
  nothing turns to the nearest target the other does not hold.

The planning cone is a stand-in for the image (a target inside it is inside the image whatever
the image's roll); the gimbal's choice, made on the camera itself, is the one that counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations

import numba
import numpy as np

from mission import frames
from vehicle_sim import physics
from vehicle_sim.camera import Camera
from vehicle_sim.pose import Pose
from vehicle_sim.world import City


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the clairvoyant planner (times in s, distances in m, angles in degrees)."""

    decision_period_s: float = 2.0
    """Loiter centres are chosen again this often."""
    horizon_s: float = 10.0
    """A candidate centre is judged over this long."""
    horizon_sample_s: float = 1.0
    """Holds are counted this often over the horizon."""
    grid_step_m: float = 10.0
    """Spacing of the candidate centres (a square grid over the city)."""
    reach_margin_m: float = 60.0
    """Candidates lie within airspeed x horizon + this of the UAV (farther ones fly the same
    straight line for the whole horizon)."""
    rollout_step_s: float = 0.1
    """Integration step of the guidance rollouts."""
    alternations: int = 3
    """Rounds of the UAVs choosing in turn."""
    cone_half_angle_deg: float | None = None
    """Half-angle of the cone an axis holds in planning; None: half the vertical field of view."""
    idle_tiebreak_per_m: float = 1e-4
    """epsilon: holds per metre between a rollout's end and the nearest target nobody else holds."""

    def __post_init__(self) -> None:
        for name in ("decision_period_s", "horizon_s", "horizon_sample_s", "grid_step_m", "rollout_step_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"PlannerConfig.{name} must be > 0, got {getattr(self, name)}")
        for whole, part in (("horizon_s", "horizon_sample_s"), ("horizon_sample_s", "rollout_step_s")):
            ratio = getattr(self, whole) / getattr(self, part)
            if abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(f"PlannerConfig.{whole} must be a whole number of {part}")
        if self.alternations < 1:
            raise ValueError(f"PlannerConfig.alternations must be >= 1, got {self.alternations}")


# ------------------------------------------------------------------ geometry of the targets
def _subsets(count: int, size: int) -> np.ndarray:
    return np.array(list(combinations(range(count), size)), dtype=np.intp).reshape(-1, size)


def candidate_axes(directions: np.ndarray) -> np.ndarray:
    """Candidate axes (..., A, 3), A = K + K(K-1)/2 + K(K-1)(K-2)/6, of unit directions (..., K, 3):
    the directions, the pairs' bisectors, the triples' circumcentres (module docstring), in the
    order of :func:`itertools.combinations`. A degenerate triple (collinear) gets its mean."""
    d = np.asarray(directions, float)
    k = d.shape[-2]
    pairs, triples = _subsets(k, 2), _subsets(k, 3)
    bisector = d[..., pairs[:, 0], :] + d[..., pairs[:, 1], :]
    a, b, c = (d[..., triples[:, i], :] for i in range(3))
    normal = np.cross(b - a, c - a)  # equidistant from a, b, c on the sphere
    normal *= np.where(np.sum(normal * a, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    flat = np.linalg.norm(normal, axis=-1, keepdims=True) < 1e-12
    normal = np.where(flat, a + b + c, normal)
    axes = np.concatenate([d, bisector, normal], axis=-2)
    return axes / np.linalg.norm(axes, axis=-1, keepdims=True)


def axis_masks(directions: np.ndarray, holdable: np.ndarray, cos_half_angle: float) -> np.ndarray:
    """Holds (..., A) int64 of each candidate axis: bit k set when target k is holdable and
    d_k . axis >= cos(half-angle). directions (..., K, 3) unit, holdable (..., K) bool."""
    axes = candidate_axes(directions)  # (..., A, 3)
    inside = axes @ np.swapaxes(directions, -1, -2) >= cos_half_angle  # (..., A, K): d_k . axis
    bits = np.left_shift(1, np.arange(directions.shape[-2], dtype=np.int64))
    return np.sum(np.where(inside & holdable[..., None, :], bits, 0), axis=-1)


def popcount(masks: np.ndarray) -> np.ndarray:
    """Number of set bits of non-negative int64 masks (any shape)."""
    m = np.asarray(masks, np.int64)
    count = np.zeros(m.shape, np.int64)
    while np.any(m):
        count += m & 1
        m = m >> 1
    return count


def best_new(masks: np.ndarray, held_other: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For holds (..., A) and the other UAV's holds (...,) int64: the most targets one axis adds,
    max_a |M_a & ~H|, and the holds of that axis (ties: the one holding more in all), both (...,)."""
    new = popcount(masks & ~np.asarray(held_other, np.int64)[..., None])
    score = new * 64 + popcount(masks)  # lexicographic: new first, then all (K < 64)
    best = np.argmax(score, axis=-1)[..., None]
    return np.take_along_axis(new, best, -1)[..., 0], np.take_along_axis(masks, best, -1)[..., 0]


def holdable(city: City | None, range_m: float, p_uav_ned_m: np.ndarray, p_targets_ned_m: np.ndarray) -> np.ndarray:
    """(N, K) whether target k is within ``range_m`` (slant) of UAV position n and in its line of
    sight. p_uav_ned_m (N, 3), p_targets_ned_m (N, K, 3); ``city=None``: no buildings."""
    rel = p_targets_ned_m - p_uav_ned_m[:, None, :]
    ok = np.linalg.norm(rel, axis=-1) <= range_m
    if city is not None and ok.any():
        n, k = np.nonzero(ok)
        ok[n, k] = city.line_of_sight_many(p_uav_ned_m[n], p_targets_ned_m[n, k])
    return ok


def unit(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)


# ------------------------------------------------------------------ loiter centres
@numba.njit  # not cached: it calls vehicle_sim.physics, whose changes a cache would not see
def _rollout(airframe: np.ndarray, centres_ne_m: np.ndarray, step_s: float, steps: int, every: int) -> np.ndarray:
    """North/east (C, steps // every, 2) of the airframe vector flying to each centre, sampled every
    ``every`` steps of ``step_s``; the command is renewed every step (no failsafe)."""
    out = np.empty((centres_ne_m.shape[0], steps // every, 2))
    for c in range(centres_ne_m.shape[0]):
        a = airframe.copy()
        a[physics.CENTER_N_M], a[physics.CENTER_E_M] = centres_ne_m[c, 0], centres_ne_m[c, 1]
        a[physics.WAYPOINT_MODE] = 1.0
        for s in range(steps):
            a[physics.LAST_COMMAND_S] = a[physics.TIME_S]
            physics.airframe_step(a, step_s)
            if (s + 1) % every == 0:
                out[c, (s + 1) // every - 1, 0] = a[physics.NORTH_M]
                out[c, (s + 1) // every - 1, 1] = a[physics.EAST_M]
    return out


def rollout(airframe_vector: np.ndarray, centres_ne_m: np.ndarray, radius_m: float, config: PlannerConfig) -> np.ndarray:
    """(C, T, 2) north/east at the horizon samples of an airframe (:meth:`Airframe.to_vector`)
    ordered to orbit each centre (C, 2) clockwise at ``radius_m``."""
    a = np.array(airframe_vector, float)
    a[physics.RADIUS_M], a[physics.DIRECTION] = radius_m, 1.0
    every = int(round(config.horizon_sample_s / config.rollout_step_s))
    steps = every * int(round(config.horizon_s / config.horizon_sample_s))
    return _rollout(a, np.ascontiguousarray(centres_ne_m, float), config.rollout_step_s, steps, every)


def candidate_centres(city: City, p_ne_m: np.ndarray, reach_m: float, step_m: float) -> np.ndarray:
    """(C, 2) grid points (spacing ``step_m``, over the city's bounds) within ``reach_m`` of the UAV."""
    n_min, n_max, e_min, e_max = city.bounds_ne_m
    north = np.arange(n_min, n_max + 1e-9, step_m)
    east = np.arange(e_min, e_max + 1e-9, step_m)
    grid = np.stack(np.meshgrid(north, east, indexing="ij"), axis=-1).reshape(-1, 2)
    near = np.hypot(*(grid - p_ne_m[:2]).T) <= reach_m
    return grid[near] if near.any() else grid[np.argmin(np.hypot(*(grid - p_ne_m[:2]).T))][None]


def centre_holds(paths_ne_m: np.ndarray, altitude_m: float, targets_ned_m: np.ndarray, city: City | None,
                 range_m: float, cos_half_angle: float) -> np.ndarray:
    """Holds (C, T, A) of every candidate axis along rollouts (C, T, 2) at ``altitude_m``, targets
    (T, K, 3) at the same instants."""
    c, t, _ = paths_ne_m.shape
    p_uav = np.concatenate([paths_ne_m, np.full((c, t, 1), -altitude_m)], axis=-1).reshape(-1, 3)
    p_tgt = np.broadcast_to(targets_ned_m, (c, t) + targets_ned_m.shape[1:]).reshape(c * t, -1, 3)
    ok = holdable(city, range_m, p_uav, p_tgt)
    k = p_tgt.shape[1]
    masks = np.zeros((c * t, k + len(_subsets(k, 2)) + len(_subsets(k, 3))), np.int64)
    rows = ok.any(axis=1)  # positions that can hold nothing need no axes
    masks[rows] = axis_masks(unit(p_tgt[rows] - p_uav[rows, None, :]), ok[rows], cos_half_angle)
    return masks.reshape(c, t, -1)


def choose_team_centres(holds: list[np.ndarray], path_ends_ne_m: list[np.ndarray], targets_end_ne_m: np.ndarray,
                        alternations: int, idle_tiebreak_per_m: float) -> tuple[list[int], list[np.ndarray]]:
    """Coordinate ascent of the team plan (module docstring).

    holds[u]: (C_u, T, A) holds of UAV u's candidates; path_ends_ne_m[u]: (C_u, 2) where its rollouts
    end; targets_end_ne_m (K, 2): the targets at the horizon's end. Returns each UAV's chosen
    candidate index and its holds over the horizon (T,) int64."""
    t = holds[0].shape[1]
    chosen = [0] * len(holds)
    held = [np.zeros(t, np.int64) for _ in holds]
    k = targets_end_ne_m.shape[0]
    for _ in range(alternations):
        for u, masks in enumerate(holds):
            other = np.zeros(t, np.int64)
            for v, h in enumerate(held):
                if v != u:
                    other |= h
            new, best = best_new(masks, other[None, :])  # (C_u, T)
            free = [j for j in range(k) if not (other[-1] >> j) & 1] or list(range(k))
            gaps = np.linalg.norm(path_ends_ne_m[u][:, None, :] - targets_end_ne_m[free][None], axis=-1)
            gap = gaps.min(axis=1)  # d(c)
            score = new.sum(axis=1) - idle_tiebreak_per_m * gap  # J(c)
            chosen[u] = int(np.argmax(score))
            held[u] = best[chosen[u]]
    return chosen, held


# ------------------------------------------------------------------ gimbal
@dataclass(frozen=True)
class Aim:
    """A gimbal choice: mount_pitch_rad (earth frame), mount_yaw_rad (body frame), holds (int
    mask of the targets the camera would see there) and new (those the other UAV does not)."""

    mount_pitch_rad: float
    mount_yaw_rad: float
    holds: int
    new: int


def choose_aim(camera: Camera, city: City | None, pose: Pose, yaw_at_frame_rad: float,
               el_limits_rad: tuple[float, float], max_rate_rps: float, p_targets_ned_m: np.ndarray,
               held_other: int) -> Aim:
    """The candidate axis that gives the camera the most targets the other UAVs do not see (then
    the most targets, then the shortest slew), each tried on the camera at the angles the gimbal
    would reach from ``pose`` with the body at ``yaw_at_frame_rad`` (the heading at the next frame).
    With none in view: the axis of the nearest target the others do not see.

    el_limits_rad: the gimbal's (min, max) elevation; max_rate_rps: its slew rate (rad/s);
    p_targets_ned_m (K, 3); held_other: bit mask of the targets the other cameras hold."""
    rel = p_targets_ned_m - pose.p_ned_m
    directions = unit(rel)
    axes = candidate_axes(directions)
    free = [k for k in range(len(rel)) if not (held_other >> k) & 1] or list(range(len(rel)))
    fallback = min(free, key=lambda k: np.linalg.norm(rel[k]))  # nothing in view: the nearest free target
    # an axis can show only holdable targets within the image's half-diagonal of it: skip the others
    ok = holdable(city, camera.config.range_m, pose.p_ned_m[None], p_targets_ned_m[None])[0]
    cos_diagonal = camera.f_px / math.hypot(camera.f_px, camera.half_width_px, camera.half_height_px)
    promising = ((axes @ directions.T >= cos_diagonal - 1e-3) & ok).any(axis=1)
    best_key, best, towards = None, None, None
    for index, axis in enumerate(axes):
        if not promising[index] and index != fallback:
            continue
        pitch = math.atan2(-axis[2], math.hypot(axis[0], axis[1]))
        yaw = frames.wrap_pi(math.atan2(axis[1], axis[0]) - yaw_at_frame_rad)
        az, el = frames.mount_to_body_angles(pitch, yaw, pose.roll_rad, pose.pitch_rad)
        el = min(max(el, el_limits_rad[0]), el_limits_rad[1])
        seen = camera.visibility(Pose(pose.p_ned_m, pose.roll_rad, pose.pitch_rad, yaw_at_frame_rad, az, el),
                                 p_targets_ned_m, city).visible
        holds = int(np.sum(np.left_shift(1, np.nonzero(seen)[0])))
        new = holds & ~held_other
        slew_s = max(abs(frames.wrap_pi(az - pose.gimbal_az_rad)), abs(el - pose.gimbal_el_rad)) / max_rate_rps
        key = (bin(new).count("1"), bin(holds).count("1"), -slew_s)
        if best_key is None or key > best_key:
            best_key, best = key, Aim(pitch, yaw, holds, new)
        if index == fallback:
            towards = Aim(pitch, yaw, holds, new)
    return best if best.holds else towards
