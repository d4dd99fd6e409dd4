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
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise MessageError(f"{name} must be {n} numbers, got {value!r}") from exc
    arr = arr.reshape(-1) if arr.ndim else np.array([])
    # Python floats: numpy's reductions cost more than the check itself on two values
    if arr.shape != (n,) or not all_within_float32(arr.tolist()):
        raise MessageError(f"{name} must be {n} finite float32-range values, got {value!r}")
    arr.setflags(write=False)
    return arr


def all_within_float32(values: list[float]) -> bool:
    """True if every value is finite and within the float32 range (NaN fails the comparison)."""
    return all(-FLOAT32_MAX <= v <= FLOAT32_MAX for v in values)


def check_time(value: Any, name: str) -> float:
    return check_float(value, name, 0.0, 2.0**64 / 1e6 - 1)


def check_covariance(value: Any) -> np.ndarray:
    """4x4 symmetric positive semi-definite covariance (symmetrised; float32 round-off allowed).

    Positive semi-definite within the tolerance: the smallest eigenvalue is at least
    ``-1e-5 * scale``, i.e. ``cov + 1e-5 * scale * I`` is positive definite, which one
    closed-form factorisation decides (:func:`is_positive_definite_4x4`).
    """
    try:
        cov = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise MessageError(f"cov must be a 4x4 matrix of numbers, got {value!r}") from exc
    rows = cov.tolist() if cov.shape == (4, 4) else None
    if rows is None or not all_within_float32([v for row in rows for v in row]):
        raise MessageError(f"cov must be a finite 4x4 matrix, got shape {cov.shape}")
    scale = max(max(abs(v) for row in rows for v in row), 1e-30)
    asymmetry = max(abs(rows[i][j] - rows[j][i]) for i in range(4) for j in range(i + 1, 4))
    if asymmetry > 1e-6 * scale:
        raise MessageError("cov must be symmetric")
    if asymmetry > 0.0:  # an exactly symmetric matrix is its own symmetrisation
        cov = 0.5 * (cov + cov.T)
        rows = cov.tolist()
    tolerance = 1e-5 * scale
    shifted = [[v + tolerance if i == j else v for j, v in enumerate(row)] for i, row in enumerate(rows)]
    if not is_positive_definite_4x4(shifted):
        raise MessageError("cov must be positive semi-definite")
    cov.setflags(write=False)
    return cov


def is_positive_definite_4x4(rows: list[list[float]]) -> bool:
    """Whether a symmetric 4x4 matrix (rows of Python floats) is positive definite.

    The test of a Cholesky factorisation, in closed form: every pivot ``d_j`` of A = L D L'
    (unit lower-triangular L) must be > 0; NaN fails. Only the lower triangle is read, as
    LAPACK's ``potrf`` does. About 0.7 us, against 3.4 us for ``np.linalg.cholesky``.
    """
    (a00, _, _, _), (a10, a11, _, _), (a20, a21, a22, _), (a30, a31, a32, a33) = rows
    d0 = a00
    if not d0 > 0.0:
        return False
    l10, l20, l30 = a10 / d0, a20 / d0, a30 / d0
    d1 = a11 - l10 * a10
    if not d1 > 0.0:
        return False
    b21, b31 = a21 - l20 * a10, a31 - l30 * a10  # d1 * l21, d1 * l31
    l21, l31 = b21 / d1, b31 / d1
    d2 = a22 - l20 * a20 - l21 * b21
    if not d2 > 0.0:
        return False
    b32 = a32 - l30 * a20 - l31 * b21  # d2 * l32
    d3 = a33 - l30 * a30 - l31 * b31 - (b32 / d2) * b32
    return d3 > 0.0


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
