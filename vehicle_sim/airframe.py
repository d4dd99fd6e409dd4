"""Fixed-wing kinematics (paper eq. 7) with a coordinated turn, and waypoint/orbit guidance.

Model (no wind, constant airspeed Va, constant altitude)::

    pn' = Va cos(psi),  pe' = Va sin(psi),  pd' = 0            # eq. (7)
    psi' = g tan(phi) / Va                                     # coordinated turn (B&M eq. 9.14)
    phi' = (phi_c - phi) / tau_phi,  |phi_c| <= phi_max        # first-order roll response

Integration over a step dt: roll is advanced exactly (exponential), yaw with the roll's mean over
the step, and position along the exact circular arc of that constant yaw rate, so the ground speed
is Va to rounding.

Guidance is the vector-field orbit of Beard & McLain (2012) section 10.2 around a centre c with
radius rho, direction lambda (+1 clockwise seen from above)::

    chi_c = gamma + lambda (pi/2 + atan(k_orbit (d - rho) / rho))   # B&M eq. (10.13)

where d and gamma are the distance and bearing from c to the UAV.  Far from the circle it points the
UAV at the centre (flying to the waypoint), near it the UAV joins the orbit.  Bank command:
``phi_c = sat(k_chi wrap(chi_c - chi) + lambda atan(Va^2 / (g rho)) w(d))``; the feed-forward is the
steady orbit bank, faded in by ``w(d) = max(0, 1 - |d - rho| / rho)``.

Modes: ``WAYPOINT`` orbits the last commanded waypoint; if no command has come for
``command_timeout_s`` the guidance switches to ``FAILSAFE_LOITER`` about the position where the
timeout happened (a lost ground-station link).  Before the first command it is in ``FAILSAFE_LOITER``
about the start position.

The arithmetic is compiled, in :mod:`vehicle_sim.physics`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace

import numpy as np

from vehicle_sim import physics
from mission.scenario import UavConfig


@dataclass(frozen=True, eq=False)
class AirframeState:
    """p_ned_m (3,) m; yaw_rad (course, no wind), roll_rad, pitch_rad (0: level flight) rad;
    airspeed_mps m/s."""

    p_ned_m: np.ndarray
    yaw_rad: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    airspeed_mps: float = 13.0

    def __post_init__(self) -> None:
        p = np.array(self.p_ned_m, dtype=float).reshape(3)
        p.setflags(write=False)
        object.__setattr__(self, "p_ned_m", p)

    @property
    def velocity_ned_mps(self) -> np.ndarray:
        """Ground velocity (eq. 7)."""
        return ground_velocity_ned_mps(self.airspeed_mps, self.yaw_rad)


def ground_velocity_ned_mps(airspeed_mps: float, yaw_rad: float) -> np.ndarray:
    """Ground velocity (m/s) of eq. (7) with no wind: Va (cos psi, sin psi, 0)."""
    va = airspeed_mps
    return np.array([va * math.cos(yaw_rad), va * math.sin(yaw_rad), va * 0.0])


def step_kinematics(
    state: AirframeState, roll_cmd_rad: float, dt_s: float, config: UavConfig
) -> AirframeState:
    """Advance eq. (7) with the coordinated turn and roll lag by ``dt_s``."""
    dn, de, yaw_end, roll_end = physics.kinematics_increment(
        state.yaw_rad, state.roll_rad, state.airspeed_mps, roll_cmd_rad, dt_s,
        math.radians(config.max_bank_deg), config.roll_time_constant_s,
    )
    p = state.p_ned_m + np.array([dn, de, 0.0])  # pd' = 0: altitude hold
    return AirframeState(p, yaw_end, roll_end, state.pitch_rad, state.airspeed_mps)


def orbit_roll_command(
    state: AirframeState,
    center_ned_m: np.ndarray,
    radius_m: float,
    clockwise: bool,
    config: UavConfig,
) -> float:
    """Bank command (rad, unsaturated) of the vector-field orbit, B&M eq. (10.13)."""
    center = np.asarray(center_ned_m, float)
    p = state.p_ned_m
    return physics.orbit_bank_command(
        float(p[0]), float(p[1]), state.yaw_rad, state.airspeed_mps, float(center[0]), float(center[1]),
        radius_m, 1.0 if clockwise else -1.0, config.orbit_gain, config.course_gain,
    )


class GuidanceMode(enum.Enum):
    WAYPOINT = "waypoint"
    FAILSAFE_LOITER = "failsafe_loiter"


class Airframe:
    """One UAV: kinematic state, commanded orbit and failsafe, advanced by :meth:`step`.

    Time is simulation time, advanced only by ``step``; a command is stamped with the current
    simulation time.  The kinematic state is kept as plain floats; :attr:`state` builds the
    :class:`AirframeState` when it is read, :meth:`to_vector` packs state, orbit and parameters for
    the compiled step of :mod:`vehicle_sim.physics` and :meth:`from_vector` takes the result back.
    """

    def __init__(self, config: UavConfig, initial: AirframeState, t0_s: float = 0.0) -> None:
        self.config = config
        self.state = initial
        self.t_s = float(t0_s)
        self.mode = GuidanceMode.FAILSAFE_LOITER
        self.center_ned_m = np.array(initial.p_ned_m, float)
        self.radius_m = config.loiter_radius_m
        self.clockwise = True
        self.last_command_s = self.t_s

    @property
    def state(self) -> AirframeState:
        if self._state is None:
            p = np.array([self._north_m, self._east_m, self._down_m])
            self._state = AirframeState(p, self._yaw_rad, self.roll_rad, self.pitch_rad, self._airspeed_mps)
        return self._state

    @state.setter
    def state(self, state: AirframeState) -> None:
        self._north_m, self._east_m, self._down_m = (float(c) for c in state.p_ned_m)
        self._yaw_rad, self._airspeed_mps = float(state.yaw_rad), float(state.airspeed_mps)
        self.roll_rad, self.pitch_rad = float(state.roll_rad), float(state.pitch_rad)
        self._state: AirframeState | None = state

    @property
    def yaw_rad(self) -> float:
        """Course (rad), as :attr:`state`."""
        return self._yaw_rad

    @property
    def airspeed_mps(self) -> float:
        """Airspeed (m/s), as :attr:`state`."""
        return self._airspeed_mps

    def position_ned_m(self) -> np.ndarray:
        """A new (3,) array of the NED position (m), as :attr:`state` (without building it)."""
        return np.array([self._north_m, self._east_m, self._down_m])

    def velocity_ned_mps(self) -> np.ndarray:
        """Ground velocity (m/s), as :attr:`state` (without building it)."""
        return ground_velocity_ned_mps(self._airspeed_mps, self._yaw_rad)

    def command_waypoint(
        self, p_ned_m: np.ndarray, loiter_radius_m: float | None = None, clockwise: bool = True
    ) -> None:
        """Fly to ``p_ned_m`` (north/east used; altitude is held) and orbit it."""
        radius = self.config.loiter_radius_m if loiter_radius_m is None else float(loiter_radius_m)
        if not radius >= self.config.min_turn_radius_m:
            raise ValueError(
                f"loiter radius {radius} m is below the minimum turn radius "
                f"{self.config.min_turn_radius_m:.1f} m"
            )
        self.mode = GuidanceMode.WAYPOINT
        self.center_ned_m = np.array(p_ned_m, float).reshape(3)
        self.radius_m = radius
        self.clockwise = clockwise
        self.last_command_s = self.t_s

    def keep_alive(self) -> None:
        """A sign of life from the ground station (its heartbeat): postpones the failsafe."""
        self.last_command_s = self.t_s

    def enter_loiter(self) -> None:
        """Loiter about the current position at the default radius (as the failsafe does)."""
        self.mode = GuidanceMode.FAILSAFE_LOITER
        self.center_ned_m = np.array(self.state.p_ned_m, float)
        self.radius_m = self.config.loiter_radius_m
        self.clockwise = True

    def set_airspeed(self, airspeed_mps: float) -> None:
        """Change the (constant) airspeed from now on; the minimum turn radius follows it."""
        if not airspeed_mps > 0.0:
            raise ValueError(f"airspeed must be > 0 m/s, got {airspeed_mps}")
        self.config = replace(self.config, airspeed_mps=float(airspeed_mps))
        self.state = replace(self.state, airspeed_mps=float(airspeed_mps))

    def set_default_loiter_radius(self, radius_m: float) -> None:
        """Change the default orbit radius; a loiter in progress (not a commanded orbit) follows."""
        if not radius_m >= self.config.min_turn_radius_m:
            raise ValueError(
                f"loiter radius {radius_m} m is below the minimum turn radius "
                f"{self.config.min_turn_radius_m:.1f} m"
            )
        self.config = replace(self.config, loiter_radius_m=float(radius_m))
        if self.mode is GuidanceMode.FAILSAFE_LOITER:
            self.radius_m = float(radius_m)

    def roll_command_rad(self) -> float:
        """The current guidance bank command (rad, before the bank limit)."""
        center = self.center_ned_m
        return physics.orbit_bank_command(
            self._north_m, self._east_m, self._yaw_rad, self._airspeed_mps, float(center[0]),
            float(center[1]), self.radius_m, 1.0 if self.clockwise else -1.0,
            self.config.orbit_gain, self.config.course_gain,
        )

    def step(self, dt_s: float) -> None:
        """Advance ``dt_s`` seconds: failsafe check, guidance, kinematics (read :attr:`state`)."""
        if dt_s < 0.0:
            raise ValueError(f"dt_s must be >= 0, got {dt_s}")
        vector = self.to_vector()
        physics.airframe_step(vector, dt_s)
        self.from_vector(vector)

    def to_vector(self) -> np.ndarray:
        """State, orbit and parameters as the float vector of :mod:`vehicle_sim.physics`."""
        v = np.empty(physics.AIRFRAME_SIZE)
        v[physics.NORTH_M : physics.TIME_S] = (
            self._north_m, self._east_m, self._down_m, self._yaw_rad, self.roll_rad, self.pitch_rad,
            self._airspeed_mps,
        )
        v[physics.TIME_S], v[physics.LAST_COMMAND_S] = self.t_s, self.last_command_s
        v[physics.WAYPOINT_MODE] = 1.0 if self.mode is GuidanceMode.WAYPOINT else 0.0
        v[physics.CENTER_N_M : physics.RADIUS_M] = self.center_ned_m
        v[physics.RADIUS_M], v[physics.DIRECTION] = self.radius_m, 1.0 if self.clockwise else -1.0
        c = self.config
        v[physics.MAX_BANK_RAD :] = (
            math.radians(c.max_bank_deg), c.roll_time_constant_s, c.orbit_gain, c.course_gain,
            c.command_timeout_s, c.loiter_radius_m,
        )
        return v

    def from_vector(self, vector: np.ndarray) -> None:
        """Take the state from a vector of :meth:`to_vector` advanced by :mod:`vehicle_sim.physics`
        (its parameters unchanged); a failsafe switch there is taken too."""
        v = vector.tolist()
        self._north_m, self._east_m, self._yaw_rad, self.roll_rad = (
            v[physics.NORTH_M], v[physics.EAST_M], v[physics.YAW_RAD], v[physics.ROLL_RAD]
        )
        self.t_s = v[physics.TIME_S]
        self._state = None
        if self.mode is GuidanceMode.WAYPOINT and v[physics.WAYPOINT_MODE] == 0.0:
            self.mode = GuidanceMode.FAILSAFE_LOITER
            self.center_ned_m = np.array(v[physics.CENTER_N_M : physics.RADIUS_M])
            self.radius_m = v[physics.RADIUS_M]
            self.clockwise = True
