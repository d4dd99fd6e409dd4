"""Unit conversions and geodetic <-> NED about the scenario origin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol import units
from protocol.units import GeoOrigin


def test_scaled_integer_conversions():
    assert units.deg_to_e7(47.3977421) == 473977421
    assert units.e7_to_deg(-1800000000) == -180.0
    assert units.m_to_mm(1.2345) == 1234 and units.mm_to_m(-1500) == -1.5
    assert units.deg_to_cdeg(-45.005) == -4500 and units.cdeg_to_deg(9000) == 90.0
    assert units.s_to_us(1.0000005) == 1000000 or units.s_to_us(1.0000005) == 1000001
    assert units.us_to_s(2_500_000) == 2.5


@pytest.mark.parametrize("bad", [math.nan, math.inf, 300.0])
def test_deg_to_e7_rejects_non_finite_and_overflow(bad):
    with pytest.raises(ValueError):
        units.deg_to_e7(bad)


def test_negative_time_rejected():
    with pytest.raises(ValueError):
        units.s_to_us(-1.0)


def test_ned_against_an_independent_spherical_approximation(origin):
    lat, lon = origin.lat_deg + 0.001, origin.lon_deg + 0.002
    ned = origin.to_ned(lat, lon, origin.alt_m)
    r = 6_371_000.0  # small offsets: equirectangular approximation within 0.5 %
    n_approx = math.radians(0.001) * r
    e_approx = math.radians(0.002) * r * math.cos(math.radians(origin.lat_deg))
    assert ned[0] == pytest.approx(n_approx, rel=5e-3)
    assert ned[1] == pytest.approx(e_approx, rel=5e-3)
    assert abs(ned[2]) < 0.1  # the curvature drop over ~200 m is a few mm


def test_geodetic_round_trip(origin, rng):
    for ned in rng.uniform([-3000, -3000, -150], [3000, 3000, 0], size=(20, 3)):
        back = origin.to_ned(*origin.to_geodetic(ned))
        np.testing.assert_allclose(back, ned, atol=1e-6)


def test_ne_degE7_round_trip_is_centimetre_accurate(origin):
    ne = np.array([1234.567, -987.654])
    lat_e7, lon_e7 = origin.ne_to_e7(ne)
    assert isinstance(lat_e7, int)
    np.testing.assert_allclose(origin.e7_to_ne(lat_e7, lon_e7), ne, atol=0.01)


def test_origin_validation():
    with pytest.raises(ValueError):
        GeoOrigin(91.0, 0.0)
    with pytest.raises(ValueError):
        GeoOrigin(0.0, math.nan)
    with pytest.raises(ValueError):
        GeoOrigin(0.0, 0.0).to_geodetic([1.0, 2.0, 3.0, 4.0])
    assert GeoOrigin(1, 2, 3) == GeoOrigin(1.0, 2.0, 3.0)  # frozen, comparable, hashable
    assert hash(GeoOrigin(1, 2, 3)) == hash(GeoOrigin(1.0, 2.0, 3.0))


def test_geodetic_conversion_matches_pymap3d():
    import pymap3d

    origin = GeoOrigin(40.7608, -111.8910, 1288.0)
    rng = np.random.default_rng(3)
    for _ in range(300):
        ned = np.array([rng.uniform(-5000, 5000), rng.uniform(-5000, 5000), rng.uniform(-500, 50)])
        lat, lon, alt = origin.to_geodetic(ned)
        ref = pymap3d.ned2geodetic(*ned, origin.lat_deg, origin.lon_deg, origin.alt_m)
        assert lat == pytest.approx(ref[0], abs=1e-10) and lon == pytest.approx(ref[1], abs=1e-10)
        assert alt == pytest.approx(ref[2], abs=1e-4)
        back = pymap3d.geodetic2ned(lat, lon, alt, origin.lat_deg, origin.lon_deg, origin.alt_m)
        np.testing.assert_allclose(origin.to_ned(lat, lon, alt), back, atol=1e-4)


def reference_ecef_to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    """The conversion as it was before the compiled latitude iteration (all in Python)."""
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    lat = math.atan2(z, p * (1.0 - units.WGS84_E2))
    alt = 0.0
    for _ in range(5):
        sl = math.sin(lat)
        n = units.WGS84_A_M / math.sqrt(1.0 - units.WGS84_E2 * sl * sl)
        alt = p / math.cos(lat) - n
        lat = math.atan2(z, p * (1.0 - units.WGS84_E2 * n / (n + alt)))
    return lat, lon, alt


def test_compiled_geodetic_conversion_is_bit_identical(origin):
    rng = np.random.default_rng(11)
    near = np.array(origin._frame()[0]) + rng.normal(size=(20000, 3)) * 3000.0  # the scenario
    anywhere = rng.normal(size=(20000, 3)) * 6.4e6
    edges = [(0.0, 0.0, 6356752.3), (0.0, 0.0, -6356752.3), (6378137.0, 0.0, 0.0), (-6378137.0, -0.0, 0.0),
             (1e-300, 1e-300, 6.4e6), (6378137.0, 1e-9, -0.0)]
    for x, y, z in [*near.tolist(), *anywhere.tolist(), *edges]:
        assert _outcome(units._ecef_to_geodetic, x, y, z) == _outcome(reference_ecef_to_geodetic, x, y, z)


def _outcome(convert, *xyz) -> str:
    """repr of the result, or the exception's type (on the polar axis N + h is 0)."""
    try:
        return repr(convert(*xyz))
    except ArithmeticError as exc:
        return type(exc).__name__


