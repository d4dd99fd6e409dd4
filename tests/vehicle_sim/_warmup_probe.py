"""Run as a script: the vehicle kernel signatures that a chasing vehicle compiles after it is built
(its warm-up, VehicleSim._load_compiled_code), as JSON by kernel (tests/vehicle_sim/test_sim.py)."""

import json

import numba
import numpy as np

from mission import city_map, frames
from vehicle_sim import camera, navigation, physics, world
from vehicle_sim.initial import initial_conditions, vehicle_rng
from mission.scenario import load_scenario
from vehicle_sim.sim import VehicleSim, mount_angles_for_point
from vehicle_sim.targets import TargetTruth


def _signatures() -> dict[str, set[str]]:
    return {f"{module.__name__}.{name}": set(map(str, obj.signatures))
            for module in (camera, frames, navigation, physics, city_map)
            for name, obj in vars(module).items() if isinstance(obj, numba.core.registry.CPUDispatcher)}


def compiled_after_the_build() -> dict[str, list[str]]:
    scenario = load_scenario()
    city = world.City(scenario.city)
    truth = TargetTruth(city, scenario.targets, 7)
    vehicle = VehicleSim(scenario, city, truth, initial_conditions(scenario, 7, city).uav_states[0],
                         vehicle_rng(7, 0))
    before = _signatures()
    detections = 0
    for k in range(1, 401):  # 40 s chasing target 0: frames with and without detections
        p = np.append(truth.state_at(k * 0.1)[0][0], 0.0)
        vehicle.command_waypoint(p)
        vehicle.command_mount(*mount_angles_for_point(vehicle.state, p))
        detections += sum(len(f.detections) for f in vehicle.step(k * 0.1).frames)
    assert detections > 50, detections
    return {name: sorted(sigs - before[name]) for name, sigs in _signatures().items() if sigs - before[name]}


if __name__ == "__main__":
    print(json.dumps(compiled_after_the_build()))
