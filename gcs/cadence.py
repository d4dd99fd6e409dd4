"""How often a tracker shares what it plans: a cadence on the tracker's plan instants.

The tracker plans every ``plan_period_s`` (0.1 s) and shares its estimates, path claims and gimbal
claims at some of those instants, at the rates of the scenario's ``[tracker]`` section (the paper:
every 0.1 s, 0.1 s and 2 s). :class:`Cadence` decides which instants: it is due at the first
instant asked, then at the first instant at or after each multiple of its period since then.

It is asked with the *nominal* plan instant (the tracker's schedule, not the clock reading of the
tick that ran the plan), so a live tracker whose ticks come a little late or early does not skip a
share that is due; instants a rounding error early count as on time, as in the plan schedule.
A period no longer than the plan period is due at every plan. The plan schedule itself is a
cadence too, started at t = 0 (:attr:`TrackerNode._plan_schedule`).
"""

from __future__ import annotations

import math

SCHEDULE_TOLERANCE_S = 1e-6
"""A tick or instant this close before a scheduled time counts as on time, in the tracker's plan
schedule and in a cadence (tick times such as i * 0.1 and a schedule summed in steps of 0.1
differ by rounding; without it every other plan was skipped)."""


class Cadence:
    """Due once per ``period_s`` at the instants it is asked (see the module docstring)."""

    def __init__(self, period_s: float, first_s: float | None = None) -> None:
        """``first_s``: the first due time; None: the first instant asked."""
        if not period_s >= 0.0:
            raise ValueError(f"period_s must be >= 0, got {period_s}")
        self.period_s = float(period_s)
        self._next_s: float | None = first_s

    def due(self, instant_s: float) -> bool:
        """Whether a share is due at ``instant_s``; if so, the next is scheduled."""
        return self.scheduled(instant_s) is not None

    def scheduled(self, instant_s: float) -> float | None:
        """The due time that ``instant_s`` meets (the latest one at or before it, within the
        tolerance), or None if none is due; if one is, the next is scheduled after it."""
        next_s, period = self._next_s, self.period_s
        if next_s is not None and instant_s + SCHEDULE_TOLERANCE_S < next_s:
            return None
        if next_s is None or period == 0.0 or math.isinf(period):
            self._next_s = instant_s + period
            return instant_s
        # the first multiple of the period after this instant: late instants do not pile up
        missed = math.floor((instant_s + SCHEDULE_TOLERANCE_S - next_s) / period)
        self._next_s = next_s + period * (missed + 1)
        return next_s + period * missed

    def restart(self, instant_s: float) -> None:
        """Count ``instant_s`` as a share: the next is due one period later."""
        self._next_s = instant_s + self.period_s
