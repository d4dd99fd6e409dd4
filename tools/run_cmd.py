"""``cooptrack run``: the whole team live over UDP on localhost (the main job; ``make demo``).

One ``cooptrack vehicle`` and one ``cooptrack tracker`` process per UAV. This parent process is
the team's radio relay (every tracker sends its team traffic here and the relay forwards each
datagram to the other trackers) and the monitor (the trackers send it a copy of what they share;
:class:`tools.live_monitor.LiveMonitor` scores it against the truth and draws the status table).
All ports are chosen by the OS, so two runs never collide. Every vehicle starts its clock at the
same wall-clock instant (``--start-at``), so the team shares one simulated time.

At the end (``--duration`` simulated seconds) or on Ctrl-C, every child is stopped with SIGTERM
and DIR receives: ``tracker<N>.tlog`` per tracker, ``truth.tlog``, ``summary.json`` (runs = 1),
the tables and figures, and ``logs/`` with each child's stderr. A child that dies early is
reported with its exit status and the end of its stderr, and the run exits with status 1.

``--loss``, ``--latency-ms`` and ``--jitter-ms`` make the relay a lossy radio: each forwarded copy
goes through a :class:`tools.channel.RadioChannel` (the lockstep model), in simulated time; delayed
copies wait in a :class:`tools.channel.DelayLine` that the loop drains (its select timeout is cut
to the next due copy). There is no ``--range-m`` live: the relay sees only the trackers' datagrams,
and no team message carries the sender's position, so it cannot know how far apart the UAVs are
(``cooptrack experiment --range-m`` models the range in lockstep with the true positions).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from tools.cli import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from tools.runtime import (
    MAX_RUN_DURATION_S, KeyFileError, StopSignal, delay_ms, duration, load_key_file, probability, seed,
    speedup, write_key_file,
)

if TYPE_CHECKING:
    from tools.channel import DelayLine, RadioChannel

START_DELAY_S = 0.5
"""Wall seconds between telling the vehicles to start (every child is up) and t = 0."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                        help="scenario TOML file (default: the shipped default scenario)")
    parser.add_argument("--seed", type=seed, default=1, metavar="K", help="run seed, 0 to 2**32 - 1 (default 1)")
    parser.add_argument("--method", choices=("cooperative", "independent"), default="cooperative",
                        help="Method 2 (cooperative, default) or Method 1 (independent)")
    parser.add_argument("--duration", type=duration(MAX_RUN_DURATION_S), default=None, metavar="S",
                        help=f"simulated seconds, at most {MAX_RUN_DURATION_S:g} (default: the scenario's, 100 s)")
    parser.add_argument("--speedup", type=speedup, default=1.0, metavar="X",
                        help="simulated seconds per wall second, at most 1000 (default 1)")
    parser.add_argument("--out", type=Path, default=Path("results/run"), metavar="DIR",
                        help="output folder (default results/run)")
    parser.add_argument("--key-file", type=Path, default=None, metavar="PATH",
                        help="32-byte MAVLink 2 signing key for every link, team and vehicles (default: "
                             "a fresh key, DIR/team.key)")
    parser.add_argument("--quiet", action="store_true", help="no live status table")
    radio = parser.add_argument_group("team radio (applied by the relay; no range limit live, "
                                      "see cooptrack experiment --range-m)")
    radio.add_argument("--loss", type=probability, default=0.0, metavar="P",
                       help="probability (0 to 1) that the relay drops each team packet copy (default 0)")
    radio.add_argument("--latency-ms", type=delay_ms, default=0.0, metavar="MS",
                       help="fixed team-link delay, simulated milliseconds, 0 to 60000 (default 0)")
    radio.add_argument("--jitter-ms", type=delay_ms, default=0.0, metavar="MS",
                       help="extra random delay, uniform in [0, MS) simulated ms; may reorder (default 0)")


