"""``cooptrack replay``: play a tracker's tlog back, into a fresh tracker or onto the network.

``--rerun``: the tlog holds everything the tracker received (its vehicle's stream, its team's
messages) and everything it sent, and at its start the run's manifest (seed, scenario, method,
:mod:`tools.run_manifest`). The received packets are fed into a fresh
:class:`gcs.tracker.TrackerNode` built from the recorded scenario and seed, and what it sends is
compared with what was recorded. ``--seed`` and ``--scenario`` are needed only for a tlog written
before manifests; given for one that has a manifest, they must agree with it (exit status 2 if not).

* A lockstep tlog (record times from :data:`tools.lockstep.TLOG_EPOCH_US`) is replayed exactly as
  the lockstep runner drove the tracker: per time step, the vehicle's packets, the team's, then
  one ``tick``. Every sent frame must match the recorded bytes; the first difference is printed
  and the exit status is 1.
* A live tlog has no record of the tracker's clock (it extrapolated the vehicle's timestamps with
  the wall clock), so it cannot be reproduced byte for byte. It is replayed with the vehicle's
  telemetry times as the clock, and the TARGET_ESTIMATE positions are compared with the recorded
  ones: the command reports their mean and largest difference and fails if the mean exceeds
  ``--tolerance-m``.

``--to HOST:PORT`` streams the recorded packets as UDP datagrams at the recorded pace (times
``--speed``), so MAVProxy or QGroundControl can watch a past run.

A truncated tlog (its last record cut short, as a crash leaves it) is replayed up to the break,
which is reported. A corrupt one (a record that is not a valid MAVLink frame, or more than one
record's worth of unreadable bytes) is refused with exit status 2, naming the first bad record.
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
from pathlib import Path

from tools.cli import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from tools.runtime import DEFAULT_SEED, parse_address, positive_float, seed


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("tlog", type=Path, help="a tracker's tlog")
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--rerun", action="store_true",
                      help="feed the recorded input into a fresh tracker and compare its output")
    mode.add_argument("--to", type=parse_address, metavar="HOST:PORT",
                      help="stream the tlog's packets to this UDP address at the recorded pace")
    parser.add_argument("--speed", type=positive_float, default=None, metavar="X",
                        help="with --to: playback speed factor (default 1)")
    parser.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                        help="with --rerun: the run's scenario; only for a tlog without a run manifest "
                             "(default: the recorded one, else the shipped default)")
    parser.add_argument("--seed", type=seed, default=None, metavar="K",
                        help=f"with --rerun: the run's seed; only for a tlog without a run manifest "
                             f"(default: the recorded one, else {DEFAULT_SEED})")
    parser.add_argument("--tolerance-m", type=positive_float, default=5.0, metavar="M",
                        help="live tlogs: largest accepted mean estimate difference, m (default 5)")


def run(args: argparse.Namespace) -> int:
    from protocol.tlog import read_tlog

    if args.rerun and args.speed is not None:
        print("cooptrack replay: error: --speed applies to --to only: a re-run runs as fast as it can",
              file=sys.stderr)
        return EXIT_USAGE
    if args.to is not None and (args.seed is not None or args.scenario is not None):
        print("cooptrack replay: error: --seed and --scenario apply to --rerun only", file=sys.stderr)
        return EXIT_USAGE
    if args.tlog.is_dir():
        print(f"cooptrack replay: error: {args.tlog} is a folder: give a tracker's tlog in it "
              f"(tracker1.tlog, ...)", file=sys.stderr)
        return EXIT_USAGE
    if not args.tlog.is_file():
        print(f"cooptrack replay: {args.tlog}: no such file", file=sys.stderr)
        return EXIT_USAGE
    reader = read_tlog(args.tlog, warn=False)  # reported below, once
    try:
        records = list(reader)
    except OSError as exc:
        print(f"cooptrack replay: {args.tlog}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    problem = _damage(records, reader.trailing_bytes)
    if problem is not None:
        print(f"cooptrack replay: error: {args.tlog}: {problem}", file=sys.stderr)
        return EXIT_USAGE
    if reader.trailing_bytes and records:
        print(f"cooptrack replay: {args.tlog} is truncated or corrupt after record {len(records)}: "
              f"replaying its {len(records)} complete records, {reader.trailing_bytes} trailing bytes "
              f"ignored", file=sys.stderr)
    if not records:
        cut = (f" (truncated or corrupt: {reader.trailing_bytes} bytes, less than one record)"
               if reader.trailing_bytes else "")
        print(f"cooptrack replay: error: {args.tlog}: no records{cut}", file=sys.stderr)
        return EXIT_USAGE
    if args.to is not None:
        return _stream(records, args.to, 1.0 if args.speed is None else args.speed)
    from tools.rerun import RerunError, rerun
    from tools.run_manifest import ManifestConflict

    try:
        report = rerun(records, args.tolerance_m, truncated=bool(reader.trailing_bytes), seed=args.seed,
                       scenario_path=args.scenario, where=str(args.tlog))
    except RerunError as exc:
        print(f"cooptrack replay: {args.tlog}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ManifestConflict as exc:
        print(f"cooptrack replay: error: {args.tlog}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    for note in report.notes:
        print(f"cooptrack replay: note: {note}", file=sys.stderr)
    print(report.text)
    return EXIT_OK if report.ok else EXIT_FAILED


def _damage(records: list[tuple[int, bytes]], trailing_bytes: int) -> str | None:
    """Why the tlog cannot be trusted, or None. A cut tail (shorter than one record, what a crash
    leaves) is tolerated; more bytes than one record after the break, or a record that is not a
    valid MAVLink frame, means the file is corrupt."""
    from protocol.codec import MAX_FRAME_LEN, Codec

    if trailing_bytes > 8 + MAX_FRAME_LEN:
        offset = sum(8 + len(raw) for _, raw in records)
        return (f"corrupt at byte {offset}, after record {len(records)}: the remaining {trailing_bytes} "
                f"bytes are not tlog records (8-byte time + MAVLink frame)")
    codec = Codec(255, 190)  # decodes signed frames without a key: only the framing is checked here
    for index, (t_us, raw) in enumerate(records, 1):
        before = codec.stats.as_dict()
        if not codec.feed(raw, end_of_packet=True):
            after = codec.stats.as_dict()
            why = ", ".join(k.replace("_", " ") for k in ("bad_crc", "unknown_id", "malformed", "mavlink1_dropped")
                            if after[k] > before[k]) or "undecodable"
            return f"record {index} (time {t_us} us) is not a valid MAVLink frame ({why})"
    return None


def _stream(records: list[tuple[int, bytes]], address: tuple[str, int], speed: float) -> int:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0_record, t0_wall = records[0][0], time.monotonic()
    try:
        for t_us, raw in records:
            due = t0_wall + (t_us - t0_record) * 1e-6 / speed
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            sock.sendto(raw, address)
    except KeyboardInterrupt:
        pass
    finally:
        sock.close()
    print(f"streamed {len(records)} packets to {address[0]}:{address[1]}")
    return EXIT_OK
