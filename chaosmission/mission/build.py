"""Build the MAVLink mission items of one sortie.

A sortie is: take off above home, set the cruise speed, fly the waypoints, then land, return
to launch or loiter. The items follow what QGroundControl writes for a multirotor and what
PX4 and ArduPilot read:

* Positional items use ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` (altitude above home). Its ``_INT``
  twin is, per MAVLink's common.xml, a deprecated synonym in MISSION_ITEM_INT (the message
  itself carries the scaled integers); QGroundControl writes frame 3 and MAVSDK's importer
  keeps it, so items written here compare equal to what those tools produce.
* Items without a position (speed, RTL) use ``MAV_FRAME_MISSION`` with x = y = z = 0, as
  QGroundControl writes them.
* Parameters a multirotor ignores, or whose 0 means "none / the autopilot's default", are
  0: NAV_TAKEOFF param1 (minimum pitch, fixed wings only), NAV_WAYPOINT param1-3 (hold
  time, acceptance and pass radius), NAV_LAND param1-2 (abort altitude, precision-land
  mode), NAV_LOITER_UNLIM param3 (radius, fixed wings), every param of RTL and of
  ArduPilot's home item. The yaw (param4) of take-off, waypoint, land and loiter is NaN for
  PX4, which reads NaN as "keep the current heading mode" (QGroundControl's
  ``nanUnchanged``; 0 would mean "face north"). ArduPilot Copter ignores that yaw and
  Mission Planner / QGroundControl's ArduPilot editor write 0, so ArduPilot items carry 0.

Payload, when asked for (all in ``MAV_FRAME_MISSION``, as QGroundControl writes them and PX4
1.15 requires for them):

* ``gimbal_pitch_deg``: MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW after the speed item (param1
  pitch, param2 yaw 0 = ahead, relative to the vehicle with flags 0, param7 gimbal 0 = the
  primary). PX4 takes NaN rates as "angle only"; ArduPilot stores pitch, yaw and rates as
  whole degrees (AP_Mission's int8/int16 fields), so its item carries whole degrees and
  rates of 0, and reads back the same.
* ``video``: MAV_CMD_VIDEO_START_CAPTURE (stream 0 = all) after the take-off and the
  gimbal, MAV_CMD_VIDEO_STOP_CAPTURE just before the end item (landing, RTL or loiter).
  ArduPilot stores only param1, so the other params are 0.
* ``heading``: "track" faces each leg's direction, a number of degrees is a fixed heading.
  PX4 keeps a waypoint's yaw (param4, degrees); ArduCopter drops it (param4 reads back 0)
  and resets the yaw to its default at each waypoint, so there every waypoint is followed by
  a MAV_CMD_CONDITION_YAW (param1 degrees, param2 0 = default rate, param3 0 = shortest
  way, param4 0 = absolute), which ArduPilot runs while it flies to that waypoint. These
  items count against the vehicle's storage like any other (:func:`count_items`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, NamedTuple, TypeVar

import numpy as np

from chaosmission.core.errors import PlanningError
from chaosmission.core.items import MAV, MissionItem, degrees_to_e7
from chaosmission.planning.flight_model import Wind

Firmware = Literal["px4", "ardupilot"]
EndAction = Literal["land", "rtl", "loiter"]
#: How the legs are headed: None leaves it to the firmware's own yaw mode, "track" faces
#: along each leg, a number is a fixed heading in degrees from north, clockwise.
Heading = Literal["track"] | float | None

IntOrArray = TypeVar("IntOrArray", int, np.ndarray)

FIRMWARES: tuple[str, ...] = ("px4", "ardupilot")
END_ACTIONS: tuple[str, ...] = ("land", "rtl", "loiter")


@dataclass(frozen=True)
class MissionSettings:
    """How a sortie is flown.

    ``altitude_m`` is above home. The default of 40 m keeps well below the 120 m (400 ft)
    ceiling that most open-category rules (EU 2019/947, FAA part 107) set, leaving room for
    terrain rising under the path and for barometer drift, while staying above trees and
    most buildings. ``speed_m_s`` is the ground speed set right after take-off. ``wind``
    is the forecast the sorties are timed and sized in (None: calm air).
    """

    altitude_m: float = 40.0
    speed_m_s: float = 8.0
    end: EndAction = "land"
    firmware: Firmware = "px4"
    video: bool = False
    gimbal_pitch_deg: float | None = None
    heading: Heading = None
    wind: Wind | None = None

    def __post_init__(self) -> None:
        if self.firmware not in FIRMWARES:
            raise PlanningError(f"firmware {self.firmware!r}: expected one of {FIRMWARES}")
        if self.end not in END_ACTIONS:
            raise PlanningError(f"end action {self.end!r}: expected one of {END_ACTIONS}")
        if not (math.isfinite(self.altitude_m) and self.altitude_m > 0):
            raise PlanningError(f"altitude {self.altitude_m} m: must be a positive number")
        if not (math.isfinite(self.speed_m_s) and self.speed_m_s > 0):
            raise PlanningError(f"speed {self.speed_m_s} m/s: must be a positive number")
        pitch = self.gimbal_pitch_deg
        if pitch is not None and not (math.isfinite(pitch) and -90.0 <= pitch <= 90.0):
            raise PlanningError(f"gimbal pitch {pitch} degrees: must be within -90 (straight "
                                "down) and 90")
        heading = self.heading
        if heading is not None and heading != "track" and not (
                isinstance(heading, float | int) and math.isfinite(heading)):
            raise PlanningError(f"heading {heading!r}: expected 'track' or degrees")

    @property
    def yaw_items(self) -> bool:
        """Whether every waypoint is followed by a CONDITION_YAW item (ArduPilot's heading)."""
        return self.heading is not None and self.firmware == "ardupilot"


def build_mission(
    waypoints: Sequence[tuple[float, float]],
    home: tuple[float, float, float],
    settings: MissionSettings,
) -> tuple[MissionItem, ...]:
    """Build the uploadable items of one sortie, seq from 0 and ``current`` = 1 on the first.

    ``waypoints`` are (lat, lon) degrees, ``home`` is (lat, lon, alt AMSL m). The caller
    decides whether RTL is safe; this only builds what it is told.
    """
    if not waypoints:
        raise PlanningError("sortie has no waypoints: nothing to fly")
    yaw = _unchanged_yaw(settings.firmware)
    home_lat, home_lon, _ = home
    steps: list[_Step] = []
    if settings.firmware == "ardupilot":
        steps.append(_home_step(home))
    steps.append(_Step(_RELATIVE, MAV.MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, yaw), home_lat,
                       home_lon, settings.altitude_m))
    steps.append(_speed_step(settings.speed_m_s))
    if settings.gimbal_pitch_deg is not None:
        steps.append(_gimbal_step(settings.gimbal_pitch_deg, settings.firmware))
    if settings.video:
        steps.append(_plain_step(MAV.MAV_CMD_VIDEO_START_CAPTURE))
    headings = leg_headings((home_lat, home_lon), waypoints, settings.heading)
    for (lat, lon), heading in zip(waypoints, headings, strict=True):
        waypoint_yaw = yaw if heading is None or settings.yaw_items else px4_kept_yaw(heading)
        steps.append(_Step(_RELATIVE, MAV.MAV_CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, waypoint_yaw),
                           lat, lon, settings.altitude_m))
        if heading is not None and settings.yaw_items:
            steps.append(_Step(MAV.MAV_FRAME_MISSION, MAV.MAV_CMD_CONDITION_YAW,
                               (heading, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0))
    if settings.video:
        steps.append(_plain_step(MAV.MAV_CMD_VIDEO_STOP_CAPTURE))
    steps.append(_end_step(settings, waypoints[-1], (home_lat, home_lon), yaw))
    return tuple(_to_item(seq, step) for seq, step in enumerate(steps))


def leg_headings(start: tuple[float, float], waypoints: Sequence[tuple[float, float]],
                 heading: Heading) -> list[float | None]:
    """The heading (degrees from north, clockwise, to 0.01) to fly to each waypoint with:
    None throughout for the firmware's own, the fixed one, or each leg's direction from the
    point before it (``start`` before the first; a leg of no length keeps the one before)."""
    if heading is None:
        return [None] * len(waypoints)
    if heading != "track":
        return [round(float(heading) % 360.0, 2)] * len(waypoints)
    points = np.array([start, *waypoints], float)
    lat, lon = points[:, 0], points[:, 1]
    east = np.diff(lon) * np.cos(np.radians((lat[1:] + lat[:-1]) / 2.0))
    north = np.diff(lat)
    bearings = np.round(np.degrees(np.arctan2(east, north)) % 360.0, 2) % 360.0
    result: list[float | None] = []
    previous = 0.0
    for b, moves in zip(bearings, (east != 0) | (north != 0), strict=True):
        previous = float(b) if moves else previous
        result.append(previous)
    return result


_F32 = np.float32
_PX4_TO_RAD = _F32(math.pi) / _F32(180.0)
_PX4_TO_DEG = _F32(180.0) / _F32(math.pi)


def px4_kept_yaw(degrees: float) -> float:
    """The heading nearest ``degrees`` on the 0.01 degree grid (at most 0.5 degree away)
    that PX4 hands back unchanged: it stores a waypoint's yaw as float radians
    (``math::radians`` on a float, mavlink_mission.cpp) and sends back ``math::degrees`` of
    that, which moves most values by a float's last bit, and read-back compares exactly."""
    for step in range(51):
        for candidate in {round(degrees + step * 0.01, 2), round(degrees - step * 0.01, 2)}:
            value = _F32(candidate % 360.0)
            if _F32(_F32(value * _PX4_TO_RAD) * _PX4_TO_DEG) == value:
                return float(value)
    return round(degrees, 2)  # none kept within half a degree: read-back will say so


def _gimbal_step(pitch_deg: float, firmware: str) -> _Step:
    """DO_GIMBAL_MANAGER_PITCHYAW: pitch, yaw 0 (ahead, vehicle-relative with flags 0)."""
    if firmware == "ardupilot":  # AP_Mission keeps whole degrees; 0 rates (no NaN in int8)
        return _Step(MAV.MAV_FRAME_MISSION, MAV.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                     (float(round(pitch_deg)), 0.0, 0.0, 0.0), 0.0, 0.0, 0.0)
    return _Step(MAV.MAV_FRAME_MISSION, MAV.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                 (float(pitch_deg), 0.0, math.nan, math.nan), 0.0, 0.0, 0.0)


def _plain_step(command: int) -> _Step:
    """An item without a position or parameters (video stream 0: every stream)."""
    return _Step(MAV.MAV_FRAME_MISSION, command, _ZEROS, 0.0, 0.0, 0.0)


_RELATIVE = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT
_ZEROS = (0.0, 0.0, 0.0, 0.0)


class _Step(NamedTuple):
    """One item before numbering: frame, command, param1-4, position (degrees), z."""

    frame: int
    command: int
    params: tuple[float, float, float, float]
    lat: float
    lon: float
    z: float


def _to_item(seq: int, step: _Step) -> MissionItem:
    """Give a step its seq; the first item is current, every item auto-continues."""
    p1, p2, p3, p4 = step.params
    return MissionItem(
        seq=seq,
        frame=step.frame,
        command=step.command,
        current=1 if seq == 0 else 0,
        autocontinue=1,
        param1=p1,
        param2=p2,
        param3=p3,
        param4=p4,
        x=degrees_to_e7(step.lat),
        y=degrees_to_e7(step.lon),
        z=float(step.z),
    )


def _home_step(home: tuple[float, float, float]) -> _Step:
    """ArduPilot's home item: NAV_WAYPOINT at home in MAV_FRAME_GLOBAL, z = home AMSL."""
    lat, lon, alt_amsl = home
    return _Step(MAV.MAV_FRAME_GLOBAL, MAV.MAV_CMD_NAV_WAYPOINT, _ZEROS, lat, lon, alt_amsl)


def ardupilot_home_item(home: tuple[float, float, float]) -> MissionItem:
    """Item 0 of an ArduPilot mission for ``home`` (lat, lon, alt AMSL), as current item."""
    return _to_item(0, _home_step(home))


def _unchanged_yaw(firmware: str) -> float:
    """Param4 "yaw" of NAV items: NaN (keep heading mode) for PX4, 0 (ignored) for ArduPilot."""
    return math.nan if firmware == "px4" else 0.0


def _speed_step(speed_m_s: float) -> _Step:
    """DO_CHANGE_SPEED as QGC's SpeedSection writes it for a multirotor.

    param1 SPEED_TYPE_GROUNDSPEED (ArduPilot Copter treats air and ground speed alike as
    horizontal speed, PX4 multicopters use param2 whatever the type), param2 the speed,
    param3 -1 (throttle unchanged), param4 0 (absolute speed).
    """
    params = (float(MAV.SPEED_TYPE_GROUNDSPEED), float(speed_m_s), -1.0, 0.0)
    return _Step(MAV.MAV_FRAME_MISSION, MAV.MAV_CMD_DO_CHANGE_SPEED, params, 0.0, 0.0, 0.0)


def _end_step(
    settings: MissionSettings,
    last_waypoint: tuple[float, float],
    home_latlon: tuple[float, float],
    yaw: float,
) -> _Step:
    """Build the final item: land at home (z 0), RTL (no position) or loiter at the end.

    NAV_LAND param1 (abort altitude) and param2 (precision-land mode) are 0 = off / default;
    NAV_LOITER_UNLIM param3 (radius) only matters to fixed wings and is 0.
    """
    if settings.end == "land":
        return _Step(_RELATIVE, MAV.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, yaw), *home_latlon, 0.0)
    if settings.end == "rtl":
        return _Step(MAV.MAV_FRAME_MISSION, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, _ZEROS, 0.0, 0.0,
                     0.0)
    return _Step(_RELATIVE, MAV.MAV_CMD_NAV_LOITER_UNLIM, (0.0, 0.0, 0.0, yaw), *last_waypoint,
                 settings.altitude_m)


def count_items(n_waypoints: IntOrArray, settings: MissionSettings) -> IntOrArray:
    """How many mission items a sortie with ``n_waypoints`` takes: ArduPilot's home,
    take-off, speed, gimbal, video start and stop, the end, and per waypoint its item and
    ArduPilot's CONDITION_YAW (``n_waypoints`` may be an array)."""
    fixed = (3 + (settings.firmware == "ardupilot") + (settings.gimbal_pitch_deg is not None)
             + 2 * settings.video)
    return n_waypoints * (2 if settings.yaw_items else 1) + fixed
