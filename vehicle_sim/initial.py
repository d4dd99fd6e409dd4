"""Random initial conditions of a run (paper section IV).

"The initial positions of targets and UAVs were assigned randomly for each run but they were
identical for both methods": everything here is a pure function of (scenario, seed).

Random streams (``numpy.random.default_rng([seed, stream, index])``):

* ``TARGET_STREAM`` (1), index k: target k's start and route (:mod:`vehicle_sim.targets`);
* ``UAV_START_STREAM`` (2), index i: UAV i's start position (uniform over the city square, at the
  scenario altitude) and heading (uniform);
* ``VEHICLE_NOISE_STREAM`` (3), index i: UAV i's navigation errors and detector luck
  (:func:`vehicle_rng`);
* ``CUE_STREAM`` (4), index k: the errors of target k's cue (:func:`mission_cue`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vehicle_sim.airframe import AirframeState
from mission.cue import Cue, TargetCue
from mission.frames import wrap_pi
from mission.scenario import Scenario
from vehicle_sim.targets import TargetTruth
from vehicle_sim.world import City

UAV_START_STREAM = 2
VEHICLE_NOISE_STREAM = 3
CUE_STREAM = 4

CUE_VELOCITY_SIGMA_MPS = 1.0
"""1-sigma error of the cue's target velocity per axis, m/s (the briefing says where each target
was heading; a 5 m/s target's heading known to about 15 degrees)."""


@dataclass(frozen=True, eq=False)
class InitialConditions:
    """uav_states: start state of each UAV; target_p_ne_m (K, 2) m and target_v_ne_mps (K, 2) m/s
    at t = 0."""

    uav_states: tuple[AirframeState, ...]
    target_p_ne_m: np.ndarray
    target_v_ne_mps: np.ndarray


def uav_start_state(scenario: Scenario, city: City, seed: int, uav_index: int) -> AirframeState:
    """UAV ``uav_index``'s start: uniform over the city, level, at altitude, random heading."""
    rng = np.random.default_rng([int(seed), UAV_START_STREAM, int(uav_index)])
    n_min, n_max, e_min, e_max = city.bounds_ne_m
    north, east = rng.uniform(n_min, n_max), rng.uniform(e_min, e_max)
    yaw = wrap_pi(rng.uniform(-np.pi, np.pi))
    return AirframeState(
        p_ned_m=np.array([north, east, -scenario.uavs.altitude_m]),
        yaw_rad=yaw,
        airspeed_mps=scenario.uavs.airspeed_mps,
    )


def vehicle_rng(seed: int, uav_index: int) -> np.random.Generator:
    """The generator of UAV ``uav_index``'s sensor noise for run ``seed``."""
    return np.random.default_rng([int(seed), VEHICLE_NOISE_STREAM, int(uav_index)])


def initial_conditions(scenario: Scenario, seed: int, city: City | None = None) -> InitialConditions:
    """Start states of every UAV and target for run ``seed``."""
    city = City(scenario.city) if city is None else city
    truth = TargetTruth(city, scenario.targets, seed)
    positions, velocities = truth.state_at(0.0)
    uavs = tuple(uav_start_state(scenario, city, seed, i) for i in range(scenario.uavs.count))
    return InitialConditions(uav_states=uavs, target_p_ne_m=positions, target_v_ne_mps=velocities)


def mission_cue(scenario: Scenario, seed: int, city: City | None = None) -> Cue:
    """The cue a simulated run's team is briefed with: every target's true start at t = 0 plus
    Gaussian errors of ``scenario.tracker.cue_position_sigma_m`` per axis in position and
    :data:`CUE_VELOCITY_SIGMA_MPS` in velocity, a pure function of the scenario and seed (the same
    for every method and tracker). Target ids are 1 to K."""
    start = initial_conditions(scenario, seed, city)
    sigma_p, sigma_v = scenario.tracker.cue_position_sigma_m, CUE_VELOCITY_SIGMA_MPS
    targets = []
    for k, (p, v) in enumerate(zip(start.target_p_ne_m, start.target_v_ne_mps)):
        rng = np.random.default_rng([int(seed), CUE_STREAM, k])
        cue_p = p + rng.normal(0.0, sigma_p, 2)
        cue_v = v + rng.normal(0.0, sigma_v, 2)
        targets.append(TargetCue(k + 1, cue_p, cue_v, sigma_p, sigma_v))
    return Cue(0.0, tuple(targets))
