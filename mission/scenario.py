"""Scenario configuration: typed, validated, loaded from TOML.

A scenario is everything that is fixed for an experiment: the place, the city, the airframes,
the camera and gimbal, the targets, the navigation-sensor error models, the tracker's parameters and
the simulation timing. Values and their sources are documented in ``scenarios/default.toml``; the
paper (section IV) fixes altitude (100 m), airspeed (13 m/s), camera range (250 m) and field of view
(40 deg), five targets at 5 m/s, two UAVs, 100 s runs, a 2 s gimbal hold, and the sharing periods
(0.1 s, 0.1 s, 2 s).

Each TOML table maps to one frozen dataclass below. Field metadata carries the admissible range;
:func:`load_scenario` rejects syntax errors, missing keys, unknown keys, wrong types and values out
of range with a :class:`ScenarioError` that names the file, the dotted key and the problem.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

GRAVITY_MPS2 = 9.80665
"""Standard gravity, used by the coordinated-turn relation."""

AIRSPEED_RANGE_MPS = (5.0, 30.0)
"""Cruise airspeeds the simulated ArduPlane accepts (its AIRSPEED_CRUISE parameter range), m/s."""
DetectorIdentity = Literal["known", "none"]
"""What a detection says of which target it is: its true id, or nothing (:class:`CameraConfig`)."""
MAX_FALSE_ALARMS_PER_FRAME = 100.0
"""Most clutter detections a camera frame makes on average: far beyond any working detector, and
a bound on what one frame can cost the trackers."""
Association = Literal["gnn", "jpda"]
"""How detections without identity are associated to tracks (:class:`SensorModelConfig`)."""
GimbalKind = Literal["pan_tilt", "three_axis"]
"""What a gimbal's two angles are measured from: the body, or the level frame (:class:`GimbalConfig`)."""
EstimateSharing = Literal["auto", "periodic", "event"]
"""When a tracker sends its estimates to the team (:class:`TrackerConfig`)."""
PathClaimMessage = Literal["PATH_OPTIONS", "PATH_CLAIM"]
"""How a tracker sends its ranked path targets to the team (:class:`TrackerConfig`)."""
EVENT_SHARING_ABOVE_UAVS = 4
"""``estimate_sharing = "auto"`` shares by events (gcs.event_sharing) in teams of more UAVs than
this, and periodically (the paper) in smaller ones."""
GIMBAL_RATE_RANGE_DPS = (1.0, 360.0)
"""Gimbal slew rates the simulated gimbal accepts (its SIM_GIMBAL_RATE parameter range), deg/s."""
MAX_BLOCKS_PER_SIDE = 40
"""Most city blocks along a side: the trackers' road search holds a table of every pair of the
(blocks + 1)^2 intersections (16 bytes each: 45 MB per tracker at 40 x 40 blocks)."""
MAX_ALTITUDE_M = 3000.0
"""Highest flight altitude: the trackers refuse telemetry above 5000 m (gcs.tracker.MAX_ALTITUDE_M),
which leaves room for the GPS error."""


class ScenarioError(ValueError):
    """A scenario file is unreadable or holds a value the simulation cannot use."""


def _rng(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
         hi_open: bool = False) -> dict[str, Any]:
    """Field metadata: admissible closed (or open) interval [lo, hi]."""
    return {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open}


def _f(lo: float | None = None, hi: float | None = None, **kw: bool) -> Any:
    return field(metadata=_rng(lo, hi, **kw))


@dataclass(frozen=True)
class OriginConfig:
    """Geodetic origin of the local NED frame (WGS-84)."""

    lat_deg: float = _f(-90.0, 90.0)
    lon_deg: float = _f(-180.0, 180.0)
    alt_m: float = _f(-500.0, 9000.0)


@dataclass(frozen=True)
class CityConfig:
    """A square grid city centred on the origin (see :mod:`vehicle_sim.world`)."""

    size_m: float = _f(0.0, 20000.0, lo_open=True)
    block_pitch_m: float = _f(0.0, None, lo_open=True)  # size_m / block_pitch_m: 1 to MAX_BLOCKS_PER_SIDE
    street_width_m: float = _f(0.0, None, lo_open=True)
    building_setback_m: float = _f(0.0)
    building_height_min_m: float = _f(0.0, 1000.0)
    building_height_max_m: float = _f(0.0, 1000.0)  # the tallest building on Earth is 828 m
    open_block_fraction: float = _f(0.0, 1.0)
    map_seed: int = _f(0)


