"""Broken input files give a clear error naming the file and the problem, exit status 2 and no
traceback: scenarios (vehicle, tracker, run, experiment), key files (vehicle, tracker, run) and
tlogs (replay --rerun)."""

from __future__ import annotations

import pytest

from tools import cli
from tools.lockstep import run_once
from mission.scenario import default_scenario_path, load_scenario
from tests.support import cue_file


def _commands(scenario_or_key: str, path: str, out_dir) -> dict[str, list[str]]:
    flag = ["--scenario", path] if scenario_or_key == "scenario" else ["--key-file", path]
    return {
        "vehicle": ["vehicle", "--sysid", "1", "--listen", "127.0.0.1:0", "--duration", "0.1", *flag],
        "tracker": ["tracker", "--sysid", "1", "--vehicle", "127.0.0.1:9", "--duration", "0.1",
                    "--cue", str(cue_file(out_dir)), *flag],
        "run": ["run", "--out", str(out_dir / "run"), "--quiet", "--duration", "0.1", *flag],
        "experiment": ["experiment", "--runs", "1", "--jobs", "1", "--out", str(out_dir / "exp"), *flag],
    }


def _assert_clear_error(capsys, path, *problem: str) -> None:
    err = capsys.readouterr().err
    assert str(path) in err, err
    for words in problem:
        assert words in err, err
    assert "Traceback" not in err


# ---------------------------------------------------------------- scenarios
def _broken_scenarios(tmp_path):
    text = default_scenario_path().read_text()
    cases = {
        "missing": (tmp_path / "nowhere.toml", None, "cannot read scenario"),
        "syntax": (tmp_path / "syntax.toml", "[uavs\ncount = 2\n", "TOML syntax error"),
        "out_of_range": (tmp_path / "range.toml", text.replace("altitude_m = 100.0", "altitude_m = -5.0"),
                         "uavs.altitude_m"),
        "binary": (tmp_path / "binary.toml", b"\xff\xfe\x00garbage\x9c", "cannot read scenario"),
        "folder": (tmp_path, None, "cannot read scenario"),
    }
    for path, content, _ in cases.values():
        if isinstance(content, bytes):
            path.write_bytes(content)
        elif content is not None:
            path.write_text(content)
    return cases


@pytest.mark.parametrize("command", ["vehicle", "tracker", "run", "experiment"])
@pytest.mark.parametrize("case", ["missing", "syntax", "out_of_range", "binary", "folder"])
def test_broken_scenario_is_a_clear_usage_error(tmp_path, capsys, command, case):
    path, _, problem = _broken_scenarios(tmp_path)[case]
    assert cli.main(_commands("scenario", str(path), tmp_path)[command]) == 2
    _assert_clear_error(capsys, path, problem)
    assert not (tmp_path / "run" / "team.key").exists()  # run stopped before writing anything


# ---------------------------------------------------------------- key files
@pytest.mark.parametrize("command", ["vehicle", "tracker", "run"])
@pytest.mark.parametrize("case", ["missing", "short", "passphrase", "empty", "folder"])
def test_bad_key_file_is_a_clear_usage_error(tmp_path, capsys, command, case):
    path = tmp_path / "team.key"
    problem = {"missing": "cannot read the key file", "folder": "cannot read the key file"}.get(
        case, "exactly 32 raw bytes")
    if case == "short":
        path.write_bytes(bytes(31))
    elif case == "passphrase":
        path.write_text("correct horse battery staple, a text passphrase\n")
    elif case == "empty":
        path.write_bytes(b"")
    elif case == "folder":
        path.mkdir()
    assert cli.main(_commands("key", str(path), tmp_path)[command]) == 2
    _assert_clear_error(capsys, path, problem)


def test_key_length_error_says_how_to_make_one(tmp_path, capsys):
    path = tmp_path / "team.key"
    path.write_bytes(bytes(16))
    assert cli.main(_commands("key", str(path), tmp_path)["vehicle"]) == 2
    _assert_clear_error(capsys, path, "has 16", f"cooptrack keygen --force {path}")
    # the hint's command works as given
    assert cli.main(["keygen", "--force", str(path)]) == 0
    assert len(path.read_bytes()) == 32


def test_a_key_file_open_to_others_is_warned_about(tmp_path, capsys):
    from tools.runtime import load_key_file

    path = tmp_path / "team.key"
    assert cli.main(["keygen", str(path)]) == 0
    capsys.readouterr()
    load_key_file(path)
    assert "warning" not in capsys.readouterr().err  # mode 0600: nothing to say
    path.chmod(0o644)
    assert len(load_key_file(path)) == 32  # still accepted, with a warning
    err = capsys.readouterr().err
    assert "mode 0644" in err and f"chmod 600 {path}" in err


# ---------------------------------------------------------------- tlogs
@pytest.fixture(scope="module")
def tracker_tlog(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lockstep")
    run_once(load_scenario(), 3, "cooperative", 3.0, tlog_dir=folder)
    return (folder / "tracker1.tlog").read_bytes()


def _replay(path):
    return cli.main(["replay", str(path), "--rerun", "--seed", "3"])


def test_empty_and_missing_tlogs(tmp_path, capsys):
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    assert _replay(empty) == 2
    _assert_clear_error(capsys, empty, "no records")
    assert _replay(tmp_path / "missing.tlog") == 2
    _assert_clear_error(capsys, tmp_path / "missing.tlog", "no such file")
    assert _replay(tmp_path) == 2
    _assert_clear_error(capsys, tmp_path, "is a folder")


def test_tlog_cut_inside_its_first_record(tmp_path, capsys, tracker_tlog):
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(tracker_tlog[:20])
    assert _replay(cut) == 2
    _assert_clear_error(capsys, cut, "truncated or corrupt", "no records")


def test_tlog_with_a_corrupt_record_names_it(tmp_path, capsys, tracker_tlog):
    bad = bytearray(tracker_tlog)
    bad[8 + 12] ^= 0xFF  # a payload byte of the first record: its CRC no longer matches
    path = tmp_path / "flipped.tlog"
    path.write_bytes(bytes(bad))
    assert _replay(path) == 2
    _assert_clear_error(capsys, path, "record 1", "not a valid MAVLink frame")


def test_tlog_with_garbage_in_the_middle(tmp_path, capsys, tracker_tlog):
    path = tmp_path / "garbage.tlog"
    half = len(tracker_tlog) // 2
    path.write_bytes(tracker_tlog[:half] + b"\x00" * 40 + tracker_tlog[half:])
    code = _replay(path)
    err = capsys.readouterr().err
    assert str(path) in err and "Traceback" not in err
    assert code == 2 and "corrupt at byte" in err and "after record" in err


def test_not_a_tlog_at_all(tmp_path, capsys):
    path = tmp_path / "photo.tlog"
    path.write_bytes(bytes(range(256)) * 8)
    assert _replay(path) == 2
    _assert_clear_error(capsys, path)
