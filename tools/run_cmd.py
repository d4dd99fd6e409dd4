"""``cooptrack run``: the whole team live over UDP on localhost (the main job; ``make demo``).

One ``cooptrack vehicle`` and one ``cooptrack tracker`` process per UAV. This parent process is
the team's radio relay (every tracker sends its team traffic here and the relay forwards each
datagram to the other trackers) and the monitor (the trackers send it a copy of what they share;
:class:`tools.live_monitor.LiveMonitor` scores it against the truth and draws the status table).
All ports are chosen by the OS, so two runs never collide. Every vehicle starts its clock at the
same wall-clock instant (``--start-at``), so the team shares one simulated time.

At the end (``--duration`` simulated seconds) or on Ctrl-C, every child is stopped with SIGTERM
and DIR receives: ``tracker<N>.tlog`` per tracker, ``truth.tlog``, ``summary.json`` (runs = 1),
the tables and figures, and ``logs/`` with each child's stderr; the last lines printed are Table
II's figures. A child that dies early is reported with its exit status and the end of its stderr,
and the run exits with status 1. An interrupted run (SIGINT, SIGTERM) keeps what it measured:
``summary.json`` says ``"interrupted": true`` with the simulated seconds it covered
(``duration_s``) and those planned (``planned_duration_s``), the tables say so, and the exit status
is the shell's 128 + the signal (130 for Ctrl-C). Children stopped by that shutdown (a terminal's
Ctrl-C reaches them too) are not failures.

``--gcs-out HOST:PORT`` makes every tracker send a ground station its vehicle's telemetry and its
tracks (``cooptrack tracker --gcs-out``), so MAVProxy or QGroundControl there shows the team and
the targets (docs/ground_station.md); with ``--gcs-truth`` the first vehicle sends
it the targets' true positions too (``cooptrack vehicle --truth-out``).

``--loss``, ``--latency-ms`` and ``--jitter-ms`` make the relay a lossy radio: each forwarded copy
goes through a :class:`tools.channel.RadioChannel` (the lockstep model), in simulated time; delayed
copies wait in a :class:`tools.channel.DelayLine` that the loop drains (its select timeout is cut
to the next due copy). There is no ``--range-m`` live: the relay sees only the trackers' datagrams,
and no team message carries the sender's position, so it cannot know how far apart the UAVs are
(``cooptrack experiment --range-m`` models the range in lockstep with the true positions).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import select
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from tools.cli import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from tools.runtime import (
    DEFAULT_SEED, GIMBAL_PROTOCOL_HELP, GIMBAL_PROTOCOL_NAMES, GROUND_STATION_RATE_HZ, METHOD_NAMES,
    MAX_RUN_DURATION_S, KeyFileError, StopSignal, delay_ms, duration, ground_station_rate, load_key_file,
    parse_destination, probability, seed, speedup, write_key_file,
)


START_DELAY_S = 0.5
"""Wall seconds between telling the vehicles to start (every child is up) and t = 0."""
STOP_GRACE_S = 5.0
"""After a Ctrl-C (which reaches the children too), wall seconds they get to finish their logs
before they are sent SIGTERM."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                        help="scenario TOML file (default: the shipped default scenario)")
    parser.add_argument("--seed", type=seed, default=DEFAULT_SEED, metavar="K",
                        help=f"run seed, 0 to 2**32 - 1 (default {DEFAULT_SEED})")
    parser.add_argument("--method", choices=METHOD_NAMES, default="cooperative",
                        help="cooperative (Method 2, default), independent (Method 1) or custody (the "
                             "custody method, gcs/custody.py)")
    parser.add_argument("--gimbal-protocol", choices=GIMBAL_PROTOCOL_NAMES, default="mount",
                        help=GIMBAL_PROTOCOL_HELP + " (passed to every tracker)")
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
    parser.add_argument("--gcs-out", type=parse_destination, default=None, metavar="HOST:PORT",
                        help="send a ground station (MAVProxy, QGroundControl) every vehicle's telemetry and "
                             "every tracker's tracks as ADSB_VEHICLE and TARGET_ESTIMATE (README: watch a live run)")
    parser.add_argument("--gcs-rate", type=ground_station_rate, default=GROUND_STATION_RATE_HZ, metavar="HZ",
                        help=f"how often each tracker sends its tracks to --gcs-out, 0.1 to 10 Hz "
                             f"(default {GROUND_STATION_RATE_HZ:g})")
    parser.add_argument("--gcs-truth", action="store_true",
                        help="also send --gcs-out the targets' true positions (TARGET_TRUTH, once a simulated "
                             "second), drawn by the cooptrack_targets MAVProxy module")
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
    stopped: bool = False  # told to stop by this run's own shutdown

    def ended_normally(self) -> bool:
        """Exited 0, or was stopped by the run's shutdown (SIGTERM, or a terminal's SIGINT)."""
        code = self.process.returncode
        return code == 0 or (self.stopped and code in (-signal.SIGTERM, -signal.SIGINT))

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


