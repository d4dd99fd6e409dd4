"""Bad options give exit status 2 and a message that names the option (and only that one), never a
traceback: the experiment's counts and its scheduler, the radio flags, the live commands' ports
and start time."""

from __future__ import annotations

import sys

import pytest

from tests.support import cli_status, cue_file
from tools.experiment import DASK_INSTALL


def _experiment(tmp_path, *flags: str) -> list[str]:
    return ["experiment", "--runs", "1", "--duration", "1", "--methods", "independent", "--jobs", "1",
            "--no-figures", "--out", str(tmp_path / "exp"), *flags]


def _error(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return err


@pytest.mark.parametrize(("flag", "value", "message"), [
    ("--runs", "0", "argument --runs: must be an integer from 1 to 100000, got '0'"),
    ("--runs", str(10**30), "argument --runs: must be an integer from 1 to 100000"),
    ("--jobs", "0", "argument --jobs: must be an integer from 1 to 1024, got '0'"),
    ("--liars", "-1", "argument --liars: must be an integer from 0 to 254, got '-1'"),
    ("--seed", "-1", "argument --seed: must be an integer seed from 0 to 4294967295, got '-1'"),
    ("--duration", "1e300", "argument --duration: must be a number > 0 and <= 86400 s, got '1e300'"),
    ("--methods", "independant", "argument --methods: must be a comma-separated list of independent, "
                                 "cooperative, custody, got 'independant'"),
])
def test_experiment_blames_only_the_wrong_flag(tmp_path, capsys, flag, value, message):
    assert cli_status(_experiment(tmp_path, flag, value)) == 2
    err = _error(capsys)
    assert message in err
    others = {"--runs", "--jobs", "--liars", "--seed", "--duration", "--methods"} - {flag}
    assert not [other for other in others if other in err.split("error:", 1)[1]], err
    assert not (tmp_path / "exp").exists()


def test_too_many_liars_for_the_free_system_ids(tmp_path, capsys):
    assert cli_status(_experiment(tmp_path, "--liars", "254")) == 2
    assert "--liars 254: with 2 UAVs (uavs.count) at most 253 lying peers" in _error(capsys)


@pytest.mark.parametrize("command", ["experiment", "run"])
@pytest.mark.parametrize(("flag", "value", "allowed"), [
    ("--loss", "2", "a probability from 0 to 1"),
    ("--latency-ms", "-1", "a number from 0 to 60000 ms"),
    ("--jitter-ms", "1e9", "a number from 0 to 60000 ms"),
])
def test_radio_flags_are_named_as_the_user_wrote_them(tmp_path, capsys, command, flag, value, allowed):
    base = _experiment(tmp_path) if command == "experiment" else ["run", "--out", str(tmp_path / "run"), "--quiet"]
    assert cli_status([*base, flag, value]) == 2
    err = _error(capsys)
    assert f"argument {flag}: must be {allowed}, got '{value}'" in err
    assert "loss_probability" not in err and "latency_s" not in err and "jitter_s" not in err


def test_scheduler_without_the_dask_packages_says_how_to_install_them(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # "import distributed" now fails
    assert cli_status(_experiment(tmp_path, "--scheduler", "tcp://127.0.0.1:8786")) == 2
    err = _error(capsys)
    assert "--scheduler needs the Dask 'distributed' package" in err and DASK_INSTALL in err
    assert DASK_INSTALL == "pip install -e '.[dask]'"


def test_scheduler_that_is_not_an_address_is_a_usage_error(tmp_path, capsys):
    assert cli_status(_experiment(tmp_path, "--scheduler", "nowhere")) == 2
    assert "--scheduler nowhere: cannot connect to a Dask scheduler" in _error(capsys)


# ---------------------------------------------------------------- live commands: ports, start time
def test_tracker_names_the_team_address_it_cannot_bind(capsys, bound_udp_port, tmp_path):
    argv = ["tracker", "--sysid", "1", "--vehicle", "127.0.0.1:9", "--team-listen", f"127.0.0.1:{bound_udp_port}",
            "--cue", str(cue_file(tmp_path))]
    assert cli_status(argv) == 2
    err = _error(capsys)
    where = f"127.0.0.1:{bound_udp_port}"
    assert f"cannot bind the team link (--team-listen) to UDP {where}: Address already in use" in err
    assert "port 0 to let the OS choose" in err


def test_vehicle_names_the_address_it_cannot_bind(capsys, bound_udp_port):
    assert cli_status(["vehicle", "--sysid", "1", "--listen", f"127.0.0.1:{bound_udp_port}"]) == 2
    err = _error(capsys)
    assert f"cannot bind its MAVLink link (--listen) to UDP 127.0.0.1:{bound_udp_port}: Address already in use" in err


def test_vehicle_refuses_a_start_time_far_in_the_future(capsys):
    assert cli_status(["vehicle", "--sysid", "1", "--listen", "127.0.0.1:0", "--start-at", "1e12"]) == 2
    assert "--start-at 1000000000000.0 is" in _error(capsys)


@pytest.mark.parametrize("line", ["nan\n", "inf\n", "1e12\n", "soon\n"])
def test_vehicle_refuses_a_bad_start_time_on_stdin(capsys, monkeypatch, line):
    import io

    monkeypatch.setattr(sys, "stdin", io.StringIO(line))
    argv = ["vehicle", "--sysid", "1", "--listen", "127.0.0.1:0", "--start-on-stdin", "--duration", "0.1"]
    assert cli_status(argv) == 2
    assert "start time on stdin" in _error(capsys)


@pytest.mark.parametrize(("command", "flag"), [("vehicle", "--truth-log"), ("tracker", "--tlog")])
def test_a_log_that_cannot_be_written_is_a_usage_error(tmp_path, capsys, command, flag):
    base = {"vehicle": ["vehicle", "--sysid", "1", "--listen", "127.0.0.1:0", "--duration", "0.1"],
            "tracker": ["tracker", "--sysid", "1", "--vehicle", "127.0.0.1:9", "--duration", "0.1",
                        "--cue", str(cue_file(tmp_path))]}[command]
    path = tmp_path / "no such folder" / "x.tlog"
    assert cli_status([*base, flag, str(path)]) == 2
    assert f"{flag} {path}: cannot write it: No such file or directory" in _error(capsys)


@pytest.mark.parametrize("argv", [
    ["tracker", "--sysid", "1", "--vehicle", "127.0.0.1:9", "--gimbal-protocol", "v3"],
    ["run", "--gimbal-protocol", "v3"],
])
def test_an_unknown_gimbal_protocol_is_a_usage_error(capsys, argv):
    assert cli_status(argv) == 2
    assert "argument --gimbal-protocol: invalid choice: 'v3' (choose from" in _error(capsys)


@pytest.mark.parametrize("command", ["run", "tracker"])
@pytest.mark.parametrize("value", ["14550", "127.0.0.1", "127.0.0.1:0", "127.0.0.1:70000", ":14550", "host:port"])
def test_a_ground_station_address_must_be_host_and_port(tmp_path, capsys, command, value):
    base = {"run": ["run", "--out", str(tmp_path / "run"), "--quiet"],
            "tracker": ["tracker", "--sysid", "1", "--vehicle", "127.0.0.1:9", "--duration", "0.1"]}[command]
    assert cli_status([*base, "--gcs-out", value]) == 2
    err = _error(capsys)
    assert (f"argument --gcs-out: expected HOST:PORT with a port from 1 to 65535 (for example "
            f"127.0.0.1:14550), got '{value}'") in err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("command", ["run", "tracker"])
@pytest.mark.parametrize("value", ["0", "20", "nan"])
def test_the_ground_station_rate_is_bounded(tmp_path, capsys, command, value):
    base = {"run": ["run", "--out", str(tmp_path / "run"), "--quiet"],
            "tracker": ["tracker", "--sysid", "1", "--vehicle", "127.0.0.1:9", "--duration", "0.1"]}[command]
    assert cli_status([*base, "--gcs-out", "127.0.0.1:14550", "--gcs-rate", value]) == 2
    assert f"argument --gcs-rate: must be a number from 0.1 to 10 Hz, got '{value}'" in _error(capsys)


def test_the_truth_for_a_ground_station_needs_one(tmp_path, capsys):
    assert cli_status(["run", "--out", str(tmp_path / "run"), "--quiet", "--gcs-truth"]) == 2
    assert "cooptrack run: error: --gcs-truth needs --gcs-out" in _error(capsys)
    assert not (tmp_path / "run").exists()


def test_a_truth_destination_must_be_host_and_port(capsys):
    assert cli_status(["vehicle", "--sysid", "1", "--listen", "127.0.0.1:0", "--truth-out", "127.0.0.1:0"]) == 2
    assert "argument --truth-out: expected HOST:PORT with a port from 1 to 65535" in _error(capsys)
