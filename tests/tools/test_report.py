"""Tables and figures from a summary: what they say for one run, for both methods, interrupted
runs and runs that did not measure conflicts per target."""

from __future__ import annotations

import dataclasses

import numpy as np

from tools import metrics, report
from tools.figure_data import city_layout
from mission.scenario import load_scenario
from vehicle_sim.world import City


def _record(method, error_m, per_target=(1, 0, 2)):
    T, K = 4, 3
    return metrics.RunRecord(
        method=method, seed=1, times_s=np.arange(1, T + 1, dtype=float),
        own_abs_error_m=np.full((2, T, K, 2), error_m), team_abs_error_m=np.full((T, K, 2), error_m),
        own_nees=np.ones((2, T, K)),
        gimbal_conflicts=(metrics.ConflictCounts(10, 3, per_target, 0),) * 2,
        path_conflicts=(metrics.ConflictCounts(40, 4, per_target, 0),) * 2,
    )


def test_one_run_of_one_method():
    summary = metrics.summarize({"cooperative": [_record("cooperative", 10.0)]}, "default.toml", 100.0, 1)
    text = report.tables_markdown(summary)
    assert "1 run of 100 s" in text and "1 runs" not in text
    assert "difference" not in text  # one method: nothing to compare, no empty column
    assert all("|  |" not in line for line in text.splitlines())
    assert report.headline(summary) == [
        "M2 (cooperative), 1 run of 100 s: own error 10.0 m north, 10.0 m east; team's best 10.0 / 10.0 m; "
        "ANEES 1.00"]


def test_both_methods_show_the_difference():
    summary = metrics.summarize({"independent": [_record("independent", 40.0)] * 3,
                                 "cooperative": [_record("cooperative", 10.0)] * 3}, "d.toml", 100.0, 1)
    text = report.tables_markdown(summary)
    assert "3 runs of 100 s" in text and "| 75.0 % |" in text
    assert report.headline(summary)[-1] == "cooperation's gain (own estimate): 75.0 % north, 75.0 % east"


def test_an_interrupted_run_is_labelled():
    summary = metrics.summarize({"cooperative": [_record("cooperative", 10.0)]}, "d.toml", 19.2, 1)
    summary.update(interrupted=True, planned_duration_s=100.0)
    assert "1 run of 19 s (interrupted: 100 s planned)" in report.tables_markdown(summary)


def test_unmeasured_conflicts_per_target_leave_figs_6_and_7_out(tmp_path):
    summary = metrics.summarize({"cooperative": [_record("cooperative", 10.0, per_target=None)]}, "d", 100.0, 1)
    coop = summary["methods"]["cooperative"]
    assert coop["gimbal_conflict_histogram"] is None and coop["path_conflict_fraction"] == 0.1
    names = {p.name for p in report.write_figures(summary, {}, tmp_path)}
    assert "fig6_gimbal_conflicts.png" not in names and "fig7_path_conflicts.png" not in names
    assert report.NO_CONFLICT_FIGURES in report.tables_markdown(summary)
    measured = metrics.summarize({"cooperative": [_record("cooperative", 10.0)]}, "d", 100.0, 1)
    assert {"fig6_gimbal_conflicts.png", "fig7_path_conflicts.png"} <= {
        p.name for p in report.write_figures(measured, {}, tmp_path)}
    assert report.NO_CONFLICT_FIGURES not in report.tables_markdown(measured)


def test_fig4_draws_the_city_under_the_tracks(tmp_path):
    city = City(load_scenario().city)
    layout = city_layout(city)
    assert len(layout["buildings"]) == city.n_buildings
    assert np.allclose([b[4] for b in layout["buildings"]], city.building_heights_m)
    sample = {"times_s": [0.0, 1.0], "uav_ne_m": [[[0, 0], [10, 10]], [[5, 0], [15, 10]]],
              "target_ne_m": [[[1, 1]], [[2, 2]]], "estimate_ne_m": [[[1.5, 1]], [[2.5, 2]]], "city": layout}
    summary = metrics.summarize({"cooperative": [_record("cooperative", 10.0)]}, "d", 100.0, 1)
    report.write_figures(summary, {"cooperative": sample}, tmp_path)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    report._draw_trajectories(ax, sample)
    labels = ax.get_legend_handles_labels()[1]
    plt.close(fig)
    assert {"start of a target", "start of a UAV", "UAV 1's own estimates", "buildings (darker: taller)"} <= set(labels)
    assert len(ax.patches) >= city.n_buildings + 2 * len(layout["street_coords_m"])


def test_long_runs_get_an_error_by_window_table():
    T, K = 6, 3
    own = np.ones((2, T, K, 2))
    own[:, 4:] = 3.0  # the last window (200-300 s) is three times the first
    rec = metrics.RunRecord("cooperative", 1, np.array([50.0, 100.0, 150.0, 200.0, 250.0, 300.0]), own,
                            np.ones((T, K, 2)), np.ones((2, T, K)))
    text = report.tables_markdown(metrics.summarize({"cooperative": [rec]}, "d", 300.0, 1))
    assert "| 0-100 s | 100-200 s | 200-300 s | last / first |" in text
    assert "| 1.0 / 1.0 | 1.0 / 1.0 | 3.0 / 3.0 | 3.00 / 3.00 |" in text
    short = report.tables_markdown(metrics.summarize({"cooperative": [_record("cooperative", 1.0)]}, "d", 4.0, 1))
    assert "by window" not in short


def test_the_assignment_table_is_shown_when_measured():
    plain = metrics.summarize({"cooperative": [_record("cooperative", 10.0)]}, "d", 100.0, 1)
    assert "GOSPA's optimal assignment" not in report.tables_markdown(plain)
    T, K = 4, 3
    track = np.tile(np.array([1, 2, 3]), (2, T, 1))
    track[0, 2, 0] = 4  # UAV 1's target 1: track 1, 1, 4, 1 -> two switches over 4 s
    measured = dataclasses.replace(_record("cooperative", 10.0), own_matched_track=track,
                                   own_assigned_abs_error_m=np.full((2, T, K, 2), 6.0),
                                   own_false_tracks=np.array([[0, 1, 0, 1], [0, 0, 0, 0]]))
    text = report.tables_markdown(metrics.summarize({"cooperative": [measured]}, "d", 100.0, 1))
    # 2 switches in 4 s on 1 of 6 (UAV, target) pairs: 50 / 6 = 8.33 per target per 100 s
    assert "| M2 (cooperative) | 8.33 | 0.25 | 6.00 / 6.00 | 100.0 % |" in text
    assert text.replace(text[text.index("\n\nThrough GOSPA"):text.index("100.0 % |") + 9], "") == \
        report.tables_markdown(plain)  # the other tables unchanged
