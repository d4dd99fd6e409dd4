"""``cooptrack vehicle``: one simulated ArduPlane on UDP, like a SITL instance.

The runner owns the I/O and the clock; the behaviour is :class:`vehicle_sim.node.VehicleNode`.
Simulated time is ``speedup * (monotonic() - start)``. The loop steps the node on the grid of
telemetry samples and camera frames (deadlines computed from the start time, so nothing drifts)
and, in between, waits in ``select`` on the UDP socket and a signal wake-up pipe: no busy spin.
Like SITL, everything is sent to every address that has sent us a valid packet, plus each
``--out`` address. The first line of stdout is ``listening on HOST:PORT`` (the port the OS chose
when ``--listen`` has port 0).

With ``--key-file`` every frame sent is MAVLink 2 signed (link id 0, wall-clock timestamps) and
only correctly signed commands are obeyed: frames with a bad signature or a replayed timestamp are
dropped by the codec, unsigned commands get no effect (``COMMAND_ACK`` DENIED); read-only requests
and unsigned ground-station heartbeats are still served, so a ground station without the key can
watch (see :mod:`vehicle_sim.signed_commands`). Everything dropped is counted in SYS_STATUS
``errors_comm`` and logged at exit (``-v``).

``--truth-out HOST:PORT`` sends the targets' true positions (TARGET_TRUTH, evaluation only, never
to a tracker) to a ground station once a simulated second, from a socket of its own, for the
``cooptrack_targets`` MAVProxy module to draw beside the estimates.

Exit codes: 0 after ``--duration`` simulated seconds or on SIGINT/SIGTERM; 2 for a broken scenario,
a missing or malformed key file or a bad address.
"""

from __future__ import annotations

import argparse
import logging
import math
import select
import sys
import time
from pathlib import Path

from protocol.codec import Codec, EncodeError
from protocol.dialect import mavlink_module
from protocol.tlog import TlogWriter
from protocol.udp_link import UdpLink, wall_clock_us
from tools.runtime import (
    DEFAULT_SEED, MAX_NODE_DURATION_S, BindError, StopSignal, bind_link, bounded_float, duration, load_run_inputs,
    parse_address, parse_destination, seed, sending_bind, signing_config, speedup, sysid,
)
from vehicle_sim.node import COMPONENT_ID, VehicleNode

logger = logging.getLogger(__name__)

