"""The compiled checks of the hot typed messages against the checks they replace.

TARGET_ESTIMATE and PATH_CLAIM are built and received tens of thousands of times a run, so their
construction and decoding check the usual arguments in one go (``validation.estimate_arrays``,
``validation.received_estimate_fault``) and send everything else through the field-by-field
checks. Here the field-by-field forms they had before are kept as references, and both must
give the same fields (values, types, bits, read-only arrays) or the same error, on random,
edge and hostile inputs.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from protocol import messages as M
from protocol import units
from protocol import validation as V
from protocol.dialect import mavlink_module
from protocol.units import GeoOrigin

MOD = mavlink_module()
F32_MAX = V.FLOAT32_MAX


# ------------------------------------------------------------------ the references
def reference_check_int(value, name, lo, hi):
    """validation.check_int before its plain-int shortcut."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise V.MessageError(f"{name} must be an int, got {value!r}")
    if not lo <= int(value) <= hi:
        raise V.MessageError(f"{name} must be within [{lo}, {hi}], got {value}")
    return int(value)


def reference_estimate_fields(time_s, target_id, p_ne, v_ne, cov, last=None, flags=M.EstimateFlags.NONE, track_id=0):
    """TargetEstimate.__post_init__ before the compiled check: the fields it set, in order."""
    fields = {"time_s": V.check_time(time_s, "time_s"), "target_id": reference_check_int(target_id, "target_id", 0,
                                                                                       M.MAX_TARGET_ID)}
    fields["p_ne_m"] = V.check_vector(p_ne, "p_ne_m", 2)
    fields["v_ne_mps"] = V.check_vector(v_ne, "v_ne_mps", 2)
    fields["cov"] = V.check_covariance(cov)
    fields["last_observed_s"] = None if last is None else V.check_time(last, "last_observed_s")
    fields["flags"] = M._ESTIMATE_FLAGS[reference_check_int(int(flags), "flags", 0, 15)]
    fields["track_id"] = reference_check_int(track_id, "track_id", 0, 65535)
    return fields


def reference_claim_fields(time_s, epoch, target_id, cost, rank, second, waypoint):
    """PathClaim.__post_init__ as it was: the fields it set, in order."""
    return {
        "time_s": V.check_time(time_s, "time_s"), "epoch": reference_check_int(epoch, "epoch", 0, 2**32 - 1),
        "target_id": reference_check_int(target_id, "target_id", 0, M.NO_TARGET),
        "cost": V.check_float(cost, "cost"), "rank": reference_check_int(rank, "rank", 0, 255),
        "second_target_id": reference_check_int(second, "second_target_id", 0, M.NO_TARGET),
        "waypoint_ne_m": V.check_vector(waypoint, "waypoint_ne_m", 2),
    }


def reference_received_estimate(m, origin):
    """TargetEstimate._from_fields as it was: converted, then the constructor's checks."""
    last = None if m.last_observed_usec == 0 else units.us_to_s(m.last_observed_usec)
    return reference_estimate_fields(
        units.us_to_s(m.time_usec), m.target_id, origin.to_ned(m.lat / 1e7, m.lon / 1e7)[:2],
        [m.vn, m.ve], V.upper_to_cov(m.covariance), last, M._ESTIMATE_FLAGS[m.flags & 15], m.track_id)


def reference_received_claim(m, origin):
    """PathClaim._from_fields as it was."""
    return reference_claim_fields(units.us_to_s(m.time_usec), m.epoch, m.target_id, m.cost, m.rank,
                                  m.second_target_id, origin.to_ned(m.waypoint_lat / 1e7, m.waypoint_lon / 1e7)[:2])


def _outcome(make, *args):
    """The fields (arrays by dtype, shape, flags and bits) or the error (type and text)."""
    try:
        result = make(*args)
    except (V.MessageError, ValueError, TypeError, OverflowError) as exc:
        return ("error", type(exc).__name__, str(exc))
    fields = result if isinstance(result, dict) else vars(result)
    return [(name, _describe(value)) for name, value in fields.items()]


def _describe(value):
    if isinstance(value, np.ndarray):
        return ("array", value.dtype.str, value.shape, value.flags.writeable, value.flags.c_contiguous,
                value.base is None, value.tobytes())
    return (type(value).__name__, repr(value))


def _received(typed_cls, msg, origin):
    """What from_mavlink makes of ``msg``, with its RemoteMessageError unwrapped to the cause."""
    try:
        return typed_cls._from_fields(msg, origin)
    except V.RemoteMessageError:
        raise
    except V.MessageError as exc:
        raise V.MessageError(str(exc)) from exc


