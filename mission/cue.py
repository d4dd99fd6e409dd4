"""The mission cue: what the team is briefed with before take-off about each target.

A cue is a time and, per named target, where it was, how it was moving and how well that is
known. It reaches a tracker as a JSON file (``cooptrack tracker --cue FILE``)::

    {"time_s": 0.0,
     "targets": [{"id": 1, "lat_deg": 47.397, "lon_deg": 8.545, "vn_mps": 4.9, "ve_mps": -0.2,
                  "sigma_pos_m": 20.0, "sigma_vel_mps": 1.0}, ...]}

A cue names at least one target. Positions are WGS-84 on the ground; the tracker turns them into its local frame with the mission
origin (:meth:`Cue.from_document`). ``time_s`` is mission time (the vehicles' clock) at which the
cue held; a tracker that starts later ages it to its start. Inside the code a cue is in local
metres (:class:`Cue`); :meth:`Cue.record` / :meth:`Cue.from_record` is its exact local form, which
a tracker's run manifest keeps so a re-run starts from the very same numbers.

:func:`vehicle_sim.initial.mission_cue` makes the cue of a simulated run (each target's true start
plus Gaussian errors); ``cooptrack cue`` writes it as a file.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mission.json_file import read_json
from protocol.messages import MAX_TARGET_ID  # ids are 0 to 65534, as the dialect's (65535: none)
from protocol.units import GeoOrigin

_TARGET_KEYS = ("id", "lat_deg", "lon_deg", "vn_mps", "ve_mps", "sigma_pos_m", "sigma_vel_mps")


class CueError(ValueError):
    """A cue file or record is unreadable or holds a value a tracker cannot use."""


@dataclass(frozen=True, eq=False)
class TargetCue:
    """One target's cue: position (2,) north/east m, velocity (2,) m/s, 1-sigma per axis of each."""

    target_id: int
    p_ne_m: np.ndarray
    v_ne_mps: np.ndarray
    sigma_pos_m: float
    sigma_vel_mps: float


@dataclass(frozen=True, eq=False)
class Cue:
    """The cue of every named target at mission time ``time_s``, in target-id order."""

    time_s: float
    targets: tuple[TargetCue, ...]

    @property
    def target_ids(self) -> tuple[int, ...]:
        return tuple(t.target_id for t in self.targets)

    @property
    def p_ne_m(self) -> np.ndarray:
        """(K, 2) positions, m."""
        return np.array([t.p_ne_m for t in self.targets], float).reshape(-1, 2)

    @property
    def v_ne_mps(self) -> np.ndarray:
        """(K, 2) velocities, m/s."""
        return np.array([t.v_ne_mps for t in self.targets], float).reshape(-1, 2)

    def document(self, origin: GeoOrigin) -> dict[str, Any]:
        """The cue file's JSON document (positions as WGS-84 about ``origin``)."""
        targets = []
        for t in self.targets:
            lat, lon, _ = origin.to_geodetic(t.p_ne_m)
            targets.append({"id": t.target_id, "lat_deg": lat, "lon_deg": lon,
                            "vn_mps": float(t.v_ne_mps[0]), "ve_mps": float(t.v_ne_mps[1]),
                            "sigma_pos_m": t.sigma_pos_m, "sigma_vel_mps": t.sigma_vel_mps})
        return {"time_s": self.time_s, "targets": targets}

    @classmethod
    def from_document(cls, document: Any, origin: GeoOrigin, source: str = "the cue") -> Cue:
        """A cue from its file's JSON document; CueError names what is wrong."""
        time_s, entries = _top_level(document, source)
        targets = []
        for k, entry in enumerate(entries):
            where = f"{source}: targets[{k}]"
            values = _target_values(entry, where)
            try:
                p_ne = origin.to_ned(values["lat_deg"], values["lon_deg"])[:2]
            except ValueError as exc:
                raise CueError(f"{where}: {exc}") from None
            targets.append(_target(values, p_ne, where))
        return cls._checked(time_s, targets, source)

    def record(self) -> dict[str, Any]:
        """The exact local form (floats round-trip through JSON unchanged)."""
        return {"time_s": self.time_s, "targets": [
            {"id": t.target_id, "north_m": float(t.p_ne_m[0]), "east_m": float(t.p_ne_m[1]),
             "vn_mps": float(t.v_ne_mps[0]), "ve_mps": float(t.v_ne_mps[1]),
             "sigma_pos_m": t.sigma_pos_m, "sigma_vel_mps": t.sigma_vel_mps} for t in self.targets]}

    @classmethod
    def from_record(cls, record: Any, source: str = "the recorded cue") -> Cue:
        """The inverse of :meth:`record`; CueError names what is wrong."""
        time_s, entries = _top_level(record, source)
        targets = []
        for k, entry in enumerate(entries):
            where = f"{source}: targets[{k}]"
            values = _target_values(entry, where, position_keys=("north_m", "east_m"))
            targets.append(_target(values, np.array([values["north_m"], values["east_m"]]), where))
        return cls._checked(time_s, targets, source)

    @classmethod
    def _checked(cls, time_s: float, targets: list[TargetCue], source: str) -> Cue:
        ids = [t.target_id for t in targets]
        if not ids:  # the tracker plans over the targets it knows: it needs one to start from
            raise CueError(f"{source}: the cue names no target (it needs at least one)")
        if len(set(ids)) != len(ids):
            raise CueError(f"{source}: a target id appears twice")
        return cls(time_s, tuple(sorted(targets, key=lambda t: t.target_id)))


