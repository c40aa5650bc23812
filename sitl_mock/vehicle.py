"""The mock vehicle: a MAVLink autopilot in a background thread.

:class:`MockVehicle` ties the link (with faults), the mission server and the flight model
together and speaks enough MAVLink for pymavlink scripts and mavsdk 4.1 to treat it as a
healthy PX4 or ArduPilot copter: heartbeats, telemetry streams, AUTOPILOT_VERSION and
HOME_POSITION on request, a COMMAND_ACK for every command, a few parameters.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from typing import Any

from chaosmission.core.atomic import atomic_write_text
from chaosmission.core.items import MissionItem, degrees_to_e7
from sitl_mock.config import Flavour, SimulatorError, VehicleConfig
from sitl_mock.eventlog import Event, EventLog
from sitl_mock.faults import FaultyLink
from sitl_mock.flight import FenceBreach, Flight, FlightEvents, Mode, TrackPoint
from sitl_mock.link import MAV, Endpoint, checked_address
from sitl_mock.missions import MissionServer
from sitl_mock.modes import base_mode, custom_mode, requested_mode
from sitl_mock.params import ParameterTable

POLL_S = 0.01
STOP_JOIN_S = 2.0
POSITION_INTERVAL_SIM_S = 0.2
MIN_STREAM_INTERVAL_S = 0.02
DEFAULT_STREAMS_S = {
    "SYS_STATUS": 1.0,
    "GLOBAL_POSITION_INT": 0.2,
    "GPS_RAW_INT": 1.0,
    "EXTENDED_SYS_STATE": 1.0,
    "ATTITUDE": 0.5,
    "VFR_HUD": 1.0,
    "MISSION_CURRENT": 1.0,
    "HOME_POSITION": 5.0,
    "BATTERY_STATUS": 1.0,
}
ON_REQUEST_ONLY = ("AUTOPILOT_VERSION", "PROTOCOL_VERSION")
SENSORS = (
    MAV.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | MAV.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | MAV.MAV_SYS_STATUS_SENSOR_3D_MAG
    | MAV.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | MAV.MAV_SYS_STATUS_SENSOR_GPS
    | MAV.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | MAV.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | MAV.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | MAV.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | MAV.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | MAV.MAV_SYS_STATUS_AHRS
    | MAV.MAV_SYS_STATUS_SENSOR_BATTERY
    | MAV.MAV_SYS_STATUS_PREARM_CHECK
)
CAPABILITIES = (
    MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    | MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
)
PARAM_ENCODING = {
    Flavour.PX4: MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    Flavour.ARDUPILOT: MAV.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
}
AUTOPILOT = {Flavour.PX4: MAV.MAV_AUTOPILOT_PX4, Flavour.ARDUPILOT: MAV.MAV_AUTOPILOT_ARDUPILOTMEGA}
# (major, minor, patch) reported in AUTOPILOT_VERSION.flight_sw_version.
FIRMWARE_VERSION = {Flavour.PX4: (1, 15, 0), Flavour.ARDUPILOT: (4, 5, 0)}
FORCE_DISARM_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 value meaning "force"


@dataclass(frozen=True)
class VehicleState:
    """A consistent snapshot of what the vehicle is doing."""

    time_s: float
    armed: bool
    in_air: bool
    mode: str
    lat: float
    lon: float
    alt_rel: float
    speed: float
    current_seq: int
    mission_complete: bool
    upload_in_progress: bool
    link_cut: bool


@dataclass
class _Stream:
    interval_s: float
    due: float = 0.0


class MockVehicle:
    """A mock PX4/ArduPilot copter on a MAVLink link; use as a context manager.

    ``with MockVehicle(VehicleConfig(url="udpout:127.0.0.1:PORT")) as vehicle:`` starts
    the background thread; leaving the block stops it (joined within 2 s) and writes the
    ``track_path`` GeoJSON if configured.
    """

    def __init__(self, config: VehicleConfig | None = None) -> None:
        self.config = config or VehicleConfig()
        self._params = ParameterTable(self.config)  # refuses unknown names before any socket
        address = checked_address(self.config.url, self.config.allow_remote)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        endpoint = Endpoint(address, self.config.system_id, self.config.component_id)
        try:
            self._log = EventLog(self.config.log_path)
        except SimulatorError:
            endpoint.close()
            raise
        self._link = FaultyLink(endpoint, self.config.faults, self._on_fault)
        self._flight = Flight(
            self.config,
            mission=lambda: self._missions.items(MAV.MAV_MISSION_TYPE_MISSION),
            parameters=self._params.values,
            events=FlightEvents(
                item_reached=self._send_item_reached,
                current_changed=lambda _seq: self._send_now("MISSION_CURRENT"),
                log=self._event,
                mode_changed=lambda: self._send_now("HEARTBEAT"),
            ),
        )
        self._missions = MissionServer(
            self.config.flavour,
            self.config.storage_capacity,
            self.config.faults.reject_item,
            send=self._send,
            log=lambda text: self._event("MISSION", text),
            home_item=self._home_item,
            current_seq=lambda: self._flight.current_seq,
            may_clear=self._may_clear,
            on_change=self._on_mission_change,
            item_timeout_s=self.config.item_timeout_s,
        )
        self._streams = {name: _Stream(interval) for name, interval in DEFAULT_STREAMS_S.items()}
        self._heartbeat_due = 0.0

    # -- lifecycle ---------------------------------------------------------------------

    def start(self) -> MockVehicle:
        """Start the vehicle thread (idempotent)."""
        if self._thread is None:
            self._event("STATE", f"{self.config.flavour.value} vehicle {self.config.system_id} "
                        f"on {self._link.endpoint.address}")
            self._thread = threading.Thread(target=self._run, name="sitl_mock", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread (joined within 2 s), close the link, write the track file."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(STOP_JOIN_S)
        self._link.endpoint.close()
        if self.config.track_path:
            self.write_track(self.config.track_path)
        self._log.close()
        if self._error is not None:
            raise RuntimeError(f"mock vehicle thread failed: {self._error!r}") from self._error

    def __enter__(self) -> MockVehicle:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def cut_link(self) -> None:
        """Cut the link now, as if the radio failed: nothing is sent or received any more."""
        with self._lock:
            self._link.cut_now("cut_link() called")

    @property
    def running(self) -> bool:
        """True while the vehicle thread runs."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def port(self) -> int:
        """The local port of the link (the bound port for udpin/tcpin)."""
        return self._link.endpoint.bound_port

    # -- what the vehicle holds --------------------------------------------------------

    def items(self, mission_type: int = MAV.MAV_MISSION_TYPE_MISSION) -> list[MissionItem]:
        """The stored items of one mission type (MAV_MISSION_TYPE_MISSION/FENCE/RALLY)."""
        with self._lock:
            return self._missions.items(mission_type)

    def set_items(self, mission_type: int, items: list[MissionItem]) -> None:
        """Store items directly, as if uploaded (for download tests)."""
        with self._lock:
            self._missions.set_items(mission_type, items)

    @property
    def state(self) -> VehicleState:
        """A snapshot of the flight state."""
        with self._lock:
            flight = self._flight
            lat, lon, alt = flight.position()
            return VehicleState(
                time_s=flight.time_s,
                armed=flight.armed,
                in_air=flight.in_air,
                mode=flight.mode.value,
                lat=lat,
                lon=lon,
                alt_rel=alt,
                speed=flight.body.speed,
                current_seq=flight.current_seq,
                mission_complete=flight.mission_complete,
                upload_in_progress=self._missions.upload_in_progress,
                link_cut=self._link.cut,
            )

    @property
    def track(self) -> list[TrackPoint]:
        """The flown track so far (leg end points are always among its vertices)."""
        with self._lock:
            return list(self._flight.track)

    @property
    def fence_breaches(self) -> list[FenceBreach]:
        """Every time the vehicle left its inclusion fence or entered an exclusion zone."""
        with self._lock:
            return list(self._flight.breaches)

    @property
    def events(self) -> list[Event]:
        """State changes, mission events, faults and fence breaches so far."""
        with self._lock:
            return list(self._log.events)

    @property
    def received_counts(self) -> dict[str, int]:
        """How many messages of each type arrived (after faults)."""
        with self._lock:
            return dict(self._log.received)

    def wait_for(self, condition: Callable[[VehicleState], bool], timeout: float) -> bool:
        """Wait until ``condition(state)`` holds; False after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition(self.state):
                return True
            if self._error is not None:
                return False
            time.sleep(POLL_S)
        return condition(self.state)

    def track_geojson(self) -> dict[str, Any]:
        """The track as a GeoJSON Feature (LineString, lon/lat/alt AMSL, times in s)."""
        points = self.track
        if len(points) == 1:
            points = points * 2  # a LineString needs two positions: the vehicle stood still
        return {
            "type": "Feature",
            "geometry": {
                "type": "LineString",
                "coordinates": [[p.lon, p.lat, round(p.alt_amsl, 3)] for p in points],
            },
            "properties": {
                "system_id": self.config.system_id,
                "autopilot": self.config.flavour.value,
                "time_factor": self.config.time_factor,
                "times_s": [round(p.time_s, 3) for p in points],
                "fence_breaches": [
                    {"time_s": b.time_s, "lat": b.lat, "lon": b.lon, "kind": b.kind}
                    for b in self.fence_breaches
                ],
                "written": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            },
        }

    def write_track(self, path: str) -> None:
        """Write :meth:`track_geojson` to ``path`` atomically."""
        atomic_write_text(path, json.dumps(self.track_geojson(), indent=1) + "\n")

    # -- the loop ----------------------------------------------------------------------

    def _run(self) -> None:
        last = time.monotonic()
        try:
            while not self._stop.is_set():
                messages = self._link.poll(POLL_S)
                now = time.monotonic()
                with self._lock:
                    for msg in messages:
                        self._dispatch(msg)
                    self._missions.tick()
                    self._flight.advance((now - last) * self.config.time_factor)
                    self._send_streams(now)
                last = now
        except BaseException as exc:  # surfaced by stop(); the thread must not die silently
            self._error = exc
            self._event("ERROR", f"vehicle thread failed: {exc!r}")

    def _dispatch(self, msg: Any) -> None:
        self._log.message("IN", msg, self._flight.time_s)
        if not self._addressed_to_me(msg):
            return
        if self._cuts_link(msg):
            self._link.cut_now(f"item {msg.seq} arrived (cut_at_item)")
            return
        if self._missions.handle(msg):
            return
        name = msg.get_type()
        if name in ("COMMAND_LONG", "COMMAND_INT"):
            self._on_command(msg)
        elif name == "PING" and msg.target_system == 0:
            self._send(MAV.MAVLink_ping_message(
                msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
            ))
        elif name == "MISSION_SET_CURRENT":
            self._set_current(int(msg.seq))
        elif name.startswith("PARAM_"):
            for reply in self._params.handle(msg):
                self._send(reply)
            if name == "PARAM_SET":
                self._on_param_change()

    def _cuts_link(self, msg: Any) -> bool:
        cut_at = self.config.faults.cut_at_item
        is_item = msg.get_type() in ("MISSION_ITEM_INT", "MISSION_ITEM")
        return is_item and cut_at is not None and msg.seq == cut_at and (
            self._missions.upload_in_progress
        )

    def _addressed_to_me(self, msg: Any) -> bool:
        system = getattr(msg, "target_system", 0)
        component = getattr(msg, "target_component", 0)
        return system in (0, self.config.system_id) and component in (0, self.config.component_id)

    # -- commands ----------------------------------------------------------------------

    def _on_command(self, msg: Any) -> None:
        params = _command_params(msg)
        handler = self._command_handlers().get(msg.command)
        result = MAV.MAV_RESULT_UNSUPPORTED if handler is None else handler(params)
        follow_up: Callable[[], None] | None = None
        if isinstance(result, tuple):
            result, follow_up = result
        self._event("COMMAND", f"{_command_name(msg.command)} -> {_result_name(result)}")
        self._send(
            MAV.MAVLink_command_ack_message(
                msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )
        if follow_up is not None:
            follow_up()

    def _command_handlers(self) -> dict[int, Callable[[tuple[float, ...]], Any]]:
        flight = self._flight
        return {
            MAV.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            MAV.MAV_CMD_NAV_TAKEOFF: lambda p: flight.takeoff(self._takeoff_alt(p[6])),
            MAV.MAV_CMD_NAV_LAND: lambda p: self._when_flying(flight.land),
            MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda p: self._when_flying(flight.return_to_launch),
            MAV.MAV_CMD_NAV_LOITER_UNLIM: lambda p: flight.hold(),
            MAV.MAV_CMD_MISSION_START: self._mission_start,
            MAV.MAV_CMD_DO_SET_MODE: self._set_mode,
            MAV.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
            MAV.MAV_CMD_DO_SET_MISSION_CURRENT: lambda p: (
                MAV.MAV_RESULT_ACCEPTED if self._set_current(int(p[0])) else MAV.MAV_RESULT_DENIED
            ),
            MAV.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda p: (
                MAV.MAV_RESULT_ACCEPTED, lambda: self._send_now("AUTOPILOT_VERSION")
            ),
            MAV.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
        }

    def _arm_disarm(self, params: tuple[float, ...]) -> int:
        if params[0] >= 0.5:
            return self._flight.arm()
        return self._flight.disarm(force=int(params[1]) == FORCE_DISARM_MAGIC)

    def _when_flying(self, action: Callable[[], int]) -> int:
        return action() if self._flight.in_air else MAV.MAV_RESULT_DENIED

    def _takeoff_alt(self, param7: float) -> float:
        """Takeoff altitude above home: PX4 takes param7 as AMSL, ArduPilot as relative."""
        default = self._flight.takeoff_altitude
        if not math.isfinite(param7):
            return default
        if self.config.flavour is Flavour.PX4:
            param7 -= self.config.home[2]
        return param7 if param7 > 0 else default

    def _mission_start(self, params: tuple[float, ...]) -> int:
        first = int(params[0])
        if first > 0 and not self._flight.set_current(first):
            return MAV.MAV_RESULT_DENIED
        return self._flight.start_mission()

    def _set_mode(self, params: tuple[float, ...]) -> int:
        mode = requested_mode(self.config.flavour, params)
        if mode is None:
            return MAV.MAV_RESULT_DENIED
        if mode in (Mode.RTL, Mode.LAND) and not self._flight.in_air:
            return MAV.MAV_RESULT_TEMPORARILY_REJECTED
        return self._flight.set_mode(mode)

    def _change_speed(self, params: tuple[float, ...]) -> int:
        if params[1] <= 0:
            return MAV.MAV_RESULT_DENIED
        self._flight.body.speed = params[1]
        self._event("FLIGHT", f"speed set to {params[1]:g} m/s by command")
        return MAV.MAV_RESULT_ACCEPTED

    def _request_message(self, params: tuple[float, ...]) -> Any:
        name = _message_name(int(params[0]))
        emittable = {*self._streams, *ON_REQUEST_ONLY, "HEARTBEAT"}
        if name not in emittable:
            return MAV.MAV_RESULT_UNSUPPORTED
        return MAV.MAV_RESULT_ACCEPTED, lambda: self._send_now(name)

    def _set_message_interval(self, params: tuple[float, ...]) -> int:
        name = _message_name(int(params[0]))
        if name is None or name not in self._streams:
            return MAV.MAV_RESULT_UNSUPPORTED
        interval_us = params[1]
        stream = self._streams[name]
        if interval_us < 0:
            stream.interval_s = math.inf
        elif interval_us == 0:
            stream.interval_s = DEFAULT_STREAMS_S[name]
        else:
            stream.interval_s = interval_us / 1e6
        stream.due = 0.0
        return MAV.MAV_RESULT_ACCEPTED

    def _set_current(self, seq: int) -> bool:
        if self._flight.set_current(seq):
            return True
        self._send(MAV.MAVLink_statustext_message(
            MAV.MAV_SEVERITY_WARNING, f"mission item {seq} does not exist".encode()
        ))
        return False

    # -- mission and parameter hooks ---------------------------------------------------

    def _home_item(self) -> MissionItem:
        lat, lon, alt = self.config.home
        return MissionItem(
            seq=0, frame=MAV.MAV_FRAME_GLOBAL, command=MAV.MAV_CMD_NAV_WAYPOINT, current=0,
            autocontinue=1, param1=0.0, param2=0.0, param3=0.0, param4=0.0,
            x=degrees_to_e7(lat), y=degrees_to_e7(lon), z=alt,
        )

    def _may_clear(self) -> bool:
        """ArduPilot refuses to clear the mission it is flying."""
        flying_it = self._flight.armed and self._flight.mode is Mode.MISSION
        return not (self.config.flavour is Flavour.ARDUPILOT and flying_it)

    def _on_mission_change(self, mission_type: int) -> None:
        if mission_type == MAV.MAV_MISSION_TYPE_MISSION:
            self._flight.mission_changed()
        elif mission_type == MAV.MAV_MISSION_TYPE_FENCE:
            self._flight.set_fence(self._missions.items(mission_type))

    def _on_param_change(self) -> None:
        flight = self._flight
        flight.body.speed = self._params.cruise_speed(flight.body.speed)
        flight.takeoff_altitude = self._params.takeoff_altitude()
        flight.rtl_altitude = self._params.rtl_altitude()

    # -- sending -----------------------------------------------------------------------

    def _send(self, msg: Any) -> None:
        self._link.send(msg)
        self._log.message("OUT", msg, self._flight.time_s)

    def _send_now(self, name: str) -> None:
        self._send(self._build(name))

    def _send_item_reached(self, seq: int) -> None:
        self._send(MAV.MAVLink_mission_item_reached_message(seq))
        self._send_now("MISSION_CURRENT")

    def _send_streams(self, now: float) -> None:
        if now >= self._heartbeat_due:
            self._heartbeat_due = now + 1.0
            self._send_now("HEARTBEAT")
        for name, stream in self._streams.items():
            if now >= stream.due:
                interval = stream.interval_s
                if name == "GLOBAL_POSITION_INT":
                    interval = min(interval, POSITION_INTERVAL_SIM_S / self.config.time_factor)
                stream.due = now + max(interval, MIN_STREAM_INTERVAL_S)
                self._send_now(name)

    def _time_boot_ms(self) -> int:
        """The vehicle's clock: simulated time since boot, as a simulator's autopilot keeps."""
        return int(self._flight.time_s * 1000) % 2**32

    def _build(self, name: str) -> Any:
        return getattr(self, f"_msg_{name.lower()}")()

    def _msg_heartbeat(self) -> Any:
        flight = self._flight
        status = MAV.MAV_STATE_ACTIVE if flight.armed else MAV.MAV_STATE_STANDBY
        return MAV.MAVLink_heartbeat_message(
            MAV.MAV_TYPE_QUADROTOR, AUTOPILOT[self.config.flavour],
            base_mode(flight.mode, flight.armed), custom_mode(self.config.flavour, flight.mode),
            status, 3,
        )

    def _battery_remaining(self) -> int:
        """The charge in whole percent, -1 for a vehicle without a battery monitor."""
        charge = self._flight.battery
        return -1 if charge is None else int(math.floor(charge))

    def _msg_sys_status(self) -> Any:
        return MAV.MAVLink_sys_status_message(
            SENSORS, SENSORS, SENSORS, 100, 16000, 500, self._battery_remaining(), 0, 0, 0, 0,
            0, 0
        )

    def _position(self) -> tuple[float, float, float]:
        """Where the vehicle says it is: 0, 0 without a fix, as autopilots report then."""
        lat, lon, alt = self._flight.position()
        return (lat, lon, alt) if self.config.gps_fix else (0.0, 0.0, alt)

    def _msg_global_position_int(self) -> Any:
        lat, lon, alt = self._position()
        body = self._flight.body
        heading = math.degrees(math.atan2(body.vx, body.vy)) % 360 if (body.vx or body.vy) else 0
        return MAV.MAVLink_global_position_int_message(
            int(self._flight.time_s * 1000) % 2**32, degrees_to_e7(lat), degrees_to_e7(lon),
            int(round((alt + self.config.home[2]) * 1000)), int(round(alt * 1000)),
            int(round(body.vy * 100)), int(round(body.vx * 100)), int(round(-body.vz * 100)),
            int(round(heading * 100)),
        )

    def _msg_gps_raw_int(self) -> Any:
        lat, lon, alt = self._position()
        fix = MAV.GPS_FIX_TYPE_3D_FIX if self.config.gps_fix else MAV.GPS_FIX_TYPE_NO_FIX
        return MAV.MAVLink_gps_raw_int_message(
            int(self._flight.time_s * 1e6), fix, degrees_to_e7(lat),
            degrees_to_e7(lon), int(round((alt + self.config.home[2]) * 1000)), 80, 120,
            int(round(math.hypot(self._flight.body.vx, self._flight.body.vy) * 100)),
            65535, 14 if self.config.gps_fix else 0,
        )

    def _msg_extended_sys_state(self) -> Any:
        flight = self._flight
        if not flight.in_air:
            landed = MAV.MAV_LANDED_STATE_ON_GROUND
        elif flight.body.vz > 0.01:
            landed = MAV.MAV_LANDED_STATE_TAKEOFF
        elif flight.body.vz < -0.01 and flight.mode in (Mode.LAND, Mode.RTL):
            landed = MAV.MAV_LANDED_STATE_LANDING
        else:
            landed = MAV.MAV_LANDED_STATE_IN_AIR
        return MAV.MAVLink_extended_sys_state_message(MAV.MAV_VTOL_STATE_UNDEFINED, landed)

    def _msg_attitude(self) -> Any:
        body = self._flight.body
        yaw = math.atan2(body.vx, body.vy) if (body.vx or body.vy) else 0.0
        return MAV.MAVLink_attitude_message(self._time_boot_ms(), 0.0, 0.0, yaw, 0.0, 0.0, 0.0)

    def _msg_vfr_hud(self) -> Any:
        body = self._flight.body
        speed = math.hypot(body.vx, body.vy)
        heading = int(math.degrees(math.atan2(body.vx, body.vy)) % 360) if speed else 0
        throttle = 50 if self._flight.in_air else 0
        alt_amsl = body.alt + self.config.home[2]
        return MAV.MAVLink_vfr_hud_message(speed, speed, heading, throttle, alt_amsl, body.vz)

    def _msg_mission_current(self) -> Any:
        flight = self._flight
        total = len(self._missions.items(MAV.MAV_MISSION_TYPE_MISSION))
        if total == 0:
            state = MAV.MISSION_STATE_NO_MISSION
        elif flight.mission_complete:
            state = MAV.MISSION_STATE_COMPLETE
        elif flight.mode is Mode.MISSION and flight.armed:
            state = MAV.MISSION_STATE_ACTIVE
        else:
            state = MAV.MISSION_STATE_NOT_STARTED
        mission_mode = int(flight.mode is Mode.MISSION)
        return MAV.MAVLink_mission_current_message(flight.current_seq, total, state, mission_mode)

    def _msg_home_position(self) -> Any:
        lat, lon, alt = self.config.home
        return MAV.MAVLink_home_position_message(
            degrees_to_e7(lat), degrees_to_e7(lon), int(round(alt * 1000)), 0.0, 0.0, 0.0,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(time.time() * 1e6),
        )

    def _msg_battery_status(self) -> Any:
        cells = [4000, 4000, 4000, 4000] + [65535] * 6
        return MAV.MAVLink_battery_status_message(
            0, MAV.MAV_BATTERY_FUNCTION_ALL, MAV.MAV_BATTERY_TYPE_LIPO, 2500, cells, 500, -1, -1,
            self._battery_remaining(),
        )

    def _msg_autopilot_version(self) -> Any:
        major, minor, patch = FIRMWARE_VERSION[self.config.flavour]
        version = (major << 24) | (minor << 16) | (patch << 8) | MAV.FIRMWARE_VERSION_TYPE_OFFICIAL
        capabilities = CAPABILITIES | PARAM_ENCODING[self.config.flavour]
        return MAV.MAVLink_autopilot_version_message(
            capabilities, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
            0x5349544C00000000 | self.config.system_id,
        )

    def _msg_protocol_version(self) -> Any:
        return MAV.MAVLink_protocol_version_message(200, 100, 200, [0] * 8, [0] * 8)

    def _event(self, kind: str, text: str) -> None:
        self._log.event(kind, text, self._flight.time_s)

    def _on_fault(self, text: str) -> None:
        self._event("FAULT", text)


def _command_params(msg: Any) -> tuple[float, ...]:
    """param1..7 of COMMAND_LONG, or of COMMAND_INT (x, y kept as sent, z as param7)."""
    if msg.get_type() == "COMMAND_INT":
        return (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
    return (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)


def _message_name(msg_id: int) -> str | None:
    msg_class = MAV.mavlink_map.get(msg_id)
    return None if msg_class is None else msg_class.msgname


def _enum_name(enum: str, value: int) -> str:
    entry = MAV.enums[enum].get(value)
    return entry.name if entry is not None else str(value)


def _command_name(command: int) -> str:
    return _enum_name("MAV_CMD", command)


def _result_name(result: int) -> str:
    return _enum_name("MAV_RESULT", result)
