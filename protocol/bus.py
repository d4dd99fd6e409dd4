"""In-memory packet bus for lockstep runs: real encoded MAVLink bytes, simulated time.

Endpoints are names (e.g. ``"uav1"``, ``"tracker1"``). ``send(src, dst, packet, t_s)`` asks the
:class:`ChannelModel` when (and whether) each copy arrives; ``receive(endpoint, t_s)`` and
``deliver_until(t_s)`` return everything due by ``t_s`` in a fully deterministic order::

    key = (delivery time, send order, destination registration order, copy index)

so equal-time deliveries come out in the order they were sent. ``dst=BROADCAST`` sends to every
other endpoint. The bus never decodes: each endpoint feeds the bytes to its own
:class:`protocol.codec.Codec` (with ``end_of_packet=True``), so framing, signing and tlogs are
exercised exactly as on UDP. No clocks; time is whatever the runner passes.
"""

from __future__ import annotations

import heapq
import logging
import math
from dataclasses import dataclass, field
from typing import Protocol

logger = logging.getLogger(__name__)

BROADCAST = "*"


class ChannelModel(Protocol):
    """Decides the fate of one packet copy from ``src`` to ``dst`` sent at ``t_s``.

    Returns the delivery times (s, each >= ``t_s``): ``[]`` means lost, two entries mean a
    duplicate. Implementations that are random must take their ``numpy.random.Generator`` at
    construction so a run stays deterministic for a seed.
    """

    def transmit(self, src: str, dst: str, t_s: float, packet: bytes) -> list[float]: ...


@dataclass(frozen=True)
class PerfectChannel:
    """Every packet arrives once, ``latency_s`` after it was sent (default: same instant)."""

    latency_s: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.latency_s) and self.latency_s >= 0):
            raise ValueError(f"latency_s must be finite and >= 0, got {self.latency_s}")

    def transmit(self, src: str, dst: str, t_s: float, packet: bytes) -> list[float]:
        return [t_s + self.latency_s]


@dataclass(frozen=True, order=True)
class Delivery:
    """One packet copy arriving at ``dst`` at ``t_s`` (sent by ``src`` at ``sent_s``)."""

    t_s: float
    order: tuple[int, int, int] = field(repr=False)  # (send seq, dst index, copy index)
    src: str = field(compare=False)
    dst: str = field(compare=False)
    packet: bytes = field(compare=False, repr=False)
    sent_s: float = field(compare=False)

    @classmethod
    def _of(cls, t_s: float, order: tuple[int, int, int], src: str, dst: str, packet: bytes,
            sent_s: float) -> Delivery:
        """``Delivery(t_s, order, src, dst, packet, sent_s)``, its fields set as the generated
        ``__init__`` sets them (it only assigns) without a frozen ``__setattr__`` per field."""
        delivery = object.__new__(cls)
        vars(delivery).update(t_s=t_s, order=order, src=src, dst=dst, packet=packet, sent_s=sent_s)
        return delivery


def _check_delivery_time(t_deliver: float, t_s: float) -> None:
    """ValueError unless a channel's delivery time is finite and not before the send time."""
    if not (math.isfinite(t_deliver) and t_deliver >= t_s):
        raise ValueError(f"channel returned delivery time {t_deliver} before send time {t_s}")