@dataclass
class Child:
    name: str
    process: subprocess.Popen
    stderr_path: Path

    def stderr_tail(self, lines: int = 12) -> str:
        try:
            return "\n".join(self.stderr_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


def _spawn(name: str, argv: list[str], logs: Path, stdin=subprocess.DEVNULL) -> Child:
    stderr_path = logs / f"{name}.err"
    with open(stderr_path, "w") as err:
        process = subprocess.Popen([sys.executable, "-m", "tools.cli", *argv], stdout=subprocess.PIPE,
                                   stderr=err, stdin=stdin, text=True)
    return Child(name, process, stderr_path)


def _port_from_first_line(child: Child, timeout_s: float = 30.0) -> int:
    """The port printed on a child's first line ('... listening on HOST:PORT')."""
    ready, _, _ = select.select([child.process.stdout], [], [], timeout_s)
    line = child.process.stdout.readline() if ready else ""
    try:
        return int(line.strip().rsplit(":", 1)[1])
    except (IndexError, ValueError):
        raise ChildFailed(child, f"did not report its port (first line {line.strip()!r})") from None


class ChildFailed(RuntimeError):
    def __init__(self, child: Child, what: str):
        super().__init__(f"{child.name} {what}")
        self.child = child


def _udp_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


def run(args: argparse.Namespace) -> int:
    from tools.channel import ChannelConfigError, channel_from_spec, is_perfect
    from vehicle_sim.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
        if args.key_file is not None:
            load_key_file(args.key_file)
        radio_spec = (args.loss, args.latency_ms / 1e3, args.jitter_ms / 1e3, math.inf)
        radio = None if is_perfect(radio_spec) else channel_from_spec(radio_spec, args.seed)
    except (ScenarioError, KeyFileError, ChannelConfigError) as exc:
        print(f"cooptrack run: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = Path(args.out)
    logs = out / "logs"
    try:
        logs.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"cooptrack run: error: --out {out}: cannot create the folder: {exc.strerror}", file=sys.stderr)
        return EXIT_USAGE
    key_file = args.key_file
    if key_file is None:
        key_file = out / "team.key"
        key_file.unlink(missing_ok=True)
        write_key_file(key_file, os.urandom(32))
    duration_s = args.duration if args.duration is not None else scenario.sim.duration_s
    children: list[Child] = []
    relay, monitor = _udp_socket(), _udp_socket()
    stop = StopSignal()
    try:
        return _run_team(args, scenario, duration_s, key_file, out, logs, children, relay, monitor, stop, radio)
    except ChildFailed as exc:
        print(f"cooptrack run: {exc}\n--- end of its stderr ---\n{exc.child.stderr_tail()}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        _stop_children(children)
        relay.close()
        monitor.close()
        stop.close()


def _run_team(args, scenario, duration_s, key_file, out, logs, children, relay, monitor, stop, radio) -> int:
    from protocol.units import GeoOrigin
    from tools.live_monitor import LiveMonitor
    from tools.lockstep import LockstepRun
    from vehicle_sim.targets import TargetTruth
    from vehicle_sim.world import City

    # Built once here, a lockstep run's vehicles and trackers compile every kernel (numba) into
    # the on-disk cache, so the children load them in a few tenths of a second before they report
    # their ports; on a cold cache (a fresh clone) compiling takes tens of seconds, once.
    started = time.monotonic()
    LockstepRun(scenario, args.seed, args.method)
    if time.monotonic() - started > 5.0:
        print(f"compiled the kernels in {time.monotonic() - started:.0f} s (once: numba caches them)", flush=True)
    common = ["--seed", str(args.seed), "--speedup", str(args.speedup)]
    if args.scenario is not None:
        common += ["--scenario", str(args.scenario)]
    n = scenario.uavs.count
    vehicle_ports = []
    for sysid in range(1, n + 1):
        child = _spawn(f"vehicle{sysid}", ["vehicle", "--sysid", str(sysid), "--listen", "127.0.0.1:0",
                                           "--duration", str(duration_s + 3.0), "--start-on-stdin", "--key-file", str(key_file),
                                           "--truth-log", str(out / f"truth{sysid}.part.tlog"), *common],
                       logs, stdin=subprocess.PIPE)
        children.append(child)
        vehicle_ports.append(_port_from_first_line(child))
    relay_port, monitor_port = relay.getsockname()[1], monitor.getsockname()[1]
    for sysid in range(1, n + 1):
        child = _spawn(f"tracker{sysid}", [
            "tracker", "--sysid", str(sysid), "--vehicle", f"127.0.0.1:{vehicle_ports[sysid - 1]}",
            "--method", args.method, "--tlog", str(out / f"tracker{sysid}.tlog"),
            "--team-peer", f"127.0.0.1:{relay_port}", "--monitor", f"127.0.0.1:{monitor_port}",
            "--key-file", str(key_file), "--vehicle-signed", "--duration", str(duration_s + 1.5), *common], logs)
        children.append(child)
        _port_from_first_line(child)
    start_at = time.time() + START_DELAY_S  # every child is up: start the team's clock together
    for child in children[:n]:
        child.process.stdin.write(f"{start_at!r}\n")
        child.process.stdin.close()
    o = scenario.origin
    origin = GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m)
    city = City(scenario.city)
    watcher = LiveMonitor(TargetTruth(city, scenario.targets, args.seed), origin, n,
                          scenario.targets.count, args.method)
    try:
        interrupted = _loop(args, duration_s, start_at, children, relay, monitor, stop, watcher, radio)
    except ChildFailed:
        # a child died: stop the others and keep what the run has measured so far
        _stop_children(children)
        _write_results(args, scenario, duration_s, out, watcher, n)
        raise
    _stop_children(children)
    dead = [c for c in children if c.process.returncode not in (0, None)]
    written = _write_results(args, scenario, duration_s, out, watcher, n)
    for child in dead:
        print(f"cooptrack run: {child.name} exited with status {child.process.returncode}\n"
              f"--- end of its stderr ---\n{child.stderr_tail()}", file=sys.stderr)
    print(f"results in {out}/" + (" (interrupted)" if interrupted else ""))
    return EXIT_FAILED if dead or not written else EXIT_OK


def _loop(args, duration_s, start_at, children, relay, monitor, stop, watcher, radio=None) -> bool:
    """Relay (through ``radio``, None = perfect), monitor and draw until the end; True if interrupted."""
    from protocol.codec import Codec
    from tools.channel import DelayLine

    codec = Codec(255, 190)  # decodes signed frames without verifying them: a passive monitor
    trackers: set[tuple[str, int]] = set()
    delayed = DelayLine()
    next_draw = next_sample = 0.0
    tty = sys.stdout.isatty() and not args.quiet
    while not stop.requested:
        now_s = (time.time() - start_at) * args.speedup
        _flush(relay, delayed, now_s)
        if now_s >= duration_s + 0.2:
            return False
        for child in children:
            if child.process.poll() is not None:
                raise ChildFailed(child, f"died with exit status {child.process.returncode}")
        timeout_s = 0.05
        if (due_s := delayed.next_due()) is not None:  # wake up for the next delayed team packet
            timeout_s = min(timeout_s, max(0.0, (due_s - now_s) / args.speedup))
        readable, _, _ = select.select([relay, monitor, stop.read_fd], [], [], timeout_s)
        now_s = (time.time() - start_at) * args.speedup
        if relay in readable:
            _forward(relay, trackers, radio, delayed, now_s)
        _flush(relay, delayed, now_s)
        if monitor in readable:
            while True:
                try:
                    data, _ = monitor.recvfrom(65535)
                except BlockingIOError:
                    break
                for msg in codec.feed(data, end_of_packet=True):
                    watcher.on_message(msg)
        if now_s >= next_sample and now_s > 0:
            watcher.sample(now_s)
            next_sample = now_s + 0.5
        if now_s >= next_draw and not args.quiet:
            table = watcher.status_table(max(0.0, now_s))
            print(("\x1b[H\x1b[2J" + table) if tty else table, flush=True)
            next_draw = now_s + (1.0 * args.speedup if tty else 10.0)
    return True


def _forward(relay: socket.socket, trackers: set, channel: RadioChannel | None = None,
             delayed: DelayLine | None = None, now_s: float = 0.0) -> None:
    """The radio relay: every datagram from a tracker goes to every other tracker heard so far.

    With a ``channel``, each copy's fate comes from ``channel.transmit`` at simulated ``now_s``:
    lost, sent now, or pushed on ``delayed`` (needed then) to be sent by :func:`_flush`.
    """
    while True:
        try:
            data, addr = relay.recvfrom(65535)
        except BlockingIOError:
            return
        trackers.add(addr)
        for peer in trackers:
            if peer == addr:
                continue
            if channel is None:
                _send(relay, data, peer)
                continue
            for due_s in channel.transmit(f"{addr[0]}:{addr[1]}", f"{peer[0]}:{peer[1]}", now_s, data):
                if due_s <= now_s:
                    _send(relay, data, peer)
                else:
                    delayed.push(due_s, (data, peer))


def _flush(relay: socket.socket, delayed: DelayLine, now_s: float) -> None:
    """Send every delayed copy due by ``now_s``."""
    for data, peer in delayed.pop_due(now_s):
        _send(relay, data, peer)


def _send(relay: socket.socket, data: bytes, peer: tuple[str, int]) -> None:
    try:
        relay.sendto(data, peer)
    except OSError:
        pass  # a tracker that went away: the radio does not care


def _stop_children(children: list[Child]) -> None:
    for child in reversed(children):  # trackers first, then vehicles
        if child.process.poll() is None:
            child.process.terminate()
    deadline = time.monotonic() + 10.0
    for child in children:
        try:
            child.process.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            child.process.kill()
            child.process.wait()
        if child.process.stdout is not None:
            child.process.stdout.close()


def _write_results(args, scenario, duration_s, out, watcher, n) -> bool:
    from tools import report
    from tools.metrics import summarize
    from tools.truth_log import merge_truth_logs, trajectories_from_truth_log

    parts = [out / f"truth{i}.part.tlog" for i in range(1, n + 1)]
    merge_truth_logs([p for p in parts if p.exists()], out / "truth.tlog")
    record = watcher.record(args.seed, scenario.tracker.plan_period_s, scenario.tracker.gimbal_hold_s)
    if record is None:
        print("cooptrack run: no estimates were received from every tracker; no summary written",
              file=sys.stderr)
        return False
    summary = summarize({args.method: [record]}, Path(scenario.source).name if scenario.source else "default",
                        duration_s, args.seed)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    trajectories = {args.method: trajectories_from_truth_log(out / "truth.tlog", scenario)}
    (out / "trajectories.json").write_text(json.dumps(trajectories))
    report.write_tables(summary, out)
    report.write_figures(summary, trajectories, out)
    return True