@dataclass(frozen=True)
class UavConfig:
    """Airframe and guidance of every UAV (eq. 7 plus a coordinated turn)."""

    count: int = _f(1, 64)
    altitude_m: float = _f(0.0, MAX_ALTITUDE_M, lo_open=True)  # and above city.building_height_max_m
    airspeed_mps: float = _f(*AIRSPEED_RANGE_MPS)
    max_bank_deg: float = _f(0.0, 80.0, lo_open=True)
    roll_time_constant_s: float = _f(0.0, None, lo_open=True)
    course_gain: float = _f(0.0, None, lo_open=True)
    orbit_gain: float = _f(0.0, None, lo_open=True)
    # an orbit about a point of the city stays within the trackers' plausibility margin (1000 m,
    # gcs.team.Plausibility.map_margin_m)
    loiter_radius_m: float = _f(0.0, 1000.0, lo_open=True)
    command_timeout_s: float = _f(0.0, None, lo_open=True)

    @property
    def min_turn_radius_m(self) -> float:
        """Turn radius at the bank limit: Va^2 / (g tan(phi_max))."""
        return self.airspeed_mps**2 / (GRAVITY_MPS2 * math.tan(math.radians(self.max_bank_deg)))


@dataclass(frozen=True)
class CameraConfig:
    """Pinhole camera and detector.

    ``identity``: ``"known"``, every detection carries its target's true id (the paper's
    assumption); ``"none"``, every detection carries the dialect's "no target" id (65535), as a
    detector that gives boxes, not names. ``false_alarms_per_frame``: the Poisson mean of clutter
    detections per frame, each placed uniformly in the image; clutter never carries a target id.
    """

    range_m: float = _f(0.0, None, lo_open=True)
    fov_deg: float = _f(0.0, 180.0, lo_open=True, hi_open=True)
    image_width_px: int = _f(1)
    image_height_px: int = _f(1)
    frame_rate_hz: float = _f(0.0, 100.0, lo_open=True)
    # below 1: with 1, one miss would rule out every road-search hypothesis (gcs.road_search)
    detection_probability: float = _f(0.0, 1.0, lo_open=True, hi_open=True)
    pixel_noise_px: float = _f(0.0)
    identity: DetectorIdentity = field(default="known")
    false_alarms_per_frame: float = field(default=0.0, metadata=_rng(0.0, MAX_FALSE_ALARMS_PER_FRAME))


@dataclass(frozen=True)
class GimbalConfig:
    """Two-axis (azimuth, elevation) gimbal mechanics and its kind.

    ``kind``: ``"pan_tilt"``, azimuth about the body z axis then elevation, so the image rolls
    with the aircraft; ``"three_axis"``, a gimbal that holds the horizon: roll 0, azimuth (yaw)
    from the vehicle's heading in the horizontal plane, elevation (pitch) about the horizon
    (:mod:`vehicle_sim.gimbal`). The limits and the slew rate apply to the kind's two angles.
    """

    az_min_deg: float = _f(-360.0, 360.0)
    az_max_deg: float = _f(-360.0, 360.0)
    el_min_deg: float = _f(-90.0, 90.0)
    el_max_deg: float = _f(-90.0, 90.0)
    max_rate_dps: float = _f(*GIMBAL_RATE_RANGE_DPS)
    kind: GimbalKind = field(default="pan_tilt")


@dataclass(frozen=True)
class TargetConfig:
    """Ground targets driving on the road grid."""

    count: int = _f(1, 1000)
    speed_mps: float = _f(0.0, 50.0, lo_open=True)  # 180 km/h: ground vehicles in a city


