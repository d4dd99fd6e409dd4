"""``cooptrack compare``: paired verdicts on hand-made runs.csv files, and bad input."""

import csv

import numpy as np
import pytest

from tests.support import cli_status
from tools import cli
from tools.compare import METRICS, compare, read_runs


def _write_runs(folder, rows):
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "runs.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "seed", *METRICS])
        writer.writerows(rows)
    return folder


def _runs(seeds, shift_m=0.0, noise_m=0.0, seed=0):
    """Cooperative runs whose errors are 30 m + a per-seed part + ``shift_m`` + noise."""
    rng = np.random.default_rng(seed)
    per_seed = np.random.default_rng(99).normal(0.0, 10.0, max(seeds) + 1)
    rows = []
    for s in seeds:
        errors = [round(30.0 + per_seed[s] + shift_m + noise_m * rng.normal(), 3) for _ in range(4)]
        rows.append(["cooperative", s, *errors, 1.7])
    return rows


def _verdicts(tmp_path, base_rows, cand_rows, tolerance_m=2.0):
    base = read_runs(_write_runs(tmp_path / "a", base_rows))
    cand = read_runs(_write_runs(tmp_path / "b", cand_rows))
    return {r.metric: r.verdict for r in compare(base, cand, tolerance_m, 0.2)}


def test_the_same_runs_are_identical_and_accepted(tmp_path, capsys):
    rows = _runs(range(1, 21))
    a, b = _write_runs(tmp_path / "a", rows), _write_runs(tmp_path / "b", rows)
    assert cli.main(["compare", str(a), str(b)]) == cli.EXIT_OK
    out = capsys.readouterr().out
    assert out.count("| identical |") == len(METRICS)
    assert "accepted" in out


def test_small_noise_is_equivalent_and_a_shift_is_different(tmp_path):
    seeds = range(1, 101)
    noisy = _verdicts(tmp_path / "noise", _runs(seeds), _runs(seeds, noise_m=1.0, seed=1))
    assert {noisy[m] for m in METRICS if m != "anees"} == {"equivalent"}
    assert noisy["anees"] == "identical"
    shifted = _verdicts(tmp_path / "shift", _runs(seeds), _runs(seeds, shift_m=5.0, noise_m=1.0, seed=1))
    assert {shifted[m] for m in METRICS if m != "anees"} == {"different"}


def test_too_few_runs_to_tell_is_inconclusive_and_not_accepted(tmp_path, capsys):
    seeds = range(1, 6)
    a = _write_runs(tmp_path / "a", _runs(seeds))
    b = _write_runs(tmp_path / "b", _runs(seeds, shift_m=1.0, noise_m=5.0, seed=2))
    assert cli.main(["compare", str(a), str(b)]) == cli.EXIT_FAILED
    assert "inconclusive" in capsys.readouterr().out


def test_only_the_common_runs_are_paired(tmp_path, capsys):
    a = _write_runs(tmp_path / "a", _runs(range(1, 11)))
    b = _write_runs(tmp_path / "b", _runs(range(6, 16)))
    assert cli.main(["compare", str(a), str(b)]) == cli.EXIT_OK
    out = capsys.readouterr().out
    assert "| cooperative | mean_abs_north_m | 5 |" in out
    assert "10 runs are in one folder only" in out


@pytest.mark.parametrize("content, message", [
    ("method,seed\ncooperative,1\n", "missing columns"),
    ("method,seed," + ",".join(METRICS) + "\ncooperative,one,1,2,3,4,1.5\n", "runs.csv:2"),
    ("method,seed," + ",".join(METRICS) + "\ncooperative,1,nan,2,3,4,1.5\n", "not finite"),
    ("method,seed," + ",".join(METRICS) + "\ncooperative,1,1,2,3,4,1.5\ncooperative,1,1,2,3,4,1.5\n",
     "listed twice"),
    ("method,seed," + ",".join(METRICS) + "\ncooperative,1,1,2\n", "runs.csv:2"),
])
def test_a_broken_runs_file_is_a_clear_usage_error(tmp_path, capsys, content, message):
    good = _write_runs(tmp_path / "good", _runs(range(1, 4)))
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "runs.csv").write_text(content)
    assert cli.main(["compare", str(good), str(bad)]) == cli.EXIT_USAGE
    assert message in capsys.readouterr().err


