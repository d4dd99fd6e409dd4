"""GOSPA: the generalized optimal sub-pattern assignment metric between estimates and truth.

Rahmathullah, García-Fernández and Svensson, "Generalized optimal sub-pattern assignment
metric", Proc. 20th Int. Conf. on Information Fusion, 2017, eq. (1) with alpha = 2 (their
Proposition 1). For a set X of estimated positions and a set Y of true positions,

    d(X, Y) = ( min over assignments g of  sum_(i,j) in g  d(x_i, y_j)^p
                + (c^p / 2) (|X| + |Y| - 2 |g|) )^(1/p)

where only pairs closer than the cut-off c may be assigned: an estimate farther than c from every
truth is a false estimate, a truth with no estimate within c a missed one, each costing c^p / 2.
With alpha = 2 the value splits into a localisation part (the assigned pairs' distances), a
missed part and a false part. :func:`assign` also gives the assignment itself, which the metrics
use for identity switches, false tracks and the per-target error through the assignment. It is label-free: it judges where the estimates are, not which
target each one claims to be. Distances are horizontal (north, east), in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

CUTOFF_M = 100.0
ORDER_P = 1.0


@dataclass(frozen=True)
class Gospa:
    """One GOSPA value and its parts (all in metres^p; metres for p = 1)."""

    total: float
    localisation: float
    missed: float
    false: float


@dataclass(frozen=True, eq=False)
class Assignment:
    """GOSPA's optimal assignment of ``estimate_count`` estimates to M truths, and its value.

    ``estimate_of_truth`` (M,) int: the index of the estimate assigned to truth j (closer than
    c), or -1 when truth j is missed; an estimate assigned to no truth is a false estimate.
    """

    estimate_of_truth: np.ndarray
    estimate_count: int
    gospa: Gospa

    @property
    def false_estimates(self) -> int:
        """How many estimates are assigned to no truth (the false part is this times c^p / 2)."""
        return self.estimate_count - int(np.count_nonzero(self.estimate_of_truth >= 0))


def gospa(estimates_ne_m: np.ndarray, truths_ne_m: np.ndarray, c: float = CUTOFF_M,
          p: float = ORDER_P) -> Gospa:
    """GOSPA (alpha = 2) between (N, 2) estimated and (M, 2) true positions."""
    return assign(estimates_ne_m, truths_ne_m, c, p).gospa


def assign(estimates_ne_m: np.ndarray, truths_ne_m: np.ndarray, c: float = CUTOFF_M,
           p: float = ORDER_P) -> Assignment:
    """GOSPA's optimal assignment (alpha = 2) between (N, 2) estimated and (M, 2) true positions."""
    x = np.asarray(estimates_ne_m, float).reshape(-1, 2)
    y = np.asarray(truths_ne_m, float).reshape(-1, 2)
    half = c**p / 2.0
    estimate_of_truth = np.full(len(y), -1, dtype=np.int64)
    if len(x) == 0 or len(y) == 0:
        missed, false = half * len(y), half * len(x)
        return Assignment(estimate_of_truth, len(x), Gospa((missed + false) ** (1.0 / p), 0.0, missed, false))
    d = np.hypot(x[:, None, 0] - y[None, :, 0], x[:, None, 1] - y[None, :, 1])
    # a pair at or beyond c costs c^p either way (assigned at c, or both ends unassigned at c^p / 2)
    cost = np.minimum(d, c) ** p
    rows, cols = linear_sum_assignment(cost)
    assigned = d[rows, cols] < c
    estimate_of_truth[cols[assigned]] = rows[assigned]
    localisation = float(np.sum(cost[rows, cols][assigned]))
    pairs = int(np.count_nonzero(assigned))
    missed, false = half * (len(y) - pairs), half * (len(x) - pairs)
    value = Gospa((localisation + missed + false) ** (1.0 / p), localisation, missed, false)
    return Assignment(estimate_of_truth, len(x), value)
