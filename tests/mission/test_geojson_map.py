"""Maps as GeoJSON: the scenario's city out and back, a hand-made file, broken files."""

import json

import numpy as np
import pytest

from mission.geojson_map import MapError, map_document, parse_map, read_map, write_map
from mission.scenario import load_scenario
from tests.foreign_vehicle import HAND_MAP, ORIGIN, north_east
from tools.simulated_mission import scenario_origin
from vehicle_sim.world import City
from protocol.units import GeoOrigin


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


def test_the_city_goes_out_and_back(tmp_path, scenario):
    city, origin = City(scenario.city), scenario_origin(scenario)
    path = tmp_path / "city.geojson"
    write_map(path, city, origin)
    loaded = read_map(path, origin)
    back = loaded.city
    assert loaded.skipped == 0 and back.n_buildings == city.n_buildings
    assert len(back.roads.node_ne_m) == len(city.roads.node_ne_m) and len(back.roads.edges) == len(city.roads.edges)
    np.testing.assert_allclose(np.sort(back.roads.node_ne_m, axis=0), np.sort(city.roads.node_ne_m, axis=0),
                               atol=1e-6)
    np.testing.assert_allclose(back.building_heights_m, city.building_heights_m)
    rng = np.random.default_rng(1)
    p0 = np.c_[rng.uniform(-400, 400, (5000, 2)), np.full(5000, -100.0)]
    p1 = np.c_[rng.uniform(-400, 400, (5000, 2)), np.zeros(5000)]
    assert (back.line_of_sight_many(p0, p1) != city.line_of_sight_many(p0, p1)).sum() == 0
    document = json.loads(path.read_text())
    kinds = [f["geometry"]["type"] for f in document["features"]]
    assert kinds.count("LineString") == len(city.streets) and kinds.count("Polygon") == city.n_buildings
    ring = document["features"][-1]["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1] and -180 <= ring[0][0] <= 180  # closed, [lon, lat]


def test_a_hand_made_map():
    """Two crossing streets and a bend; a box, an L and a triangle; a fountain skipped."""
    origin = GeoOrigin(*ORIGIN)
    loaded = parse_map(HAND_MAP, origin)
    city = loaded.city
    assert loaded.skipped == 1 and len(city.streets) == 3 and city.n_buildings == 3
    assert [s.width_m for s in city.streets] == [12.0, 10.0, 8.0]
    # nodes: 2 + 2 street ends, the crossing, the bend's 3 points (its start on Main Street)
    assert len(city.roads.node_ne_m) == 8
    crossing = next(k for k, p in enumerate(city.roads.node_ne_m) if np.hypot(*p) < 0.5)
    assert len(city.roads.neighbors[crossing]) == 4
    lat, lon = HAND_MAP["features"][3]["geometry"]["coordinates"][0][0][::-1]
    np.testing.assert_allclose(city.buildings[0].footprint_ne_m[0], north_east(lat, lon), atol=0.05)
    # the triangle hides a point behind it from a low viewpoint, not from overhead
    behind = np.array([-60.0, -100.0, 0.0])
    assert not city.line_of_sight(np.array([0.0, 0.0, -10.0]), behind)
    assert city.line_of_sight(np.array([-60.0, -100.0, -100.0]), behind)
    assert not city.line_of_sight(np.array([-50.0, -50.0, -100.0]), np.array([-50.0, -50.0, 0.0]))  # its roof


def _with(feature):
    return {"type": "FeatureCollection", "features": [HAND_MAP["features"][0], feature]}


def _line(coordinates, **properties):
    return {"type": "Feature", "properties": properties, "geometry": {"type": "LineString", "coordinates": coordinates}}


def _polygon(ring, **properties):
    return {"type": "Feature", "properties": properties, "geometry": {"type": "Polygon", "coordinates": [ring]}}


SQUARE = [[8.5456, 47.3977], [8.5457, 47.3977], [8.5457, 47.3978], [8.5456, 47.3978], [8.5456, 47.3977]]


@pytest.mark.parametrize(("document", "words"), [
    ([], "expected a GeoJSON FeatureCollection"),
    ({"type": "Feature"}, "expected a GeoJSON FeatureCollection"),
    ({"type": "FeatureCollection", "features": []}, "no streets"),
    (_with({"type": "Point"}), "features[1]: not a GeoJSON Feature"),
    (_with(_line([[8.5456, 47.3977]], width_m=5)), "at least 2 positions"),
    (_with(_line([[8.5456, 47.3977], [8.5457]], width_m=5)), "position 1 must be [longitude, latitude]"),
    (_with(_line([[8.5456, 47.3977], [8.5457, "x"]], width_m=5)), "latitude: expected a finite number"),
    (_with(_line([[8.5456, 47.3977], [8.5457, 95.0]], width_m=5)), "not a geodetic position"),
    (_with(_line([[8.5456, 47.3977], [8.5457, 47.3977]], width_m=-1)), "width_m: must be positive"),
    (_with(_polygon(SQUARE[:-1], height_m=10)), "must end where it starts"),
    (_with(_polygon(SQUARE[:2] + [SQUARE[0]], height_m=10)), "at least 4 positions"),
    (_with(_polygon([SQUARE[0], SQUARE[1], SQUARE[0], SQUARE[0]], height_m=10)), "no area"),
    (_with(_polygon(SQUARE, height_m="tall")), "height_m: expected a finite number"),
    (_with({"type": "Feature", "properties": {"height_m": 3}, "geometry": {"type": "Polygon", "coordinates": 5}}),
     "coordinates must be nested lists"),
])
def test_a_broken_map_is_a_clear_error(document, words):
    with pytest.raises(MapError) as err:
        parse_map(document, GeoOrigin(*ORIGIN), source="m.geojson")
    assert "m.geojson" in str(err.value) and words in str(err.value)


def test_a_file_that_is_not_json_is_a_clear_error(tmp_path):
    path = tmp_path / "m.geojson"
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(MapError, match="cannot read the map"):
        read_map(path, GeoOrigin(*ORIGIN))


def test_the_document_of_the_generated_city_is_plain_json(scenario):
    document = map_document(City(scenario.city), scenario_origin(scenario))
    assert json.loads(json.dumps(document)) == document
