"""UDP link: a thin socket shell around a :class:`protocol.codec.Codec`.

One non-blocking UDP socket bound to ``bind`` (default ``127.0.0.1`` and a port the OS picks;
read it from :attr:`UdpLink.address`: tests and runners must never use fixed ports, because two
processes can bind the same port and only the last receives). Peers for :meth:`UdpLink.broadcast`
are the addresses added with :meth:`add_peer` plus every address a valid message has come from,
like ArduPilot SITL. Each datagram is decoded as a whole (``end_of_packet=True``), so a damaged
datagram cannot delay or corrupt the next one. An optional :class:`protocol.tlog.TlogWriter`
records every frame sent and every message accepted, stamped with ``clock_us()`` (wall clock by
default: this shell is where I/O and clocks live).
"""

from __future__ import annotations

import logging
import select
import socket
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any

from protocol.codec import Codec, raw_bytes
from protocol.tlog import TlogWriter

logger = logging.getLogger(__name__)

Address = tuple[str, int]
MAX_DATAGRAM = 65535


def wall_clock_us() -> int:
    """Microseconds since the Unix epoch (tlog time for live runs)."""
    return time.time_ns() // 1000


class UdpLink:
    """Send and receive MAVLink 2 over one UDP socket.

    Args:
        codec: encodes what we send, decodes what we receive (owns seq, signing, counters).
        bind: local ``(host, port)``; port 0 lets the OS choose.
        tlog: optional writer; the caller owns it (opens and closes it).
        clock_us: time source for tlog records, microseconds.
    """

    def __init__(
        self,
        codec: Codec,
        bind: Address = ("127.0.0.1", 0),
        tlog: TlogWriter | None = None,
        clock_us: Callable[[], int] = wall_clock_us,
    ):
        self.codec = codec
        self.tlog = tlog
        self.clock_us = clock_us
        self._peers: dict[Address, None] = {}  # insertion-ordered set
        self.send_errors = 0
        self.datagrams_received = 0
        self._sock: socket.socket | None = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setblocking(False)
            self._sock.bind(bind)
        except OSError:
            self._sock.close()
            raise
        self.address: Address = self._sock.getsockname()[:2]
        logger.debug("UDP link bound to %s:%d", *self.address)

    # ------------------------------------------------------------------ peers
    def add_peer(self, addr: Address) -> None:
        """Include ``addr`` in :meth:`broadcast` from now on."""
        self._peers[(str(addr[0]), int(addr[1]))] = None

    @property
    def peers(self) -> list[Address]:
        """Broadcast destinations, in the order they were added or first heard from."""
        return list(self._peers)

    # ------------------------------------------------------------------ sending
    def send(self, msg_or_bytes: Any, addr: Address) -> bytes:
        """Send a message (encoded by the codec) or ready-made frame bytes to ``addr``.

        Returns the bytes sent. Network errors are logged and counted in ``send_errors``.
        """
        frame = self._frame(msg_or_bytes)
        self._sendto(frame, addr)
        return frame

    def broadcast(self, msg_or_bytes: Any) -> bytes:
        """Send one frame (encoded once, one sequence number) to every peer."""
        frame = self._frame(msg_or_bytes)
        for addr in self.peers:
            self._sendto(frame, addr)
        return frame

    def _frame(self, msg_or_bytes: Any) -> bytes:
        if isinstance(msg_or_bytes, (bytes, bytearray, memoryview)):
            frame = bytes(msg_or_bytes)
        else:
            frame = self.codec.encode(msg_or_bytes)
        if self.tlog is not None:
            self.tlog.write(self.clock_us(), frame)
        return frame

    def _sendto(self, frame: bytes, addr: Address) -> None:
        try:
            self._socket().sendto(frame, addr)
        except OSError as exc:  # e.g. ENETUNREACH, buffer full
            self.send_errors += 1
            logger.warning("UDP send to %s failed: %s", addr, exc)

    # ------------------------------------------------------------------ receiving
    def poll(self, timeout_s: float = 0.0) -> list[tuple[Any, Address]]:
        """Wait up to ``timeout_s`` for data, then read every datagram queued.

        Returns ``(message, sender address)`` pairs in arrival order (possibly empty).
        """
        sock = self._socket()
        readable, _, _ = select.select([sock], [], [], max(0.0, timeout_s))
        out: list[tuple[Any, Address]] = []
        if not readable:
            return out
        while True:
            try:
                data, addr = sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # ICMP errors surface here on some platforms
                logger.debug("UDP receive error: %s", exc)
                break
            self.datagrams_received += 1
            addr = (str(addr[0]), int(addr[1]))
            messages = self.codec.feed(data, end_of_packet=True)
            if messages and addr not in self._peers:
                self._peers[addr] = None
                logger.debug("learned peer %s:%d", *addr)
            for msg in messages:
                if self.tlog is not None:
                    self.tlog.write(self.clock_us(), raw_bytes(msg))
                out.append((msg, addr))
        return out

    # ------------------------------------------------------------------ lifetime
    def _socket(self) -> socket.socket:
        if self._sock is None:
            raise ValueError("UDP link is closed")
        return self._sock

    def fileno(self) -> int:
        """Socket descriptor, so runners can select() over several links."""
        return self._socket().fileno()

    def close(self) -> None:
        """Close the socket (idempotent). The tlog, if any, stays open: the caller owns it."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    @property
    def closed(self) -> bool:
        return self._sock is None

    def __enter__(self) -> UdpLink:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
