"""Validation helpers for the typed messages: finite numbers, ranges, covariance matrices.

Shared by :mod:`protocol.messages`; raising :class:`MessageError` (local, "you built something
invalid") or, via ``from_mavlink``, :class:`RemoteMessageError` ("the peer sent it").
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

FLOAT32_MAX = float(np.finfo(np.float32).max)
_UPPER = np.triu_indices(4)  # row-major upper triangle: c00 c01 c02 c03 c11 c12 c13 c22 c23 c33


class MessageError(ValueError):
    """A message was constructed with invalid content."""


class RemoteMessageError(MessageError):
    """A received message has implausible content (non-finite, out of range, not a covariance)."""


def check_float(value: Any, name: str, lo: float = -FLOAT32_MAX, hi: float = FLOAT32_MAX) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise MessageError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(value) or not lo <= value <= hi:
        raise MessageError(f"{name} must be finite and within [{lo:g}, {hi:g}], got {value}")
    return value


def check_int(value: Any, name: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise MessageError(f"{name} must be an int, got {value!r}")
    if not lo <= int(value) <= hi:
        raise MessageError(f"{name} must be within [{lo}, {hi}], got {value}")
    return int(value)


def check_vector(value: Any, name: str, n: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float).reshape(-1) if np.ndim(value) else np.array([])
    except (TypeError, ValueError) as exc:
        raise MessageError(f"{name} must be {n} numbers, got {value!r}") from exc
    # one reduction checks finiteness and range: max |x| is NaN or inf if any entry is
    largest = float(np.abs(arr).max()) if arr.size else 0.0
    if arr.shape != (n,) or not largest <= FLOAT32_MAX:
        raise MessageError(f"{name} must be {n} finite float32-range values, got {value!r}")
    arr.setflags(write=False)
    return arr


def check_time(value: Any, name: str) -> float:
    return check_float(value, name, 0.0, 2.0**64 / 1e6 - 1)


def check_covariance(value: Any) -> np.ndarray:
    """4x4 symmetric positive semi-definite covariance (symmetrised; float32 round-off allowed)."""
    try:
        cov = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise MessageError(f"cov must be a 4x4 matrix of numbers, got {value!r}") from exc
    largest = float(np.abs(cov).max()) if cov.size else math.nan  # NaN or inf if any entry is
    if cov.shape != (4, 4) or not largest <= FLOAT32_MAX:
        raise MessageError(f"cov must be a finite 4x4 matrix, got shape {cov.shape}")
    scale = max(largest, 1e-30)
    if np.max(np.abs(cov - cov.T)) > 1e-6 * scale:
        raise MessageError("cov must be symmetric")
    cov = 0.5 * (cov + cov.T)
    if np.min(np.linalg.eigvalsh(cov)) < -1e-5 * scale:
        raise MessageError("cov must be positive semi-definite")
    cov.setflags(write=False)
    return cov


def cov_to_upper(cov: np.ndarray) -> list[float]:
    """Full symmetric 4x4 -> the 10 upper-triangle entries, row-major (wire order)."""
    return [float(v) for v in np.asarray(cov, dtype=float)[_UPPER]]


def upper_to_cov(upper: Any) -> np.ndarray:
    """The 10 upper-triangle entries, row-major -> full symmetric 4x4."""
    values = np.asarray(upper, dtype=float)
    if values.shape != (10,):
        raise MessageError(f"covariance needs 10 values, got {values.shape}")
    cov = np.zeros((4, 4))
    cov[_UPPER] = values
    return cov + np.triu(cov, 1).T
