"""In-memory bus: deterministic order, broadcast, channel hook, real bytes end to end."""

from __future__ import annotations

import pytest

from protocol.bus import BROADCAST, Bus, Delivery, PerfectChannel
from protocol.codec import Codec
from protocol.dialect import mavlink_module

MOD = mavlink_module()


def _bus(*names, channel=None) -> Bus:
    bus = Bus(channel)
    for name in names:
        bus.add_endpoint(name)
    return bus


class ScriptedChannel:
    """Deterministic test channel: per (src, dst) a latency, drops and duplicates by packet."""

    def __init__(self, latency=None, drop=(), duplicate=()):
        self.latency = latency or {}
        self.drop, self.duplicate = set(drop), set(duplicate)
        self.calls: list[tuple[str, str, float, bytes]] = []

    def transmit(self, src, dst, t_s, packet):
        self.calls.append((src, dst, t_s, packet))
        if packet in self.drop or (src, dst) in self.drop:
            return []
        t = t_s + self.latency.get((src, dst), 0.0)
        return [t, t + 0.5] if packet in self.duplicate else [t]


def test_delivery_order_is_time_then_send_order():
    chan = ScriptedChannel(latency={("a", "c"): 0.2})
    bus = _bus("a", "b", "c", channel=chan)
    bus.send("a", "c", b"1", 0.0)  # arrives 0.2
    bus.send("b", "c", b"2", 0.1)  # arrives 0.1
    bus.send("a", "c", b"3", 0.1)  # arrives 0.3
    bus.send("b", "c", b"4", 0.2)  # arrives 0.2, sent after "1"
    assert bus.receive("c", 0.15) == [Delivery(0.1, (1, 2, 0), "b", "c", b"2", 0.1)]
    assert [d.packet for d in bus.receive("c", 1.0)] == [b"1", b"4", b"3"]
    assert bus.pending() == 0


def test_equal_times_keep_send_order_for_many_packets():
    bus = _bus("a", "b")
    for i in range(50):
        bus.send("a", "b", bytes([i]), 1.0)
    assert [d.packet[0] for d in bus.receive("b", 1.0)] == list(range(50))


def test_broadcast_reaches_every_other_endpoint_in_registration_order():
    bus = _bus("t1", "t2", "t3", "t4")
    assert bus.send("t2", BROADCAST, b"x", 0.0) == 3
    delivered = bus.deliver_until(0.0)
    assert [d.dst for d in delivered] == ["t1", "t3", "t4"]
    assert all(d.src == "t2" and d.packet == b"x" for d in delivered)


def test_nothing_is_delivered_early():
    bus = _bus("a", "b", channel=PerfectChannel(latency_s=0.05))
    bus.send("a", "b", b"p", 1.0)
    assert bus.receive("b", 1.049) == [] and bus.next_delivery_time() == pytest.approx(1.05)
    assert [d.t_s for d in bus.receive("b", 1.05)] == [pytest.approx(1.05)]
    assert bus.next_delivery_time() is None


def test_channel_hook_drops_and_duplicates():
    chan = ScriptedChannel(drop={("a", "c"), b"lost"}, duplicate={b"twice"})
    bus = _bus("a", "b", "c", channel=chan)
    bus.send("a", BROADCAST, b"hello", 0.0)
    bus.send("a", "b", b"lost", 0.0)
    bus.send("a", "b", b"twice", 0.0)
    assert [d.packet for d in bus.receive("b", 10.0)] == [b"hello", b"twice", b"twice"]
    assert bus.receive("c", 10.0) == []
    assert (bus.sent, bus.lost, bus.delivered) == (4, 2, 3)
    assert [(c[0], c[1]) for c in chan.calls] == [("a", "b"), ("a", "c"), ("a", "b"), ("a", "b")]


def test_channel_cannot_deliver_into_the_past():
    class Backwards:
        def transmit(self, src, dst, t_s, packet):
            return [t_s - 1.0]

    bus = _bus("a", "b", channel=Backwards())
    with pytest.raises(ValueError, match="before send time"):
        bus.send("a", "b", b"p", 5.0)


def test_endpoint_errors():
    bus = _bus("a")
    with pytest.raises(ValueError):
        bus.add_endpoint("a")
    with pytest.raises(ValueError):
        bus.add_endpoint(BROADCAST)
    with pytest.raises(KeyError, match="unknown bus endpoint"):
        bus.send("a", "nobody", b"p", 0.0)
    with pytest.raises(KeyError):
        bus.receive("nobody", 0.0)