def _port_from_first_line(child: Child, stop: StopSignal, timeout_s: float = 30.0) -> int:
    """The port printed on a child's first line ('... listening on HOST:PORT')."""
    ready, _, _ = select.select([child.process.stdout, stop.read_fd], [], [], timeout_s)
    if stop.requested:
        raise RunInterrupted("interrupted while the team was starting: nothing was run")
    line = child.process.stdout.readline() if ready else ""
    try:
        return int(line.strip().rsplit(":", 1)[1])
    except (IndexError, ValueError):
        if not line and _exited(child, within_s=2.0):  # end of its output: it died before it could say
            raise ChildFailed(child, f"died with exit status {child.process.returncode} "
                                     "before it reported its port") from None
        raise ChildFailed(child, f"did not report its port (first line {line.strip()!r})") from None


def _exited(child: Child, within_s: float) -> bool:
    """Whether the child has exited, or does within ``within_s``."""
    try:
        child.process.wait(timeout=within_s)
    except subprocess.TimeoutExpired:
        return False
    return True


class ChildFailed(RuntimeError):
    def __init__(self, child: Child, what: str):
        super().__init__(f"{child.name} {what}")
        self.child = child


class RunInterrupted(RuntimeError):
    """A signal came before the team's clock started."""


def _report_failed(child: Child, what: str) -> None:
    tail = child.stderr_tail()
    detail = f"--- end of its stderr ---\n{tail}" if tail.strip() else "(its stderr is empty)"
    print(f"cooptrack run: {child.name} {what}\n{detail}", file=sys.stderr)


def _udp_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


def run(args: argparse.Namespace) -> int:
    from tools.channel import ChannelConfigError, channel_from_spec, is_perfect
    from tools.kernel_cache import ready_kernels
    from mission.scenario import ScenarioError, load_scenario

    if args.gcs_truth and args.gcs_out is None:
        print("cooptrack run: error: --gcs-truth needs --gcs-out", file=sys.stderr)
        return EXIT_USAGE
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
    try:  # compiled here once into numba's on-disk cache, the kernels load in tenths of a second in each child
        ready_kernels(scenario, args.seed, args.method, lambda line: print(line, flush=True))
    except KeyboardInterrupt:
        print("cooptrack run: interrupted while readying the kernels: nothing was run", file=sys.stderr)
        return 128 + signal.SIGINT
    children: list[Child] = []
    relay, monitor = _udp_socket(), _udp_socket()
    stop = StopSignal()
    try:
        return _run_team(args, scenario, duration_s, key_file, out, logs, children, relay, monitor, stop, radio)
    except ChildFailed as exc:
        _report_failed(exc.child, str(exc).removeprefix(exc.child.name + " "))
        return EXIT_FAILED
    except RunInterrupted as exc:
        print(f"cooptrack run: {exc}", file=sys.stderr)
        return stop.exit_status
    finally:
        _stop_children(children, STOP_GRACE_S if stop.requested else 0.0)
        relay.close()
        monitor.close()
        stop.close()


