"""MAVLink mission items as plain typed values.

A :class:`MissionItem` has exactly the fields of MAVLink's MISSION_ITEM_INT, so that what
is exported, uploaded and read back can be compared field by field. Enum values always
come from pymavlink's generated constants (``MAV.MAV_CMD_NAV_WAYPOINT``, ...), of the
common dialect: every command and frame a mission here uses is a common one, and loading
it alone costs half of what ``pymavlink.mavutil`` with the ArduPilot dialect does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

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