@dataclass(frozen=True)
class NavigationConfig:
    """Navigation-sensor error models; every error is a Gauss-Markov bias plus white noise.

    The upper bounds are far beyond any working sensor (a receiver with 100 m errors, an AHRS
    30 deg off); beyond them the reported values no longer fit their MAVLink fields.
    """

    gps_markov_sigma_ne_m: float = _f(0.0, 100.0)
    gps_markov_sigma_d_m: float = _f(0.0, 100.0)
    gps_time_constant_s: float = _f(0.0, None, lo_open=True)
    gps_white_sigma_ne_m: float = _f(0.0, 100.0)
    gps_white_sigma_d_m: float = _f(0.0, 100.0)
    gps_velocity_sigma_mps: float = _f(0.0, 10.0)
    attitude_bias_sigma_deg: float = _f(0.0, 30.0)
    attitude_time_constant_s: float = _f(0.0, None, lo_open=True)
    attitude_white_sigma_deg: float = _f(0.0, 30.0)
    heading_bias_sigma_deg: float = _f(0.0, 30.0)
    heading_white_sigma_deg: float = _f(0.0, 30.0)
    gimbal_bias_sigma_deg: float = _f(0.0, 30.0)
    gimbal_time_constant_s: float = _f(0.0, None, lo_open=True)
    gimbal_white_sigma_deg: float = _f(0.0, 30.0)


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker parameters (section II-C, II-D, III); consumed by gcs/."""

    plan_period_s: float = _f(0.01, 10.0)
    w1: float = _f(0.0)
    w2: float = _f(0.0)
    w3: float = _f(0.0)
    beta_per_s: float = _f(0.0)
    gimbal_candidates: int = _f(1)
    gimbal_hold_s: float = _f(0.0)
    cue_position_sigma_m: float = _f(0.0, 10000.0, lo_open=True)
    process_accel_sigma_mps2: float = _f(0.0, None, lo_open=True)
    estimate_share_rate_hz: float = _f(0.0, None, lo_open=True)
    path_share_rate_hz: float = _f(0.0, None, lo_open=True)
    gimbal_share_rate_hz: float = _f(0.0, None, lo_open=True)
    status_rate_hz: float = _f(0.0, None, lo_open=True)
    fusion: Literal["min_det", "covariance_intersection"] = field(default="min_det")
    estimate_sharing: EstimateSharing = field(default="auto")
    """"periodic": every estimate at estimate_share_rate_hz (the paper); "event": an estimate when
    it has moved beyond what the peers predict of the last one sent (gcs.event_sharing), checked
    at that rate; "auto": "event" in teams of more than EVENT_SHARING_ABOVE_UAVS UAVs."""
    event_share_threshold_nats: float = field(default=1.0, metadata=_rng(0.0, None, lo_open=True))
    """"event" sharing: the KL divergence (nats) of the peers' prediction that triggers a send."""
    event_share_refresh_s: float = field(default=5.0, metadata=_rng(0.0, None, lo_open=True))
    """"event" sharing: an estimate observed since its last send is sent again after this long, s."""
    event_share_repeats: int = field(default=0, metadata=_rng(0, 10))
    """"event" sharing: each event is sent again at this many following share instants (a lossy
    radio; 0: once)."""
    path_claim_message: PathClaimMessage = field(default="PATH_OPTIONS")
    """"PATH_OPTIONS": a decision's ranked path targets in one message; "PATH_CLAIM": one message
    each, as trackers before cooptrack 0.3 sent them (the same auction, more messages)."""

    def shares_by_events(self, team_size: int) -> bool:
        """Whether estimates go to the team by events (``estimate_sharing``)."""
        if self.estimate_sharing == "auto":
            return team_size > EVENT_SHARING_ABOVE_UAVS
        return self.estimate_sharing == "event"


