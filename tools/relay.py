"""The radio relay of ``cooptrack run``: every tracker's team datagram goes to every other tracker.

The parent process of a live run owns one UDP socket that every tracker names as its team peer.
:func:`forward` sends each datagram it receives to every other tracker heard so far, through a
:class:`tools.channel.RadioChannel` when the run models a lossy radio (each copy is lost, sent at
once, or held in a :class:`tools.channel.DelayLine` until :func:`flush` sends it).
"""

from __future__ import annotations

import socket

from tools.channel import DelayLine, RadioChannel


def forward(relay: socket.socket, trackers: set, channel: RadioChannel | None = None,
            delayed: DelayLine | None = None, now_s: float = 0.0) -> None:
    """Every datagram waiting on ``relay`` goes to every other tracker heard so far (``trackers``,
    updated).

    With a ``channel``, each copy's fate comes from ``channel.transmit`` at simulated ``now_s``:
    lost, sent now, or pushed on ``delayed`` (needed then) to be sent by :func:`flush`.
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
                send(relay, data, peer)
                continue
            for due_s in channel.transmit(f"{addr[0]}:{addr[1]}", f"{peer[0]}:{peer[1]}", now_s, data):
                if due_s <= now_s:
                    send(relay, data, peer)
                else:
                    delayed.push(due_s, (data, peer))


def flush(relay: socket.socket, delayed: DelayLine, now_s: float) -> None:
    """Send every delayed copy due by ``now_s``."""
    for data, peer in delayed.pop_due(now_s):
        send(relay, data, peer)


def send(relay: socket.socket, data: bytes, peer: tuple[str, int]) -> None:
    """One datagram to ``peer``; a peer that is gone is no error."""
    try:
        relay.sendto(data, peer)
    except OSError:
        pass  # a tracker that went away: the radio does not care