def test_real_signed_mavlink_bytes_through_the_bus(signed_codec):
    bus = _bus("uav1", "tracker1", "tracker2")
    codecs = {name: signed_codec(i + 1) for i, name in enumerate(bus.endpoints)}
    msg = MOD.MAVLink_target_detection_message(1000, 1, 4, 10.0, -5.0, 0)
    bus.send("uav1", BROADCAST, codecs["uav1"].encode(msg), 0.0)
    for name in ("tracker1", "tracker2"):
        got = [m for d in bus.receive(name, 0.0) for m in codecs[name].feed(d.packet, end_of_packet=True)]
        assert [(m.get_type(), m.target_id, m.get_signed()) for m in got] == [("TARGET_DETECTION", 4, True)]


def test_two_identical_runs_are_identical():
    def run():
        chan = ScriptedChannel(latency={("a", "b"): 0.3, ("c", "b"): 0.1})
        bus = _bus("a", "b", "c", channel=chan)
        codec_a, codec_c = Codec(1, 1), Codec(3, 1)
        for k in range(10):
            bus.send("a", "b", codec_a.encode(MOD.MAVLink_target_detection_message(k, k, 1, 0.0, 0.0, 0)), k * 0.1)
            bus.send("c", BROADCAST, codec_c.encode(MOD.MAVLink_target_detection_message(k, k, 2, 0.0, 0.0, 0)), k * 0.1)
        return [(d.t_s, d.src, d.dst, d.packet) for d in bus.deliver_until(100.0)]

    assert run() == run()


def test_the_bus_builds_deliveries_as_the_constructor_does():
    args = (0.25, (3, 1, 0), "t1", "t2", b"\xfd\x01", 0.125)
    fast, reference = Delivery._of(*args), Delivery(*args)
    assert list(vars(fast).items()) == list(vars(reference).items())
    assert fast == reference and hash(fast) == hash(reference) and repr(fast) == repr(reference)
    assert not fast < reference and fast < Delivery(0.25, (3, 2, 0), "t1", "t3", b"", 0.125)
    with pytest.raises(AttributeError):
        fast.t_s = 1.0  # still frozen


class _DelegatingChannel:
    """A PerfectChannel behind another type: the bus takes its general per-copy path."""

    def __init__(self, latency_s=0.0):
        self.inner = PerfectChannel(latency_s)

    def transmit(self, src, dst, t_s, packet):
        return self.inner.transmit(src, dst, t_s, packet)


def _outcome(bus, action):
    try:
        result = action(bus)
    except (ValueError, KeyError) as exc:
        result = (type(exc), str(exc))
    return result, bus.sent, bus.lost, bus.delivered, bus.pending()


@pytest.mark.parametrize("latency_s", [0.0, 0.05, 1e300])
def test_the_perfect_channel_path_matches_the_general_path(latency_s):
    """Deliveries, their order, the counters and the errors (times that are not finite, unknown
    endpoints, a broadcast with nobody to hear it) are those of the per-copy channel loop."""
    sends = [("a", "b", 0.0), ("b", BROADCAST, 0.1), ("c", BROADCAST, 0.1), ("a", "c", 0.0),
             ("a", "b", float("nan")), ("b", BROADCAST, float("inf")), ("a", "x", 1.0), ("x", "a", 1.0),
             ("a", "b", 2), ("c", "a", 1e308)]
    buses = [_bus("a", "b", "c", channel=PerfectChannel(latency_s)), _bus("a", "b", "c", channel=_DelegatingChannel(latency_s))]
    lonely = [_bus("a", channel=PerfectChannel(latency_s)), _bus("a", channel=_DelegatingChannel(latency_s))]
    assert _outcome(lonely[0], lambda b: b.send("a", BROADCAST, b"p", float("nan"))) == \
        _outcome(lonely[1], lambda b: b.send("a", BROADCAST, b"p", float("nan")))
    for k, (src, dst, t_s) in enumerate(sends):
        fast, general = (_outcome(bus, lambda b: b.send(src, dst, bytearray([k]), t_s)) for bus in buses)
        assert fast == general
    assert buses[0].pending() > 0
    for t_s in (0.0, 0.1, float("nan"), 5.0, float("inf")):
        for endpoint in ("a", "b", "c", "x"):
            fast, general = (_outcome(bus, lambda b: [[(k, type(v), v) for k, v in vars(d).items()]
                                                      for d in b.receive(endpoint, t_s)]) for bus in buses)
            assert fast == general
    assert buses[0].pending() == buses[1].pending() == 0