EXIT_OK, EXIT_USAGE = 0, 2
BASE_PORT = 14560  #: vehicle N listens on 14560 + 10 * (N - 1) by default (SITL's spacing)
TRUTH_OUT_PERIOD_S = 1.0
"""Simulated seconds between two sets of TARGET_TRUTH sent to ``--truth-out``."""
MAX_START_WAIT_S = 3600.0
"""Furthest ahead of now a start time (``--start-at`` or the line on stdin) may be, seconds."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sysid", type=sysid, required=True, metavar="N",
                        help="MAVLink system id of this vehicle, 1..255; UAV index = sysid - 1")
    parser.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                        help="scenario TOML file (default: the shipped default scenario)")
    parser.add_argument("--seed", type=seed, default=DEFAULT_SEED, metavar="K",
                        help=f"run seed: start positions, target routes, sensor noise (an integer, 0 to 2**32 - 1; "
                             f"default {DEFAULT_SEED})")
    parser.add_argument("--listen", type=parse_address, default=None, metavar="HOST:PORT",
                        help="UDP address to bind (default 127.0.0.1:14560+10*(sysid-1); "
                             "port 0 lets the OS choose, printed on the first line of stdout)")
    parser.add_argument("--out", type=parse_address, action="append", default=[], metavar="HOST:PORT",
                        help="also send everything to this UDP address (repeatable)")
    parser.add_argument("--speedup", type=speedup, default=1.0, metavar="X",
                        help="simulated seconds per wall-clock second, at most 1000 (default 1)")
    parser.add_argument("--duration", type=duration(MAX_NODE_DURATION_S), default=None, metavar="S",
                        help=f"stop after this many simulated seconds, at most {MAX_NODE_DURATION_S:g} "
                             "(default: run until SIGINT/SIGTERM)")
    parser.add_argument("--start-at", type=bounded_float(0.0, unit="s"), default=None, metavar="UNIX_TIME",
                        help="start simulated time t = 0 at this wall-clock time (Unix seconds, at most "
                             f"{MAX_START_WAIT_S:g} s from now), so that the vehicles of a team share one "
                             "clock (default: at once)")
    parser.add_argument("--start-on-stdin", action="store_true",
                        help="after printing the port, wait for a line on stdin holding the Unix time "
                             "at which t = 0 (how 'cooptrack run' starts a team together)")
    parser.add_argument("--truth-log", type=Path, default=None, metavar="PATH",
                        help="write a truth tlog here: TARGET_TRUTH, SIM_STATE (true pose) and the true "
                             "gimbal at every telemetry sample (record times: Unix epoch microseconds)")
    parser.add_argument("--truth-out", type=parse_destination, default=None, metavar="HOST:PORT",
                        help="send the targets' true positions (TARGET_TRUTH) here once a simulated second, "
                             "for a ground station's map (the cooptrack_targets MAVProxy module)")
    parser.add_argument("--key-file", type=Path, default=None, metavar="PATH",
                        help="32-byte MAVLink 2 signing key (cooptrack keygen): sign everything sent and "
                             "obey only correctly signed commands; read-only requests (parameters, "
                             "mission list) are still answered unsigned")


def run(args: argparse.Namespace) -> int:
    scenario, key, error = load_run_inputs("vehicle", args.scenario, args.key_file)
    if error is not None:
        print(error, file=sys.stderr)
        return EXIT_USAGE
    if args.start_at is not None and (problem := start_time_problem(args.start_at, time.time())):
        print(f"cooptrack vehicle: error: --start-at {problem}", file=sys.stderr)
        return EXIT_USAGE
    listen = args.listen or ("127.0.0.1", BASE_PORT + 10 * (args.sysid - 1))
    # Unsigned frames pass the codec (a watcher's heartbeat registers it as a peer); the node
    # decides what they may do. Bad signatures and replays are dropped here.
    signing = signing_config(key, link_id=0, require_signed=False)
    codec = Codec(args.sysid, COMPONENT_ID, signing)
    try:
        link = bind_link("vehicle", "its MAVLink link (--listen)", codec, listen)
    except BindError as exc:
        print(exc, file=sys.stderr)
        return EXIT_USAGE
    truth_log = truth_out = None
    stop = StopSignal()
    try:
        for out in args.out:
            link.add_peer(out)
        if args.truth_out is not None:
            # its own socket and codec: the truth is neither on the vehicle's link nor in its truth log
            truth_out = TruthOut(args.truth_out, args.sysid)
        if args.truth_log is not None:
            try:
                truth_log = TlogWriter(args.truth_log)
            except OSError as exc:
                print(f"cooptrack vehicle: error: --truth-log {args.truth_log}: cannot write it: {exc.strerror}",
                      file=sys.stderr)
                return EXIT_USAGE
        boot = args.start_at if args.start_at is not None else time.time()
        node = VehicleNode(args.sysid, scenario, args.seed, mavlink_module(), boot_unix_time_s=boot,
                           require_signed_commands=key is not None)
        print(f"listening on {link.address[0]}:{link.address[1]}", flush=True)
        start_at = args.start_at
        if args.start_on_stdin:
            start_at, problem = _read_start_time(sys.stdin.readline())
            if problem is not None:
                print(f"cooptrack vehicle: error: {problem}", file=sys.stderr)
                return EXIT_USAGE
        _wait_for_start(start_at, stop)
        _loop(node, link, truth_log, truth_out, stop, args.speedup, args.duration)
        logger.info("vehicle %d stopped at t = %.2f s; node %s; codec %s", args.sysid, node.time_s,
                    node.stats.as_dict(), codec.stats.as_dict())
    finally:
        link.close()
        if truth_log is not None:
            truth_log.close()
        if truth_out is not None:
            truth_out.close()
        stop.close()
    return EXIT_OK


def _send(link: UdpLink, messages: list) -> None:
    for msg in messages:
        try:
            link.broadcast(msg)
        except EncodeError as exc:  # a node bug must not kill the vehicle
            logger.error("cannot send %s: %s", type(msg).__name__, exc)


def start_time_problem(start_at: float, now_s: float) -> str | None:
    """Why the Unix time ``start_at`` cannot start the clock at wall time ``now_s``, or None."""
    if not math.isfinite(start_at):
        return f"{start_at!r} is not a Unix time"
    ahead_s = start_at - now_s
    if ahead_s > MAX_START_WAIT_S:
        return f"{start_at!r} is {ahead_s:.3g} s from now; it must be at most {MAX_START_WAIT_S:g} s ahead"
    return None


def _read_start_time(line: str) -> tuple[float | None, str | None]:
    """(start time, None) from the line on stdin, or (None, what is wrong with it)."""
    try:
        start_at = float(line)
    except ValueError:
        return None, f"expected a start time on stdin, got {line!r}"
    problem = start_time_problem(start_at, time.time())
    return (None, f"start time on stdin: {problem}") if problem else (start_at, None)


def _wait_for_start(start_at: float | None, stop: StopSignal) -> None:
    """Sleep (interruptibly) until the wall-clock ``start_at``; answer no packet before it."""
    while start_at is not None and not stop.requested:
        remaining = start_at - time.time()
        if remaining <= 0.0:
            return
        select.select([stop.read_fd], [], [], remaining)


class TruthOut:
    """TARGET_TRUTH to a ground station (``--truth-out``), once every :data:`TRUTH_OUT_PERIOD_S`."""

    def __init__(self, address: tuple[str, int], sysid: int) -> None:
        self.address = address
        self.link = UdpLink(Codec(sysid, COMPONENT_ID), bind=sending_bind(address[0]))
        self._next_s = 0.0

    def send(self, t_s: float, truth_messages: list) -> None:
        if t_s + 1e-9 < self._next_s:
            return
        self._next_s = t_s + TRUTH_OUT_PERIOD_S
        for msg in truth_messages:
            if msg.get_type() == "TARGET_TRUTH":  # not the true pose: the map shows the reported one
                self.link.send(msg, self.address)

    def close(self) -> None:
        self.link.close()


def _loop(node: VehicleNode, link: UdpLink, truth_log: TlogWriter | None, truth_out: TruthOut | None,
          stop: StopSignal, speedup: float, duration_s: float | None) -> None:
    sc = node.scenario
    tick_s = min(1.0 / sc.sim.telemetry_rate_hz, 1.0 / sc.camera.frame_rate_hz)
    truth_period_s = 1.0 / sc.sim.telemetry_rate_hz
    truth_codec = Codec(node.sysid, COMPONENT_ID)  # its own sequence numbers: not on the wire
    start = time.monotonic()
    k = 0  # next tick index
    next_truth = 0
    end_s = math.inf if duration_s is None else duration_s
    while not stop.requested:
        sim_now = (time.monotonic() - start) * speedup
        tick_t = min(k * tick_s, end_s)
        if sim_now >= tick_t:  # due (or overdue: one step catches up)
            target = min(max(tick_t, math.floor(sim_now / tick_s + 1e-9) * tick_s), end_s)
            _send(link, node.step(target))
            n_truth = round(node.time_s / truth_period_s)
            wants_truth = truth_log is not None or truth_out is not None
            if wants_truth and n_truth >= next_truth and abs(n_truth * truth_period_s - node.time_s) < 1e-6:
                # truth at telemetry instants the loop stepped to (instants skipped while catching
                # up after an overload are missing rather than wrong)
                truth = node.truth_messages(node.time_s)
                if truth_log is not None:
                    for msg in truth:
                        truth_log.write(wall_clock_us(), truth_codec.encode(msg))
                if truth_out is not None:
                    truth_out.send(node.time_s, truth)
                next_truth = n_truth + 1
            if target >= end_s:
                return
            k = int(round(target / tick_s)) + 1
            continue
        wait_s = (tick_t - sim_now) / speedup
        readable, _, _ = select.select([link.fileno(), stop.read_fd], [], [], max(0.0, wait_s))
        if link.fileno() in readable:
            t_msg = max(node.time_s, (time.monotonic() - start) * speedup)
            for msg, _addr in link.poll(0.0):
                _send(link, node.handle(msg, t_msg))
            _count_link_drops(node, link.codec)


def _count_link_drops(node: VehicleNode, codec: Codec) -> None:
    """Copy what the codec dropped into the node's counters (SYS_STATUS errors_comm)."""
    s = codec.stats
    node.stats.link_rejected_signature = s.rejected_signature + s.rejected_unsigned + s.rejected_replay
    node.stats.link_malformed = s.bad_crc + s.malformed + s.unknown_id + s.mavlink1_dropped


if __name__ == "__main__":  # pragma: no cover
    from tools.cli import main

    sys.exit(main(["vehicle", *sys.argv[1:]]))