def _write_briefing(scenario, seed: int, out: Path) -> list[str]:
    """The trackers' briefing as files, as a real team gets it: the run's cue (DIR/cue.json) and
    the map (DIR/city.geojson); the tracker arguments that hand them over."""
    from mission.cue import write_cue
    from mission.geojson_map import write_map
    from tools.simulated_mission import scenario_origin
    from vehicle_sim.initial import mission_cue
    from vehicle_sim.world import City

    city, origin = City(scenario.city), scenario_origin(scenario)
    write_cue(out / "cue.json", mission_cue(scenario, seed, city), origin)
    write_map(out / "city.geojson", city, origin)
    return ["--cue", str(out / "cue.json"), "--map", str(out / "city.geojson")]


def _run_team(args, scenario, duration_s, key_file, out, logs, children, relay, monitor, stop, radio) -> int:
    from protocol.units import GeoOrigin
    from tools.live_monitor import LiveMonitor
    from vehicle_sim.targets import TargetTruth
    from vehicle_sim.world import City

    common = ["--speedup", str(args.speedup)]
    if args.scenario is not None:
        common += ["--scenario", str(args.scenario)]
    briefing = _write_briefing(scenario, args.seed, out)
    ground_station, truth_out = [], {}
    if args.gcs_out is not None:  # every tracker to the one ground station: it tells them apart by sysid
        gcs_out = f"{args.gcs_out[0]}:{args.gcs_out[1]}"
        ground_station = ["--gcs-out", gcs_out, "--gcs-rate", str(args.gcs_rate)]
        if args.gcs_truth:  # every vehicle simulates every target: the first one's truth is enough
            truth_out = {1: ["--truth-out", gcs_out]}
    n = scenario.uavs.count
    print(f"starting the team: {n} vehicle and {n} tracker processes", flush=True)
    vehicles = [_spawn(f"vehicle{sysid}", ["vehicle", "--sysid", str(sysid), "--listen", "127.0.0.1:0",
                                           "--duration", str(duration_s + 3.0), "--start-on-stdin", "--key-file", str(key_file),
                                           "--truth-log", str(out / f"truth{sysid}.part.tlog"),
                                           "--seed", str(args.seed), *truth_out.get(sysid, []), *common],
                       logs, stdin=subprocess.PIPE)
                for sysid in range(1, n + 1)]
    children += vehicles  # each readies its kernels at once; all of them start together
    vehicle_ports = [_port_from_first_line(child, stop) for child in vehicles]
    relay_port, monitor_port = relay.getsockname()[1], monitor.getsockname()[1]
    trackers = [_spawn(f"tracker{sysid}", [
        "tracker", "--sysid", str(sysid), "--vehicle", f"127.0.0.1:{vehicle_ports[sysid - 1]}",
        "--method", args.method, "--gimbal-protocol", args.gimbal_protocol, "--tlog", str(out / f"tracker{sysid}.tlog"),
        "--team-peer", f"127.0.0.1:{relay_port}", "--monitor", f"127.0.0.1:{monitor_port}",
        "--key-file", str(key_file), "--vehicle-signed", "--duration", str(duration_s + 1.5), *briefing,
        *ground_station,
        *common], logs)
        for sysid in range(1, n + 1)]
    children += trackers
    for child in trackers:
        _port_from_first_line(child, stop)
    start_at = time.time() + START_DELAY_S  # every child is up: start the team's clock together
    for child in children[:n]:
        child.process.stdin.write(f"{start_at!r}\n")
        child.process.stdin.close()
    o = scenario.origin
    origin = GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m)
    city = City(scenario.city)
    watcher = LiveMonitor(TargetTruth(city, scenario.targets, args.seed), origin, n,
                          scenario.targets.count, args.method)
    span = RunSpan(planned_s=duration_s)
    try:
        _loop(args, duration_s, start_at, children, relay, monitor, stop, watcher, radio, span)
    except ChildFailed:
        # a child died: stop the others and keep what the run has measured so far
        _stop_children(children)
        _write_results(args, scenario, span, out, watcher, n)
        raise
    _stop_children(children, STOP_GRACE_S if span.interrupted else 0.0)
    failed = [c for c in children if not c.ended_normally()]
    summary = _write_results(args, scenario, span, out, watcher, n)
    for child in failed:
        _report_failed(child, f"exited with status {child.process.returncode}")
    if summary is not None:
        from tools.report import headline

        print("\n".join(headline(summary)))
    print(f"results in {out}/" + (f" (interrupted at t = {span.simulated_s:.1f} s)" if span.interrupted else ""))
    if failed or summary is None:
        return EXIT_FAILED
    return stop.exit_status if span.interrupted else EXIT_OK


