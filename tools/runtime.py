"""Pieces shared by the live runners (vehicle, tracker, run): addresses, stop signals, keys."""

from __future__ import annotations

import argparse
import errno
import math
import os
import signal
import stat
import sys
from dataclasses import dataclass
from pathlib import Path

from protocol.signing import KEY_LEN

METHOD_NAMES = ("independent", "cooperative", "custody")
"""The methods, by name: the paper's Method 1 and Method 2, and the custody method
(:mod:`gcs.custody`). The same names, with each one's tracker mode, are
:data:`gcs.config.METHOD_MODES` (which takes a second to import; the command line needs only the
names)."""
GIMBAL_PROTOCOL_NAMES = ("mount", "v2")
"""How a tracker may point its gimbal (:class:`gcs.gimbal_control.GimbalProtocol`)."""
GIMBAL_PROTOCOL_HELP = ("how the tracker points the gimbal: mount (MAV_CMD_DO_MOUNT_CONTROL, default) or v2 "
                        "(the MAVLink gimbal manager: takes primary control with DO_GIMBAL_MANAGER_CONFIGURE "
                        "while nobody holds it, points with DO_GIMBAL_MANAGER_PITCHYAW); with either, the "
                        "tracker stops pointing while a ground station holds gimbal control")
PAPER_METHODS = ("independent", "cooperative")
"""The paper's two methods, which the default experiment compares."""
TEAM_LINK_METHODS = ("cooperative", "custody")
"""The methods whose trackers talk over the team link."""

DEFAULT_SEED = 1
"""The run seed every command uses when none is given (``experiment``: the seed of its first run)."""


class KeyFileError(ValueError):
    """A signing key file that is missing, unreadable or not exactly 32 bytes."""


def parse_address(text: str) -> tuple[str, int]:
    """argparse type for HOST:PORT (port 0 = let the OS choose)."""
    host, sep, port = text.rpartition(":")
    try:
        port_number = int(port)
    except ValueError:
        port_number = -1
    if not sep or not host or not 0 <= port_number <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, port_number


def parse_destination(text: str) -> tuple[str, int]:
    """argparse type for a HOST:PORT to send to (a port from 1 to 65535: 0 is no destination)."""
    try:
        host, port = parse_address(text)
    except argparse.ArgumentTypeError:
        host, port = "", 0
    if not host or port == 0:
        raise argparse.ArgumentTypeError(
            f"expected HOST:PORT with a port from 1 to 65535 (for example 127.0.0.1:14550), got {text!r}")
    return host, port


def sending_bind(host: str) -> tuple[str, int]:
    """Where a socket that only sends to ``host`` binds: loopback for a local host, else every
    interface; the OS chooses the port."""
    local = host == "localhost" or host.startswith("127.")
    return ("127.0.0.1" if local else "0.0.0.0", 0)


