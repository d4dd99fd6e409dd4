"""A clairvoyant yardstick for coverage: how much of the time could our UAVs see the targets?

Coverage is ``bench/camera_coverage.py``'s rule, as :func:`tools.metrics.coverage_summary` counts
it: every 0.5 s from t = 2 s, a target is seen by a UAV that detected it within the last 1.0 s,
and by the team when any UAV did. The tracker is judged on it; this bench asks what a planner
that knows the future could reach with the same vehicles.

The vehicles are the simulator's own (:class:`vehicle_sim.sim.VehicleSim`, built from the scenario
and seed as :class:`vehicle_sim.node.VehicleNode` builds them, so the start states are the
experiment's): airframe, orbit guidance, gimbal limits and slew, camera, range, line of sight and
detection luck are all ours. Only the commands differ: every 0.1 s (the tracker's plan period)
the planner of :mod:`bench.bound_planner`, which reads the true target paths, sends
``command_mount`` and, every 2 s, ``command_waypoint`` (a loiter centre at the scenario's loiter
radius). A target counts as observed when a simulated camera frame detects it.

Usage: python -m bench.coverage_bound [--scenario FILE] [--seeds 1-8] [--processes 2]
[--duration S] [--no-buildings] [--tracker] [--methods M1,M2], from the project root (it imports its neighbours in
``bench/``). Prints a table; asserts nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from multiprocessing import Pool

import numpy as np

from bench.bound_planner import (
    PlannerConfig, candidate_centres, centre_holds, choose_aim, choose_team_centres, rollout,
)
from tools.metrics import SAMPLE_PERIOD_S, SEEN_WITHIN_S, coverage_summary
from tools.runtime import METHOD_NAMES
from vehicle_sim.initial import uav_start_state, vehicle_rng
from vehicle_sim.physics import GRAVITY_MPS2
from vehicle_sim.pose import Pose
from mission.scenario import Scenario, ScenarioError, load_scenario, parse_scenario
from mission.scenario_text import scenario_toml
from vehicle_sim.sim import VehicleSim
from vehicle_sim.targets import TargetTruth
from vehicle_sim.world import City


@dataclass(frozen=True)
class SeenRecord:
    """What :func:`tools.metrics.coverage_summary` reads of a run: times_s (T,) and own_seen
    (U, T, K), whether UAV u detected target k within SEEN_WITHIN_S of sample t."""

    times_s: np.ndarray
    own_seen: np.ndarray


def no_buildings(scenario: Scenario) -> Scenario:
    """The same scenario with every block open (``city.open_block_fraction = 1``): no buildings,
    the same roads and target routes; validated as a scenario file is."""
    open_city = dataclasses.replace(scenario, city=dataclasses.replace(scenario.city, open_block_fraction=1.0))
    return parse_scenario(scenario_toml(open_city), source=f"{scenario.source} with no buildings")


class _Team:
    """The UAVs of one run and the planner's state."""

    def __init__(self, scenario: Scenario, seed: int, config: PlannerConfig) -> None:
        self.scenario, self.config = scenario, config
        self.city = City(scenario.city)
        self.truth = TargetTruth(self.city, scenario.targets, seed)
        self.sims = [VehicleSim(scenario, self.city, self.truth, uav_start_state(scenario, self.city, seed, i),
                                vehicle_rng(seed, i)) for i in range(scenario.uavs.count)]
        camera = self.sims[0].camera
        half = 0.5 * camera.vertical_fov_rad if config.cone_half_angle_deg is None else math.radians(
            config.cone_half_angle_deg)
        self.cos_half_angle = math.cos(half)
        self.holds = [0] * len(self.sims)  # each camera's present holds (bit masks)

    def plan_centres(self, t_s: float) -> None:
        """Choose and command every UAV's loiter centre (bench.bound_planner, "Loiter centres")."""
        c, u = self.config, self.scenario.uavs
        n = int(round(c.horizon_s / c.horizon_sample_s))
        times = t_s + c.horizon_sample_s * np.arange(1, n + 1)
        targets = np.stack([self.truth.positions_ned_at(float(t)) for t in times])  # (T, K, 3)
        reach = u.airspeed_mps * c.horizon_s + c.reach_margin_m
        centres, holds, ends = [], [], []
        for sim in self.sims:
            p = sim.state.p_ned_m
            cand = candidate_centres(self.city, p, reach, c.grid_step_m)
            paths = rollout(sim.airframe.to_vector(), cand, u.loiter_radius_m, c)
            centres.append(cand)
            ends.append(paths[:, -1])
            holds.append(centre_holds(paths, -float(p[2]), targets, self.city, self.scenario.camera.range_m,
                                      self.cos_half_angle))
        chosen, _ = choose_team_centres(holds, ends, targets[-1, :, :2], c.alternations, c.idle_tiebreak_per_m)
        for sim, cand, j in zip(self.sims, centres, chosen):
            sim.command_waypoint(np.array([*cand[j], sim.state.p_ned_m[2]]), u.loiter_radius_m)

    def aim_gimbals(self, t_s: float, step_s: float) -> None:
        """Point every camera for the next frame (bench.bound_planner, "Gimbal"), in turn."""
        targets = np.array(self.truth.positions_ned_at(t_s + step_s))
        g = self.scenario.gimbal
        el_limits = (math.radians(g.el_min_deg), math.radians(g.el_max_deg))
        for u, sim in enumerate(self.sims):
            s, pose = sim.state, sim.true_pose()
            yaw_rate = GRAVITY_MPS2 * math.tan(s.roll_rad) / s.airspeed_mps  # coordinated turn
            ahead = Pose(pose.p_ned_m + s.velocity_ned_mps * step_s, pose.roll_rad, pose.pitch_rad,
                         pose.yaw_rad, pose.gimbal_az_rad, pose.gimbal_el_rad)
            other = 0  # the others' holds: this tick's for the UAVs before u, the last tick's for those after
            for h in self.holds[:u] + self.holds[u + 1:]:
                other |= h
            aim = choose_aim(sim.camera, self.city, ahead, pose.yaw_rad + yaw_rate * step_s, el_limits,
                             sim.gimbal.max_rate_rps, targets, other)
            sim.command_mount(aim.mount_pitch_rad, aim.mount_yaw_rad)
            self.holds[u] = aim.holds