# ------------------------------------------------------------------ inputs
def _covariances(rng):
    good = [a @ a.T + 0.1 * np.eye(4) for a in rng.normal(size=(30, 4, 4))]
    near = good[0] + np.diag([1e-9, 0, 0, 0])
    near[0, 1] += 1e-9 * np.abs(good[0]).max()  # asymmetric within the tolerance: symmetrised
    semi = np.zeros((4, 4))
    semi[0, 0] = 1.0
    bad = [np.full((4, 4), np.nan), -np.eye(4), np.eye(4) + np.triu(np.ones((4, 4)), 1), np.eye(4) * 1e39]
    return good + [near, semi, np.eye(4) * F32_MAX, np.zeros((4, 4))] + bad


VECTORS = [np.array([1.0, -2.0]), np.array([0.0, -0.0]), np.array([F32_MAX, -F32_MAX]), np.array([np.nan, 1.0]),
           np.array([1.0, np.inf]), np.array([4e38, 0.0]), np.array([1e-310, 3.0])]


def test_check_int_shortcut_is_the_reference():
    for value in [0, 1, -1, 255, 256, 2**32 - 1, 2**32, 2**70, True, False, np.int64(5), np.uint8(7), 5.0, "5",
                  None, np.int64(-3), 65534, 65535]:
        for lo, hi in ((0, 255), (0, 2**32 - 1), (-5, 5), (0, 65534)):
            assert _outcome(lambda: {"v": V.check_int(value, "x", lo, hi)}) == \
                _outcome(lambda: {"v": reference_check_int(value, "x", lo, hi)})


def test_built_estimates_are_the_reference(rng):
    covs = _covariances(rng)
    cases = []
    for k, cov in enumerate(covs):
        p, v = VECTORS[k % len(VECTORS)], VECTORS[(3 * k + 1) % len(VECTORS)]
        cases.append((12.5, 3, p, v, cov, 11.0, 1))
    cases += [
        (1.0, 2, rng.normal(size=2), rng.normal(size=2), covs[1], None, 0),
        (1.0, 2, [1.0, 2.0], (0.5, 0.5), covs[1].tolist(), 0.0, M.EstimateFlags.FUSED),  # lists: converted
        (1.0, 2, np.array([1, 2]), np.array([1.0, 2.0], dtype=np.float32), np.asfortranarray(covs[2]), None, 0),
        (1.0, 2, np.array([[1.0], [2.0]]), np.zeros(2), covs[3], None, 0),  # (2, 1): flattened
        (1.0, 2, np.zeros(3), np.zeros(2), covs[3], None, 0),
        (1.0, 2, np.zeros(2), np.zeros(2), covs[3][:3, :3], None, 0),
        (1.0, 2, np.zeros(2), np.zeros(2), covs[3].astype(np.float32), None, 0),
        (1.0, 2, np.zeros(2)[::-1], np.zeros(4)[::2], covs[3].T, None, 0),  # strided: copied contiguous
        (-1.0, 2, VECTORS[3], np.zeros(2), covs[-1], None, 0),  # several faults: the first one's error
        (1.0, 65535, VECTORS[3], np.zeros(2), covs[-1], None, 0),
        (1.0, 2, np.zeros(2), np.zeros(2), covs[4], -3.0, 0),
        (1.0, 2, np.zeros(2), np.zeros(2), covs[4], None, 8),
        (1.0, True, np.zeros(2), np.zeros(2), covs[4], None, 0),
        (math.nan, 2, np.zeros(2), np.zeros(2), covs[4], None, 0),
    ]
    unpickled = pickle.loads(pickle.dumps((np.array([1.0, 2.0]), np.array([0.5, 0.5]), covs[5])))
    assert unpickled[0].dtype is not V.FLOAT64  # an equal copy of numpy's dtype, as from numba's cache
    big_endian = (np.array([1.0, 2.0], dtype=">f8"), np.zeros(2), covs[5])
    cases += [(1.0, 2, *unpickled, None, 0), (1.0, 2, *big_endian, None, 0)]
    for args in cases:
        assert _outcome(M.TargetEstimate, *args) == _outcome(reference_estimate_fields, *args)
    assert V.estimate_arrays(cases[0][2], cases[0][3], covs[0]) is not None  # the usual case is compiled
    assert V.estimate_arrays(*unpickled) is not None and V.estimate_arrays(*big_endian) is None


def test_the_input_arrays_are_copied_not_frozen_or_symmetrised(rng):
    p, v, cov = np.array([1.0, 2.0]), np.array([0.5, 0.5]), _covariances(rng)[30]  # the near-symmetric one
    before = cov.copy()
    est = M.TargetEstimate(1.0, 2, p, v, cov)
    assert p.flags.writeable and v.flags.writeable and cov.flags.writeable
    assert np.array_equal(cov, before) and np.array_equal(est.cov, est.cov.T)
    assert not np.shares_memory(est.p_ne_m, p) and not np.shares_memory(est.cov, cov)


