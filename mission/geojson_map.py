"""A map as a GeoJSON file (RFC 7946: WGS-84 longitude, latitude): streets and buildings.

* A **street** is a ``LineString`` (or ``MultiLineString``) feature with a ``width_m`` property.
* A **building** is a ``Polygon`` (or ``MultiPolygon``) feature with a ``height_m`` property: its
  exterior ring is the footprint; holes are not modelled (a courtyard blocks the view as the
  building does, the cautious choice for line of sight).

Any other feature (a point of interest, a park) is skipped and counted (:attr:`MapFile.skipped`);
a feature that looks like a street or building but is malformed is an error (:class:`MapError`
names the feature and the problem). Coordinates become local NED metres about the mission
origin, on the ground.

``cooptrack map export`` writes a scenario's generated city with :func:`map_document`;
``cooptrack tracker --map FILE`` reads one with :func:`read_map`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mission.city_map import Building, CityMap, Street
from mission.json_file import read_json
from protocol.units import GeoOrigin

MAX_FEATURES = 100_000
"""Most features a map file may hold (the road graph is built by pairwise crossing tests)."""


class MapError(ValueError):
    """A map file is unreadable or holds a street or building the tracker cannot use."""


@dataclass(frozen=True, eq=False)
class MapFile:
    """A map read from a file, how many of its features were not streets or buildings, and the
    GeoJSON document it came from (a tracker's run manifest keeps it)."""

    city: CityMap
    skipped: int
    document: dict[str, Any]


def map_document(city: CityMap, origin: GeoOrigin) -> dict[str, Any]:
    """The GeoJSON FeatureCollection of a map (module docstring)."""
    def ring(points_ne: np.ndarray) -> list[list[float]]:
        out = []
        for p in points_ne:
            lat, lon, _ = origin.to_geodetic(p)
            out.append([lon, lat])
        return out

    features = [_feature("LineString", ring(s.centreline_ne_m), {"width_m": s.width_m})
                for s in city.streets]
    for b in city.buildings:
        closed = ring(b.footprint_ne_m)
        features.append(_feature("Polygon", [closed + [closed[0]]], {"height_m": b.height_m}))
    return {"type": "FeatureCollection", "features": features}


def write_map(path: str | Path, city: CityMap, origin: GeoOrigin) -> None:
    Path(path).write_text(json.dumps(map_document(city, origin)) + "\n", encoding="utf-8")


def read_map(path: str | Path, origin: GeoOrigin) -> MapFile:
    """Read a GeoJSON map file; MapError names the file and the problem."""
    return parse_map(read_json(path, MapError, "the map"), origin, source=str(path))


def parse_map(document: Any, origin: GeoOrigin, source: str = "the map") -> MapFile:
    """A map from its GeoJSON document (module docstring)."""
    if not isinstance(document, dict) or document.get("type") != "FeatureCollection" \
            or not isinstance(document.get("features"), list):
        raise MapError(f'{source}: expected a GeoJSON FeatureCollection with a "features" list')
    features = document["features"]
    if len(features) > MAX_FEATURES:
        raise MapError(f"{source}: {len(features)} features; at most {MAX_FEATURES}")
    streets, buildings, skipped = [], [], 0
    for k, feature in enumerate(features):
        where = f"{source}: features[{k}]"
        kind, parts, value = _classify(feature, where)
        if kind == "street":
            streets += [Street(_points(line, origin, where, 2), value) for line in parts]
        elif kind == "building":
            buildings += [Building(_footprint(polygon, origin, where), value) for polygon in parts]
        else:
            skipped += 1
    if not streets:
        raise MapError(f"{source}: no streets (LineString features with a width_m property)")
    return MapFile(CityMap(streets, buildings), skipped, document)


def _feature(geometry_type: str, coordinates: Any, properties: dict[str, float]) -> dict[str, Any]:
    return {"type": "Feature", "geometry": {"type": geometry_type, "coordinates": coordinates},
            "properties": properties}


def _classify(feature: Any, where: str) -> tuple[str, list[Any], float]:
    """("street" | "building" | "other", the geometry's parts, the width or height)."""
    if not isinstance(feature, dict) or feature.get("type") != "Feature":
        raise MapError(f"{where}: not a GeoJSON Feature")
    geometry, properties = feature.get("geometry"), feature.get("properties") or {}
    if not isinstance(geometry, dict) or not isinstance(properties, dict):
        raise MapError(f"{where}: a Feature needs a geometry object and a properties object or null")
    shape, coordinates = geometry.get("type"), geometry.get("coordinates")
    if shape in ("LineString", "MultiLineString") and "width_m" in properties:
        parts = [coordinates] if shape == "LineString" else coordinates
        return "street", _list(parts, where), _positive(properties["width_m"], f"{where}: width_m")
    if shape in ("Polygon", "MultiPolygon") and "height_m" in properties:
        parts = [coordinates] if shape == "Polygon" else coordinates
        return "building", _list(parts, where), _positive(properties["height_m"], f"{where}: height_m")
    return "other", [], 0.0


def _footprint(polygon: Any, origin: GeoOrigin, where: str) -> np.ndarray:
    rings = _list(polygon, where)
    if not rings:
        raise MapError(f"{where}: a Polygon needs an exterior ring")
    points = _points(rings[0], origin, where, 4)
    if np.hypot(*(points[0] - points[-1])) > 1e-6:
        raise MapError(f"{where}: a Polygon's ring must end where it starts (RFC 7946 3.1.6)")
    footprint = points[:-1]
    if abs(_area(footprint)) < 1e-6:
        raise MapError(f"{where}: the footprint has no area")
    return footprint


def _points(line: Any, origin: GeoOrigin, where: str, least: int) -> np.ndarray:
    positions = _list(line, where)
    if len(positions) < least:
        raise MapError(f"{where}: needs at least {least} positions, got {len(positions)}")
    out = np.empty((len(positions), 2))
    for i, position in enumerate(positions):
        if not isinstance(position, list) or len(position) not in (2, 3):
            raise MapError(f"{where}: position {i} must be [longitude, latitude] (or with altitude)")
        lon = _number(position[0], f"{where}: position {i} longitude")
        lat = _number(position[1], f"{where}: position {i} latitude")
        try:
            out[i] = origin.to_ned(lat, lon)[:2]
        except ValueError as exc:
            raise MapError(f"{where}: position {i}: {exc}") from None
    return out


def _area(ring: np.ndarray) -> float:
    n, e = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(n, np.roll(e, -1)) - np.dot(e, np.roll(n, -1)))


def _list(value: Any, where: str) -> list[Any]:
    if not isinstance(value, list):
        raise MapError(f"{where}: coordinates must be nested lists, got {type(value).__name__}")
    return value


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MapError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _positive(value: Any, where: str) -> float:
    number = _number(value, where)
    if number <= 0.0:
        raise MapError(f"{where}: must be positive, got {number}")
    return number