@dataclass(frozen=True)
class SensorModelConfig:
    """What the trackers assume of their vehicles' sensors, for the measurement noise R
    (docs/architecture.md#measurement-noise); consumed by gcs/. The errors the simulator makes
    are ``[camera] pixel_noise_px`` and ``[navigation]``: a tracker knows its model, not the truth.

    Every value is a 1-sigma level (biases: steady state); attitude is roll and pitch, heading yaw; gimbal both
    encoder axes; GPS per horizontal axis and down.
    """

    pixel_px: float = _f(0.0, 100.0)
    attitude_bias_deg: float = _f(0.0, 30.0)
    attitude_white_deg: float = _f(0.0, 30.0)
    heading_bias_deg: float = _f(0.0, 30.0)
    heading_white_deg: float = _f(0.0, 30.0)
    gimbal_bias_deg: float = _f(0.0, 30.0)
    gimbal_white_deg: float = _f(0.0, 30.0)
    gps_bias_ne_m: float = _f(0.0, 100.0)
    gps_bias_d_m: float = _f(0.0, 100.0)
    gps_white_ne_m: float = _f(0.0, 100.0)
    gps_white_d_m: float = _f(0.0, 100.0)
    detector_names: bool = field(default=True)
    """Whether the detector names the targets it sees (TARGET_DETECTION's id): then what it
    leaves unnamed is something it does not know, never a named track (gcs.unnamed_detections)."""
    association: Association = field(default="gnn")
    """How a frame's unnamed detections update the tracks (gcs.unnamed_detections): "gnn", each
    track takes its global nearest neighbour; "jpda", each track the PDA update with JPDA's
    association probabilities of every detection in its gate (gcs.jpda)."""


@dataclass(frozen=True)
class SimConfig:
    """Simulation timing."""

    duration_s: float = _f(0.0, 86400.0, lo_open=True)  # a simulated day, as the CLI's --duration
    physics_step_s: float = _f(0.001, 1.0)
    telemetry_rate_hz: float = _f(0.0, 100.0, lo_open=True)
    monte_carlo_runs: int = _f(1, 100_000)  # as the CLI's --runs


@dataclass(frozen=True)
class Scenario:
    """A whole scenario; ``source`` is the file it came from (for messages)."""

    origin: OriginConfig
    city: CityConfig
    uavs: UavConfig
    camera: CameraConfig
    gimbal: GimbalConfig
    targets: TargetConfig
    navigation: NavigationConfig
    tracker: TrackerConfig
    sensor_model: SensorModelConfig
    sim: SimConfig
    source: str = field(default="<memory>", compare=False)


def default_scenario_path() -> Path:
    """Path of the shipped default scenario (package data)."""
    return Path(str(resources.files("mission") / "scenarios" / "default.toml"))


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read and validate a scenario TOML file; ``None`` loads the shipped default."""
    file = Path(path) if path is not None else default_scenario_path()
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{file}: cannot read scenario: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{file}: cannot read scenario: not UTF-8 text ({exc.reason} at byte "
                            f"{exc.start})") from None
    return parse_scenario(text, source=str(file))


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """Validate scenario TOML text; ``source`` names it in error messages."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: TOML syntax error: {exc}") from exc
    sections = {f.name: f for f in dataclasses.fields(Scenario) if f.name != "source"}
    hints = typing.get_type_hints(Scenario)
    _check_keys(data, sections, "", source)
    built = {name: _build(hints[name], data[name], name, source) for name in sections}
    scenario = Scenario(**built, source=source)
    _check_consistency(scenario, source)
    return scenario


def _check_keys(table: Any, expected: dict[str, Any], prefix: str, source: str) -> None:
    where = prefix or "top level"
    if not isinstance(table, dict):
        raise ScenarioError(f"{source}: {prefix}: expected a table, got {type(table).__name__}")
    for key in table:
        if key not in expected:
            dotted = f"{prefix}.{key}" if prefix else key
            raise ScenarioError(
                f"{source}: {dotted}: unknown key in {where} (expected one of {sorted(expected)})"
            )
    for key in expected:
        if key not in table:
            dotted = f"{prefix}.{key}" if prefix else key
            raise ScenarioError(f"{source}: {dotted}: missing key")


def _build(cls: type, table: Any, prefix: str, source: str) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    _check_keys(table, fields, prefix, source)
    hints = typing.get_type_hints(cls)
    values = {}
    for name, fld in fields.items():
        dotted = f"{prefix}.{name}"
        values[name] = _convert(table[name], hints[name], dotted, source)
        _check_range(values[name], fld.metadata, dotted, source)
    return cls(**values)


