"""The lossy team radio in lockstep runs and in `cooptrack experiment` (flags and loss sweep)."""

import csv
import json
import math

import numpy as np
import pytest

from tests.support import cli_status
from tools import cli
from tools.channel import channel_from_spec
from tools.lockstep import LockstepRun, run_once
from mission.scenario import load_scenario

CONTRACT = {"scenario", "runs", "duration_s", "seed", "methods", "improvement_pct"}


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


def test_total_loss_is_the_same_as_not_sharing(scenario):
    independent = run_once(scenario, 7, "independent", 8.0)
    run = LockstepRun(scenario, 7, "cooperative", team_channel=channel_from_spec((1.0, 0, 0, math.inf), 7))
    cooperative = run.run(8.0)
    assert all(u.tracker.counters.estimates_fused == 0 for u in run.uavs)
    assert all(u.team_codec.stats.packets_ok == 0 for u in run.uavs)
    link = cooperative.extra["team_link"]
    assert link["sent"] > 0 and link["lost"] == link["sent"] and link["delivered"] == 0
    # nothing heard from the peer: each UAV's own estimate is exactly the independent one
    np.testing.assert_array_equal(cooperative.own_abs_error_m, independent.own_abs_error_m)


def test_a_perfect_radio_channel_is_the_same_as_no_channel(scenario):
    plain = run_once(scenario, 8, "cooperative", 6.0)
    radio = run_once(scenario, 8, "cooperative", 6.0, team_channel=channel_from_spec((0, 0, 0, math.inf), 8))
    np.testing.assert_array_equal(plain.own_abs_error_m, radio.own_abs_error_m)
    assert radio.extra["team_link"]["lost"] == 0


def test_partial_loss_and_latency_still_fuse_and_are_deterministic(scenario):
    def once():
        run = LockstepRun(scenario, 9, "cooperative",
                          team_channel=channel_from_spec((0.3, 0.05, 0.2, math.inf), 9))
        record = run.run(6.0)
        heard = [u.team_codec.stats.packets_ok for u in run.uavs]
        return record, [u.tracker.counters.estimates_fused for u in run.uavs], heard, run.team_bus.channel

    (a, fused_a, heard_a, channel), (b, fused_b, heard_b, _) = once(), once()
    np.testing.assert_array_equal(a.own_abs_error_m, b.own_abs_error_m)
    assert fused_a == fused_b and sum(fused_a) > 0
    assert heard_a == heard_b and all(h > 0 for h in heard_a)
    assert 0.2 < channel.lost_random / channel.offered < 0.4


def test_a_channel_factory_gets_the_true_positions(scenario):
    seen = {}

    def factory(position_of):
        seen["position_of"] = position_of
        return channel_from_spec((0, 0, 0, 1.0), 3, position_of)  # 1 m: the UAVs are never that close

    run = LockstepRun(scenario, 3, "cooperative", team_channel=factory)
    for i in range(20):
        run.step(i * 0.1)
    channel = run.team_bus.channel
    assert channel.offered > 0 and channel.lost_range == channel.offered
    assert all(u.tracker.counters.estimates_fused == 0 for u in run.uavs)
    position_of = seen["position_of"]
    np.testing.assert_array_equal(position_of("t2", 1.9), run.uavs[1].vehicle.sim.state.p_ned_m)
    assert position_of("uav9", 1.9) is None and position_of("t9", 1.9) is None
    run.close()


# ---------------------------------------------------------------------- cooptrack experiment

@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("loss_sweep")
    code = cli.main(["experiment", "--runs", "2", "--duration", "10", "--jobs", "2", "--seed", "4",
                     "--loss", "0.3", "--latency-ms", "50", "--jitter-ms", "20", "--range-m", "1e5",
                     "--loss-sweep", "0,0.3,1", "--out", str(out)])
    assert code == 0
    return out


def test_experiment_flags_reach_the_summary(sweep_dir):
    summary = json.loads((sweep_dir / "summary.json").read_text())
    assert CONTRACT <= set(summary)
    assert set(summary["methods"]) == {"independent", "cooperative"}
    assert summary["team_channel"] == {"loss": 0.3, "latency_s": 0.05, "jitter_s": 0.02, "range_m": 1e5}


def test_loss_sweep_rows(sweep_dir):
    summary = json.loads((sweep_dir / "summary.json").read_text())
    rows = summary["loss_sweep"]
    assert [(r["method"], r["loss"]) for r in rows] == [
        ("independent", None), ("cooperative", 0.0), ("cooperative", 0.3), ("cooperative", 1.0)]
    ind, zero, main, total = rows
    assert all(r["runs"] == 2 for r in rows)
    assert zero["lost_fraction"] == 0.0 and total["lost_fraction"] == 1.0
    assert 0.15 < main["lost_fraction"] < 0.45
    # the --loss point of the sweep is the main cooperative run
    coop = summary["methods"]["cooperative"]
    assert main["team_mean_abs_north_m"] == coop["team_mean_abs_north_m"]
    # at 100 % loss nobody hears anybody: own errors are the independent ones
    assert total["mean_abs_north_m"] == pytest.approx(ind["mean_abs_north_m"])
    assert total["mean_abs_east_m"] == pytest.approx(ind["mean_abs_east_m"])
    for r in rows[1:]:
        assert set(r["team_gain_m"]) == {"north", "east"} and set(r["team_beats_independent"]) == {"north", "east"}


def test_loss_sweep_files(sweep_dir):
    with open(sweep_dir / "loss_sweep.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["method"] for r in rows] == ["independent"] + ["cooperative"] * 3
    assert float(rows[3]["lost_fraction"]) == 1.0
    md = (sweep_dir / "loss_sweep.md").read_text()
    assert "| cooperative | 30 % |" in md and "latency 50 ms" in md
    assert (sweep_dir / "fig_loss_sweep.png").read_bytes()[:4] == b"\x89PNG"
    assert len((sweep_dir / "runs.csv").read_text().splitlines()) == 1 + 4  # the main runs only


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--loss", "2"], "argument --loss: must be a probability from 0 to 1, got '2'"),
        (["--jitter-ms", "-5"], "argument --jitter-ms: must be a number from 0 to 60000 ms, got '-5'"),
        (["--latency-ms", "nan"], "argument --latency-ms: must be a number from 0 to 60000 ms"),
        (["--range-m", "0"], "argument --range-m: must be a number > 0 m (inf for no limit), got '0'"),
        (["--loss-sweep", "0,lots"], "argument --loss-sweep: must be comma-separated probabilities"),
        (["--loss-sweep", "0,1.5"], "argument --loss-sweep: must be comma-separated probabilities from 0 to 1"),
        (["--loss-sweep", "0,0.5", "--methods", "cooperative"], "--methods"),
    ],
)
def test_bad_radio_flags_are_usage_errors(flags, message, tmp_path, capsys):
    assert cli_status(["experiment", "--runs", "1", "--duration", "1", "--out", str(tmp_path), *flags]) == 2
    err = capsys.readouterr().err
    assert message in err and "loss_probability" not in err and "Traceback" not in err
    assert not (tmp_path / "summary.json").exists()
