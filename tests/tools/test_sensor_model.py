"""The tracker's own sensor model ([sensor_model]), not the simulator's true errors."""

import dataclasses

import numpy as np
import pytest

from bench.sensor_model_mismatch import mismatch_run, scaled_sensor_model
from gcs.tracks import angle_noise_from_model
from mission.scenario import load_scenario
from tools.simulated_mission import simulated_tracker_setup
from protocol.dialect import mavlink_module
from protocol.messages import CooptrackMode


def test_the_noise_model_comes_from_the_sensor_model_not_the_simulator():
    scenario = load_scenario()
    truth_changed = dataclasses.replace(
        scenario, navigation=dataclasses.replace(scenario.navigation, attitude_bias_sigma_deg=9.0),
        camera=dataclasses.replace(scenario.camera, pixel_noise_px=7.0))
    setups = [simulated_tracker_setup(s, 1, 1, CooptrackMode.COOPERATIVE, mavlink_module())
              for s in (scenario, truth_changed, scaled_sensor_model(scenario, 2.0))]
    assert setups[0].angle_noise == setups[1].angle_noise  # the truth is not the tracker's to read
    assert setups[2].angle_noise.sigma_px == 2.0 * setups[0].angle_noise.sigma_px
    model = scenario.sensor_model
    noise = angle_noise_from_model(model, 0.1, 2.5)
    assert noise.sigma_px == model.pixel_px and noise.sigma_gps_white_ne_m == model.gps_white_ne_m


@pytest.fixture(scope="module")
def mismatch():
    """Own error and ANEES of 3 paired 60 s runs, the model times 0.5, 1 and 2."""
    return {scale: np.array([mismatch_run(scale, seed, "cooperative", 60.0) for seed in (1, 2, 3)])
            for scale in (0.5, 1.0, 2.0)}


def test_a_mis_set_model_degrades_the_tracker_and_does_not_diverge(mismatch):
    nominal_error, nominal_anees = mismatch[1.0].mean(axis=0)
    for scale in (0.5, 2.0):
        error, anees = mismatch[scale].mean(axis=0)
        assert np.isfinite(error) and error < 1.5 * nominal_error, (scale, error, nominal_error)
        assert anees < 3.0 * nominal_anees, (scale, anees)  # measured: 1.4x at 0.5, 0.96x at 2
    # the model is what the filter trusts: believed-better sensors make it overconfident
    assert mismatch[0.5][:, 1].mean() > nominal_anees > mismatch[2.0][:, 1].mean()
