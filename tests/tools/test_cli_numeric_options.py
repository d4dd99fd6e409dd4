"""Every numeric option of every sub-command, given absurd values: exit status 0 or 2, no traceback.

The options come from the parser itself (:func:`tools.cli.build_parser`), so an option added
later is covered without editing this file. An option is numeric if it takes a value and its
``type`` is ``int``, ``float``, one of the number types of :mod:`tools.runtime`
(:class:`tools.runtime.NumberType`, :func:`tools.runtime.positive_float`) or its default is a
number. Each is given ``0``, ``-1``, ``nan``, ``1e300`` and, for integers, ``10**30``, placed
after a minimal valid command line of its sub-command (:data:`BASE`; argparse keeps the last
occurrence, so the value under test wins).

What is checked: ``tools.cli.main`` returns 0 or 2 or argparse exits with 2; no other exception
escapes; nothing on stderr or in the log records carries a traceback; NaN is always refused
(status 2). A value that is accepted really runs, so the base command lines keep that tiny:

* ``experiment``: one independent run of 1 simulated s in this process, no figures;
* ``vehicle``: stops after 0.2 simulated s at speed-up 10, on an OS-chosen port, nobody listening;
* ``compare``: two folders holding the same one-row ``runs.csv``;
* ``replay``: a two-record tlog streamed to a socket of the test (``--to``);
* ``tracker`` and ``run`` would start a live loop that waits for a vehicle or for child
  processes; for them the loop (``tools.tracker_cmd._loop``, ``tools.run_cmd._run_team``) is
  replaced by a stub that returns at once, so everything before it runs for real (argparse, the
  scenario, key and channel checks, binding the UDP ports, writing the team key) but not the
  loop itself. Their accepted values (seeds, zero loss, zero delays) leave the loop unchanged.
"""

from __future__ import annotations

import argparse
import csv
import math

import pytest

from protocol.codec import Codec
from protocol.dialect import mavlink_module
from protocol.tlog import TlogWriter
from tools import cli, compare, run_cmd, runtime, tracker_cmd
from tests.support import cue_file

NUMBER_TYPES = (int, float, runtime.positive_float)
ABSURD = ("0", "-1", "nan", "1e300")
HUGE_INT = str(10**30)

# Options that must be found: the discovery below must not silently find nothing.
EXPECTED = {
    ("vehicle", "--sysid"), ("vehicle", "--seed"), ("vehicle", "--speedup"), ("vehicle", "--duration"),
    ("vehicle", "--start-at"), ("tracker", "--sysid"), ("tracker", "--duration"), ("run", "--loss"),
    ("run", "--latency-ms"), ("run", "--jitter-ms"), ("run", "--seed"), ("experiment", "--runs"),
    ("experiment", "--jobs"), ("experiment", "--liars"), ("experiment", "--loss"),
    ("experiment", "--range-m"), ("experiment", "--seed"), ("compare", "--tolerance-m"),
    ("replay", "--speed"), ("cue", "--seed"),
}


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = cli.build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def _is_numeric(action: argparse.Action) -> bool:
    if not action.option_strings or action.nargs == 0:  # positionals, flags and counters
        return False
    default_is_number = isinstance(action.default, (int, float)) and not isinstance(action.default, bool)
    return (action.type in NUMBER_TYPES or isinstance(action.type, runtime.NumberType)
            or default_is_number)


def _is_integer(action: argparse.Action) -> bool:
    return action.type is int or getattr(action.type, "kind", None) is int


def numeric_options() -> list[tuple[str, str, bool]]:
    """(sub-command, long option, takes an integer) for every numeric option."""
    found = []
    for command, parser in _subcommands().items():
        for action in parser._actions:
            if _is_numeric(action):
                flag = max(action.option_strings, key=len)
                found.append((command, flag, _is_integer(action)))
    return found


def _cases() -> list[tuple[str, str, str]]:
    return [(command, flag, value) for command, flag, integer in numeric_options()
            for value in ABSURD + ((HUGE_INT,) if integer else ())]


