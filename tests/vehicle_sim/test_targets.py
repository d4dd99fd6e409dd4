"""Target truth: on the roads, at constant speed, deterministic across processes and query orders."""

import json
import subprocess
import sys

import numpy as np
import pytest

from mission.scenario import load_scenario
from vehicle_sim.targets import TargetTruth
from vehicle_sim.world import City

SEED = 42
TIMES = [0.0, 0.37, 12.5, 49.99, 77.7, 100.0, 250.0]


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


@pytest.fixture(scope="module")
def city(scenario):
    return City(scenario.city)


def test_on_roads_at_speed_for_100_s(scenario, city):
    truth = TargetTruth(city, scenario.targets, SEED)
    dt = 0.05
    times = np.arange(0.0, 100.0 + dt / 2, dt)
    pos = np.array([truth.state_at(t)[0] for t in times])  # (T, K, 2)
    vel = np.array([truth.state_at(t)[1] for t in times])
    assert pos.shape == (times.size, 5, 2)
    assert np.all(city.is_on_road(pos))
    # on a centreline: one coordinate is always a street coordinate
    c = city.street_coords_m
    off = np.minimum(
        np.min(np.abs(pos[..., 0, None] - c), -1), np.min(np.abs(pos[..., 1, None] - c), -1)
    )
    assert off.max() < 1e-9
    np.testing.assert_allclose(np.linalg.norm(vel, axis=-1), 5.0)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1)
    assert step.max() <= 5.0 * dt + 1e-9  # no jumps
    assert step.min() > 0.5 * 5.0 * dt  # never stops (corner cut at most halves a step)
    # it really turns at intersections, and never reverses on a straight street
    headings = np.round(np.arctan2(vel[..., 1], vel[..., 0]) / (np.pi / 2)) % 4
    assert len(np.unique(headings)) >= 3
    assert np.all(np.linalg.norm(vel[1:] + vel[:-1], axis=-1) > 1e-9)


def test_out_of_order_queries_agree(scenario, city):
    a = TargetTruth(city, scenario.targets, SEED)
    b = TargetTruth(city, scenario.targets, SEED)
    forward = [a.state_at(t) for t in TIMES]
    backward = [b.state_at(t) for t in reversed(TIMES)][::-1]
    for (pa, va), (pb, vb) in zip(forward, backward):
        np.testing.assert_array_equal(pa, pb)
        np.testing.assert_array_equal(va, vb)
    np.testing.assert_array_equal(a.state_at(12.5)[0], forward[2][0])  # re-asking is stable


def test_target_routes_are_independent_of_count(scenario, city):
    import dataclasses

    more = TargetTruth(city, dataclasses.replace(scenario.targets, count=8), SEED)
    five = TargetTruth(city, scenario.targets, SEED)
    np.testing.assert_array_equal(more.state_at(33.0)[0][:5], five.state_at(33.0)[0])


def test_seeds_differ(scenario, city):
    p1 = TargetTruth(city, scenario.targets, 1).state_at(10.0)[0]
    p2 = TargetTruth(city, scenario.targets, 2).state_at(10.0)[0]
    assert not np.allclose(p1, p2)


def test_negative_time_rejected(scenario, city):
    with pytest.raises(ValueError):
        TargetTruth(city, scenario.targets, SEED).state_at(-1.0)


def test_identical_in_another_process(scenario, city):
    code = (
        "import json, sys\n"
        "from mission.scenario import load_scenario\n"
        "from vehicle_sim.targets import TargetTruth\n"
        "from vehicle_sim.world import City\n"
        "s = load_scenario()\n"
        f"truth = TargetTruth(City(s.city), s.targets, {SEED})\n"
        f"times = {TIMES[::-1]!r}\n"
        "out = [[truth.state_at(t)[0].tolist(), truth.state_at(t)[1].tolist()] for t in times]\n"
        "json.dump(out[::-1], sys.stdout)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    theirs = json.loads(result.stdout)
    truth = TargetTruth(city, scenario.targets, SEED)
    assert len(theirs) == len(TIMES)  # zip would stop at the shorter
    for t, (p, v) in zip(TIMES, theirs):
        mine_p, mine_v = truth.state_at(t)
        np.testing.assert_array_equal(mine_p, np.array(p))
        np.testing.assert_array_equal(mine_v, np.array(v))


def _reference_state(truth, t_s):
    """The route arithmetic on numpy corner points (the former form): (K, 4) north, east, v_north, v_east."""
    rows = []
    for route in truth._routes:
        corners, times = route.corners_until(t_s)
        k = int(np.searchsorted(times, t_s, side="right")) - 1
        (n0, e0), (n1, e1) = corners[k].tolist(), corners[k + 1].tolist()
        t0, t1 = float(times[k]), float(times[k + 1])
        v_n, v_e = (n1 - n0) / (t1 - t0), (e1 - e0) / (t1 - t0)
        rows.append((n0 + v_n * (t_s - t0), e0 + v_e * (t_s - t0), v_n, v_e))
    return np.array(rows)


def test_state_and_ned_positions_are_the_route_arithmetic_bit_for_bit(scenario, city):
    truth = TargetTruth(city, scenario.targets, SEED)
    for t in [*TIMES, *np.arange(0.0, 60.0, 0.1).tolist(), 12.5, 0.0]:
        expected = _reference_state(truth, t)
        positions, velocities = truth.state_at(t)
        np.testing.assert_array_equal(positions, expected[:, :2])
        np.testing.assert_array_equal(velocities, expected[:, 2:])
        ned = truth.positions_ned_at(t)
        np.testing.assert_array_equal(ned, np.column_stack([expected[:, :2], np.zeros(len(expected))]))
        assert not ned.flags.writeable and positions.flags.writeable and positions.flags.c_contiguous
        assert truth.positions_ned_at(t) is ned  # kept for the latest instant
