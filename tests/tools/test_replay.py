"""`cooptrack replay`: exact re-run of lockstep tlogs, truncation, live-style comparison, streaming."""

import json
import socket
import subprocess
import sys

import pytest

from protocol.codec import Codec
from protocol.manifest import ManifestAssembler
from protocol.tlog import TlogWriter, read_tlog
from tools import cli
from tools.lockstep import run_once
from tools.run_manifest import cooptrack_version, tracker_run
from mission.scenario import default_scenario_path, load_scenario


@pytest.fixture(scope="module")
def lockstep_tlogs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lockstep")
    run_once(load_scenario(), 3, "cooperative", 8.0, tlog_dir=folder)
    return folder


def test_rerun_needs_no_flags(lockstep_tlogs, capsys):
    for sysid in (1, 2):
        assert cli.main(["replay", str(lockstep_tlogs / f"tracker{sysid}.tlog"), "--rerun"]) == 0
        assert "reproduced byte for byte" in capsys.readouterr().out


def test_flags_that_agree_with_the_manifest_are_accepted(lockstep_tlogs, capsys):
    tlog = str(lockstep_tlogs / "tracker1.tlog")
    assert cli.main(["replay", tlog, "--rerun", "--seed", "3", "--scenario", str(default_scenario_path())]) == 0
    assert "reproduced byte for byte" in capsys.readouterr().out


def test_a_seed_that_contradicts_the_manifest_is_refused(lockstep_tlogs, capsys):
    assert cli.main(["replay", str(lockstep_tlogs / "tracker1.tlog"), "--rerun", "--seed", "4"]) == 2
    err = capsys.readouterr().err
    assert "records seed 3" in err and "--seed 4 contradicts it" in err


def test_a_scenario_that_contradicts_the_manifest_is_refused(lockstep_tlogs, tmp_path, capsys):
    other = tmp_path / "other.toml"
    other.write_text(default_scenario_path().read_text().replace("duration_s = 100.0", "duration_s = 50.0"))
    assert cli.main(["replay", str(lockstep_tlogs / "tracker1.tlog"), "--rerun", "--scenario", str(other)]) == 2
    assert "is not the scenario the tlog records" in capsys.readouterr().err


def _without_manifest(path, out):
    """The tlog as a cooptrack without run manifests wrote it."""
    codec = Codec(255, 190)
    kept = [(t, raw) for t, raw in read_tlog(path)
            if codec.feed(raw, end_of_packet=True)[0].get_type() != "RUN_MANIFEST"]
    with TlogWriter(out) as writer:
        for t, raw in kept:
            writer.write(t, raw)
    return len(kept)


def test_a_tlog_without_manifest_takes_the_flags(lockstep_tlogs, tmp_path, capsys):
    legacy = tmp_path / "legacy.tlog"
    _without_manifest(lockstep_tlogs / "tracker1.tlog", legacy)
    assert cli.main(["replay", str(legacy), "--rerun", "--seed", "3"]) == 0
    captured = capsys.readouterr()
    assert "reproduced byte for byte" in captured.out and "has no run manifest" in captured.err
    assert cli.main(["replay", str(legacy), "--rerun", "--seed", "4"]) == 1
    assert "first divergence at t = " in capsys.readouterr().out


def test_the_manifest_records_the_run(lockstep_tlogs):
    codec, assembler = Codec(255, 190), ManifestAssembler()
    for _, raw in read_tlog(lockstep_tlogs / "tracker2.tlog"):
        assembler.feed(codec.feed(raw, end_of_packet=True)[0])
    run = tracker_run(assembler.document(), "tracker2.tlog")
    assert (run.sysid, run.seed, run.method, run.runner, run.signed) == (2, 3, "cooperative", "lockstep", False)
    assert run.scenario == load_scenario() and run.version == cooptrack_version()
    assert "key" not in json.dumps(assembler.document())


def test_speed_is_refused_with_rerun(lockstep_tlogs, capsys):
    assert cli.main(["replay", str(lockstep_tlogs / "tracker1.tlog"), "--rerun", "--speed", "2"]) == 2
    assert "--speed applies to --to only" in capsys.readouterr().err


def test_truncated_tlog_replays_up_to_the_break(lockstep_tlogs, tmp_path):
    data = (lockstep_tlogs / "tracker1.tlog").read_bytes()
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(data[: len(data) // 2 + 7])
    # a real process: the warning must be said once, not also by the tlog reader's log
    result = subprocess.run([sys.executable, "-m", "tools.cli", "replay", str(cut), "--rerun"],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stderr.count("trailing bytes ignored") == 1 and "stopped after" not in result.stderr, result.stderr
    assert "reproduced byte for byte" in result.stdout


def test_not_a_tracker_tlog_is_a_clear_error(tmp_path, capsys):
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(b"\x00" * 8 + b"not mavlink at all")
    assert cli.main(["replay", str(junk), "--rerun"]) == 2
    assert "junk.tlog" in capsys.readouterr().err
    assert cli.main(["replay", str(tmp_path / "missing.tlog"), "--rerun"]) == 2


def test_stream_to_udp(lockstep_tlogs, tmp_path):
    data = (lockstep_tlogs / "tracker1.tlog").read_bytes()
    short = tmp_path / "short.tlog"
    short.write_bytes(data[:3000])
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.bind(("127.0.0.1", 0))
    receiver.settimeout(5.0)
    port = receiver.getsockname()[1]
    try:
        assert cli.main(["replay", str(short), "--to", f"127.0.0.1:{port}", "--speed", "100"]) == 0
        first = receiver.recv(4096)
        assert first[0] == 0xFD
    finally:
        receiver.close()


def test_a_damaged_manifest_is_a_clear_error(lockstep_tlogs, tmp_path, capsys):
    records = list(read_tlog(lockstep_tlogs / "tracker1.tlog"))
    damaged = tmp_path / "damaged.tlog"
    with TlogWriter(damaged) as writer:
        for t, raw in records[1:]:  # the first manifest chunk is gone
            writer.write(t, raw)
    assert cli.main(["replay", str(damaged), "--rerun"]) == 2
    err = capsys.readouterr().err
    assert "damaged.tlog" in err and "incomplete run manifest" in err and "Traceback" not in err