def fly_bound(scenario: Scenario, seed: int, duration_s: float | None = None,
              config: PlannerConfig = PlannerConfig()) -> SeenRecord:
    """One run of the clairvoyant planner; which targets each UAV's camera detected, per sample."""
    duration_s = scenario.sim.duration_s if duration_s is None else float(duration_s)
    if not duration_s >= SAMPLE_PERIOD_S:
        raise ValueError(f"a run of {duration_s} s is shorter than one sample period ({SAMPLE_PERIOD_S} s)")
    team = _Team(scenario, seed, config)
    step_s = scenario.tracker.plan_period_s
    sample_every = max(1, int(round(SAMPLE_PERIOD_S / step_s)))
    decide_every = max(1, int(round(config.decision_period_s / step_s)))
    last_seen = np.full((len(team.sims), scenario.targets.count), -np.inf)
    times, seen = [], []
    for i in range(int(round(duration_s / step_s)) + 1):
        t_s = i * step_s
        for u, sim in enumerate(team.sims):
            for frame in sim.step(t_s).frames:
                for detection in frame.detections:
                    if detection.target_id is not None:  # not a false alarm
                        last_seen[u, detection.target_id] = frame.capture_time_s
        if i % sample_every == 0 and i > 0:
            times.append(t_s)
            seen.append(t_s - last_seen <= SEEN_WITHIN_S)
        if i % decide_every == 0:
            team.plan_centres(t_s)
        team.aim_gimbals(t_s, step_s)
    return SeenRecord(np.array(times), np.stack(seen, axis=1))


def bound_coverage(scenario: Scenario, seed: int, duration_s: float | None = None,
                   config: PlannerConfig = PlannerConfig()) -> dict:
    """The clairvoyant planner's coverage on one run, as :func:`tools.metrics.coverage_summary`
    gives it: ``{"team": float, "per_uav": [...], "team_holds_0_1_2_3plus": [...]}``."""
    return coverage_summary([fly_bound(scenario, seed, duration_s, config)])