def reference_to_ned(origin: GeoOrigin, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
    """GeoOrigin.to_ned as it was before the compiled kernels (all in Python)."""

    def geodetic_to_ecef(lat_rad, lon_rad, h_m):
        sl, cl = math.sin(lat_rad), math.cos(lat_rad)
        n = units.WGS84_A_M / math.sqrt(1.0 - units.WGS84_E2 * sl * sl)
        return ((n + h_m) * cl * math.cos(lon_rad), (n + h_m) * cl * math.sin(lon_rad),
                (n * (1.0 - units.WGS84_E2) + h_m) * sl)

    lat0, lon0 = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    sl, cl, so, co = math.sin(lat0), math.cos(lat0), math.sin(lon0), math.cos(lon0)
    rows = ((-sl * co, -sl * so, cl), (-so, co, 0.0), (-cl * co, -cl * so, -sl))
    x0, y0, z0 = geodetic_to_ecef(lat0, lon0, origin.alt_m)
    x, y, z = geodetic_to_ecef(math.radians(lat_deg), math.radians(lon_deg), alt_m)
    dx, dy, dz = x - x0, y - y0, z - z0
    return np.array([r[0] * dx + r[1] * dy + r[2] * dz for r in rows])


@pytest.mark.parametrize("where", [(47.397742, 8.545594, 488.0), (-33.9, 151.2, -20.0), (90.0, 180.0, 0.0),
                                   (-90.0, -180.0, 1e4), (0.0, -0.0, 0.0)])
def test_compiled_ned_conversion_is_bit_identical(where):
    origin = GeoOrigin(*where)
    rng = np.random.default_rng(5)
    offsets = rng.normal(size=(5000, 3)) * [0.05, 0.05, 200.0]
    points = [(min(90.0, max(-90.0, origin.lat_deg + dn)), min(180.0, max(-180.0, origin.lon_deg + de)),
               origin.alt_m + du) for dn, de, du in offsets.tolist()]
    points += [(-90.0, -180.0, 0.0), (90.0, 180.0, -0.0), (0.0, 0.0, 1e5),
               (origin.lat_deg, origin.lon_deg, origin.alt_m)]
    for lat, lon, alt in points:
        assert origin.to_ned(lat, lon, alt).tobytes() == reference_to_ned(origin, lat, lon, alt).tobytes()
    assert origin.to_ned(origin.lat_deg, origin.lon_deg, 0).tobytes() == origin.to_ned(
        origin.lat_deg, origin.lon_deg, 0.0).tobytes()  # an int altitude reads as its float


def _reference_ne_to_e7(origin: GeoOrigin, ne_m) -> tuple[int, int]:
    """GeoOrigin.ne_to_e7 through deg_to_e7 for both angles."""
    lat, lon, _ = origin.to_geodetic(ne_m)
    return units.deg_to_e7(lat), units.deg_to_e7(lon)


def _reference_e7_to_ne(origin: GeoOrigin, lat_e7: int, lon_e7: int) -> np.ndarray:
    """GeoOrigin.e7_to_ne through e7_to_deg and to_ned."""
    return origin.to_ned(units.e7_to_deg(lat_e7), units.e7_to_deg(lon_e7))[:2]


def _either(convert, *args) -> str:
    """repr (bytes for arrays) of the result, or the exception's type and message."""
    try:
        result = convert(*args)
    except (ValueError, OverflowError) as exc:
        return f"{type(exc).__name__}: {exc}"
    return repr(result.tobytes()) if isinstance(result, np.ndarray) else repr(result)


@pytest.mark.parametrize("where", [(47.397742, 8.545594, 488.0), (-33.9, 151.2, -20.0), (89.9, 179.9, 0.0),
                                   (-90.0, -180.0, 1e4), (0.0, -0.0, 0.0)])
def test_degE7_conversions_match_their_reference(where):
    """ne_to_e7 and e7_to_ne equal the conversions they are made of, on random offsets, far
    points, the edges of the ranges and values that do not convert (the same errors)."""
    origin = GeoOrigin(*where)
    rng = np.random.default_rng(21)
    offsets = [*(rng.normal(size=(3000, 2)) * 5000.0).tolist(), *(rng.normal(size=(300, 2)) * 2e7).tolist(),
               [0.0, 0.0], [-0.0, 0.0], [1e308, 1e308], [float("nan"), 0.0], [0.0, float("inf")], [1e-300, -1e-300]]
    for ne in offsets:
        assert _either(origin.ne_to_e7, np.array(ne)) == _either(_reference_ne_to_e7, origin, np.array(ne))
    lat0, lon0 = units.deg_to_e7(origin.lat_deg), units.deg_to_e7(origin.lon_deg)
    e7s = [(lat0 + int(dn), lon0 + int(de)) for dn, de in (rng.normal(size=(3000, 2)) * 1e5).tolist()]
    e7s += [(900000000, 1800000000), (-900000000, -1800000000), (900000001, 0), (0, -1800000001), (0, 0),
            (2**31 - 1, -(2**31)), (10**30, 0)]
    for lat_e7, lon_e7 in e7s:
        assert _either(origin.e7_to_ne, lat_e7, lon_e7) == _either(_reference_e7_to_ne, origin, lat_e7, lon_e7)


def _reference_to_geodetic(origin: GeoOrigin, ned_m) -> tuple[float, float, float]:
    """GeoOrigin.to_geodetic with its input read through ravel() and checked by all()."""
    if type(ned_m) is np.ndarray and ned_m.dtype == np.float64:
        values = ned_m.ravel().tolist()
    else:
        try:
            values = list(map(float, ned_m.ravel().tolist() if isinstance(ned_m, np.ndarray) else ned_m))
        except (TypeError, ValueError):
            values = []
    if len(values) == 2:
        values.append(0.0)
    if len(values) != 3 or not all(map(math.isfinite, values)):
        raise ValueError(f"ned_m must be 2 or 3 finite values, got {ned_m!r}")
    (x0, y0, z0), ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22)), _ = origin._frame()
    n, e, d = values
    x = x0 + r00 * n + r10 * e + r20 * d
    y = y0 + r01 * n + r11 * e + r21 * d
    z = z0 + r02 * n + r12 * e + r22 * d
    lat, lon, alt = units._ecef_to_geodetic(x, y, z)
    return math.degrees(lat), math.degrees(lon), alt


def test_to_geodetic_matches_its_reference_for_every_kind_of_input():
    origin = GeoOrigin(47.397742, 8.545594, 488.0)
    rng = np.random.default_rng(4)
    inputs = [np.array(v) for v in (rng.normal(size=(500, 3)) * 3000.0).tolist()]
    inputs += [np.array(v) for v in (rng.normal(size=(500, 2)) * 3000.0).tolist()]
    grid = np.arange(12.0).reshape(3, 4)
    inputs += [np.array([[1.0, 2.0]]), np.array([[1.0], [2.0], [3.0]]), grid[:, 0], grid[0, ::2], grid[0, :3],
               np.array([1, 2]), np.array([1.0, 2.0], dtype=np.float32), [1.0, 2.0], (1, 2, 3), [1.0, 2.0, 3.0, 4.0],
               np.array([float("nan"), 0.0]), np.array([0.0, 0.0, float("inf")]), [0.0, float("-inf")],
               np.zeros(0), np.zeros(1), np.array(5.0), "ab", ["x", 1.0], None, np.array([1e308, 1e308, 0.0])]
    for ned in inputs:
        assert _either(origin.to_geodetic, ned) == _either(_reference_to_geodetic, origin, ned)
