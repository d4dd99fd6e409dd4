"""The lossy team radio (tools.channel): statistics, range, determinism, validation, delay line."""

import math

import numpy as np
import pytest
from scipy import stats

from protocol.bus import Bus
from tools.channel import (
    ChannelConfigError,
    DelayLine,
    RadioChannel,
    channel_from_spec,
    is_perfect,
)

N = 20_000


def _channel(loss=0.0, latency_s=0.0, jitter_s=0.0, range_m=math.inf, seed=3, position_of=None):
    return RadioChannel(loss, latency_s, jitter_s, range_m, np.random.default_rng([seed, 5]), position_of)


@pytest.mark.parametrize("p", [0.0, 0.1, 0.3, 0.5, 1.0])
def test_loss_fraction_is_within_binomial_bounds(p):
    channel = _channel(loss=p)
    lost = sum(not channel.transmit("t1", "t2", 0.0, b"x") for _ in range(N))
    # 99.9 % two-sided binomial interval for N independent copies (exact at p = 0 and 1).
    low, high = stats.binom.interval(0.999, N, p)
    assert low <= lost <= high
    assert channel.lost_random == lost and channel.delivered == N - lost and channel.offered == N


def test_delay_lies_in_latency_plus_jitter_and_is_uniform():
    channel = _channel(latency_s=0.05, jitter_s=0.2)
    delays = np.array([channel.transmit("t1", "t2", 10.0, b"x")[0] - 10.0 for _ in range(N)])
    assert delays.min() >= 0.05 and delays.max() < 0.25
    # U[0.05, 0.25): mean 0.15, sd 0.2 / sqrt(12); KS against the uniform law.
    assert abs(delays.mean() - 0.15) < 4 * 0.2 / math.sqrt(12 * N)
    assert stats.kstest(delays, "uniform", args=(0.05, 0.2)).pvalue > 0.001


def test_no_jitter_means_a_fixed_delay_and_no_reordering():
    channel = _channel(latency_s=0.1)
    assert [channel.transmit("t1", "t2", t, b"x") for t in (0.0, 0.1)] == [[0.1], [0.2]]


def test_jitter_can_reorder_packets_on_the_bus():
    bus = Bus(_channel(jitter_s=1.0))
    for name in ("t1", "t2"):
        bus.add_endpoint(name)
    for i in range(50):
        bus.send("t1", "t2", bytes([i]), i * 0.1)
    order = [d.packet[0] for d in bus.receive("t2", 100.0)]
    assert sorted(order) == list(range(50)) and order != list(range(50))


def test_range_cuts_off_far_apart_uavs():
    positions = {"t1": np.array([0.0, 0.0, -100.0]), "t2": np.array([300.0, 400.0, -100.0])}  # 500 m
    channel = _channel(range_m=499.0, position_of=lambda name, t: positions[name])
    assert all(channel.transmit("t1", "t2", 0.0, b"x") == [] for _ in range(100))
    assert channel.lost_range == 100 and channel.lost_random == 0
    channel = _channel(range_m=501.0, position_of=lambda name, t: positions[name])
    assert all(channel.transmit("t2", "t1", 0.0, b"x") == [0.0] for _ in range(100))


def test_range_depends_on_the_time_of_sending():
    # t2 flies away east at 10 m/s from t1: in range (1000 m) until t = 100 s.
    def position_of(name, t):
        return np.array([0.0, 10.0 * t if name == "t2" else 0.0, -100.0])

    channel = _channel(range_m=1000.0, position_of=position_of)
    assert [bool(channel.transmit("t1", "t2", t, b"x")) for t in (0.0, 99.0, 101.0, 200.0)] == [
        True, True, False, False]


def test_unknown_position_is_never_cut():
    channel = _channel(range_m=1.0, position_of=lambda name, t: None)
    assert channel.transmit("t1", "t2", 0.0, b"x") == [0.0]


def test_same_seed_same_fates_and_losses_nest_across_p():
    fates = {}
    for p in (0.1, 0.3):
        channel = _channel(loss=p, jitter_s=0.1, seed=9)
        fates[p] = [channel.transmit("t1", "t2", 0.0, b"x") for _ in range(2000)]
    again = _channel(loss=0.1, jitter_s=0.1, seed=9)
    assert fates[0.1] == [again.transmit("t1", "t2", 0.0, b"x") for _ in range(2000)]
    # common random numbers: every copy lost at p = 0.1 is lost at p = 0.3, and delays agree
    for low, high in zip(fates[0.1], fates[0.3]):
        assert high == [] or high == low
        assert low != [] or high == []


def test_channel_from_spec_seeds_per_run():
    a = channel_from_spec((0.5, 0.0, 0.0, math.inf), 1)
    b = channel_from_spec((0.5, 0.0, 0.0, math.inf), 1)
    c = channel_from_spec((0.5, 0.0, 0.0, math.inf), 2)
    draw = [lambda ch=ch: [bool(ch.transmit("t1", "t2", 0.0, b"")) for _ in range(64)] for ch in (a, b, c)]
    first, second, third = (d() for d in draw)
    assert first == second and first != third


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ((1.5, 0, 0, math.inf), "loss_probability"),
        ((-0.1, 0, 0, math.inf), "loss_probability"),
        ((math.nan, 0, 0, math.inf), "loss_probability"),
        ((0, -1, 0, math.inf), "latency_s"),
        ((0, math.inf, 0, math.inf), "latency_s"),
        ((0, 0, -0.01, math.inf), "jitter_s"),
        ((0, 0, 0, 0.0), "range_m"),
        ((0, 0, 0, math.nan), "range_m"),
        ((0, 0, 0), "channel spec"),
    ],
)
def test_bad_parameters_are_refused_with_their_name(spec, match):
    with pytest.raises(ChannelConfigError, match=match):
        channel_from_spec(spec, 1, position_of=lambda name, t: None)


def test_a_finite_range_needs_positions():
    with pytest.raises(ChannelConfigError, match="position_of"):
        channel_from_spec((0, 0, 0, 500.0), 1)


def test_a_generator_is_required():
    with pytest.raises(ChannelConfigError, match="Generator"):
        RadioChannel(0.1, 0, 0, math.inf, rng=42)


def test_is_perfect():
    assert is_perfect(None) and is_perfect((0, 0, 0, math.inf))
    assert not is_perfect((0, 0.01, 0, math.inf)) and not is_perfect((0, 0, 0, 1e4))


def test_delay_line_pops_in_time_then_push_order():
    line = DelayLine()
    for t, item in [(0.3, "c"), (0.1, "a"), (0.3, "d"), (0.2, "b")]:
        line.push(t, item)
    assert line.next_due() == 0.1 and len(line) == 4
    assert line.pop_due(0.05) == []
    assert line.pop_due(0.3) == ["a", "b", "c", "d"]
    assert line.next_due() is None and len(line) == 0
