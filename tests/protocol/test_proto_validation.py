"""Covariance validation: the compiled check against the Python code it replaced."""

from __future__ import annotations

import numpy as np
import pytest

from protocol.validation import (
    FLOAT32_MAX,
    MessageError,
    all_within_float32,
    asymmetry_4x4,
    check_covariance,
    is_positive_definite_4x4,
)


def reference_check_covariance(value) -> np.ndarray:
    """check_covariance as it was before the compiled kernel (list arithmetic in Python)."""
    try:
        cov = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise MessageError(f"cov must be a 4x4 matrix of numbers, got {value!r}") from exc
    flat = cov.ravel().tolist() if cov.shape == (4, 4) else None
    if flat is None or not all_within_float32(flat):
        raise MessageError(f"cov must be a finite 4x4 matrix, got shape {cov.shape}")
    scale = max(max(flat), -min(flat), 1e-30)
    asymmetry = asymmetry_4x4(flat)
    if asymmetry > 1e-6 * scale:
        raise MessageError("cov must be symmetric")
    if asymmetry > 0.0:
        cov = 0.5 * (cov + cov.T)
        flat = cov.ravel().tolist()
    tolerance = 1e-5 * scale
    for diagonal in (0, 5, 10, 15):
        flat[diagonal] += tolerance
    if not is_positive_definite_4x4(flat):
        raise MessageError("cov must be positive semi-definite")
    return cov


def _outcome(check, value):
    try:
        return check(value)
    except MessageError as exc:
        return str(exc)


def _assert_same(value):
    new, old = _outcome(check_covariance, value), _outcome(reference_check_covariance, value)
    if isinstance(old, str):
        assert new == old
    else:
        assert new.tobytes() == old.tobytes()  # bit for bit, -0.0 included
        assert not new.flags.writeable and new.flags.c_contiguous


def _random_covariance(rng) -> np.ndarray:
    a = rng.normal(size=(4, 4)) * rng.choice([1e-3, 1.0, 1e3], size=4)
    return a @ a.T


def _edge_cases():
    rng = np.random.default_rng(7)
    base = _random_covariance(rng)
    singular = np.outer([1.0, 2.0, -1.0, 0.5], [1.0, 2.0, -1.0, 0.5])  # rank 1
    vals, vecs = np.linalg.eigh(base)
    cases = {"base": base, "zeros": np.zeros((4, 4)), "negative zeros": -np.zeros((4, 4)),
             "singular": singular, "identity": np.eye(4), "negative": -np.eye(4)}
    for name, eigenvalue in (("within tolerance", -0.5e-5), ("beyond tolerance", -2e-5)):
        shifted = vals.copy()
        shifted[0] = eigenvalue * np.abs(base).max()
        cases[f"eigenvalue {name}"] = (vecs * shifted) @ vecs.T
    for name, bad in (("nan", np.nan), ("inf", np.inf), ("-inf", -np.inf),
                      ("float32 max", FLOAT32_MAX), ("beyond float32", 2 * FLOAT32_MAX),
                      ("-0.0", -0.0)):
        for i, j in ((0, 0), (1, 2), (3, 3)):
            cov = base.copy()
            cov[i, j] = bad
            cases[f"{name} at {i}{j}"] = cov
    for relative in (1e-7, 2e-6):  # asymmetric within and beyond the 1e-6 bound
        cov = base.copy()
        cov[0, 3] += relative * np.abs(base).max()
        cases[f"asymmetric by {relative:g}"] = cov
    cases["fortran order"] = np.asfortranarray(base)
    cases["transposed view"] = (base + np.triu(base, 1) * 1e-8).T
    cases["nested lists"] = base.tolist()
    cases["ints"] = np.eye(4, dtype=int) * 3
    cases["shape 3x3"] = np.eye(3)
    cases["strings"] = [["a"] * 4] * 4
    return cases


@pytest.mark.parametrize("name", list(_edge_cases()))
def test_edge_cases_as_before(name):
    _assert_same(_edge_cases()[name])


def test_random_covariances_as_before():
    rng = np.random.default_rng(3)
    for _ in range(3000):
        cov = _random_covariance(rng)
        kind = rng.integers(4)
        if kind == 1:  # float32 round-off, as received
            cov = cov.astype(np.float32).astype(float)
            cov[np.tril_indices(4, -1)] = cov.T[np.tril_indices(4, -1)] * (1 + rng.normal(scale=1e-7))
        elif kind == 2:  # indefinite
            cov = cov - rng.uniform(0, 2) * np.abs(cov).max() * np.eye(4) * 1e-5
        elif kind == 3:  # not symmetric at all
            cov = rng.normal(size=(4, 4))
        _assert_same(cov)


def test_hostile_covariances_refused():
    good = np.eye(4)
    for bad, message in ((np.nan, "finite"), (np.inf, "finite"), (1e39, "finite")):
        cov = good.copy()
        cov[2, 1] = bad
        with pytest.raises(MessageError, match=message):
            check_covariance(cov)
    asymmetric = good.copy()
    asymmetric[0, 1] = 1e-5
    with pytest.raises(MessageError, match="symmetric"):
        check_covariance(asymmetric)
    with pytest.raises(MessageError, match="positive semi-definite"):
        check_covariance(np.diag([1.0, 1.0, 1.0, -1e-4]))


def test_input_is_copied_not_symmetrised_in_place():
    cov = np.eye(4)
    cov[0, 1] = 1e-9
    checked = check_covariance(cov)
    assert cov[0, 1] == 1e-9 and cov[1, 0] == 0.0
    assert checked[0, 1] == checked[1, 0] == 0.5e-9
