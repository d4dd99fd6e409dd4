"""What a simulated run briefs its trackers with: the generated city as the map, and the cue of
the run's seed (:func:`vehicle_sim.initial.mission_cue`).

A tracker takes its map and cue as data (:func:`gcs.config.tracker_setup`); the runners, the
tests and the studies that fly the simulator build them here from the scenario and seed.
"""

from __future__ import annotations

from typing import Any

from gcs.config import TrackerSetup, tracker_setup
from mission.city_map import CityMap
from mission.cue import Cue
from mission.geojson_map import parse_map
from mission.scenario import Scenario
from protocol.messages import CooptrackMode
from protocol.units import GeoOrigin
from vehicle_sim.initial import mission_cue
from vehicle_sim.world import City


def simulated_tracker_setup(scenario: Scenario, seed: int, sysid: int, mode: CooptrackMode,
                            mavlink: Any, city: City | None = None) -> TrackerSetup:
    """The tracker of UAV ``sysid`` in run ``seed`` of ``scenario`` over its generated city."""
    city = City(scenario.city) if city is None else city
    return tracker_setup(scenario, mission_cue(scenario, seed, city), city, sysid, mode, mavlink)


def scenario_origin(scenario: Scenario) -> GeoOrigin:
    o = scenario.origin
    return GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m)


def recorded_mission(scenario: Scenario, seed: int | None, cue: Cue | None,
                     map_document: dict[str, Any] | None) -> tuple[Cue, CityMap]:
    """The cue and map a tracker was given, as its run manifest records them: the recorded cue
    (or the seed's, in a manifest of cooptrack 0.2) and the recorded GeoJSON map (or, when there is
    none, the scenario's generated city). Raises MapError for a recorded map that does not parse."""
    city = (City(scenario.city) if map_document is None
            else parse_map(map_document, scenario_origin(scenario), "the recorded map").city)
    if cue is None:
        if seed is None:
            raise ValueError("a tracker's cue needs the cue or the run's seed")
        cue = mission_cue(scenario, seed, City(scenario.city))
    return cue, city
