"""``cooptrack tracker``: the tracker of one UAV, live over UDP (ground-station style).

The behaviour is :class:`gcs.tracker.TrackerNode`; this runner owns the sockets, the clock and the
tlog. It connects to its vehicle (``--vehicle``: the vehicle's listen address; the vehicle streams
to whoever sends it packets, like SITL), binds its team port and sends team traffic to every
``--team-peer`` (and to every team address it has heard from). Everything sent and received on
both links goes to ``--tlog``. ``--monitor`` receives a copy of what the tracker shares (and, for
Method 1, of what it would share), for a status display. ``--gcs-out`` receives what a ground
station's map needs: every message of the vehicle as it came (but its answers to the tracker's
commands), and the tracks as ADSB_VEHICLE and TARGET_ESTIMATE (:mod:`gcs.adsb_tracks`) every
``1 / --gcs-rate`` s, unsigned; nothing is read from the ground station, and none of it goes to
the tlog.

Clock: the tracker's time is its vehicle's simulated time: the latest telemetry timestamp
extrapolated by the wall clock times ``--speedup`` until the next one, so a silent vehicle does
not stop the tracker's clock (its loss is then noticed and reported).

Signing (``--key-file``): everything sent on both links is signed. The team link accepts only
correctly signed, fresh traffic; what it drops (unsigned, bad signature, replayed timestamp) is
counted in TRACKER_STATUS ``rejected_signature``. The vehicle link accepts unsigned telemetry (a
vehicle started without the key) unless ``--vehicle-signed`` is given, for a vehicle started with
the same ``--key-file``.

The first line of stdout is ``team listening on HOST:PORT``. Exit codes: 0 on SIGINT/SIGTERM or
after ``--duration``; 2 for a broken scenario, a bad address or a bad key file.
"""

from __future__ import annotations

import argparse
import logging
import select
import sys
import time
from dataclasses import replace
from pathlib import Path

from tools.cli import EXIT_OK, EXIT_USAGE
from tools.runtime import (
    GIMBAL_PROTOCOL_HELP, GIMBAL_PROTOCOL_NAMES, GROUND_STATION_RATE_HZ, METHOD_NAMES, MAX_NODE_DURATION_S,
    BindError, StopSignal, bind_link, duration, ground_station_rate, load_run_inputs, parse_address,
    parse_destination, sending_bind, signing_config, speedup, sysid,
)

logger = logging.getLogger(__name__)

VEHICLE_LINK_BIND = ("127.0.0.1", 0)
"""Local address of the tracker's end of its vehicle link (the OS chooses the port)."""