class Bus:
    """Deterministic in-memory bus between named endpoints."""

    def __init__(self, channel: ChannelModel | None = None):
        self.channel: ChannelModel = channel if channel is not None else PerfectChannel()
        self._index: dict[str, int] = {}
        # per endpoint, a heap of (t_s, order, delivery): the Delivery's own sort key, as a
        # tuple that heapq compares in C rather than through the dataclass's generated __lt__
        self._queues: dict[str, list[tuple[float, tuple[int, int, int], Delivery]]] = {}
        self._send_seq = 0
        self.sent = 0  #: packet copies offered to the channel
        self.lost = 0  #: copies the channel dropped
        self.delivered = 0  #: copies handed to receivers

    def add_endpoint(self, name: str) -> None:
        """Register an endpoint; names must be unique and not ``"*"``."""
        if not name or name == BROADCAST:
            raise ValueError(f"invalid endpoint name {name!r}")
        if name in self._index:
            raise ValueError(f"endpoint {name!r} already exists")
        self._index[name] = len(self._index)
        self._queues[name] = []

    @property
    def endpoints(self) -> list[str]:
        """Endpoint names in registration order."""
        return list(self._index)

    def send(self, src: str, dst: str, packet: bytes, t_s: float) -> int:
        """Offer ``packet`` from ``src`` to ``dst`` (or ``BROADCAST``) at time ``t_s``.

        Returns the number of copies scheduled for delivery. Raises ``KeyError`` for an unknown
        endpoint and ``ValueError`` if the channel returns a time before ``t_s``.
        """
        index = self._index
        if src not in index:
            self._require(src)
        if dst == BROADCAST:
            targets = [name for name in index if name != src]
        else:
            if dst not in index:
                self._require(dst)
            targets = [dst]
        seq = self._send_seq
        self._send_seq = seq + 1
        packet = bytes(packet)
        if type(self.channel) is PerfectChannel:
            return self._send_perfect(src, targets, packet, t_s, seq)
        scheduled = 0
        for dst_name in targets:
            self.sent += 1
            times = self.channel.transmit(src, dst_name, t_s, packet)
            if not times:
                self.lost += 1
                continue
            for copy, t_deliver in enumerate(times):
                self._schedule(src, dst_name, packet, t_s, t_deliver, (seq, index[dst_name], copy))
                scheduled += 1
        return scheduled

    def _send_perfect(self, src: str, targets: list[str], packet: bytes, t_s: float, seq: int) -> int:
        """:meth:`send` over a :class:`PerfectChannel`: one copy per target, all due at the
        ``t_s + latency_s`` its ``transmit`` returns, checked once; the same counts."""
        if not targets:
            return 0
        self.sent += 1  # the first copy is counted before its time is checked, as in send
        t_deliver = t_s + self.channel.latency_s
        _check_delivery_time(t_deliver, t_s)
        t_deliver = float(t_deliver)
        index, queues = self._index, self._queues
        for dst_name in targets:
            order = (seq, index[dst_name], 0)
            delivery = Delivery._of(t_deliver, order, src, dst_name, packet, t_s)
            heapq.heappush(queues[dst_name], (t_deliver, order, delivery))
        self.sent += len(targets) - 1
        return len(targets)

    def _schedule(self, src: str, dst: str, packet: bytes, t_s: float, t_deliver: float,
                  order: tuple[int, int, int]) -> None:
        """Queue one copy due at ``t_deliver`` (checked by :func:`_check_delivery_time`)."""
        _check_delivery_time(t_deliver, t_s)
        delivery = Delivery._of(float(t_deliver), order, src, dst, packet, t_s)
        heapq.heappush(self._queues[dst], (delivery.t_s, order, delivery))

    def receive(self, endpoint: str, t_s: float) -> list[Delivery]:
        """Pop every delivery for ``endpoint`` due at or before ``t_s``, in order."""
        queue = self._queues.get(endpoint)
        if queue is None:
            self._require(endpoint)
        if not queue or queue[0][0] > t_s:
            return []
        out: list[Delivery] = []
        while queue and queue[0][0] <= t_s:
            out.append(heapq.heappop(queue)[2])
        self.delivered += len(out)
        return out

    def deliver_until(self, t_s: float) -> list[Delivery]:
        """Pop every delivery due at or before ``t_s`` for all endpoints, in global order."""
        out: list[Delivery] = []
        for name in self._index:
            out.extend(self.receive(name, t_s))
        out.sort()
        return out

    def next_delivery_time(self) -> float | None:
        """Earliest pending delivery time, or None when nothing is in flight."""
        heads = [q[0][0] for q in self._queues.values() if q]
        return min(heads) if heads else None

    def pending(self, endpoint: str | None = None) -> int:
        """Copies in flight (for one endpoint, or all)."""
        if endpoint is not None:
            self._require(endpoint)
            return len(self._queues[endpoint])
        return sum(len(q) for q in self._queues.values())

    def _require(self, name: str) -> None:
        if name not in self._index:
            raise KeyError(f"unknown bus endpoint {name!r}; add it with add_endpoint()")
