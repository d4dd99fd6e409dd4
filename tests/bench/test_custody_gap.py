"""bench/custody_gap.py's staleness: how long each target has gone unseen, from the coverage
rule's samples, worked out by hand."""

import numpy as np

from bench.custody_gap import staleness_s
from tools.metrics import SEEN_WITHIN_S


def test_staleness_counts_from_the_last_sample_seen_plus_the_rules_second():
    times = np.array([2.0, 2.5, 3.0, 3.5, 4.0])
    seen = np.array([[True, False], [False, False], [False, True], [True, False], [False, False]])
    stale = staleness_s(times, seen)
    np.testing.assert_allclose(stale[:, 0], [0.0, 0.5 + SEEN_WITHIN_S, 1.0 + SEEN_WITHIN_S, 0.0,
                                             0.5 + SEEN_WITHIN_S])
    # target 2, not seen before 3.0 s: the time since the start until then
    np.testing.assert_allclose(stale[:, 1], [2.0, 2.5, 0.0, 0.5 + SEEN_WITHIN_S, 1.0 + SEEN_WITHIN_S])
