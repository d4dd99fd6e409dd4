"""Helpers shared by the tests that start real ``cooptrack`` processes (not a test module)."""

from __future__ import annotations

import ast
import queue
import re
import select
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


class CooptrackProcess:
    """A ``cooptrack`` child on OS-chosen ports; stderr goes to a file (a full pipe would block
    a chatty child). Its first stdout line must end in ``listening on 127.0.0.1:PORT``."""

    def __init__(self, tmp_path: Path, name: str, *argv: str) -> None:
        self.stderr_path = tmp_path / f"{name}.err"
        with open(self.stderr_path, "w") as err:
            self.proc = subprocess.Popen([sys.executable, "-m", "tools.cli", *argv], cwd=REPO,
                                         stdout=subprocess.PIPE, stderr=err, text=True)
        ready, _, _ = select.select([self.proc.stdout], [], [], 30.0)
        line = self.proc.stdout.readline() if ready else ""
        match = re.search(r"listening on 127\.0\.0\.1:(\d+)$", line.strip())
        if match is None:
            self.stop()
            raise AssertionError(f"{name}: first line {line!r}; stderr: {self.stderr()}")
        self.port = int(match.group(1))

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.proc.stdout.close()
        return self.proc.returncode

    def final_stats(self, label: str) -> dict:
        """A ``label {...}`` dict from the stop line the runner logs with ``-v``."""
        match = re.search(re.escape(label) + r" (\{[^}]*\})", self.stderr())
        assert match, f"no {label!r} in {self.stderr()[-2000:]}"
        return ast.literal_eval(match.group(1))


def cli_status(argv: list[str]) -> int:
    """``tools.cli.main(argv)``'s exit status; argparse refuses bad options with SystemExit(2)."""
    from tools import cli

    try:
        return cli.main(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 1


def cue_file(folder: Path, seed: int = 1) -> Path:
    """The default scenario's cue of run ``seed``, written in ``folder`` (``cooptrack cue``), for a
    ``cooptrack tracker --cue``."""
    from mission.cue import write_cue
    from mission.scenario import load_scenario
    from tools.simulated_mission import scenario_origin
    from vehicle_sim.initial import mission_cue

    scenario = load_scenario()
    path = Path(folder) / f"cue{seed}.json"
    write_cue(path, mission_cue(scenario, seed), scenario_origin(scenario))
    return path


class OutputLines:
    """A child's output lines, collected on a thread, so a test can wait for one with a timeout."""

    def __init__(self, stream, name: str = "the child") -> None:
        self.name = name
        self.lines: list[str] = []
        self._queue: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._pump, args=(stream,), daemon=True).start()

    def _pump(self, stream) -> None:
        for line in stream:
            self._queue.put(line.rstrip("\n"))

    def wait_for(self, pattern: str, timeout_s: float = 20.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                break
            self.lines.append(line)
            if re.search(pattern, line):
                return line
        raise AssertionError(f"no line matching {pattern!r}; {self.name} printed:\n" + "\n".join(self.lines))
