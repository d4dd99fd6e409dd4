"""Products of small matrices inside the compiled (numba) kernels of the filters and fusion.

A 4x4 or 5x5 product is about a hundred multiply-adds; called from compiled code, BLAS costs more
in its call than in that arithmetic, so the kernels multiply by plain loops. No fastmath: each
entry is the sum of its products in order of the inner index.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for 2-D float arrays a (n, m) and b (m, k): a new (n, k) array."""
    out = np.zeros((a.shape[0], b.shape[1]))
    for i in range(a.shape[0]):
        for k in range(a.shape[1]):
            a_ik = a[i, k]
            for j in range(b.shape[1]):
                out[i, j] += a_ik * b[k, j]
    return out


@numba.njit(cache=True)
def congruence(F: np.ndarray, P: np.ndarray) -> np.ndarray:
    """F P F^T for F (n, m) and P (m, m): a new (n, n) array (a covariance through a linear map)."""
    return matmul(matmul(F, P), F.T)