def test_built_claims_are_the_reference():
    waypoints = [(1.0, 2.0), (np.float64(3.0), np.float64(-4.0)), np.array([5.0, 6.0]), [np.nan, 0.0], (1.0,),
                 "ab", (1, 2), np.array([1e39, 0.0])]
    scalars = [(1.0, 3, 2, 1.5, 0, M.NO_TARGET), (1.0, -1, 2, 1.5, 0, 4), (1.0, 3, 2, math.inf, 0, 4),
               (1.0, 3, 70000, 1.5, 256, 4), (1.0, 3.0, 2, 1.5, 0, 4), (2.0**60, 3, 2, 1.5, 0, 4)]
    for args in scalars:
        for waypoint in waypoints:
            assert _outcome(M.PathClaim, *args, waypoint) == _outcome(reference_claim_fields, *args, waypoint)


def _estimate_messages(rng, origin):
    """Received TARGET_ESTIMATE messages: ordinary ones and every kind of implausible content."""
    lat0, lon0 = round(origin.lat_deg * 1e7), round(origin.lon_deg * 1e7)
    covs = _covariances(rng)
    out = []
    for k, cov in enumerate(covs):
        upper = V.cov_to_upper(cov)
        out.append(MOD.MAVLink_target_estimate_message(
            int(rng.integers(0, 2**40)), int(rng.integers(0, 2)) * int(rng.integers(1, 2**40)), int(rng.integers(0, 70)),
            lat0 + int(rng.integers(-50000, 50000)), lon0 + int(rng.integers(-50000, 50000)),
            float(np.float32(rng.normal())), float(np.float32(rng.normal())),
            [float(np.float32(min(max(c, -F32_MAX), F32_MAX))) for c in upper], int(rng.integers(0, 256))))
    u = V.cov_to_upper(covs[0])
    raw = lambda **kw: MOD.MAVLink_target_estimate_message(  # noqa: E731
        **{"time_usec": 5_000_000, "last_observed_usec": 0, "target_id": 3, "lat": lat0, "lon": lon0, "vn": 1.0,
           "ve": -1.0, "covariance": list(u), "flags": 1, **kw})
    out += [
        raw(), raw(vn=math.nan), raw(ve=math.inf), raw(vn=4e38), raw(covariance=[math.nan] + u[1:]),
        raw(covariance=[-1.0] + u[1:]), raw(covariance=[-0.0] * 10), raw(covariance=u[:9]),
        raw(covariance=tuple(u)), raw(covariance=np.array(u)), raw(target_id=65535), raw(time_usec=2**64 - 1),
        raw(last_observed_usec=2**64 - 1), raw(lat=91 * 10**7), raw(lon=-181 * 10**7), raw(lat=90 * 10**7),
        raw(vn=1), raw(vn=np.float32(1.0)), raw(vn="1.5"), raw(flags=3.0), raw(target_id=True),
        raw(time_usec=2**64 - 1, vn=math.nan), raw(target_id=70000, covariance=[-1.0] + u[1:]),
        raw(track_id=7), raw(track_id=65535), raw(flags=8), raw(flags=15),
    ]
    return out


def test_received_estimates_are_the_reference(rng, origin):
    for msg in _estimate_messages(rng, origin):
        assert _outcome(_received, M.TargetEstimate, msg, origin) == _outcome(reference_received_estimate, msg, origin)


def test_received_claims_are_the_reference(rng, origin):
    lat0, lon0 = round(origin.lat_deg * 1e7), round(origin.lon_deg * 1e7)
    raw = lambda **kw: MOD.MAVLink_path_claim_message(  # noqa: E731
        **{"time_usec": 5_000_000, "epoch": 7, "target_id": 3, "cost": 1.5, "rank": 0, "second_target_id": 65535,
           "waypoint_lat": lat0, "waypoint_lon": lon0, **kw})
    msgs = [raw(waypoint_lat=lat0 + int(d), waypoint_lon=lon0 - int(d)) for d in rng.integers(-90000, 90000, 30)]
    msgs += [raw(cost=math.nan), raw(cost=-math.inf), raw(target_id=65536), raw(rank=256), raw(epoch=-1),
             raw(time_usec=2**64 - 1), raw(waypoint_lat=-91 * 10**7), raw(waypoint_lon=180 * 10**7),
             raw(epoch=1.0), raw(cost=1), raw(second_target_id=True), raw(cost=math.nan, waypoint_lat=10**10)]
    for msg in msgs:
        assert _outcome(_received, M.PathClaim, msg, origin) == _outcome(reference_received_claim, msg, origin)


