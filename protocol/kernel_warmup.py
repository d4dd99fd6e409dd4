"""Readying the protocol's compiled (numba) kernels before a real-time loop needs them.

The message path runs these kernels: the checks of every TARGET_ESTIMATE
(:func:`protocol.validation.estimate_fault` when one is built,
:func:`~protocol.validation.received_estimate_fault` when one is received, both around
:func:`~protocol.validation.covariance_fault`, which :func:`~protocol.validation.check_covariance`
also calls) and the geodetic conversions of :class:`protocol.units.GeoOrigin`
(``_latitude_and_height`` for NED -> WGS-84, ``_ned_from_geodetic``, ``_geodetic_to_local`` and
``_geodetic_to_ecef`` for WGS-84 -> NED). numba compiles each at its first call (about a second
for all, on a cold cache) or loads it from its cache on disk (milliseconds). :func:`warm_up` calls
each once with the argument types the message path passes (every kernel has one: float64
scalars, C-contiguous float64 arrays), so a node that calls it before its loop never compiles
inside it (``tests/protocol/test_proto_kernel_warmup.py`` checks).
"""

from __future__ import annotations

import numpy as np

from protocol.messages import TargetEstimate
from protocol.units import GeoOrigin
from protocol.validation import check_covariance


def warm_up() -> None:
    """Compile, or load from numba's cache, every protocol kernel for the message path's types."""
    check_covariance(np.eye(4))
    origin = GeoOrigin(0.0, 0.0)
    origin.to_ned(*origin.to_geodetic([1.0, 1.0])[:2])
    estimate = TargetEstimate(0.0, 1, np.zeros(2), np.zeros(2), np.eye(4))
    TargetEstimate.from_mavlink(estimate.to_mavlink(origin), origin)