def read_cue(path: str | Path, origin: GeoOrigin) -> Cue:
    """Read a cue file (module docstring); CueError names the file and the problem."""
    return Cue.from_document(read_json(path, CueError, "the cue"), origin, source=str(path))


def write_cue(path: str | Path, cue: Cue, origin: GeoOrigin) -> None:
    Path(path).write_text(json.dumps(cue.document(origin), indent=1) + "\n", encoding="utf-8")


def _top_level(document: Any, source: str) -> tuple[float, list[Any]]:
    if not isinstance(document, dict) or set(document) - {"time_s", "targets"} or "targets" not in document:
        raise CueError(f'{source}: expected an object with "time_s" and "targets" (and nothing else)')
    time_s = _number(document.get("time_s", 0.0), f"{source}: time_s")
    if time_s < 0.0:
        raise CueError(f"{source}: time_s must not be negative, got {time_s}")
    if not isinstance(document["targets"], list):
        raise CueError(f"{source}: targets must be a list")
    return time_s, document["targets"]


def _target_values(entry: Any, where: str,
                   position_keys: tuple[str, str] = ("lat_deg", "lon_deg")) -> dict[str, Any]:
    keys = ("id", *position_keys, *_TARGET_KEYS[3:])
    if not isinstance(entry, dict):
        raise CueError(f"{where}: expected an object")
    missing = [k for k in keys if k not in entry]
    unknown = sorted(set(entry) - set(keys))
    if missing or unknown:
        raise CueError(f"{where}: missing {missing}, unknown {unknown} (expected {list(keys)})")
    target_id = entry["id"]
    if not isinstance(target_id, int) or isinstance(target_id, bool) or not 0 <= target_id <= MAX_TARGET_ID:
        raise CueError(f"{where}: id must be an integer from 0 to {MAX_TARGET_ID}, got {target_id!r}")
    values = {k: _number(entry[k], f"{where}: {k}") for k in keys[1:]}
    for k in ("sigma_pos_m", "sigma_vel_mps"):
        if values[k] <= 0.0:
            raise CueError(f"{where}: {k} must be positive, got {values[k]}")
    return {"id": target_id, **values}


def _target(values: dict[str, Any], p_ne: np.ndarray, where: str) -> TargetCue:
    p_ne = np.asarray(p_ne, float)
    if not np.all(np.isfinite(p_ne)):
        raise CueError(f"{where}: the position is not finite")
    return TargetCue(values["id"], p_ne, np.array([values["vn_mps"], values["ve_mps"]]),
                     values["sigma_pos_m"], values["sigma_vel_mps"])


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CueError(f"{where}: expected a finite number, got {value!r}")
    return float(value)
