"""A hostile team member for experiments: a peer that reports confidently wrong estimates.

It joins the team link with its own system id and, every plan period, broadcasts a
TARGET_ESTIMATE for every target: the true position moved by ``offset_m`` in a direction that
turns slowly, with a tiny covariance (``sigma_m``), so that plain min-det fusion (Algorithm 1)
prefers it to every honest estimate. It has no vehicle and makes no claims.
"""

from __future__ import annotations

import math

import numpy as np

from protocol import messages
from protocol.units import GeoOrigin
from vehicle_sim.targets import TargetTruth


class LyingPeer:
    def __init__(self, sysid: int, truth: TargetTruth, origin: GeoOrigin, offset_m: float = 150.0,
                 sigma_m: float = 0.1) -> None:
        self.sysid, self.truth, self.origin = sysid, truth, origin
        self.offset_m, self.sigma_m = offset_m, sigma_m

    def messages(self, t_s: float) -> list:
        positions, velocities = self.truth.state_at(t_s)
        angle = 0.05 * t_s  # rad: the lie turns slowly, so it cannot be undone by a fixed bias
        shift = self.offset_m * np.array([math.cos(angle), math.sin(angle)])
        cov = np.diag([self.sigma_m**2] * 2 + [0.01] * 2)
        return [
            messages.TargetEstimate(t_s, k + 1, positions[k] + shift, velocities[k], cov, t_s,
                                    messages.EstimateFlags.OWN_OBSERVATION).to_mavlink(self.origin)
            for k in range(len(positions))
        ]