@dataclass
class RunSpan:
    """How much of the planned run was simulated."""

    planned_s: float
    simulated_s: float = 0.0
    interrupted: bool = False

    def reached(self, now_s: float) -> None:
        self.simulated_s = min(self.planned_s, max(self.simulated_s, now_s))


def _loop(args, duration_s, start_at, children, relay, monitor, stop, watcher, radio, span: RunSpan) -> None:
    """Relay (through ``radio``, None = perfect), monitor and draw until the end or a signal;
    ``span`` follows the simulated time."""
    from protocol.codec import Codec
    from tools.channel import DelayLine
    from tools.relay import flush as relay_flush
    from tools.relay import forward as relay_forward

    codec = Codec(255, 190)  # decodes signed frames without verifying them: a passive monitor
    trackers: set[tuple[str, int]] = set()
    delayed = DelayLine()
    next_draw = next_sample = 0.0
    tty = sys.stdout.isatty() and not args.quiet
    while not stop.requested:
        now_s = (time.time() - start_at) * args.speedup
        span.reached(now_s)
        relay_flush(relay, delayed, now_s)
        if now_s >= duration_s + 0.2:
            return
        for child in children:
            if child.process.poll() is not None and not stop.requested:
                raise ChildFailed(child, f"died with exit status {child.process.returncode}")
        timeout_s = 0.05
        if (due_s := delayed.next_due()) is not None:  # wake up for the next delayed team packet
            timeout_s = min(timeout_s, max(0.0, (due_s - now_s) / args.speedup))
        readable, _, _ = select.select([relay, monitor, stop.read_fd], [], [], timeout_s)
        now_s = (time.time() - start_at) * args.speedup
        if relay in readable:
            relay_forward(relay, trackers, radio, delayed, now_s)
        relay_flush(relay, delayed, now_s)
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
    span.interrupted = True


def _stop_children(children: list[Child], grace_s: float = 0.0) -> None:
    """Stop every child still running: after ``grace_s`` wall seconds to end by itself (it may
    have had the same Ctrl-C), SIGTERM, and SIGKILL 10 s later."""
    deadline = time.monotonic() + grace_s
    for child in children:
        child.stopped = child.stopped or child.process.poll() is None
        with contextlib.suppress(subprocess.TimeoutExpired):
            child.process.wait(timeout=max(0.0, deadline - time.monotonic()))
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


def _write_results(args, scenario, span: RunSpan, out, watcher, n) -> dict | None:
    """summary.json, the tables and figures of what was measured; the summary, or None if there
    was nothing to summarize."""
    from tools import report
    from tools.figure_data import city_layout
    from tools.metrics import summarize
    from tools.truth_log import merge_truth_logs, trajectories_from_truth_log
    from vehicle_sim.world import City

    parts = [out / f"truth{i}.part.tlog" for i in range(1, n + 1)]
    merge_truth_logs([p for p in parts if p.exists()], out / "truth.tlog")
    record = watcher.record(args.seed, scenario.tracker.plan_period_s, scenario.tracker.gimbal_hold_s)
    if record is None:
        print("cooptrack run: no estimates were received from every tracker; no summary written",
              file=sys.stderr)
        return None
    summary = summarize({args.method: [record]}, Path(scenario.source).name if scenario.source else "default",
                        span.simulated_s, args.seed)
    summary.update(interrupted=span.interrupted, planned_duration_s=span.planned_s)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    sample = trajectories_from_truth_log(out / "truth.tlog", scenario)
    if sample is not None:
        sample.update(city=city_layout(City(scenario.city)),
                      estimate_ne_m=watcher.first_uav_estimates()["estimate_ne_m"])
    trajectories = {args.method: sample}
    (out / "trajectories.json").write_text(json.dumps(trajectories))
    report.write_tables(summary, out)
    report.write_figures(summary, trajectories, out)
    return summary
