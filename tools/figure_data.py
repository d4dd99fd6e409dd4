"""What Fig. 4 needs beyond the error samples: the city as plain data (``trajectories.json``).

``trajectories.json`` holds, per method, one sample run: ``times_s``, ``uav_ne_m`` (T, U, 2) and
``target_ne_m`` (T, K, 2) of the truth, ``estimate_ne_m`` (T, K, 2) of the first UAV's own
estimates, and ``city`` from :func:`city_layout`, so ``cooptrack report`` draws the map under the
tracks without rebuilding the city.
"""

from __future__ import annotations


def city_layout(city) -> dict:
    """The streets and buildings of a :class:`vehicle_sim.world.City`, in local metres.

    ``street_coords_m``: the north (and east) coordinates of the street centre lines, which run
    the whole city both ways; ``street_width_m``; ``buildings``: ``[n_min, e_min, n_max, e_max,
    height_m]`` per building footprint.
    """
    boxes = [[float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]), float(-lo[2])]
             for lo, hi in zip(city.box_min_ned_m, city.box_max_ned_m)]
    return {"street_coords_m": [float(c) for c in city.street_coords_m],
            "street_width_m": float(city.config.street_width_m), "buildings": boxes}
