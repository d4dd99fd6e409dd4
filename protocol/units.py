"""The one place for MAVLink unit conversions and geodetic <-> local NED.

MAVLink carries integers in scaled units (degE7, mm, cdeg, us); the rest of cooptrack uses SI
floats in a local NED frame about the scenario origin (DESIGN.md section 3). Every conversion at
the MAVLink boundary goes through these functions. Geodetic conversion uses pymap3d on the
WGS-84 ellipsoid; altitudes are ellipsoidal heights in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d

DEG_E7 = 1e7
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1


def _finite(value: float, name: str) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def deg_to_e7(deg: float) -> int:
    """Degrees to integer degE7 (rounded to nearest, about 1.1 cm of latitude)."""
    value = round(_finite(deg, "angle") * DEG_E7)
    if not INT32_MIN <= value <= INT32_MAX:
        raise ValueError(f"{deg} deg does not fit an int32 degE7 field")
    return value


def e7_to_deg(deg_e7: int) -> float:
    """Integer degE7 to degrees."""
    return deg_e7 / DEG_E7


def m_to_mm(m: float) -> int:
    """Metres to integer millimetres (rounded)."""
    return round(_finite(m, "length") * 1000.0)


def mm_to_m(mm: int) -> float:
    """Integer millimetres to metres."""
    return mm / 1000.0


def deg_to_cdeg(deg: float) -> int:
    """Degrees to integer centidegrees (rounded)."""
    return round(_finite(deg, "angle") * 100.0)


def cdeg_to_deg(cdeg: int) -> float:
    """Integer centidegrees to degrees."""
    return cdeg / 100.0


def s_to_us(t_s: float) -> int:
    """Seconds to integer microseconds (rounded); negative times are rejected."""
    value = round(_finite(t_s, "time") * 1e6)
    if value < 0:
        raise ValueError(f"time must be >= 0 s, got {t_s}")
    return value


def us_to_s(t_us: int) -> float:
    """Integer microseconds to seconds."""
    return t_us / 1e6


@dataclass(frozen=True)
class GeoOrigin:
    """Scenario origin: WGS-84 latitude and longitude (deg) and ellipsoidal height (m).

    The local frame is NED (north, east, down) in metres about this point; ground level in the
    scenario is down = 0, i.e. altitude ``alt_m``.
    """

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            object.__setattr__(self, name, _finite(getattr(self, name), name))
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"lat_deg must be within [-90, 90], got {self.lat_deg}")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"lon_deg must be within [-180, 180], got {self.lon_deg}")

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float | None = None) -> np.ndarray:
        """Geodetic point to NED metres ``[north, east, down]`` (alt defaults to the origin's)."""
        alt = self.alt_m if alt_m is None else _finite(alt_m, "alt_m")
        if not (-90.0 <= _finite(lat_deg, "lat_deg") <= 90.0 and -180.0 <= _finite(lon_deg, "lon_deg") <= 180.0):
            raise ValueError(f"not a WGS-84 position: lat {lat_deg} deg, lon {lon_deg} deg")
        n, e, d = pymap3d.geodetic2ned(lat_deg, lon_deg, alt, self.lat_deg, self.lon_deg, self.alt_m)
        return np.array([float(n), float(e), float(d)])

    def to_geodetic(self, ned_m: np.ndarray) -> tuple[float, float, float]:
        """NED metres (``[n, e]`` means ground level, down = 0) to ``(lat_deg, lon_deg, alt_m)``."""
        ned = np.asarray(ned_m, dtype=float).reshape(-1)
        if ned.shape == (2,):
            ned = np.array([ned[0], ned[1], 0.0])
        if ned.shape != (3,) or not np.all(np.isfinite(ned)):
            raise ValueError(f"ned_m must be 2 or 3 finite values, got {ned_m!r}")
        lat, lon, alt = pymap3d.ned2geodetic(ned[0], ned[1], ned[2], self.lat_deg, self.lon_deg, self.alt_m)
        return float(lat), float(lon), float(alt)

    def ne_to_e7(self, ne_m: np.ndarray) -> tuple[int, int]:
        """Ground-level north/east metres to ``(lat, lon)`` in degE7."""
        lat, lon, _ = self.to_geodetic(ne_m)
        return deg_to_e7(lat), deg_to_e7(lon)

    def e7_to_ne(self, lat_e7: int, lon_e7: int) -> np.ndarray:
        """``(lat, lon)`` degE7 to north/east metres at the origin's altitude, shape (2,)."""
        return self.to_ned(e7_to_deg(lat_e7), e7_to_deg(lon_e7))[:2]
