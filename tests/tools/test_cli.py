"""The command line wiring."""

import subprocess
import sys

import pytest

from tools import cli


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for name in cli._COMMANDS:
        assert name in out


def test_no_command_is_a_usage_error(capsys):
    assert cli.main([]) == cli.EXIT_USAGE


def test_console_script_runs():
    result = subprocess.run(
        [sys.executable, "-m", "tools.cli", "--help"], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0
    assert "cooptrack" in result.stdout


def test_an_unknown_option_is_reported_by_its_sub_command(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["experiment", "--rnus", "2"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "usage: cooptrack experiment" in err and "unrecognized arguments: --rnus 2" in err


def test_options_are_not_abbreviated(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["experiment", "--run", "1"])  # not --runs
    assert exit_info.value.code == 2
    assert "unrecognized arguments: --run 1" in capsys.readouterr().err
