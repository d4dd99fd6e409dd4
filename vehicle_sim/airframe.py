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
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace

import numpy as np

from vehicle_sim.frames import wrap_pi
from vehicle_sim.scenario import GRAVITY_MPS2, UavConfig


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
        return self.airspeed_mps * np.array([math.cos(self.yaw_rad), math.sin(self.yaw_rad), 0.0])


def step_kinematics(
    state: AirframeState, roll_cmd_rad: float, dt_s: float, config: UavConfig
) -> AirframeState:
    """Advance eq. (7) with the coordinated turn and roll lag by ``dt_s``."""
    dn, de, yaw_end, roll_end = kinematics_increment(
        state.yaw_rad, state.roll_rad, state.airspeed_mps, roll_cmd_rad, dt_s, config
    )
    p = state.p_ned_m + np.array([dn, de, 0.0])  # pd' = 0: altitude hold
    return AirframeState(p, yaw_end, roll_end, state.pitch_rad, state.airspeed_mps)


def kinematics_increment(
    yaw_rad: float, roll_rad: float, airspeed_mps: float, roll_cmd_rad: float, dt_s: float, config: UavConfig
) -> tuple[float, float, float, float]:
    """:func:`step_kinematics` on plain floats: (dn_m, de_m, yaw_end_rad (wrapped), roll_end_rad)."""
    phi_max = math.radians(config.max_bank_deg)
    roll_cmd = min(max(roll_cmd_rad, -phi_max), phi_max)
    tau = config.roll_time_constant_s
    decay = math.exp(-dt_s / tau)
    roll_end = roll_cmd + (roll_rad - roll_cmd) * decay
    # mean roll over the step of the exact exponential response
    if dt_s > 0.0:
        roll_mean = roll_cmd + (roll_rad - roll_cmd) * tau * (1.0 - decay) / dt_s
    else:
        roll_mean = roll_end
    va = airspeed_mps
    yaw_rate = GRAVITY_MPS2 * math.tan(roll_mean) / va  # coordinated turn
    yaw0 = yaw_rad
    yaw1 = yaw0 + yaw_rate * dt_s
    if abs(yaw_rate * dt_s) < 1e-9:
        dn, de = va * dt_s * math.cos(yaw0), va * dt_s * math.sin(yaw0)
    else:  # exact arc of eq. (7) at constant yaw rate
        radius = va / yaw_rate
        dn = radius * (math.sin(yaw1) - math.sin(yaw0))
        de = radius * (math.cos(yaw0) - math.cos(yaw1))
    return dn, de, wrap_pi(yaw1), roll_end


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
    return orbit_bank_command(
        float(p[0]), float(p[1]), state.yaw_rad, state.airspeed_mps,
        float(center[0]), float(center[1]), radius_m, clockwise, config,
    )


def orbit_bank_command(
    north_m: float,
    east_m: float,
    yaw_rad: float,
    airspeed_mps: float,
    center_north_m: float,
    center_east_m: float,
    radius_m: float,
    clockwise: bool,
    config: UavConfig,
) -> float:
    """:func:`orbit_roll_command` on plain floats (the UAV's north/east, yaw and airspeed)."""
    lam = 1.0 if clockwise else -1.0
    rel_n, rel_e = north_m - center_north_m, east_m - center_east_m
    dist_m = math.hypot(rel_n, rel_e)
    bearing = math.atan2(rel_e, rel_n)
    approach = math.atan(config.orbit_gain * (dist_m - radius_m) / radius_m)
    course_cmd = bearing + lam * (0.5 * math.pi + approach)  # B&M eq. (10.13)
    course_err = wrap_pi(course_cmd - yaw_rad)
    va = airspeed_mps
    fade = max(0.0, 1.0 - abs(dist_m - radius_m) / radius_m)
    feed_forward = lam * math.atan(va * va / (GRAVITY_MPS2 * radius_m)) * fade
    return config.course_gain * course_err + feed_forward


class GuidanceMode(enum.Enum):
    WAYPOINT = "waypoint"
    FAILSAFE_LOITER = "failsafe_loiter"


class Airframe:
    """One UAV: kinematic state, commanded orbit and failsafe, advanced by :meth:`step`.

    Time is simulation time, advanced only by ``step``; a command is stamped with the current
    simulation time.  The kinematic state is kept as plain floats between steps (the 50 Hz loop
    needs no arrays); :attr:`state` builds the :class:`AirframeState` when it is read.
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
        return orbit_bank_command(
            self._north_m, self._east_m, self._yaw_rad, self._airspeed_mps,
            float(center[0]), float(center[1]), self.radius_m, self.clockwise, self.config,
        )

    def step(self, dt_s: float) -> None:
        """Advance ``dt_s`` seconds: failsafe check, guidance, kinematics (read :attr:`state`)."""
        if dt_s < 0.0:
            raise ValueError(f"dt_s must be >= 0, got {dt_s}")
        if (
            self.mode is GuidanceMode.WAYPOINT
            and self.t_s - self.last_command_s >= self.config.command_timeout_s
        ):
            self.mode = GuidanceMode.FAILSAFE_LOITER
            self.center_ned_m = np.array(self.state.p_ned_m, float)
            self.radius_m = self.config.loiter_radius_m
            self.clockwise = True
        if dt_s > 0.0:
            dn, de, self._yaw_rad, self.roll_rad = kinematics_increment(
                self._yaw_rad, self.roll_rad, self._airspeed_mps, self.roll_command_rad(), dt_s, self.config
            )
            self._north_m += dn
            self._east_m += de  # pd' = 0: altitude hold
            self._state = None
            self.t_s += dt_s