def test_ground_positions_from_degE7_are_to_neds_first_two_components(rng):
    for where in [(47.397742, 8.545594, 488.0), (-33.9, 151.2, -20.0), (90.0, 180.0, 0.0), (0.0, -0.0, 0.0)]:
        origin = GeoOrigin(*where)
        lat = np.clip(origin.lat_deg * 1e7 + rng.integers(-10**6, 10**6, 2000), -9e8, 9e8).astype(int).tolist()
        lon = np.clip(origin.lon_deg * 1e7 + rng.integers(-10**6, 10**6, 2000), -18e8, 18e8).astype(int).tolist()
        for lat_e7, lon_e7 in [*zip(lat, lon), (9 * 10**8, 18 * 10**8), (-9 * 10**8, -18 * 10**8), (0, 0)]:
            ne = origin.e7_to_ne(lat_e7, lon_e7)
            assert ne.tobytes() == origin.to_ned(lat_e7 / 1e7, lon_e7 / 1e7)[:2].tobytes()
            assert ne.shape == (2,) and ne.dtype == np.float64 and ne.flags.writeable and ne.base is None
        for lat_e7, lon_e7 in [(9 * 10**8 + 1, 0), (0, -18 * 10**8 - 1), (math.nan, 0.0)]:
            with pytest.raises(ValueError, match="not a geodetic position"):
                origin.e7_to_ne(lat_e7, lon_e7)


def reference_to_geodetic(origin, ned_m):
    """GeoOrigin.to_geodetic as it was before its float64 shortcut."""
    try:
        values = tuple(map(float, ned_m.ravel().tolist() if isinstance(ned_m, np.ndarray) else ned_m))
    except (TypeError, ValueError):
        values = ()
    if len(values) == 2:
        values = (values[0], values[1], 0.0)
    if len(values) != 3 or not all(map(math.isfinite, values)):
        raise ValueError(f"ned_m must be 2 or 3 finite values, got {ned_m!r}")
    (x0, y0, z0), rows, _ = origin._frame()
    n, e, d = values
    x = x0 + rows[0][0] * n + rows[1][0] * e + rows[2][0] * d
    y = y0 + rows[0][1] * n + rows[1][1] * e + rows[2][1] * d
    z = z0 + rows[0][2] * n + rows[1][2] * e + rows[2][2] * d
    lat, lon, alt = units._ecef_to_geodetic(x, y, z)
    return math.degrees(lat), math.degrees(lon), alt


def test_to_geodetic_is_the_reference(rng, origin):
    inputs = [*rng.normal(size=(2000, 2)) * 3000.0, *rng.normal(size=(500, 3)) * 3000.0]
    inputs += [[1.0, 2.0], (1, 2), [1.0, 2.0, 3.0], np.array([1, 2]), np.array([1.0, 2.0], dtype=np.float32),
               np.array([[1.0, 2.0]]), np.zeros(4), [math.nan, 0.0], np.array([math.inf, 0.0]), "ab", None, 5.0,
               np.array([-0.0, 0.0]), np.array([1e300, 0.0]), np.array([1.0, 2.0], dtype=">f8"),
               pickle.loads(pickle.dumps(np.array([3.0, -4.0])))]
    for ned in inputs:
        got, expected = (_outcome(lambda: {"r": origin.to_geodetic(ned)}),
                         _outcome(lambda: {"r": reference_to_geodetic(origin, ned)}))
        assert got == expected


@pytest.mark.parametrize("cls", [M.TargetEstimate, M.PathClaim])
def test_written_out_constructors_take_the_dataclass_fields(cls):
    """Names, order and defaults of the hand-written ``__init__`` are the dataclass fields'."""
    import dataclasses
    import inspect

    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    fields = dataclasses.fields(cls)
    assert [p.name for p in params] == [f.name for f in fields]
    for param, field in zip(params, fields):
        expected = inspect.Parameter.empty if field.default is dataclasses.MISSING else field.default
        assert param.default is expected and param.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD
    assert not hasattr(cls, "__post_init__")


def test_messages_stay_frozen_and_keyword_constructible(rng):
    est = M.TargetEstimate(time_s=1.0, target_id=2, p_ne_m=[1.0, 2.0], v_ne_mps=[0.0, 0.0], cov=np.eye(4),
                           flags=1)
    claim = M.PathClaim(time_s=1.0, epoch=3, target_id=2, cost=1.5, rank=0, second_target_id=M.NO_TARGET,
                        waypoint_ne_m=(1.0, 2.0))
    assert est.flags is M.EstimateFlags.OWN_OBSERVATION and claim.waypoint_ne_m.tolist() == [1.0, 2.0]
    for message, name in ((est, "time_s"), (claim, "cost")):
        with pytest.raises(AttributeError):
            setattr(message, name, 0.0)
    assert "TargetEstimate(time_s=1.0, target_id=2" in repr(est)