def test_a_missing_folder_or_no_common_run_is_a_usage_error(tmp_path, capsys):
    good = _write_runs(tmp_path / "good", _runs(range(1, 4)))
    assert cli.main(["compare", str(good), str(tmp_path / "nowhere")]) == cli.EXIT_USAGE
    other = _write_runs(tmp_path / "other", _runs(range(10, 12)))
    assert cli.main(["compare", str(good), str(other)]) == cli.EXIT_USAGE
    assert "no (method, seed) in common" in capsys.readouterr().err


def test_experiments_of_other_lengths_are_not_paired(tmp_path, capsys):
    import json

    rows = _runs(range(1, 6))
    a, b = _write_runs(tmp_path / "a", rows), _write_runs(tmp_path / "b", rows)
    (a / "summary.json").write_text(json.dumps({"duration_s": 100.0, "scenario": "default.toml"}))
    (b / "summary.json").write_text(json.dumps({"duration_s": 20.0, "scenario": "default.toml"}))
    assert cli.main(["compare", str(a), str(b)]) == 2
    assert "not the same experiment: runs of 100.0 s against runs of 20.0 s" in capsys.readouterr().err
    (b / "summary.json").write_text(json.dumps({"duration_s": 100.0, "scenario": "default.toml"}))
    assert cli.main(["compare", str(a), str(b)]) == 0
    # another scenario may be the point of the comparison: said, not refused
    (b / "summary.json").write_text(json.dumps({"duration_s": 100.0, "scenario": "variant.toml"}))
    capsys.readouterr()
    assert cli.main(["compare", str(a), str(b)]) == 0
    assert "the scenarios differ (default.toml against variant.toml)" in capsys.readouterr().out


def test_a_folder_without_runs_is_named(tmp_path, capsys):
    live = tmp_path / "live"
    live.mkdir()
    (live / "summary.json").write_text("{}")
    b = _write_runs(tmp_path / "b", _runs(range(1, 4)))
    assert cli.main(["compare", str(live), str(b)]) == 2
    err = capsys.readouterr().err
    assert f"{live} has no runs.csv" in err and "cooptrack experiment" in err


def test_two_methods_of_one_folder_are_paired_by_seed(tmp_path, capsys):
    seeds = range(1, 31)
    better = [["custody", *row[1:2], *[round(v - 6.0, 3) for v in row[2:6]], row[6]] for row in _runs(seeds)]
    folder = _write_runs(tmp_path / "both", _runs(seeds) + better + [["independent", 1, 50.0, 50.0, 40.0, 40.0, 1.8]])
    assert cli.main(["compare", str(folder), str(folder), "--methods", "cooperative:custody"]) == cli.EXIT_FAILED
    out = capsys.readouterr().out
    assert out.count("| cooperative vs custody | ") == len(METRICS)
    assert "| cooperative vs custody | mean_abs_north_m | 30 |" in out and "-6.00 [-6.00, -6.00] | different" in out
    assert "| identical |" in out  # the ANEES column is the same in both
    assert "independent" not in out


@pytest.mark.parametrize("pair", ["cooperative", "cooperative:", "coop:custody", "a:b:c"])
def test_a_bad_method_pair_is_a_usage_error(tmp_path, capsys, pair):
    folder = _write_runs(tmp_path / "x", _runs(range(1, 3)))
    assert cli_status(["compare", str(folder), str(folder), "--methods", pair]) == cli.EXIT_USAGE
    assert "argument --methods: must be BASE:CAND" in capsys.readouterr().err
