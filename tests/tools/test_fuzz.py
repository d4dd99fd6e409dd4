"""Fuzzing the vehicle and the tracker with hostile bytes, through the node APIs and through their
real UDP ports: random bytes, mutated valid frames, and valid frames (right CRC, signed when the
link needs it) whose fields hold absurd values (NaN, infinities, extreme integers, any id).

Properties: no exception escapes, each node keeps streaming and commanding afterwards, and the
counters account for the drops. Hypothesis is bounded (``max_examples``, no deadline) and
derandomized, so CI runs the same cases every time. Each test prints its tallies (``-s``).
"""

from __future__ import annotations

import contextlib
import math
import re
import select
import socket
import struct
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tools.simulated_mission import simulated_tracker_setup
from gcs.tracker import Link, TrackerNode
from protocol import signing
from protocol.codec import Codec
from protocol.dialect import mavlink_module
from protocol.messages import CooptrackMode
from protocol.signing import wall_clock_timestamp
from vehicle_sim.node import VehicleNode
from mission.scenario import load_scenario
from tests.support import CooptrackProcess, cue_file

MAV = mavlink_module()
KEY = bytes(range(7, 39))
FUZZ = settings(max_examples=150, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

VEHICLE_INPUT = ["COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "PARAM_REQUEST_READ", "PARAM_REQUEST_LIST",
                 "MISSION_ITEM_INT", "MISSION_COUNT", "MISSION_CLEAR_ALL", "MISSION_REQUEST_INT",
                 "MISSION_REQUEST_LIST", "TIMESYNC", "FILE_TRANSFER_PROTOCOL", "REQUEST_DATA_STREAM",
                 "HEARTBEAT", "SET_MODE"]
TEAM_INPUT = ["TARGET_ESTIMATE", "PATH_OPTIONS", "PATH_CLAIM", "GIMBAL_CLAIM", "CUSTODY_BID", "TRACKER_STATUS",
              "TARGET_DETECTION", "TARGET_TRUTH", "HEARTBEAT", "COMMAND_LONG"]
TELEMETRY_INPUT = ["GLOBAL_POSITION_INT", "ATTITUDE", "GIMBAL_DEVICE_ATTITUDE_STATUS", "TARGET_DETECTION",
                   "COMMAND_ACK", "HEARTBEAT"]


# ---------------------------------------------------------------- hostile frames
def _cls(name: str):
    return MAV.mavlink_map[getattr(MAV, f"MAVLINK_MSG_ID_{name}")]


_INT_RANGES = {"b": (-2**7, 2**7 - 1), "B": (0, 2**8 - 1), "h": (-2**15, 2**15 - 1), "H": (0, 2**16 - 1),
               "i": (-2**31, 2**31 - 1), "I": (0, 2**32 - 1), "q": (-2**63, 2**63 - 1), "Q": (0, 2**64 - 1)}
_ABSURD_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, 3.4e38, -3.4e38, 1e-45, 1e9, -1e9]


