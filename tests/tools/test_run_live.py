"""`cooptrack run`: the whole team as real processes over UDP on localhost."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from protocol.dialect import register_with_pymavlink

pytestmark = pytest.mark.slow


def _run(out: Path, *extra: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tools.cli", "run", "--out", str(out), "--quiet", *extra],
        capture_output=True, text=True, timeout=timeout, check=False,
    )


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("live")
    result = _run(out, "--duration", "12", "--speedup", "4", "--seed", "2")
    return out, result


def test_run_ends_cleanly_with_results(live_run):
    out, result = live_run
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 1 and set(summary["methods"]) == {"cooperative"}
    for name in ("tracker1.tlog", "tracker2.tlog", "truth.tlog", "fig5_error_vs_time.png", "tables.md",
                 "cue.json", "city.geojson"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "team.key").stat().st_mode & 0o777 == 0o600


def test_tlogs_read_with_stock_pymavlink(live_run):
    out, _ = live_run
    mavutil = register_with_pymavlink()
    for sysid in (1, 2):
        conn = mavutil.mavlink_connection(str(out / f"tracker{sysid}.tlog"))
        estimates_from, mount_commands = set(), 0
        while (msg := conn.recv_match()) is not None:
            if msg.get_type() == "TARGET_ESTIMATE":
                estimates_from.add(msg.get_srcSystem())
            elif msg.get_type() == "COMMAND_LONG" and msg.command == 205:
                mount_commands += 1
        conn.close()
        assert estimates_from == {1, 2}
        assert mount_commands > 0


def test_a_live_tlog_reruns_with_no_flags(live_run):
    """The run used seed 2, not the default: the tlog's manifest records the cue and map the
    tracker was given (its files), so no seed is needed, and one is refused."""
    out, _ = live_run
    result = subprocess.run([sys.executable, "-m", "tools.cli", "replay", str(out / "tracker1.tlog"), "--rerun"],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "within the 5 m tolerance" in result.stdout
    wrong = subprocess.run([sys.executable, "-m", "tools.cli", "replay", str(out / "tracker1.tlog"), "--rerun",
                            "--seed", "1"], capture_output=True, text=True, check=False)
    assert wrong.returncode == 2 and "records the tracker's cue, not a seed" in wrong.stderr


def test_truth_log_has_every_target(live_run):
    out, _ = live_run
    mavutil = register_with_pymavlink()
    conn = mavutil.mavlink_connection(str(out / "truth.tlog"))
    ids = set()
    while (msg := conn.recv_match(type="TARGET_TRUTH")) is not None:
        ids.add(msg.target_id)
    conn.close()
    assert ids == {1, 2, 3, 4, 5}


def test_dead_child_is_reported(tmp_path):
    process = subprocess.Popen(
        [sys.executable, "-m", "tools.cli", "run", "--out", str(tmp_path), "--quiet",
         "--duration", "60", "--speedup", "2"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        tracker_pid = _wait_for_child(process.pid, "tracker")
        _wait_for_bytes(tmp_path / "tracker1.tlog")  # it is up and talking
        os.kill(tracker_pid, signal.SIGKILL)
        _, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 1
    assert "died with exit status -9" in stderr
    # what was measured before the crash is kept
    assert (tmp_path / "tracker1.tlog").stat().st_size > 0 and (tmp_path / "truth.tlog").exists()


def _wait_for_bytes(path: Path, timeout_s: float = 60.0, min_bytes: int = 1) -> None:
    """Poll until the file at ``path`` holds ``min_bytes`` (a child's log: it has started its loop)."""
    deadline = time.monotonic() + timeout_s
    while not (path.exists() and path.stat().st_size >= min_bytes):
        assert time.monotonic() < deadline, f"{path.name} stayed empty for {timeout_s} s"
        time.sleep(0.05)


def _wait_for_child(parent_pid: int, word: str, timeout_s: float = 30.0) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for pid in Path(f"/proc/{parent_pid}/task/{parent_pid}/children").read_text().split():
            try:
                cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if word.encode() in cmdline and b"--tlog" in cmdline:
                return int(pid)
        time.sleep(0.2)
    raise AssertionError(f"no {word} child of {parent_pid}")


def test_ctrl_c_keeps_what_was_measured_and_says_so(tmp_path):
    """A terminal's Ctrl-C reaches the whole process group: the run and its children."""
    process = subprocess.Popen(
        [sys.executable, "-m", "tools.cli", "run", "--out", str(tmp_path), "--quiet",
         "--duration", "60", "--speedup", "2"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    try:
        _wait_for_bytes(tmp_path / "tracker2.tlog", min_bytes=200_000)  # seconds of estimates
        os.killpg(process.pid, signal.SIGINT)
        stdout, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 130, stderr
    assert "exited with status" not in stderr and "end of its stderr" not in stderr, stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["planned_duration_s"] == 60.0
    assert 0.0 < summary["duration_s"] < 60.0
    assert "(interrupted: 60 s planned)" in (tmp_path / "tables.md").read_text()
    assert "interrupted at t = " in stdout and "own error" in stdout
