"""The simulated vehicle as a MAVLink system: sans-IO, it behaves on the wire like ArduPlane SITL.

:class:`VehicleNode` wraps one :class:`~vehicle_sim.sim.VehicleSim`. It does no I/O and reads no
clock: runners feed it received messages with ``handle(msg, t_s)``, advance it with ``step(t_s)``
and send whatever both return (pymavlink message objects; encode them with
``protocol.codec.Codec(sysid, 1)``). Times are simulated seconds since boot.

Identity (docs/architecture.md#vehicle-conventions): component 1 of its own sysid; HEARTBEAT at 1 Hz with
MAV_TYPE_FIXED_WING, MAV_AUTOPILOT_ARDUPILOTMEGA, base mode custom + guided + stabilize + armed,
custom mode ArduPlane GUIDED (15) while it follows commands and LOITER (12) before the first
command or after the lost-link failsafe; MAV_STATE_ACTIVE. The failsafe
(``uavs.command_timeout_s`` without a guidance command, :mod:`vehicle_sim.airframe`) is postponed by
every ground-station HEARTBEAT (MAV_TYPE_GCS) too, as ArduPlane stays in GUIDED while its GCS link
is alive: a waypoint set from MAVProxy is held, and a tracker that dies drops into LOITER.

What it answers (messages addressed to another system or component are ignored, not answered;
target system 0 is broadcast):

* commands (COMMAND_LONG, COMMAND_INT): always a COMMAND_ACK; see :mod:`vehicle_sim.commands`;
* the gimbal protocol v2 (:mod:`vehicle_sim.gimbal_manager`): GIMBAL_MANAGER_INFORMATION on
  request, GIMBAL_MANAGER_STATUS streamed and after every change of control, the configure and
  pitch/yaw commands, and GIMBAL_MANAGER_SET_ATTITUDE (a message: what it cannot obey is counted
  and dropped, as it has no answer);
* parameters: PARAM_REQUEST_LIST, PARAM_REQUEST_READ (by index, or by name when index is -1),
  PARAM_SET (range-checked; the reply is PARAM_VALUE with the value now in force, plus a
  STATUSTEXT when refused); unknown names get no reply (the MAVLink parameter protocol);
* missions: no stored missions. MISSION_REQUEST_LIST -> MISSION_COUNT 0 for the type asked;
  MISSION_ITEM_INT with current = 2 is ArduPilot's guided "fly here" -> MISSION_ACK and the
  waypoint; uploads (MISSION_COUNT > 0) -> MISSION_ACK NO_SPACE; clear -> ACCEPTED;
* TIMESYNC requests (tc1 = 0): tc1 = our time in ns, ts1 echoed;
* FILE_TRANSFER_PROTOCOL: NAK UnknownCommand (no MAVFTP; MAVProxy then falls back to PARAM_*);
* REQUEST_DATA_STREAM (deprecated) is counted and ignored: stream rates are set with
  SET_MESSAGE_INTERVAL or the SR0_* parameters, so a ground station's default 4 Hz request cannot
  silently slow the tracker's 10 Hz telemetry.

Streams (:mod:`vehicle_sim.streams`) are sent at telemetry sample instants; at each instant the
telemetry comes first, then the TARGET_DETECTION of a camera frame captured at that instant
(``time_usec`` = capture time, ``target_id`` = truth index + 1, or NO_TARGET (65535) for a false
alarm and for every detection when ``[camera] identity = "none"``), so a tracker always has the
reported pose of the capture instant before the detections.

Signed commands (``require_signed_commands=True``, what ``cooptrack vehicle --key-file`` sets):
only messages whose MAVLink 2 signature the runner's codec verified are obeyed; read-only requests
are answered unsigned, so a ground station without the key can watch but not command. The policy
(which messages, what a refused sender hears back) is in :mod:`vehicle_sim.signed_commands`.

Anything malformed or hostile (non-message objects, NaN or absurd fields, a handler error) is
counted in :attr:`VehicleNode.stats` and dropped: ``handle`` and ``step`` never raise.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import partial
from types import ModuleType
from typing import Any

import numpy as np

from protocol import kernel_warmup as protocol_kernels
from protocol import messages
from protocol.units import GeoOrigin
from vehicle_sim import commands, services, signed_commands
from vehicle_sim.camera import Detection
from vehicle_sim.commands import Command
from vehicle_sim.gimbal_manager import GimbalManager
from vehicle_sim.initial import uav_start_state, vehicle_rng
from vehicle_sim.node_info import NodeInfo, build_params
from vehicle_sim.params import ParamError
from mission.scenario import Scenario
from vehicle_sim.sim import CameraFrame, TelemetrySample, VehicleSim
from vehicle_sim.streams import GIMBAL_DEVICE_ID, StreamSchedule, TelemetryBuilder
from vehicle_sim.targets import TargetTruth
from vehicle_sim.world import City

logger = logging.getLogger(__name__)

COMPONENT_ID = 1  #: MAV_COMP_ID_AUTOPILOT1


@dataclass
class NodeStats:
    """Counters of everything the node received and did."""

    messages_handled: int = 0  #: messages addressed to us and acted on
    commands_accepted: int = 0
    commands_denied: int = 0
    commands_failed: int = 0  #: FAILED or TEMPORARILY_REJECTED
    commands_unsupported: int = 0
    not_for_us: int = 0  #: addressed to another system/component: ignored, not acked
    ignored: int = 0  #: messages with no meaning for a vehicle (GCS heartbeats, our own echo, ...)
    malformed: int = 0  #: not a message, or fields that cannot be read
    handler_errors: int = 0  #: unexpected exceptions caught (a bug, or input we did not foresee)
    params_set: int = 0
    params_refused: int = 0
    params_unknown: int = 0
    waypoints: int = 0  #: guided targets accepted (DO_REPOSITION, MISSION_ITEM_INT current=2)
    altitude_not_honoured: int = 0
    ftp_refused: int = 0
    gcs_heartbeats: int = 0  #: each one postpones the lost-link failsafe
    data_stream_requests_ignored: int = 0
    bad_step_times: int = 0  #: step() with a time that is not a number or goes backwards
    unsigned_refused: int = 0  #: commands without a verified signature, given no effect
    gcs_heartbeats_unsigned: int = 0  #: unsigned GCS heartbeats while signing is required
    link_rejected_signature: int = 0  #: set by the runner: frames its codec refused (signature, replay)
    link_malformed: int = 0  #: set by the runner: frames its codec could not decode (CRC, unknown id...)
    gimbal_not_in_control: int = 0  #: pointing refused: another component holds gimbal primary control
    gimbal_bad_requests: int = 0  #: gimbal manager commands and SET_ATTITUDEs refused for their fields
    gimbal_set_attitude_dropped: int = 0  #: GIMBAL_MANAGER_SET_ATTITUDEs not obeyed (no ACK to send)

    @property
    def comm_errors(self) -> int:
        """Everything dropped on reception, for SYS_STATUS ``errors_comm``."""
        return (self.malformed + self.handler_errors + self.unsigned_refused
                + self.link_rejected_signature + self.link_malformed)

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class VehicleNode:
    """One simulated ArduPlane; see the module docstring.

    Args:
        sysid: MAVLink system id (1..255); UAV index ``sysid - 1`` picks the start state
            (:func:`vehicle_sim.initial.uav_start_state`, what ``initial_conditions`` uses) and
            the noise generator (:func:`vehicle_sim.initial.vehicle_rng`).
        scenario, seed: the run.
        mavlink_module: the generated dialect (``protocol.dialect.mavlink_module()``).
        city, truth: shared world objects (built from the scenario and seed if None).
        boot_unix_time_s: Unix time of t = 0 for SYSTEM_TIME (None: 0, "unknown"; live runners
            pass the wall clock at start so lockstep runs stay deterministic).
        require_signed_commands: obey only messages whose MAVLink 2 signature was verified by
            the runner's codec (see the module docstring for what stays answered unsigned).
    """

    def __init__(
        self,
        sysid: int,
        scenario: Scenario,
        seed: int,
        mavlink_module: ModuleType,
        city: City | None = None,
        truth: TargetTruth | None = None,
        boot_unix_time_s: float | None = None,
        require_signed_commands: bool = False,
    ) -> None:
        if not 1 <= int(sysid) <= 255:
            raise ValueError(f"sysid must be in 1..255, got {sysid}")
        protocol_kernels.warm_up()  # the telemetry's geodetic kernels, ready before any real-time loop
        self.sysid = int(sysid)
        self.m = mavlink_module
        self.scenario = scenario
        self.seed = int(seed)
        self.boot_unix_time_s = boot_unix_time_s
        self.require_signed_commands = bool(require_signed_commands)
        self.warned_unsigned: set[int] = set()  # senders already told that commands must be signed
        self.city = City(scenario.city) if city is None else city
        self.truth = TargetTruth(self.city, scenario.targets, seed) if truth is None else truth
        o = scenario.origin
        self.origin = GeoOrigin(o.lat_deg, o.lon_deg, o.alt_m)
        index = self.sysid - 1
        initial = uav_start_state(scenario, self.city, seed, index)
        self.sim = VehicleSim(scenario, self.city, self.truth, initial, vehicle_rng(seed, index))
        self.stats = NodeStats()
        self.last_refusal = ""
        self.gimbal_manager = GimbalManager(GIMBAL_DEVICE_ID)
        self.builder = TelemetryBuilder(mavlink_module, scenario, self.origin)
        self._stream_builders = self._stream_builder_table()
        self.info = NodeInfo(self)
        self.streams = StreamSchedule(self.info.default_intervals_s(), 1.0 / scenario.sim.telemetry_rate_hz)
        self.params = build_params(self)
        self._default_radius_orbit = True  # the current orbit uses WP_LOITER_RAD
        self._last_sample: TelemetrySample | None = None
        self._pending: list[Any] = []  # messages produced between steps (STATUSTEXT)
        m = mavlink_module
        self._handlers = {
            m.MAVLINK_MSG_ID_COMMAND_LONG: lambda msg, t: self._on_command(Command.from_long(msg), msg, t),
            m.MAVLINK_MSG_ID_COMMAND_INT: lambda msg, t: self._on_command(Command.from_int(msg), msg, t),
            m.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._on_param_request_list,
            m.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._on_param_request_read,
            m.MAVLINK_MSG_ID_PARAM_SET: self._on_param_set,
            m.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: partial(services.on_mission_request_list, self),
            m.MAVLINK_MSG_ID_MISSION_ITEM_INT: partial(services.on_mission_item_int, self),
            m.MAVLINK_MSG_ID_MISSION_COUNT: partial(services.on_mission_count, self),
            m.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: partial(services.on_mission_clear_all, self),
            m.MAVLINK_MSG_ID_MISSION_REQUEST_INT: partial(services.on_mission_request_item, self),
            m.MAVLINK_MSG_ID_MISSION_REQUEST: partial(services.on_mission_request_item, self),
            m.MAVLINK_MSG_ID_TIMESYNC: partial(services.on_timesync, self),
            m.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: partial(services.on_ftp, self),
            m.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: self._on_request_data_stream,
            m.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            m.MAVLINK_MSG_ID_GIMBAL_MANAGER_SET_ATTITUDE: partial(commands.on_gimbal_manager_set_attitude, self),
        }
        self._read_only = signed_commands.read_only_ids(m)  # answered without a signature

    # ------------------------------------------------------------------ state
    @property
    def time_s(self) -> float:
        """Simulation time reached by the last ``step``."""
        return self.sim.t_s

    @property
    def custom_mode(self) -> int:
        """ArduPlane mode number: GUIDED (15) or LOITER (12)."""
        return commands.plane_mode(self.sim.airframe.mode)

    @property
    def last_sample(self) -> TelemetrySample | None:
        return self._last_sample

    def estimated_yaw_rad(self) -> float:
        """The vehicle's own yaw estimate: the reported yaw of the latest telemetry sample (the
        true yaw before the first one)."""
        sample = self._last_sample
        return self.sim.state.yaw_rad if sample is None else sample.reported_pose.yaw_rad

    def gimbal_manager_status(self, t_s: float) -> Any:
        """GIMBAL_MANAGER_STATUS now (the stream's message, and the announcement of a change)."""
        manager = self.gimbal_manager
        return self.builder.gimbal_manager_status(t_s, manager.gimbal_device_id, manager.primary,
                                                  manager.secondary)

    def warn(self, text: str) -> None:
        """Queue a STATUSTEXT warning (sent with the next ``handle`` answer or ``step``)."""
        logger.info("vehicle %d: %s", self.sysid, text)
        self._pending.append(self.m.MAVLink_statustext_message(
            self.m.MAV_SEVERITY_WARNING, text.encode("ascii", errors="replace")[:50], 0, 0))

    def fly_to(self, p_ned_m: np.ndarray, radius_m: float | None, clockwise: bool) -> None:
        """Guided target: orbit ``p_ned_m`` (None radius: WP_LOITER_RAD)."""
        self.sim.airframe.command_waypoint(p_ned_m, radius_m, clockwise)
        self._default_radius_orbit = radius_m is None
        self.stats.waypoints += 1

    def set_default_loiter_radius(self, radius_m: float) -> None:
        """WP_LOITER_RAD: the default radius; an orbit using the default follows the change."""
        airframe = self.sim.airframe
        airframe.set_default_loiter_radius(radius_m)
        if self._default_radius_orbit:
            airframe.radius_m = float(radius_m)

    # ------------------------------------------------------------------ input
    def handle(self, msg: Any, t_s: float) -> list[Any]:
        """Act on one received message at simulated time ``t_s``; returns the answers."""
        try:
            msg_id = msg.get_msgId()
            source = (int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        except Exception:
            self.stats.malformed += 1
            return self._flush([])
        handler = self._handlers.get(msg_id)
        if handler is None or source == (self.sysid, COMPONENT_ID):  # our own echo; a companion computer (same sysid, other component) is obeyed
            self.stats.ignored += 1
            return self._flush([])
        try:
            if not self._for_us(msg):
                self.stats.not_for_us += 1
                return self._flush([])
            if self.require_signed_commands and not msg.get_signed() and msg_id not in self._read_only:
                return self._flush(signed_commands.refuse_unsigned(self, msg, msg_id))
            out = handler(msg, float(t_s))
            self.stats.messages_handled += 1
        except (TypeError, ValueError, AttributeError, OverflowError) as exc:
            self.stats.malformed += 1
            logger.debug("vehicle %d: malformed %s: %s", self.sysid, type(msg).__name__, exc)
            out = []
        except Exception:  # never let hostile input through the loop
            self.stats.handler_errors += 1
            logger.exception("vehicle %d: error handling %s", self.sysid, type(msg).__name__)
            out = []
        return self._flush(out)

    def _flush(self, out: list[Any]) -> list[Any]:
        if self._pending:
            out = out + self._pending
            self._pending = []
        return out

    def _for_us(self, msg: Any) -> bool:
        target_system = getattr(msg, "target_system", 0)
        target_component = getattr(msg, "target_component", 0)
        return target_system in (0, self.sysid) and target_component in (0, COMPONENT_ID)

    # ---- commands
    def _on_command(self, cmd: Command, msg: Any, t_s: float) -> list[Any]:
        m = self.m
        result, extra = commands.execute(self, cmd, t_s)
        counter = {
            m.MAV_RESULT_ACCEPTED: "commands_accepted",
            m.MAV_RESULT_DENIED: "commands_denied",
            m.MAV_RESULT_UNSUPPORTED: "commands_unsupported",
        }.get(result, "commands_failed")
        setattr(self.stats, counter, getattr(self.stats, counter) + 1)
        ack = m.MAVLink_command_ack_message(
            cmd.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        return [ack] + extra

    # ---- parameters
    def param_value_message(self, index: int) -> Any:
        """PARAM_VALUE of parameter ``index`` with the value now in force."""
        return self.m.MAVLink_param_value_message(
            self.params.spec(index).name.encode("ascii"), self.params.value(index), self.m.MAV_PARAM_TYPE_REAL32,
            len(self.params), index,
        )

    def _on_param_request_list(self, msg: Any, t_s: float) -> list[Any]:
        return [self.param_value_message(i) for i in range(len(self.params))]

    def _on_param_request_read(self, msg: Any, t_s: float) -> list[Any]:
        index = int(msg.param_index)
        if index < 0:
            index = self.params.index_of(_param_name(msg.param_id))
        if index is None or not 0 <= index < len(self.params):
            self.stats.params_unknown += 1
            return []
        return [self.param_value_message(index)]

    def _on_param_set(self, msg: Any, t_s: float) -> list[Any]:
        name = _param_name(msg.param_id)
        index = self.params.index_of(name)
        if index is None:
            self.stats.params_unknown += 1
            return []
        try:
            self.params.set(name, msg.param_value)
            self.stats.params_set += 1
        except ParamError as exc:
            self.stats.params_refused += 1
            self.warn(str(exc))
        return [self.param_value_message(index)]

    def _on_heartbeat(self, msg: Any, t_s: float) -> list[Any]:
        """A ground station's heartbeat keeps GUIDED alive (the failsafe is a lost GCS link)."""
        if int(msg.type) != self.m.MAV_TYPE_GCS:
            self.stats.ignored += 1
            return []
        self.stats.gcs_heartbeats += 1
        self.sim.airframe.keep_alive()
        return []

    def _on_request_data_stream(self, msg: Any, t_s: float) -> list[Any]:
        self.stats.data_stream_requests_ignored += 1
        return []

    # ------------------------------------------------------------------ requested messages
    def build_message(self, msg_id: int, t_s: float) -> Any | None:
        """A message MAV_CMD_REQUEST_MESSAGE may ask for, or None if we cannot provide it."""
        return self.info.build(msg_id, t_s)

    def stream_message(self, msg_id: int, sample: TelemetrySample) -> Any:
        """The message of stream ``msg_id`` for one telemetry sample."""
        build = self._stream_builders.get(msg_id)
        if build is None:
            raise KeyError(f"no stream for message {msg_id}")
        return build(sample)

    def _stream_builder_table(self) -> dict[int, Callable[[TelemetrySample], Any]]:
        """The builder of each stream's message from a telemetry sample, by message id."""
        b, m = self.builder, self.m
        return {
            m.MAVLINK_MSG_ID_HEARTBEAT: lambda sample: b.heartbeat(commands.plane_mode(sample.mode)),
            m.MAVLINK_MSG_ID_SYS_STATUS: lambda sample: b.sys_status(self.stats.comm_errors),
            m.MAVLINK_MSG_ID_SYSTEM_TIME: lambda sample: b.system_time(sample.time_s, self.boot_unix_time_s),
            m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: b.global_position_int,
            m.MAVLINK_MSG_ID_GPS_RAW_INT: b.gps_raw_int,
            m.MAVLINK_MSG_ID_ATTITUDE: b.attitude,
            m.MAVLINK_MSG_ID_VFR_HUD: b.vfr_hud,
            m.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS:
                lambda sample: b.gimbal_device_attitude_status(sample.time_s, sample.reported_pose),
            m.MAVLINK_MSG_ID_MOUNT_STATUS: lambda sample: b.mount_status(sample.reported_pose),
            m.MAVLINK_MSG_ID_GIMBAL_MANAGER_STATUS: lambda sample: self.gimbal_manager_status(sample.time_s),
        }

    # ------------------------------------------------------------------ time
    def step(self, t_s: float) -> list[Any]:
        """Advance the simulation to ``t_s``; returns the streams and detections on the way."""
        try:
            t_s = float(t_s)
        except (TypeError, ValueError):
            t_s = math.nan
        if not math.isfinite(t_s) or t_s < self.sim.t_s - 1e-9:
            self.stats.bad_step_times += 1
            return self._flush([])
        try:
            events = self.sim.step(t_s)
            out: list[Any] = []
            frames = list(events.frames)
            for sample in events.telemetry:
                while frames and frames[0].capture_time_s < sample.time_s - 1e-9:
                    out += self._detections(frames.pop(0))
                builders = self._stream_builders
                out += [builders[i](sample) for i in self.streams.due(sample.time_s)]
                self._last_sample = sample
            for frame in frames:
                out += self._detections(frame)
            return self._flush(out)
        except Exception:
            self.stats.handler_errors += 1
            logger.exception("vehicle %d: error stepping to %r", self.sysid, t_s)
            return self._flush([])

    def _detections(self, frame: CameraFrame) -> list[Any]:
        return [
            messages.TargetDetection(d.capture_time_s, d.frame_number, self._wire_target_id(d), d.x_px, d.y_px)
            .to_mavlink()
            for d in frame.detections
        ]

    def _wire_target_id(self, detection: Detection) -> int:
        """The target id a TARGET_DETECTION carries: index + 1 when the detector knows identities
        (``[camera] identity = "known"``) and the detection is of a target, else NO_TARGET."""
        if detection.target_id is None or self.scenario.camera.identity == "none":
            return messages.NO_TARGET
        return detection.target_id + 1

    # ------------------------------------------------------------------ truth
    def truth_messages(self, t_s: float) -> list[Any]:
        """Truth for the evaluation log, never for a tracker: TARGET_TRUTH of every target at
        ``t_s`` (``target_id`` = index + 1, as in TARGET_DETECTION), then the vehicle's true pose
        as SIM_STATE and its true gimbal as GIMBAL_DEVICE_ATTITUDE_STATUS, at the simulation time
        reached by ``step`` (call it right after ``step(t_s)`` on a telemetry instant, where
        the two times are equal)."""
        positions, velocities = self.truth.state_at(max(0.0, float(t_s)))
        out = [
            messages.TargetTruth(t_s, k + 1, positions[k], velocities[k]).to_mavlink(self.origin)
            for k in range(self.truth.count)
        ]
        pose = self.sim.true_pose()
        state = self.sim.state
        out.append(self.builder.sim_state(pose, state.velocity_ned_mps, state.airspeed_mps))
        out.append(self.builder.gimbal_device_attitude_status(self.sim.t_s, pose))
        return out


def _param_name(raw: Any) -> str:
    """param_id as received (str or bytes, NUL padded) to a name."""
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0].strip()