def test_the_discovery_finds_the_numeric_options():
    found = {(command, flag) for command, flag, _ in numeric_options()}
    assert EXPECTED <= found, EXPECTED - found


# ---------------------------------------------------------------- minimal valid command lines
def _tiny_tlog(path):
    codec, mav = Codec(1, 1), mavlink_module()
    with TlogWriter(path) as tlog:
        for i in range(2):
            tlog.write(1_000 * (i + 1), codec.encode(mav.MAVLink_heartbeat_message(1, 3, 0, 0, 0, 3)))
    return path


def _runs_folder(folder):
    folder.mkdir()
    with open(folder / "runs.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method", "seed", *compare.METRICS])
        writer.writerow(["independent", 1, *(["1.000"] * len(compare.METRICS))])
    return folder


def _base(command: str, tmp_path, sink_port: int) -> list[str]:
    if command == "experiment":
        return ["experiment", "--runs", "1", "--duration", "1", "--methods", "independent", "--jobs", "1",
                "--no-figures", "--out", str(tmp_path / "exp")]
    if command == "vehicle":
        return ["vehicle", "--sysid", "1", "--listen", "127.0.0.1:0", "--duration", "0.2", "--speedup", "10"]
    if command == "tracker":
        return ["tracker", "--sysid", "1", "--vehicle", "127.0.0.1:9", "--duration", "0.2",
                "--cue", str(cue_file(tmp_path))]
    if command == "cue":
        return ["cue", "--out", str(tmp_path / "cue.json")]
    if command == "run":
        return ["run", "--out", str(tmp_path / "run"), "--quiet", "--duration", "1"]
    if command == "compare":
        return ["compare", str(_runs_folder(tmp_path / "a")), str(_runs_folder(tmp_path / "b"))]
    if command == "replay":
        return ["replay", str(_tiny_tlog(tmp_path / "tiny.tlog")), "--to", f"127.0.0.1:{sink_port}"]
    raise AssertionError(f"no base command line for {command!r}: add one to _base")


def _no_live_loops(monkeypatch) -> None:
    monkeypatch.setattr(tracker_cmd, "_loop", lambda *args, **kwargs: None)
    monkeypatch.setattr(run_cmd, "_run_team", lambda *args, **kwargs: cli.EXIT_OK)


def _status(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:  # argparse refuses the value
        return exc.code
    except Exception as exc:  # noqa: BLE001 - the point: nothing may escape main
        pytest.fail(f"cooptrack {' '.join(argv)}: {type(exc).__name__} escaped main: {exc}")


# ---------------------------------------------------------------- the test
@pytest.mark.parametrize(("command", "flag", "value"), _cases())
def test_absurd_numbers_are_refused_or_run_cleanly(command, flag, value, tmp_path, bound_udp_port, monkeypatch,
                                                   capsys, caplog):
    _no_live_loops(monkeypatch)
    argv = [*_base(command, tmp_path, bound_udp_port), flag, value]
    status = _status(argv)
    err = capsys.readouterr().err
    assert status in (cli.EXIT_OK, cli.EXIT_USAGE), f"{argv}: status {status}\n{err}"
    assert "Traceback" not in err, err
    assert not [r for r in caplog.records if r.exc_info], [r.getMessage() for r in caplog.records]
    if math.isnan(float(value)):
        assert status == cli.EXIT_USAGE, f"{argv}: NaN accepted"
    if status == cli.EXIT_USAGE:
        assert flag in err, f"{argv}: the message does not name {flag}: {err}"


def test_base_command_lines_run(tmp_path, bound_udp_port, monkeypatch):
    """The base command lines are valid: what the test adds to them is what gets refused."""
    _no_live_loops(monkeypatch)
    for command in sorted({command for command, _, _ in numeric_options()}):
        (tmp_path / command).mkdir()
        base = _base(command, tmp_path / command, bound_udp_port)
        assert _status(base) == cli.EXIT_OK, base
