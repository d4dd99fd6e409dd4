"""Pieces shared by the live runners (vehicle, tracker, run): addresses, stop signals, keys."""

from __future__ import annotations

import argparse
import math
import os
import signal
import stat
import sys
from pathlib import Path

from protocol.signing import KEY_LEN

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


def positive_float(text: str) -> float:
    """argparse type for a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def sysid(text: str) -> int:
    """argparse type for a MAVLink system id, 1..255."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"sysid must be in 1..255, got {text!r}")
    return value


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
    from vehicle_sim.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(scenario_path)
        key = load_key_file(key_path) if key_path is not None else None
    except (ScenarioError, KeyFileError) as exc:
        return None, None, f"cooptrack {command}: error: {exc}"
    return scenario, key, None