TIMESTAMPED = ("GLOBAL_POSITION_INT", "ATTITUDE", "GIMBAL_DEVICE_ATTITUDE_STATUS")
NOT_FOR_THE_GROUND_STATION = frozenset({"COMMAND_ACK"})
"""Vehicle messages not copied to ``--gcs-out``: the answers to this tracker's own commands."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sysid", type=sysid, required=True, metavar="N",
                        help="the system id of this tracker's vehicle (the tracker is component 191 of it)")
    parser.add_argument("--vehicle", type=parse_address, required=True, metavar="HOST:PORT",
                        help="UDP address the vehicle listens on")
    parser.add_argument("--scenario", type=Path, default=None, metavar="FILE",
                        help="scenario TOML file (default: the shipped default scenario)")
    parser.add_argument("--cue", type=Path, required=True, metavar="FILE",
                        help="the mission cue, JSON: where each target was at the start (mission/cue.py; "
                             "cooptrack cue writes a simulated run's)")
    parser.add_argument("--map", type=Path, default=None, metavar="FILE",
                        help="the map, GeoJSON streets and buildings (mission/geojson_map.py; cooptrack map "
                             "export writes a scenario's); default: the scenario's generated city")
    parser.add_argument("--team-listen", type=parse_address, default=("127.0.0.1", 0), metavar="HOST:PORT",
                        help="UDP address of the team link (default 127.0.0.1:0: the OS chooses; "
                             "the first line of stdout says which)")
    parser.add_argument("--team-peer", type=parse_address, action="append", default=[], metavar="HOST:PORT",
                        help="another tracker's (or the radio relay's) team address (repeatable)")
    parser.add_argument("--method", choices=METHOD_NAMES, default="cooperative",
                        help="cooperative (Method 2, share and deconflict; default), independent "
                             "(Method 1, team link off) or custody (the custody method, gcs/custody.py)")
    parser.add_argument("--gimbal-protocol", choices=GIMBAL_PROTOCOL_NAMES, default="mount", help=GIMBAL_PROTOCOL_HELP)
    parser.add_argument("--tlog", type=Path, default=None, metavar="PATH",
                        help="record every packet sent and received on both links (MAVProxy tlog format)")
    parser.add_argument("--key-file", type=Path, default=None, metavar="PATH",
                        help="32-byte MAVLink 2 signing key: sign everything sent and accept only "
                             "correctly signed team traffic")
    parser.add_argument("--vehicle-signed", action="store_true",
                        help="with --key-file: also require the vehicle's telemetry to be signed (start "
                             "the vehicle with the same --key-file); default: accept it unsigned")
    parser.add_argument("--monitor", type=parse_address, default=None, metavar="HOST:PORT",
                        help="also send a copy of the shared messages (estimates, claims, status) here")
    parser.add_argument("--gcs-out", type=parse_destination, default=None, metavar="HOST:PORT",
                        help="also send a ground station (MAVProxy, QGroundControl) the vehicle's telemetry "
                             "and the tracks as ADSB_VEHICLE and TARGET_ESTIMATE (README: watch a live run)")
    parser.add_argument("--gcs-rate", type=ground_station_rate, default=GROUND_STATION_RATE_HZ, metavar="HZ",
                        help=f"how often the tracks go to --gcs-out, 0.1 to 10 Hz (default {GROUND_STATION_RATE_HZ:g})")
    parser.add_argument("--speedup", type=speedup, default=1.0, metavar="X",
                        help="simulated seconds per wall second of the vehicle, at most 1000 (default 1): "
                             "used to extrapolate the vehicle's clock between telemetry messages")
    parser.add_argument("--duration", type=duration(MAX_NODE_DURATION_S), default=None, metavar="S",
                        help=f"stop after this many simulated seconds, at most {MAX_NODE_DURATION_S:g} "
                             "(default: until SIGINT/SIGTERM)")


MAX_CLOCK_JUMP_S = 30.0
"""A vehicle timestamp this far (simulated s) ahead of the extrapolated clock is not followed."""


class VehicleClock:
    """The vehicle's simulated time, extrapolated between its timestamped messages.

    Only the vehicle's own messages (``sysid``, component 1) move it; a restarted vehicle (time
    back to 0) is not followed back, and a timestamp more than :data:`MAX_CLOCK_JUMP_S` ahead
    (a forged or corrupt packet) is not followed forward.
    """

    def __init__(self, speedup: float, sysid: int | None = None) -> None:
        self.speedup = speedup
        self.sysid = sysid
        self._anchor_s = 0.0
        self._anchor_wall: float | None = None  # no telemetry yet: the clock stands at 0

    def observe(self, msg) -> None:
        if msg.get_type() not in TIMESTAMPED:
            return
        if self.sysid is not None and (msg.get_srcSystem(), msg.get_srcComponent()) != (self.sysid, 1):
            return
        t_s = msg.time_boot_ms * 1e-3
        now = self.now()
        if self._anchor_wall is None or now - 1.0 <= t_s <= now + MAX_CLOCK_JUMP_S:
            self._anchor_s, self._anchor_wall = t_s, time.monotonic()

    def now(self) -> float:
        if self._anchor_wall is None:
            return 0.0
        return self._anchor_s + (time.monotonic() - self._anchor_wall) * self.speedup


def run(args: argparse.Namespace) -> int:
    from gcs.config import METHOD_MODES, tracker_setup
    from gcs.gimbal_control import GimbalProtocol
    from gcs.tracker import MAV_COMP_ID_ONBOARD_COMPUTER, TrackerNode
    from protocol.codec import Codec
    from protocol.dialect import mavlink_module
    from protocol.tlog import TlogWriter
    from protocol.udp_link import UdpLink

    scenario, key, error = load_run_inputs("tracker", args.scenario, args.key_file)
    if error is not None:
        print(error, file=sys.stderr)
        return EXIT_USAGE
    if args.vehicle_signed and key is None:
        print("cooptrack tracker: error: --vehicle-signed needs --key-file", file=sys.stderr)
        return EXIT_USAGE
    try:
        cue, city, map_document = _mission_inputs(args, scenario)
    except ValueError as exc:  # CueError, MapError
        print(f"cooptrack tracker: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    mode = METHOD_MODES[args.method]
    setup = replace(tracker_setup(scenario, cue, city, args.sysid, mode, mavlink_module(),
                                  gimbal_protocol=GimbalProtocol(args.gimbal_protocol)),
                    ground_station_period_s=1.0 / args.gcs_rate)
    node = TrackerNode(setup)
    try:
        tlog = TlogWriter(args.tlog) if args.tlog is not None else None
    except OSError as exc:
        print(f"cooptrack tracker: error: --tlog {args.tlog}: cannot write it: {exc.strerror}", file=sys.stderr)
        return EXIT_USAGE
    if tlog is not None:
        _write_manifest(tlog, args, scenario, cue, map_document, signed=key is not None)
    # Commands to the vehicle are signed; its telemetry is taken signed or not (a vehicle started
    # without the key streams unsigned) unless --vehicle-signed. The team link takes signed traffic only.
    vehicle_codec = Codec(args.sysid, MAV_COMP_ID_ONBOARD_COMPUTER,
                          signing_config(key, 0, require_signed=args.vehicle_signed))
    team_codec = Codec(args.sysid, MAV_COMP_ID_ONBOARD_COMPUTER, signing_config(key, 1, require_signed=True))
    try:
        vehicle_link, team_link = _bind_links(vehicle_codec, team_codec, args.team_listen, tlog)
    except BindError as exc:
        print(exc, file=sys.stderr)
        if tlog is not None:
            tlog.close()
        return EXIT_USAGE
    stop = StopSignal()
    try:
        for peer in args.team_peer:
            team_link.add_peer(peer)
        print(f"team listening on {team_link.address[0]}:{team_link.address[1]}", flush=True)
        monitor_link = UdpLink(Codec(args.sysid, MAV_COMP_ID_ONBOARD_COMPUTER)) if args.monitor else None
        # unsigned: a ground station without the key accepts it, and nothing is read back
        gcs_link = (UdpLink(Codec(args.sysid, MAV_COMP_ID_ONBOARD_COMPUTER), bind=sending_bind(args.gcs_out[0]))
                    if args.gcs_out else None)
        try:
            _loop(node, vehicle_link, team_link, monitor_link, gcs_link, args, tlog, stop, team_codec)
        finally:
            for link in (monitor_link, gcs_link):
                if link is not None:
                    link.close()
        logger.info("tracker %d stopped: %s; team codec %s; vehicle codec %s", args.sysid,
                    vars(node.counters), team_codec.stats.as_dict(), vehicle_codec.stats.as_dict())
    finally:
        vehicle_link.close()
        team_link.close()
        if tlog is not None:
            tlog.close()
        stop.close()
    return EXIT_OK


def _mission_inputs(args, scenario):
    """(cue, map, the map's GeoJSON document or None) from --cue and --map; CueError or
    MapError (ValueErrors) name the file and the problem."""
    from mission.cue import read_cue
    from mission.geojson_map import read_map
    from tools.simulated_mission import scenario_origin
    from vehicle_sim.world import City

    origin = scenario_origin(scenario)
    cue = read_cue(args.cue, origin)
    if args.map is None:
        return cue, City(scenario.city), None
    loaded = read_map(args.map, origin)
    if loaded.skipped:
        logger.info("%s: %d features that are neither streets nor buildings skipped", args.map, loaded.skipped)
    return cue, loaded.city, loaded.document


def _write_manifest(tlog, args, scenario, cue, map_document, signed: bool) -> None:
    """The run's manifest first in the tlog, so ``cooptrack replay --rerun`` needs no flags."""
    from gcs.tracker import MAV_COMP_ID_ONBOARD_COMPUTER
    from protocol.codec import Codec
    from protocol.udp_link import wall_clock_us
    from tools.run_manifest import TrackerRun, cooptrack_version

    run = TrackerRun(sysid=args.sysid, seed=None, method=args.method, scenario=scenario,
                     signed=signed, runner="live", version=cooptrack_version(), cue=cue,
                     map_document=map_document, gimbal_protocol=args.gimbal_protocol)
    # a codec of its own: the manifest is not on any link and must not move the links' sequence numbers
    for frame in run.frames(Codec(args.sysid, MAV_COMP_ID_ONBOARD_COMPUTER)):
        tlog.write(wall_clock_us(), frame)


def _bind_links(vehicle_codec, team_codec, team_listen, tlog):
    """(vehicle link, team link), both bound; :class:`BindError` naming the one that cannot be."""
    vehicle_link = bind_link("tracker", "the vehicle link", vehicle_codec, VEHICLE_LINK_BIND, tlog)
    try:
        return vehicle_link, bind_link("tracker", "the team link (--team-listen)", team_codec, team_listen, tlog)
    except BindError:
        vehicle_link.close()
        raise


def _loop(node, vehicle_link, team_link, monitor_link, gcs_link, args, tlog, stop, team_codec) -> None:
    from gcs.tracker import MAV_COMP_ID_AUTOPILOT1, Link
    from protocol.codec import raw_bytes, sender
    from protocol.udp_link import wall_clock_us

    clock = VehicleClock(args.speedup, args.sysid)
    guard, drops = NodeGuard(), LinkDrops()
    period_wall = node.setup.plan_period_s / args.speedup
    next_tick = time.monotonic()
    fds = [vehicle_link.fileno(), team_link.fileno(), stop.read_fd]
    while not stop.requested:
        timeout = max(0.0, next_tick - time.monotonic())
        readable, _, _ = select.select(fds, [], [], timeout)
        if vehicle_link.fileno() in readable:
            for msg, _ in vehicle_link.poll(0.0):
                clock.observe(msg)
                guard.call(node.handle, msg, Link.VEHICLE, clock.now())
                if (gcs_link is not None and sender(msg) == (args.sysid, MAV_COMP_ID_AUTOPILOT1)
                        and msg.get_type() not in NOT_FOR_THE_GROUND_STATION):
                    gcs_link.send(raw_bytes(msg), args.gcs_out)  # the vehicle's own frame, as it came
        if team_link.fileno() in readable:
            for msg, _ in team_link.poll(0.0):
                guard.call(node.handle, msg, Link.TEAM, clock.now())
        drops.update(node.counters, team_codec.stats)
        now = time.monotonic()
        if now < next_tick:
            continue
        next_tick = max(next_tick + period_wall, now)
        t_s = clock.now()
        for out in guard.call(node.tick, t_s) or []:
            if out.link is Link.VEHICLE:
                vehicle_link.send(out.message, args.vehicle)
            elif out.link is Link.TEAM:
                frame = team_link.broadcast(out.message)
                if monitor_link is not None:
                    monitor_link.send(frame, args.monitor)
            elif out.link is Link.GCS:
                if gcs_link is not None:
                    gcs_link.send(out.message, args.gcs_out)
            else:  # LOG: the tlog and the monitor only
                frame = team_codec.encode(out.message)
                if tlog is not None:
                    tlog.write(wall_clock_us(), frame)
                if monitor_link is not None:
                    monitor_link.send(frame, args.monitor)
        if args.duration is not None and t_s >= args.duration:
            break
    if guard.errors:
        logger.error("tracker %d: %d errors in the tracker node (input dropped, see the first traceback)",
                     args.sysid, guard.errors)


class NodeGuard:
    """Calls into the node; an exception (a node bug that hostile input found) is logged and counted,
    and the input or tick it came from is dropped, so the tracker keeps running."""

    def __init__(self) -> None:
        self.errors = 0

    def call(self, fn, *args):
        try:
            return fn(*args)
        except Exception:
            self.errors += 1
            if self.errors == 1:
                logger.exception("error in the tracker node (dropped; further ones are only counted)")
            return None


class LinkDrops:
    """Adds what the team codec dropped since the last call to the node's TRACKER_STATUS counters
    (added, not assigned: the node counts its own rejections in the same fields)."""

    def __init__(self) -> None:
        self._signature = self._malformed = 0

    def update(self, counters, stats) -> None:
        signature = stats.rejected_signature + stats.rejected_unsigned + stats.rejected_replay
        malformed = stats.bad_crc + stats.malformed + stats.unknown_id
        counters.rejected_signature += signature - self._signature
        counters.rejected_malformed += malformed - self._malformed
        self._signature, self._malformed = signature, malformed


if __name__ == "__main__":  # pragma: no cover
    from tools.cli import main

    sys.exit(main(["tracker", *sys.argv[1:]]))
