"""`cooptrack replay`: exact re-run of lockstep tlogs, truncation, live-style comparison, streaming."""

import socket

import pytest

from tools import cli
from tools.lockstep import run_once
from vehicle_sim.scenario import load_scenario


@pytest.fixture(scope="module")
def lockstep_tlogs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lockstep")
    run_once(load_scenario(), 3, "cooperative", 8.0, tlog_dir=folder)
    return folder


def test_rerun_reproduces_every_sent_byte(lockstep_tlogs, capsys):
    for sysid in (1, 2):
        assert cli.main(["replay", str(lockstep_tlogs / f"tracker{sysid}.tlog"), "--rerun", "--seed", "3"]) == 0
        assert "reproduced byte for byte" in capsys.readouterr().out


def test_rerun_with_another_seed_reports_the_first_divergence(lockstep_tlogs, capsys):
    assert cli.main(["replay", str(lockstep_tlogs / "tracker1.tlog"), "--rerun", "--seed", "4"]) == 1
    assert "first divergence at t = " in capsys.readouterr().out


def test_truncated_tlog_replays_up_to_the_break(lockstep_tlogs, tmp_path, capsys):
    data = (lockstep_tlogs / "tracker1.tlog").read_bytes()
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(data[: len(data) // 2 + 7])
    assert cli.main(["replay", str(cut), "--rerun", "--seed", "3"]) == 0
    captured = capsys.readouterr()
    assert "truncated" in captured.err and "reproduced byte for byte" in captured.out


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
