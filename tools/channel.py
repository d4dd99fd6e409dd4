"""A lossy radio for the team link: packet loss, latency with jitter, and a communication range.

:class:`RadioChannel` implements :class:`protocol.bus.ChannelModel`, so the lockstep team bus
(:class:`protocol.bus.Bus`) and the live relay of ``cooptrack run`` apply the same model. Each
packet copy from ``src`` to ``dst`` sent at ``t`` is, independently of every other copy:

* lost if the two UAVs are farther apart than ``range_m`` at ``t`` (3-D distance between the
  positions returned by ``position_of``; an endpoint whose position is unknown is never cut);
* otherwise lost with probability ``loss_probability`` (Bernoulli: lost iff ``u < p`` with
  ``u ~ U[0, 1)``);
* otherwise delivered once at ``t + latency_s + jitter``, ``jitter ~ U[0, jitter_s)``.

So the delay lies in ``[latency_s, latency_s + jitter_s)`` with mean ``latency_s + jitter_s / 2``.
Jitter larger than the send interval reorders packets, as a real radio can; the receivers must cope.

Both draws ``u`` and ``jitter`` are made for every copy, whatever its fate, so the random stream
does not depend on the geometry or on ``p``: with the same generator seed the copies lost at
``p = 0.1`` are a subset of those lost at ``p = 0.3`` (common random numbers, which make a loss
sweep compare like with like). Runners seed the generator with ``default_rng([seed, CHANNEL_STREAM])``.

:class:`DelayLine` is the small time-ordered queue a real-time relay needs to hold delayed packets.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

CHANNEL_STREAM = 5
"""Random stream of the team channel: ``numpy.random.default_rng([seed, CHANNEL_STREAM])``."""

PositionOf = Callable[[str, float], "np.ndarray | None"]
"""``position_of(endpoint, t_s) -> (3,) NED position (m)`` of that endpoint's UAV, or None if unknown."""

ChannelSpec = tuple[float, float, float, float]
"""``(loss_probability, latency_s, jitter_s, range_m)``; ``range_m = inf`` means no range limit."""


class ChannelConfigError(ValueError):
    """A channel parameter is out of range (the message names it and says what is allowed)."""


class RadioChannel:
    """Independent loss, latency + uniform jitter, and a range cut-off (see the module docstring).

    Args:
        loss_probability: p, probability in [0, 1] that a copy in range is lost.
        latency_s: fixed part of the delay (s), finite and >= 0.
        jitter_s: width of the uniform random part of the delay (s), finite and >= 0.
        range_m: maximum distance (m) between sender and receiver, > 0; ``math.inf`` for none.
        rng: the channel's own random generator.
        position_of: ``(endpoint, t_s) -> (3,) NED m or None``; required when ``range_m`` is finite.

    Counters (copies): ``offered``, ``lost_random``, ``lost_range``, ``delivered``.
    """

    def __init__(
        self,
        loss_probability: float,
        latency_s: float,
        jitter_s: float,
        range_m: float,
        rng: np.random.Generator,
        position_of: PositionOf | None = None,
    ) -> None:
        self.loss_probability = _check(float(loss_probability), "loss_probability",
                                       0.0 <= loss_probability <= 1.0, "a probability in [0, 1]")
        self.latency_s = _check(float(latency_s), "latency_s",
                                math.isfinite(latency_s) and latency_s >= 0, "finite and >= 0 s")
        self.jitter_s = _check(float(jitter_s), "jitter_s",
                               math.isfinite(jitter_s) and jitter_s >= 0, "finite and >= 0 s")
        self.range_m = _check(float(range_m), "range_m", range_m > 0, "> 0 m (inf for no limit)")
        if not isinstance(rng, np.random.Generator):
            raise ChannelConfigError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if math.isfinite(self.range_m) and position_of is None:
            raise ChannelConfigError(
                f"range_m = {self.range_m} m needs position_of(endpoint, t_s) to know where the UAVs are")
        self.rng = rng
        self.position_of = position_of
        self.offered = self.lost_random = self.lost_range = self.delivered = 0

    def transmit(self, src: str, dst: str, t_s: float, packet: bytes) -> list[float]:
        """Delivery times of one copy (``[]`` = lost); see the module docstring for the model."""
        self.offered += 1
        u, jitter = self.rng.random(2)  # both drawn for every copy: see "common random numbers"
        if self._out_of_range(src, dst, t_s):
            self.lost_range += 1
            return []
        if u < self.loss_probability:
            self.lost_random += 1
            return []
        self.delivered += 1
        return [t_s + self.latency_s + jitter * self.jitter_s]

    def _out_of_range(self, src: str, dst: str, t_s: float) -> bool:
        if not math.isfinite(self.range_m) or self.position_of is None:
            return False
        a, b = self.position_of(src, t_s), self.position_of(dst, t_s)
        if a is None or b is None:
            return False
        return float(np.linalg.norm(np.asarray(a, float) - np.asarray(b, float))) > self.range_m

    def stats(self) -> dict[str, int]:
        """The counters as a dict (for run records and logs)."""
        return {"offered": self.offered, "lost_random": self.lost_random,
                "lost_range": self.lost_range, "delivered": self.delivered}


def _check(value: float, name: str, ok: bool, allowed: str) -> float:
    if not ok or math.isnan(value):
        raise ChannelConfigError(f"{name} must be {allowed}, got {value}")
    return value


def is_perfect(spec: ChannelSpec | None) -> bool:
    """True if ``spec`` is None or describes a perfect link (no loss, no delay, no range limit)."""
    return spec is None or (spec[0] == 0 and spec[1] == 0 and spec[2] == 0 and math.isinf(spec[3]))


def channel_from_spec(spec: Sequence[float], seed: int, position_of: PositionOf | None = None) -> RadioChannel:
    """A :class:`RadioChannel` from ``(loss, latency_s, jitter_s, range_m)`` seeded for run ``seed``."""
    if len(spec) != 4:
        raise ChannelConfigError(f"a channel spec is (loss, latency_s, jitter_s, range_m), got {tuple(spec)!r}")
    loss, latency_s, jitter_s, range_m = (float(v) for v in spec)
    rng = np.random.default_rng([int(seed), CHANNEL_STREAM])
    return RadioChannel(loss, latency_s, jitter_s, range_m, rng, position_of)


class DelayLine:
    """Items waiting for their delivery time: ``push(t_s, item)``, ``pop_due(t_s)``.

    Equal times come out in push order. No clock: the caller passes time.
    """

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, Any]] = []
        self._seq = 0

    def push(self, t_s: float, item: Any) -> None:
        heapq.heappush(self._heap, (float(t_s), self._seq, item))
        self._seq += 1

    def pop_due(self, t_s: float) -> list[Any]:
        """Every item due at or before ``t_s``, in (time, push) order."""
        out = []
        while self._heap and self._heap[0][0] <= t_s:
            out.append(heapq.heappop(self._heap)[2])
        return out

    def next_due(self) -> float | None:
        """Earliest pending time, or None if empty."""
        return self._heap[0][0] if self._heap else None

    def __len__(self) -> int:
        return len(self._heap)
