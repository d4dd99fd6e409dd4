"""Validation helpers for the typed messages: finite numbers, ranges, covariance matrices.

Shared by :mod:`protocol.messages`; raising :class:`MessageError` (local, "you built something
invalid") or, via ``from_mavlink``, :class:`RemoteMessageError` ("the peer sent it").
"""

from __future__ import annotations

import math
import operator
from typing import Any

import numpy as np

FLOAT32_MAX = float(np.finfo(np.float32).max)
_UPPER = np.triu_indices(4)  # row-major upper triangle: c00 c01 c02 c03 c11 c12 c13 c22 c23 c33
_FULL_FROM_UPPER = np.array([[list(zip(*_UPPER)).index((min(i, j), max(i, j))) for j in range(4)]
                             for i in range(4)])
"""Index into the 10 upper-triangle values of every entry (i, j) of the full 4x4."""
_LOWER_4X4 = operator.itemgetter(0, 4, 5, 8, 9, 10, 12, 13, 14, 15)
"""a00 a10 a11 a20 a21 a22 a30 a31 a32 a33 from the 16 row-major entries of a 4x4."""
_UPPER_4X4 = operator.itemgetter(*(4 * i + j for i, j in zip(*_UPPER)))
"""a00 a01 a02 a03 a11 a12 a13 a22 a23 a33 (wire order) from the 16 row-major entries of a 4x4."""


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
    if arr.ndim != 1:
        arr = arr.reshape(-1) if arr.ndim else np.array([])
    # Python floats: numpy's reductions cost more than the check itself on two values
    if arr.shape != (n,) or not all_within_float32(arr.tolist()):
        raise MessageError(f"{name} must be {n} finite float32-range values, got {value!r}")
    arr.setflags(write=False)
    return arr


def all_within_float32(values: list[float]) -> bool:
    """True if every value is finite and within the float32 range.

    One chained comparison per value (NaN fails every comparison, an infinity the range): on
    the 2 to 16 values of a message, a plain loop costs half of ``min``, ``max`` and ``isnan``.
    """
    for value in values:
        if not -FLOAT32_MAX <= value <= FLOAT32_MAX:
            return False
    return True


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
    flat = cov.ravel().tolist() if cov.shape == (4, 4) else None
    if flat is None or not all_within_float32(flat):
        raise MessageError(f"cov must be a finite 4x4 matrix, got shape {cov.shape}")
    scale = max(max(flat), -min(flat), 1e-30)  # the largest |entry|
    asymmetry = asymmetry_4x4(flat)
    if asymmetry > 1e-6 * scale:
        raise MessageError("cov must be symmetric")
    if asymmetry > 0.0:  # an exactly symmetric matrix is its own symmetrisation
        cov = 0.5 * (cov + cov.T)
        flat = cov.ravel().tolist()
    tolerance = 1e-5 * scale
    for diagonal in (0, 5, 10, 15):
        flat[diagonal] += tolerance
    if not is_positive_definite_4x4(flat):
        raise MessageError("cov must be positive semi-definite")
    cov.setflags(write=False)
    return cov


def asymmetry_4x4(flat: list[float]) -> float:
    """max |a_ij - a_ji| of a 4x4 matrix given as its 16 entries, row-major."""
    return max(abs(flat[1] - flat[4]), abs(flat[2] - flat[8]), abs(flat[3] - flat[12]),
               abs(flat[6] - flat[9]), abs(flat[7] - flat[13]), abs(flat[11] - flat[14]))


def is_positive_definite_3x3(flat: list[float]) -> bool:
    """:func:`is_positive_definite_4x4` of a symmetric 3x3 matrix (its 9 entries, row-major):
    the same pivots, in the same order, one row fewer."""
    a00, _, _, a10, a11, _, a20, a21, a22 = flat
    d0 = a00
    if not d0 > 0.0:
        return False
    l10, l20 = a10 / d0, a20 / d0
    d1 = a11 - l10 * a10
    if not d1 > 0.0:
        return False
    b21 = a21 - l20 * a10  # d1 * l21
    d2 = a22 - l20 * a20 - (b21 / d1) * b21
    return d2 > 0.0


def is_positive_definite_4x4(flat: list[float]) -> bool:
    """Whether a symmetric 4x4 matrix (its 16 entries, row-major) is positive definite.

    The test of a Cholesky factorisation, in closed form: every pivot ``d_j`` of A = L D L'
    (unit lower-triangular L) must be > 0; NaN fails. Only the lower triangle is read, as
    LAPACK's ``potrf`` does. About 0.7 us, against 3.4 us for ``np.linalg.cholesky``.
    """
    a00, a10, a11, a20, a21, a22, a30, a31, a32, a33 = _LOWER_4X4(flat)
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
    # picked from a Python list: half the cost of numpy's fancy indexing for ten values
    return list(_UPPER_4X4(np.asarray(cov, dtype=float).ravel().tolist()))


def upper_to_cov(upper: Any) -> np.ndarray:
    """The 10 upper-triangle entries, row-major -> full symmetric 4x4."""
    values = np.asarray(upper, dtype=float)
    if values.shape != (10,):
        raise MessageError(f"covariance needs 10 values, got {values.shape}")
    return values[_FULL_FROM_UPPER] + 0.0  # + 0.0: a -0.0 entry reads as 0.0, as it always has