def tracker_coverage(scenario: Scenario, seed: int, duration_s: float | None = None,
                     method: str = "cooperative") -> dict:
    """The tracker's coverage on the same run (a lockstep run of ``method``), the same summary."""
    from tools.lockstep import run_once  # the tracker itself: only for the comparison

    duration_s = scenario.sim.duration_s if duration_s is None else float(duration_s)
    return coverage_summary([run_once(scenario, seed, method, duration_s)])


# ------------------------------------------------------------------ command line
def _job(args: tuple[str, Scenario, int, float]) -> tuple[str, int, SeenRecord, float]:
    """One run of the bound or of a tracker method: (who, seed, record, CPU seconds)."""
    who, scenario, seed, duration_s = args
    start = time.process_time()
    if who == "bound":
        record = fly_bound(scenario, seed, duration_s)
    else:
        from tools.lockstep import run_once

        run = run_once(scenario, seed, who, duration_s)
        record = SeenRecord(run.times_s, run.own_seen)
    return who, seed, record, time.process_time() - start


def _seeds(text: str) -> list[int]:
    """'1-8' or '1,3,5' (or a mix: '1-3,7') as a list of seeds."""
    seeds = []
    try:
        for part in text.split(","):
            lo, _, hi = part.partition("-")
            seeds += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds must look like 1-8 or 1,3,5, got {text!r}") from None
    if not seeds:
        raise argparse.ArgumentTypeError(f"no seeds in {text!r}")
    return seeds


def _row(name: str, summary: dict, cpu_s: float) -> str:
    per_uav = " / ".join(f"{x:.1%}" for x in summary["per_uav"])
    holds = " / ".join(f"{x:.0%}" for x in summary["team_holds_0_1_2_3plus"])
    return f"| {name} | {summary['team']:.1%} | {per_uav} | {holds} | {cpu_s:.1f} |"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", help="scenario TOML file (default: the shipped default scenario)")
    parser.add_argument("--seeds", type=_seeds, default="1-8",
                        help="run seeds (the experiment's initial conditions), as 1-8 or 1,3,5 (default 1-8)")
    parser.add_argument("--processes", type=int, default=2, help="worker processes, one run each at a time (default 2)")
    parser.add_argument("--duration", type=float,
                        help="simulated seconds per run, s (default: the scenario's sim.duration_s)")
    parser.add_argument("--no-buildings", action="store_true",
                        help="open every block (city.open_block_fraction = 1): the same roads and targets, "
                             "no buildings")
    parser.add_argument("--tracker", action="store_true",
                        help="also run the cooperative tracker (a lockstep run) on the same seeds, for comparison")
    parser.add_argument("--methods", default="",
                        help="also run these tracker methods, comma-separated (e.g. cooperative,custody)")
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        if args.no_buildings:
            scenario = no_buildings(scenario)
    except ScenarioError as exc:
        print(f"coverage_bound: {exc}", file=sys.stderr)
        return 2
    duration_s = scenario.sim.duration_s if args.duration is None else args.duration
    seeds = args.seeds
    methods = [m for m in args.methods.split(",") if m] or (["cooperative"] if args.tracker else [])
    unknown = [m for m in methods if m not in METHOD_NAMES]
    if unknown:
        print(f"coverage_bound: unknown methods {unknown}; of {', '.join(METHOD_NAMES)}", file=sys.stderr)
        return 2
    who = ["bound"] + methods
    jobs = [(w, scenario, s, duration_s) for s in seeds for w in who]
    with Pool(args.processes) as pool:
        results = pool.map(_job, jobs)
    print(f"coverage, {scenario.source}, "
          f"seeds {','.join(map(str, seeds))}, {duration_s:g} s runs, samples every {SAMPLE_PERIOD_S} s from 2 s")
    for w in who:
        print(f"\n{'clairvoyant bound' if w == 'bound' else w + ' tracker'}")
        print("| seed | team sees | each UAV sees | team holds 0 / 1 / 2 / 3+ targets | CPU s |")
        print("|---|---|---|---|---|")
        mine = [(s, r, cpu) for v, s, r, cpu in results if v == w]
        for seed, record, cpu in mine:
            print(_row(str(seed), coverage_summary([record]), cpu))
        print(_row("mean", coverage_summary([r for _, r, _ in mine]), float(np.mean([x for *_, x in mine]))))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
