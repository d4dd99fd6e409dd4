"""Stepping a lockstep run and stopping at the bench's sample instants (every 0.5 s from 2 s).

Shared by the coverage, custody-loss and error-budget studies, which look inside the trackers
at the instants the bench's coverage rule samples (``bench/camera_coverage.py``).
"""

from __future__ import annotations

from collections.abc import Iterator

from tools.lockstep import LockstepRun
from mission.scenario import Scenario

SAMPLE_EVERY_STEPS = 5
"""Plan steps between two samples (5 x 0.1 s = 0.5 s)."""
FIRST_SAMPLE_S = 2.0


def runs_processes_method(argv: list[str], runs: int, method: str = "cooperative") -> tuple[int, int, str]:
    """The studies' command line, ``[RUNS] [PROCESSES] [METHOD]``, with these defaults (2 processes)."""
    return (int(argv[0]) if argv else runs, int(argv[1]) if len(argv) > 1 else 2,
            argv[2] if len(argv) > 2 else method)


def sample_instants(scenario: Scenario, seed: int, method: str) -> Iterator[tuple[float, LockstepRun]]:
    """Step a :class:`LockstepRun` through the scenario's duration; yield ``(t_s, run)`` right
    after each step at a sample instant. The run is closed when the iteration ends."""
    run = LockstepRun(scenario, seed, method)
    step_s = scenario.tracker.plan_period_s
    try:
        for i in range(int(round(scenario.sim.duration_s / step_s)) + 1):
            t_s = i * step_s
            run.step(t_s)
            if i % SAMPLE_EVERY_STEPS == 0 and t_s >= FIRST_SAMPLE_S:
                yield t_s, run
    finally:
        run.close()
