"""MAVLink mission items as plain typed values.

A :class:`MissionItem` has exactly the fields of MAVLink's MISSION_ITEM_INT, so that what
is exported, uploaded and read back can be compared field by field. Enum values always
come from pymavlink's generated constants (``MAV.MAV_CMD_NAV_WAYPOINT``, ...), of the
common dialect: every command and frame a mission here uses is a common one, and loading
it alone costs half of what ``pymavlink.mavutil`` with the ArduPilot dialect does.

Reading a list of items (which of them are places the vehicle flies to, which is ArduPilot's
home, whether two lists are the same) lives here too, beside the values: the safety gate, the
exports and the mock vehicle all read items, and none of them builds a sortie.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import astuple, dataclass, replace

from pymavlink.dialects.v20 import common as MAV


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT: x/y are latitude/longitude in degrees x 1e7 (integers)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MAV.MAV_MISSION_TYPE_MISSION

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees."""
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees."""
        return self.y / 1e7


def degrees_to_e7(deg: float) -> int:
    """Degrees to the MAVLink integer encoding (degrees x 1e7), rounded to nearest."""
    return int(round(deg * 1e7))


INT32_MAX = 2**31 - 1


def numbered(items: Sequence[MissionItem]) -> tuple[MissionItem, ...]:
    """Renumber from 0 with ``current`` on the first item only, as uploaded and stored."""
    return tuple(replace(item, seq=seq, current=int(seq == 0)) for seq, item in enumerate(items))


def position_int(value: float, frame: int) -> int:
    """A file's x/y value as MISSION_ITEM_INT's integer: degrees x 1e7, but the raw value
    (rounded) in MAV_FRAME_MISSION. ValueError names what is wrong with ``value``."""
    if not math.isfinite(value):
        raise ValueError(f"{value} is not a finite number")
    scaled = round(value) if frame == MAV.MAV_FRAME_MISSION else degrees_to_e7(value)
    if abs(scaled) > INT32_MAX:
        raise ValueError(f"{value} does not fit MISSION_ITEM_INT")
    return int(scaled)


@dataclass(frozen=True)
class MissionBundle:
    """Everything one sortie sends to a vehicle: mission, geofence and rally items.

    ``mission`` is numbered as it is uploaded (for ArduPilot, item 0 is home). ``fence``
    holds MAV_MISSION_TYPE_FENCE items (polygon vertices, param1 = vertex count), ``rally``
    MAV_MISSION_TYPE_RALLY items. ``home`` is (lat, lon, alt AMSL m).
    """

    mission: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...]
    rally: tuple[MissionItem, ...]
    firmware: str
    home: tuple[float, float, float]


POSITIONAL_COMMANDS = frozenset(
    {
        MAV.MAV_CMD_NAV_WAYPOINT,
        MAV.MAV_CMD_NAV_TAKEOFF,
        MAV.MAV_CMD_NAV_LAND,
        MAV.MAV_CMD_NAV_LOITER_UNLIM,
        MAV.MAV_CMD_NAV_LOITER_TURNS,
        MAV.MAV_CMD_NAV_LOITER_TIME,
        MAV.MAV_CMD_NAV_LOITER_TO_ALT,
        MAV.MAV_CMD_NAV_SPLINE_WAYPOINT,
        MAV.MAV_CMD_NAV_VTOL_TAKEOFF,
        MAV.MAV_CMD_NAV_VTOL_LAND,
    }
)
"""NAV commands whose x/y is a place the vehicle flies to (QGC's ``specifiesCoordinate``)."""


def mission_positions(items: Sequence[MissionItem]) -> tuple[tuple[float, float], ...]:
    """(lat, lon) of the items the vehicle flies to, in order.

    ArduPilot's home item 0 is not a place the mission flies to (the vehicle is already
    there), so it is left out; RTL has no position in the item itself.
    """
    return tuple(
        (item.lat_deg, item.lon_deg)
        for item in items
        if item.command in POSITIONAL_COMMANDS and not is_ardupilot_home(item)
    )


def is_ardupilot_home(item: MissionItem) -> bool:
    """Tell whether ``item`` is ArduPilot's home: seq 0, a waypoint in the AMSL frame."""
    return (
        item.seq == 0
        and item.command == MAV.MAV_CMD_NAV_WAYPOINT
        and item.frame in (MAV.MAV_FRAME_GLOBAL, MAV.MAV_FRAME_GLOBAL_INT)
    )


def item_key(item: MissionItem) -> tuple[object, ...]:
    """Return a comparison key for an item in which NaN equals NaN.

    Dataclass equality compares floats with ``==``, so two items both carrying PX4's NaN
    yaw would never compare equal; compare ``item_key`` values instead.
    """
    return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in astuple(item))


def same_items(a: Sequence[MissionItem], b: Sequence[MissionItem]) -> bool:
    """Whether two item lists are field-for-field equal, NaN matching NaN."""
    return len(a) == len(b) and all(item_key(x) == item_key(y) for x, y in zip(a, b, strict=True))