def _field(kind: str, count: int, overrides: dict) -> st.SearchStrategy:
    if kind in "cs":
        return st.binary(max_size=count)
    if kind in "fd":
        one = st.one_of(st.sampled_from(_ABSURD_FLOATS), st.floats(width=32 if kind == "f" else 64))
    else:
        lo, hi = _INT_RANGES[kind]
        one = st.one_of(st.sampled_from([lo, hi, 0, 1, hi // 2]), st.integers(lo, hi), *overrides.get(kind, []))
    return st.lists(one, min_size=count, max_size=count) if count > 1 else one


@st.composite
def absurd_payload(draw, name: str, target_system: int | None = None):
    """Payload bytes of message ``name`` with absurd field values (``target_system`` often ours)."""
    cls = _cls(name)
    values = []
    for field_name, kind, count in zip(cls.ordered_fieldnames, cls.native_format[1:].decode(), cls.lengths):
        if field_name == "target_system" and target_system is not None and draw(st.booleans()):
            values.append(target_system)
        elif field_name == "target_component" and target_system is not None and draw(st.booleans()):
            values.append(draw(st.sampled_from([0, 1])))
        else:
            value = draw(_field(kind, count, {}))
            values.extend(value if isinstance(value, list) else [value])
    return cls.unpacker.pack(*values)


class Framer:
    """Builds MAVLink 2 frames around any payload, with the right CRC, signed when a key is given."""

    def __init__(self, key: bytes | None = None, link_id: int = 3) -> None:
        self.key, self.link_id, self._last = key, link_id, 0

    def frame(self, name: str, payload: bytes, sysid: int, compid: int, seq: int = 0) -> bytes:
        cls = _cls(name)
        msg_id = cls.id
        header = bytes([0xFD, len(payload), 1 if self.key else 0, 0, seq & 255, sysid, compid,
                        msg_id & 255, (msg_id >> 8) & 255, msg_id >> 16])
        crc = MAV.x25crc(header[1:] + payload)
        crc.accumulate(bytes([cls.crc_extra]))
        frame = header + payload + struct.pack("<H", crc.crc)
        if self.key is None:
            return frame
        self._last = max(self._last + 1, wall_clock_timestamp())
        return signing.append_signature(self.key, frame, self.link_id, self._last)


def _mutate(draw, frame: bytes) -> bytes:
    how = draw(st.sampled_from(["flip", "truncate", "extend", "splice", "length"]))
    data = bytearray(frame)
    if how == "flip":
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
    elif how == "truncate":
        data = data[: draw(st.integers(0, len(data) - 1))]
    elif how == "extend":
        data += draw(st.binary(min_size=1, max_size=40))
    elif how == "splice":
        i = draw(st.integers(0, len(data)))
        data[i:i] = draw(st.binary(min_size=1, max_size=20))
    else:
        data[1] = draw(st.integers(0, 255))  # a lying payload length
    return bytes(data)


@st.composite
def hostile_datagram(draw, names: list[str], framer: Framer, sources: list[tuple[int, int]],
                     target_system: int | None = None):
    """(kind, bytes): random bytes, a well-formed frame with absurd fields, or a mutated one."""
    kind = draw(st.sampled_from(["random", "absurd", "absurd", "mutated", "unsigned", "several"]))
    if kind == "random":
        return kind, draw(st.one_of(st.binary(max_size=300), st.binary(max_size=60).map(lambda b: b"\xfd" + b)))
    name = draw(st.sampled_from(names))
    source = draw(st.one_of(st.sampled_from(sources), st.tuples(st.integers(0, 255), st.integers(0, 255))))
    payload = draw(absurd_payload(name, target_system))
    if kind == "unsigned":
        return kind, Framer().frame(name, payload, *source)
    frame = framer.frame(name, payload, *source, seq=draw(st.integers(0, 255)))
    if kind == "mutated":
        return kind, _mutate(draw, frame)
    if kind == "several":  # several frames in one datagram, one of them damaged
        other = framer.frame(name, draw(absurd_payload(name, target_system)), *source)
        return kind, frame + _mutate(draw, other) + frame
    return kind, frame


# ---------------------------------------------------------------- node APIs
@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


def _valid_mount_command(sysid: int):
    return MAV.MAVLink_command_long_message(sysid, 1, MAV.MAV_CMD_DO_MOUNT_CONTROL, 0, -45, 0, 30, 0, 0, 0, 2)


def test_vehicle_node_survives_hostile_frames(scenario):
    node = VehicleNode(2, scenario, 4, MAV)
    node.step(0.0)
    rx = Codec(200, 1)
    tally = {"datagrams": 0, "messages": 0}

    @FUZZ
    @given(hostile_datagram(VEHICLE_INPUT, Framer(), [(255, 190), (2, 191), (2, 1)], target_system=2))
    def feed(datagram):
        _, data = datagram
        tally["datagrams"] += 1
        for msg in rx.feed(data, end_of_packet=True):
            tally["messages"] += 1
            answers = node.handle(msg, node.time_s)
            for answer in answers:  # every answer must still be encodable
                Codec(2, 1).encode(answer)
        node.step(node.time_s + 0.1)

    feed()
    s = node.stats
    assert s.handler_errors == 0
    # every message was acted on, ignored or counted as malformed (a non-GCS heartbeat is both
    # handled and ignored, hence the inequality)
    assert s.messages_handled + s.not_for_us <= tally["messages"] <= (
        s.messages_handled + s.not_for_us + s.ignored + s.malformed)
    out = node.step(node.time_s + 2.0)
    assert "HEARTBEAT" in [m.get_type() for m in out]  # still streaming
    (ack,) = [a for a in node.handle(_valid_mount_command(2), node.time_s) if a.get_type() == "COMMAND_ACK"]
    assert ack.result == MAV.MAV_RESULT_ACCEPTED  # and still commanded
    print(f"\nvehicle node: {tally}, codec {_nonzero(rx.stats.as_dict())}, node {_nonzero(s.as_dict())}")


def _nonzero(d: dict) -> dict:
    return {k: v for k, v in d.items() if v}


class TrackerHarness:
    """A tracker node fed by a real simulated vehicle (as bytes), plus whatever the fuzz adds."""

    def __init__(self, scenario) -> None:
        self.vehicle = VehicleNode(1, scenario, 9, MAV)
        self.node = TrackerNode(simulated_tracker_setup(scenario, 9, 1, CooptrackMode.COOPERATIVE, MAV))
        self.v_tx, self.v_rx = Codec(1, 1), Codec(1, 191)
        self.t_s = 0.0
        self.sent: list = []

    def step(self, dt_s: float = 0.1) -> None:
        self.t_s += dt_s
        for msg in self.vehicle.step(self.t_s):
            for decoded in self.v_rx.feed(self.v_tx.encode(msg), end_of_packet=True):
                self.node.handle(decoded, Link.VEHICLE, self.t_s)
        out = self.node.tick(self.t_s)
        codec = Codec(1, 191)
        for o in out:
            codec.encode(o.message)  # everything it sends is encodable
            if o.link is Link.VEHICLE:
                for answer in self.vehicle.handle(o.message, self.t_s):
                    self.v_rx.feed(self.v_tx.encode(answer), end_of_packet=True)
        self.sent = out


def _tracker_fuzz(scenario, on_team_strategy):
    h = TrackerHarness(scenario)
    for _ in range(30):  # 3 s of normal operation first: tracks started, plans made
        h.step()
    team_rx, vehicle_rx = Codec(1, 191), Codec(1, 191)
    tally = {"datagrams": 0, "team_messages": 0, "vehicle_messages": 0}
    framer = Framer()

    @FUZZ
    @given(on_team_strategy, hostile_datagram(TEAM_INPUT, framer, [(2, 191), (3, 191), (1, 191)]),
           hostile_datagram(TELEMETRY_INPUT, framer, [(1, 1)]))
    def feed(on_team, team_datagram, vehicle_datagram):
        tally["datagrams"] += 1
        if on_team:
            for msg in team_rx.feed(team_datagram[1], end_of_packet=True):
                tally["team_messages"] += 1
                h.node.handle(msg, Link.TEAM, h.t_s)
        else:
            for msg in vehicle_rx.feed(vehicle_datagram[1], end_of_packet=True):
                tally["vehicle_messages"] += 1
                h.node.handle(msg, Link.VEHICLE, h.t_s)
        h.step()

    feed()
    kinds = set()
    for _ in range(20):  # 2 s more: it keeps ticking, sharing and commanding
        h.step()
        kinds |= {o.message.get_type() for o in h.sent}
    assert {"TRACKER_STATUS", "TARGET_ESTIMATE", "HEARTBEAT"} <= kinds
    estimates = [o.message for o in h.sent if o.message.get_type() == "TARGET_ESTIMATE"]
    assert all(math.isfinite(e.lat) and all(map(math.isfinite, e.covariance)) for e in estimates)
    c = h.node.counters
    print(f"\ntracker node: {tally}, counters {_nonzero(vars(c))}, team codec "
          f"{_nonzero(team_rx.stats.as_dict())}, vehicle codec {_nonzero(vehicle_rx.stats.as_dict())}")
    return h, tally


def test_tracker_node_survives_hostile_team_frames(scenario):
    h, tally = _tracker_fuzz(scenario, st.just(True))
    c = h.node.counters
    assert c.packets_received == tally["team_messages"] and c.rejected_implausible > 0


def test_tracker_node_survives_hostile_vehicle_frames(scenario):
    _, tally = _tracker_fuzz(scenario, st.just(False))
    assert tally["vehicle_messages"] > 50


def test_tracker_node_drops_non_finite_vehicle_attitude(scenario):
    h = TrackerHarness(scenario)
    for _ in range(30):
        h.step()
    bad = MAV.MAVLink_attitude_message(2**32 - 1, math.inf, 0.0, 0.0, 0.0, 0.0, 0.0)
    (msg,) = Codec(1, 191).feed(Codec(1, 1).encode(bad), end_of_packet=True)
    h.node.handle(msg, Link.VEHICLE, h.t_s)
    for _ in range(30):
        h.step()
    assert h.node.counters.rejected_implausible >= 1
    statuses = [o.message for o in h.node.tick(h.t_s + 1.0) if o.message.get_type() == "TRACKER_STATUS"]
    assert statuses and all(s.vehicle_ok for s in statuses)


# ---------------------------------------------------------------- real processes, real UDP ports
Process = CooptrackProcess


class Udp:
    def __init__(self, codec: Codec | None = None) -> None:
        self.codec = codec or Codec(250, 1)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.port = self.sock.getsockname()[1]
        self.last_sender: tuple[str, int] | None = None

    def send(self, data: bytes, port: int) -> None:
        self.sock.sendto(data, ("127.0.0.1", port))

    def wait_for(self, predicate, timeout_s: float = 20.0):
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            ready, _, _ = select.select([self.sock], [], [], remaining)
            if not ready:
                break
            data, self.last_sender = self.sock.recvfrom(65535)
            for msg in self.codec.feed(data, end_of_packet=True):
                if predicate(msg):
                    return msg
        raise AssertionError("expected message not received")

    def drain(self) -> None:
        self.sock.setblocking(False)
        try:
            while True:
                self.sock.recvfrom(65535)
        except BlockingIOError:
            pass
        finally:
            self.sock.setblocking(True)

    def close(self) -> None:
        self.sock.close()


def _from(sysid: int, compid: int, kind: str):
    return lambda m: m.get_type() == kind and (m.get_srcSystem(), m.get_srcComponent()) == (sysid, compid)


@pytest.mark.slow
def test_vehicle_process_survives_hostile_datagrams(tmp_path):
    vehicle = Process(tmp_path, "vehicle", "-v", "vehicle", "--sysid", "2", "--listen", "127.0.0.1:0",
                      "--speedup", "4")
    fuzzer, gcs = Udp(), Udp()
    tally: dict[str, int] = {}
    try:
        @FUZZ
        @given(hostile_datagram(VEHICLE_INPUT, Framer(), [(255, 190), (2, 191), (2, 1)], target_system=2))
        def send(datagram):
            kind, data = datagram
            tally[kind] = tally.get(kind, 0) + 1
            fuzzer.send(data, vehicle.port)

        send()
        time.sleep(0.5)
        gcs.send(Codec(255, 190).encode(MAV.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)), vehicle.port)
        assert gcs.wait_for(_from(2, 1, "HEARTBEAT"))  # still streaming
        gcs.send(Codec(255, 190).encode(_valid_mount_command(2)), vehicle.port)
        assert gcs.wait_for(_from(2, 1, "COMMAND_ACK")).result == MAV.MAV_RESULT_ACCEPTED  # still obeying
        assert vehicle.proc.poll() is None
    finally:
        assert vehicle.stop() == 0
        fuzzer.close()
        gcs.close()
    node, codec = vehicle.final_stats("; node"), vehicle.final_stats("; codec")
    assert node["handler_errors"] == 0
    assert codec["bad_crc"] + codec["malformed"] + codec["unknown_id"] > 0 and node["not_for_us"] > 0
    print(f"\nvehicle process: sent {sum(tally.values())} datagrams {tally}; codec {_nonzero(codec)}; "
          f"node {_nonzero(node)}")


@pytest.mark.slow
def test_tracker_process_survives_hostile_datagrams(tmp_path):
    key_file = tmp_path / "team.key"
    key_file.write_bytes(KEY)
    fake_vehicle, monitor, team_fuzzer = Udp(), Udp(), Udp()
    tracker = Process(tmp_path, "tracker", "-v", "tracker", "--sysid", "1",
                      "--vehicle", f"127.0.0.1:{fake_vehicle.port}", "--speedup", "4",
                      "--key-file", str(key_file), "--monitor", f"127.0.0.1:{monitor.port}",
                      "--cue", str(cue_file(tmp_path)))
    started = time.monotonic()
    telemetry = Codec(1, 1)
    origin = load_scenario().origin

    def send_telemetry(port: int) -> None:
        """The fake vehicle: hovering at the origin, its clock 4x the wall clock."""
        ms = int((time.monotonic() - started) * 4000)
        for msg in (MAV.MAVLink_heartbeat_message(1, 3, 217, 15, 4, 3),
                    MAV.MAVLink_global_position_int_message(ms, round(origin.lat_deg * 1e7),
                                                            round(origin.lon_deg * 1e7), 0, 100_000,
                                                            0, 0, 0, 0),
                    MAV.MAVLink_attitude_message(ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                    MAV.MAVLink_gimbal_device_attitude_status_message(
                        0, 0, ms, MAV.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME, [0.7071068, 0.0, -0.7071068, 0.0],
                        0.0, 0.0, 0.0, 0, 0.0, 0.0, 1)):
            fake_vehicle.send(telemetry.encode(msg), port)

    tally: dict[str, int] = {}
    try:
        fake_vehicle.wait_for(_from(1, 191, "HEARTBEAT"))
        vehicle_link_port = fake_vehicle.last_sender[1]  # where the tracker listens for its vehicle
        send_telemetry(vehicle_link_port)
        monitor.wait_for(_from(1, 191, "TRACKER_STATUS"))
        team = Framer(KEY)  # signed with the team key: absurd content reaches the node

        @FUZZ
        @given(st.booleans(), hostile_datagram(TEAM_INPUT, team, [(2, 191), (3, 191), (1, 191)]),
               hostile_datagram(TELEMETRY_INPUT, Framer(), [(1, 1)]))
        def send(on_team, team_datagram, vehicle_datagram):
            kind, data = team_datagram if on_team else vehicle_datagram
            key = ("team " if on_team else "vehicle ") + kind
            tally[key] = tally.get(key, 0) + 1
            team_fuzzer.send(data, tracker.port) if on_team else fake_vehicle.send(data, vehicle_link_port)
            send_telemetry(vehicle_link_port)

        send()
        monitor.drain()
        fake_vehicle.drain()
        def while_flying(udp: Udp, predicate, timeout_s: float = 20.0):
            """Wait for a message while the fake vehicle keeps sending telemetry (a tracker slowed
            down by a loaded machine must not see its vehicle fall silent meanwhile)."""
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                send_telemetry(vehicle_link_port)
                with contextlib.suppress(AssertionError):
                    return udp.wait_for(predicate, timeout_s=0.25)
            raise AssertionError("expected message not received")

        # afterwards: a well-behaved vehicle
        status = while_flying(monitor, lambda m: _from(1, 191, "TRACKER_STATUS")(m) and m.vehicle_ok == 1)
        assert while_flying(fake_vehicle, lambda m: m.get_srcSystem() == 1 and m.get_type() in
                            ("COMMAND_LONG", "COMMAND_INT"))  # still commanding its vehicle
        assert status.rejected_signature > 0 and status.rejected_malformed > 0
        assert status.rejected_implausible > 0
        assert tracker.proc.poll() is None
    finally:
        assert tracker.stop() == 0
        for sock in (fake_vehicle, monitor, team_fuzzer):
            sock.close()
    team_codec, vehicle_codec = tracker.final_stats("team codec"), tracker.final_stats("vehicle codec")
    node_errors = re.search(r"(\d+) errors in the tracker node", tracker.stderr_path.read_text())
    print(f"\ntracker process: sent {sum(tally.values())} datagrams {dict(sorted(tally.items()))}; "
          f"TRACKER_STATUS received {status.packets_received}, rejected_signature "
          f"{status.rejected_signature}, rejected_malformed {status.rejected_malformed}, "
          f"rejected_implausible {status.rejected_implausible}; team codec {_nonzero(team_codec)}; "
          f"vehicle codec {_nonzero(vehicle_codec)}; node errors caught by the runner: "
          f"{node_errors.group(1) if node_errors else 0}")