def _convert(value: Any, hint: Any, dotted: str, source: str) -> Any:
    if typing.get_origin(hint) is Literal:
        choices = typing.get_args(hint)
        if value not in choices:
            raise ScenarioError(f"{source}: {dotted}: must be one of {list(choices)}, got {value!r}")
        return value
    ok = {
        float: isinstance(value, (int, float)) and not isinstance(value, bool),
        int: isinstance(value, int) and not isinstance(value, bool),
        str: isinstance(value, str),
        bool: isinstance(value, bool),
    }[hint]
    if not ok:
        raise ScenarioError(
            f"{source}: {dotted}: expected {hint.__name__}, got {type(value).__name__} {value!r}"
        )
    if hint is float:
        value = float(value)
        if not math.isfinite(value):
            raise ScenarioError(f"{source}: {dotted}: must be finite, got {value!r}")
    return value


def _check_range(value: Any, meta: Any, dotted: str, source: str) -> None:
    if "lo" not in meta:
        return
    lo, hi = meta["lo"], meta["hi"]
    bad_lo = lo is not None and (value <= lo if meta["lo_open"] else value < lo)
    bad_hi = hi is not None and (value >= hi if meta["hi_open"] else value > hi)
    if bad_lo or bad_hi:
        left = "(" if meta["lo_open"] else "["
        right = ")" if meta["hi_open"] else "]"
        span = f"{left}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{right}"
        raise ScenarioError(f"{source}: {dotted}: {value!r} is out of range {span}")


def _check_consistency(s: Scenario, source: str) -> None:
    """Rules that tie several values together."""

    def fail(dotted: str, what: str) -> None:
        raise ScenarioError(f"{source}: {dotted}: {what}")

    city = s.city
    blocks = city.size_m / city.block_pitch_m
    if abs(blocks - round(blocks)) > 1e-9 or round(blocks) < 1:
        fail("city.block_pitch_m", f"city.size_m ({city.size_m}) must be a whole number of blocks")
    if round(blocks) > MAX_BLOCKS_PER_SIDE:
        fail("city.block_pitch_m", f"{round(blocks)} blocks along a side; at most {MAX_BLOCKS_PER_SIDE} "
             "(the trackers' road search tables grow as the square of the intersections)")
    if city.street_width_m + 2.0 * city.building_setback_m >= city.block_pitch_m:
        fail("city.street_width_m", "street width plus two setbacks leaves no room for buildings")
    if city.building_height_min_m > city.building_height_max_m:
        fail("city.building_height_min_m", "must not exceed city.building_height_max_m")
    if s.uavs.altitude_m <= city.building_height_max_m:
        fail("uavs.altitude_m", f"{s.uavs.altitude_m!r} must be above city.building_height_max_m "
             f"({city.building_height_max_m!r}): the UAVs fly at a constant altitude over the city")
    if s.uavs.loiter_radius_m < 1.2 * s.uavs.min_turn_radius_m:
        fail(
            "uavs.loiter_radius_m",
            f"must be at least 1.2 x the minimum turn radius ({s.uavs.min_turn_radius_m:.1f} m) "
            "so the orbit guidance keeps bank authority",
        )
    if s.gimbal.az_min_deg >= s.gimbal.az_max_deg:
        fail("gimbal.az_min_deg", "must be less than gimbal.az_max_deg")
    if s.gimbal.az_max_deg - s.gimbal.az_min_deg > 360.0:
        fail("gimbal.az_max_deg", "azimuth span must not exceed 360 deg")
    if s.gimbal.el_min_deg >= s.gimbal.el_max_deg:
        fail("gimbal.el_min_deg", "must be less than gimbal.el_max_deg")
    tr = s.tracker
    for name in ("estimate_share_rate_hz", "path_share_rate_hz", "gimbal_share_rate_hz"):
        if getattr(tr, name) * tr.plan_period_s > 1.0 + 1e-9:
            fail(f"tracker.{name}", "must not exceed 1/tracker.plan_period_s: the tracker shares "
                 "when it plans")
    if tr.gimbal_hold_s > 0.0 and tr.gimbal_share_rate_hz * tr.gimbal_hold_s < 1.0 - 1e-9:
        fail("tracker.gimbal_share_rate_hz", "must be at least 1/tracker.gimbal_hold_s: every "
             "gimbal decision is shared when it is made")
    if s.sim.physics_step_s > 1.0 / s.sim.telemetry_rate_hz:
        fail("sim.physics_step_s", "must not exceed the telemetry period 1/sim.telemetry_rate_hz")