def positive_float(text: str) -> float:
    """argparse type for a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


@dataclass(frozen=True)
class NumberType:
    """argparse type for a number within bounds; argparse names the option in the error.

    ``kind`` is ``int`` or ``float``. ``lo``/``hi`` are inclusive unless ``lo_open``/``hi_open``
    (None = unbounded). NaN is always refused; ``inf`` only with ``allow_inf`` (it then means "no
    limit" and needs no ``hi``). ``unit`` is written after the bounds in the message.
    Build them with :func:`bounded_float`, :func:`bounded_int` and the helpers below.
    """

    kind: type
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    allow_inf: bool = False
    noun: str = ""

    def __call__(self, text: str) -> int | float:
        value = self._parse(text)
        if value is None or not self.contains(value):
            raise argparse.ArgumentTypeError(f"must be {self.describe()}, got {text!r}")
        return value

    def _parse(self, text: str) -> int | float | None:
        try:
            value = int(text) if self.kind is int else float(text)
        except ValueError:
            return None
        if self.kind is float and (math.isnan(value) or (math.isinf(value) and not self.allow_inf)):
            return None
        return value

    def contains(self, value: float) -> bool:
        """True if ``value`` is within the bounds (``inf`` passes the upper one with allow_inf)."""
        lo, hi = self.lo, self.hi
        if lo is not None and (value <= lo if self.lo_open else value < lo):
            return False
        if hi is not None and not math.isinf(value) and (value >= hi if self.hi_open else value > hi):
            return False
        return True

    def describe(self) -> str:
        """What is allowed, for the error message: 'an integer from 1 to 100', 'a number > 0 s'."""
        noun = self.noun or ("an integer" if self.kind is int else "a number")
        lo, hi = self.lo, self.hi
        if lo is not None and hi is not None and not (self.lo_open or self.hi_open):
            bounds = f"from {_number(lo)} to {_number(hi)}"
        else:
            parts = []
            if lo is not None:
                parts.append(f"{'>' if self.lo_open else '>='} {_number(lo)}")
            if hi is not None:
                parts.append(f"{'<' if self.hi_open else '<='} {_number(hi)}")
            bounds = " and ".join(parts)
        text = " ".join(part for part in (noun, bounds, self.unit) if part)
        return text + (" (inf for no limit)" if self.allow_inf else "")


def _number(value: float) -> str:
    return str(value) if isinstance(value, int) else f"{value:g}"


def bounded_float(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
                  hi_open: bool = False, unit: str = "", allow_inf: bool = False,
                  noun: str = "") -> NumberType:
    """argparse type for a finite float in [lo, hi] (see :class:`NumberType`)."""
    return NumberType(float, lo, hi, lo_open, hi_open, unit, allow_inf, noun)


def bounded_int(lo: int | None = None, hi: int | None = None, *, unit: str = "",
                noun: str = "") -> NumberType:
    """argparse type for an integer in [lo, hi] (see :class:`NumberType`)."""
    return NumberType(int, lo, hi, unit=unit, noun=noun)


def positive_int(hi: int | None = None, *, unit: str = "") -> NumberType:
    """argparse type for an integer from 1 to ``hi``."""
    return bounded_int(1, hi, unit=unit)


probability = bounded_float(0.0, 1.0, noun="a probability")
"""argparse type for a probability, 0 to 1."""

MAX_SEED = 2**32 - 1
seed = bounded_int(0, MAX_SEED, noun="an integer seed")
"""argparse type for a run seed, 0 to 2**32 - 1 (numpy's SeedSequence takes any such integer)."""

sysid = bounded_int(1, 255, noun="a MAVLink system id")
"""argparse type for a MAVLink system id, 1 to 255."""


def duration(hi_s: float) -> NumberType:
    """argparse type for a length of simulated time, seconds, > 0 and at most ``hi_s``."""
    return bounded_float(0.0, hi_s, lo_open=True, unit="s")


MAX_RUN_DURATION_S = 86_400.0
"""Longest run of ``cooptrack experiment`` and ``cooptrack run``: a simulated day (the paper's is 100 s)."""

MAX_NODE_DURATION_S = 30 * 86_400.0
"""Longest ``--duration`` of one vehicle or tracker (a month; they may also run until stopped)."""

MAX_SPEEDUP = 1000.0
"""Largest ``--speedup`` of the live commands (simulated seconds per wall second)."""

speedup = bounded_float(0.0, MAX_SPEEDUP, lo_open=True)
"""argparse type for a live run's speed-up factor, > 0 and at most :data:`MAX_SPEEDUP`."""

MAX_DELAY_MS = 60_000.0
"""Largest team-link ``--latency-ms`` and ``--jitter-ms`` (a minute: no radio is that slow)."""

delay_ms = bounded_float(0.0, MAX_DELAY_MS, unit="ms")
"""argparse type for a team-link delay, simulated milliseconds, 0 to :data:`MAX_DELAY_MS`."""

GROUND_STATION_RATE_HZ = 1.0
"""How often a tracker sends a ground station its tracks by default (``--gcs-rate``, Hz)."""

ground_station_rate = bounded_float(0.1, 10.0, unit="Hz")
"""argparse type for ``--gcs-rate``, 0.1 to 10 Hz (a map needs 1 to 2)."""


class BindError(RuntimeError):
    """A live command cannot bind one of its UDP links; the message names the link and address."""


def bind_link(command: str, link: str, codec, address: tuple[str, int], tlog=None):
    """A :class:`protocol.udp_link.UdpLink` bound to ``address``, or :class:`BindError`.

    ``link`` says which one for the message, e.g. ``"the team link (--team-listen)"``.
    """
    from protocol.udp_link import UdpLink

    try:
        return UdpLink(codec, bind=address, tlog=tlog)
    except (OSError, OverflowError) as exc:
        why = getattr(exc, "strerror", None) or str(exc)
        hint = ""
        if getattr(exc, "errno", None) == errno.EADDRINUSE:
            hint = " (another process has that port: choose another one, or port 0 to let the OS choose)"
        raise BindError(f"cooptrack {command}: error: cannot bind {link} to UDP "
                        f"{address[0]}:{address[1]}: {why}{hint}") from None


def load_key_file(path: Path) -> bytes:
    """The 32-byte MAVLink 2 signing key stored raw in ``path``."""
    try:
        key = Path(path).read_bytes()
    except OSError as exc:
        raise KeyFileError(f"{path}: cannot read the key file: {exc.strerror}") from None
    if len(key) != KEY_LEN:
        raise KeyFileError(f"{path}: a signing key file holds exactly {KEY_LEN} raw bytes, "
                           f"this one has {len(key)} (replace it with 'cooptrack keygen --force {path}')")
    if (warning := key_permission_warning(path)) is not None:
        print(f"cooptrack: warning: {warning}", file=sys.stderr)
    return key


def key_permission_warning(path: Path) -> str | None:
    """Why a key file's mode is unsafe (readable or writable by group or others), as ssh warns; or None."""
    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        return None
    if not mode & 0o077:
        return None
    return (f"{path} is open to other users (mode {mode:04o}): whoever can read it can command the "
            f"team and impersonate its trackers; make it private with 'chmod 600 {path}'")


def write_key_file(path: Path, key: bytes) -> None:
    """Write a key readable by its owner only (mode 0600), refusing to overwrite a file."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, stat.S_IRUSR | stat.S_IWUSR)
    with os.fdopen(fd, "wb") as f:
        f.write(key)


class StopSignal:
    """SIGINT/SIGTERM set a flag and write to a pipe a runner's select() can watch."""

    def __init__(self) -> None:
        self.requested = False
        self.signum: int | None = None  # the first signal received
        self.read_fd, self.write_fd = os.pipe()
        os.set_blocking(self.read_fd, False)
        os.set_blocking(self.write_fd, False)
        self._old = {sig: signal.signal(sig, self._on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}

    def _on_signal(self, signum: int, frame: object) -> None:
        self.requested = True
        if self.signum is None:
            self.signum = signum
        try:
            os.write(self.write_fd, b"x")
        except OSError:
            pass

    @property
    def exit_status(self) -> int:
        """What a shell expects of a program stopped by the signal: 128 + its number (130 for
        SIGINT); 0 if none came."""
        return 0 if self.signum is None else 128 + self.signum

    def close(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        os.close(self.read_fd)
        os.close(self.write_fd)


def signing_config(key: bytes | None, link_id: int, require_signed: bool):
    """MAVLink 2 signing for a live link, timestamps from the wall clock; None without a key."""
    if key is None:
        return None
    from protocol.signing import SigningConfig, wall_clock_timestamp

    return SigningConfig(key=key, link_id=link_id, timestamp_source=wall_clock_timestamp,
                         require_signed=require_signed)


def load_run_inputs(command: str, scenario_path: Path | None, key_path: Path | None):
    """(scenario, key or None) for a live command, or an error line naming the file and problem.

    Returns ``(scenario, key, None)`` on success and ``(None, None, message)`` otherwise, so each
    runner prints the message and exits with status 2 the same way.
    """
    from mission.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(scenario_path)
        key = load_key_file(key_path) if key_path is not None else None
    except (ScenarioError, KeyFileError) as exc:
        return None, None, f"cooptrack {command}: error: {exc}"
    return scenario, key, None
