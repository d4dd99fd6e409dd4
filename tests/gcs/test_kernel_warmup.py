"""The warm-ups ready every kernel for the argument types the tracker's and the vehicle's paths pass them."""

import json
import subprocess
import sys

import numba
import numpy as np
import pytest

from gcs import fusion, path_planner, road_kernels, search_view, sensor_manager, target_model
from protocol import units, validation
from gcs.estimation import FilterConfig, TargetFilter
from gcs.kernel_warmup import warm_up
from gcs.measurement import LosMeasurement, measurement_covariance
from tools import lockstep
from mission import city_map, frames
from vehicle_sim import camera, physics
from mission.scenario import load_scenario

MODULES = (target_model, fusion, path_planner, sensor_manager, road_kernels, search_view, units, validation,
           camera, frames, physics, city_map)


def _kernels():
    return {f"{module.__name__}.{name}": obj for module in MODULES
            for name, obj in vars(module).items() if isinstance(obj, numba.core.registry.CPUDispatcher)}


def _signatures():
    return {name: set(kernel.signatures) for name, kernel in _kernels().items()}


def _filter_paths():
    """The filter's data-dependent branches, which a short lockstep run may not reach: a long
    gap (range reset), an out-of-sequence measurement, a lost target's re-initialisation."""
    p_uav, v_uav = np.array([0.0, 0.0, -100.0]), np.array([12.0, 0.0, 0.0])
    filt = TargetFilter.from_cue(1, 0.0, np.array([100.0, 0.0]), 20.0, p_uav, v_uav, FilterConfig())
    filt.predict(5.0, p_uav + 5.0 * v_uav, v_uav)
    los = np.array([100.0, 0.0, 100.0]) - (p_uav + 5.0 * v_uav)
    los /= np.linalg.norm(los)
    R = measurement_covariance(los, 140.0, 0.01, 2.0)
    z = p_uav + 4.8 * v_uav
    filt.update(LosMeasurement(4.8, los, z, v_uav, R))  # 0.2 s behind the filter
    filt._consecutive_rejections = FilterConfig().max_consecutive_rejections  # counts as lost
    filt.update(LosMeasurement(5.0, los, z, v_uav, R))


def _compiled_after_the_warm_up() -> dict[str, list[str]]:
    """The kernel signatures that the tracker's and the vehicle's paths add after their warm-ups
    (:func:`warm_up`, and the vehicle's when it is built), by kernel."""
    warm_up()
    scenario = load_scenario()
    lockstep.LockstepRun(scenario, 1, "cooperative").close()  # builds (and warms) vehicles and trackers
    before = _signatures()  # (kernels called only from other kernels may show none: loaded from cache)
    for method in ("cooperative", "independent"):
        lockstep.run_once(scenario, 1, method, 10.0)
    _filter_paths()
    return {name: sorted(map(str, sigs - before[name])) for name, sigs in _signatures().items()
            if sigs - before[name]}


@pytest.mark.slow
def test_the_tracker_paths_compile_nothing_after_the_warm_up():
    """In a fresh interpreter: in this one, other tests have compiled signatures already."""
    result = subprocess.run([sys.executable, __file__], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert json.loads(result.stdout.splitlines()[-1]) == {}


if __name__ == "__main__":
    print(json.dumps(_compiled_after_the_warm_up()))
