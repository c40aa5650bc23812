"""Mission Planner / QGroundControl ``QGC WPL 110`` waypoint files.

Layout: the header line ``QGC WPL 110``, then one line per item with 12 tab-separated
columns ``INDEX CURRENT_WP COORD_FRAME COMMAND PARAM1 PARAM2 PARAM3 PARAM4 LAT LON ALT
AUTOCONTINUE``. Line 0 is home (frame MAV_FRAME_GLOBAL, altitude AMSL) by the format's
convention, for PX4 too; reading a PX4 file drops it again, since PX4 keeps home outside the
mission. Writing follows what the readers of this format accept:

* LF line endings only: MAVSDK's Mission Planner importer parses the last column with
  strtoul and rejects the trailing CR of CRLF files (reading here accepts both).
* A NaN in a parameter its command ignores is written as 0 (Mission Planner rejects
  "nan"); a NaN that carries meaning (PX4's "keep heading" yaw) stays "nan", because 0
  would make the vehicle face north. ArduPilot missions built here never contain NaN.
* LAT/LON are written from the 1e-7 degree integers with exactly 7 decimals, so reading
  them back gives the same integers; other numbers use the shortest text that reads back
  to the same float, without exponents.
* x/y are degrees x 1e7 in every frame except MAV_FRAME_MISSION, where they are raw values
  (as MAVSDK's importers treat them).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from chaosmission.core.atomic import atomic_write_text
from chaosmission.core.errors import FieldError
from chaosmission.core.items import (
    MAV,
    POSITIONAL_COMMANDS,
    MissionBundle,
    MissionItem,
    is_ardupilot_home,
    numbered,
    position_int,
)
from chaosmission.mission.build import FIRMWARES, ardupilot_home_item

HEADER = "QGC WPL 110"
COLUMNS = 12

PARAMS_USED: dict[int, frozenset[int]] = {
    MAV.MAV_CMD_NAV_WAYPOINT: frozenset({1, 2, 3, 4}),
    MAV.MAV_CMD_NAV_TAKEOFF: frozenset({1, 4}),
    MAV.MAV_CMD_NAV_LAND: frozenset({1, 2, 4}),
    MAV.MAV_CMD_NAV_LOITER_UNLIM: frozenset({3, 4}),
    MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH: frozenset(),
    MAV.MAV_CMD_DO_CHANGE_SPEED: frozenset({1, 2, 3}),
}
"""Which of param1-4 each command reads (MAVLink common.xml); others are 'Empty'/reserved.

A command missing here is assumed to read all four, so its NaNs are kept."""


def write_waypoints(bundle: MissionBundle, path: str | os.PathLike[str]) -> Path:
    """Write the bundle's mission as a QGC WPL 110 file (home on line 0), atomically."""
    items = _items_with_home(bundle)
    lines = [HEADER] + [_line(index, item) for index, item in enumerate(items)]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def _items_with_home(bundle: MissionBundle) -> list[MissionItem]:
    """ArduPilot's mission already starts with home; a PX4 mission gets it prepended."""
    if bundle.firmware == "ardupilot" and bundle.mission and is_ardupilot_home(bundle.mission[0]):
        return list(bundle.mission)
    return [ardupilot_home_item(bundle.home), *bundle.mission]


def _line(index: int, item: MissionItem) -> str:
    """One item as 12 tab-separated columns; only line 0 is marked current."""
    used = PARAMS_USED.get(item.command, frozenset({1, 2, 3, 4}))
    params = [
        _number(value, keep_nan=n in used)
        for n, value in enumerate((item.param1, item.param2, item.param3, item.param4), start=1)
    ]
    z_used = item.command in POSITIONAL_COMMANDS or item.frame != MAV.MAV_FRAME_MISSION
    columns = [
        str(index),
        "1" if index == 0 else "0",
        str(item.frame),
        str(item.command),
        *params,
        _position(item.x, item.frame),
        _position(item.y, item.frame),
        _number(item.z, keep_nan=z_used),
        str(item.autocontinue),
    ]
    return "\t".join(columns)


def _number(value: float, *, keep_nan: bool) -> str:
    """Shortest round-tripping positional decimal; NaN as 'nan' or, if ignored, 0."""
    if math.isnan(value):
        return "nan" if keep_nan else "0"
    return str(np.format_float_positional(value, unique=True, trim="-"))


def _position(value: int, frame: int) -> str:
    """LAT/LON column: exact 7-decimal degrees from the 1e-7 integer, raw in MISSION frame."""
    if frame == MAV.MAV_FRAME_MISSION:
        return str(value)
    sign = "-" if value < 0 else ""
    whole, fraction = divmod(abs(value), 10**7)
    return f"{sign}{whole}.{fraction:07d}"


def read_waypoints(path: str | os.PathLike[str], firmware: str) -> tuple[MissionItem, ...]:
    """Read a QGC WPL 110 file into mission items as ``firmware`` stores them.

    For ArduPilot every line is an item (line 0 is its home item); for PX4 line 0 (home)
    is dropped. Items are numbered from 0 with ``current`` on the first. CRLF is accepted.
    """
    if firmware not in FIRMWARES:
        raise FieldError(f"{path}: firmware {firmware!r} is not one of {FIRMWARES}")
    lines = _read_lines(path)
    if not lines or lines[0].strip() != HEADER:
        raise FieldError(f"{path}: line 1 is not the header {HEADER!r}")
    items = []
    for line_number, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        items.append(_parse_line(line, f"{path}: line {line_number}", expected_index=len(items)))
    if firmware == "px4" and items:
        items = items[1:]
    return numbered(items)


def _read_lines(path: str | os.PathLike[str]) -> list[str]:
    """The file's lines without their endings (LF or CRLF)."""
    try:
        return Path(path).read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise FieldError(f"{path}: cannot read waypoints ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        raise FieldError(f"{path}: not a UTF-8 text file (byte {exc.start})") from exc


def _parse_line(line: str, where: str, expected_index: int) -> MissionItem:
    """One item line; columns may be separated by tabs or spaces (as pymavlink reads them)."""
    columns = line.split()
    if len(columns) != COLUMNS:
        raise FieldError(f"{where}: {len(columns)} columns, expected {COLUMNS}")
    index, current, frame, command = (_integer(c, where, name) for c, name in zip(
        columns[:4], ("INDEX", "CURRENT_WP", "COORD_FRAME", "COMMAND"), strict=True))
    if index != expected_index:
        raise FieldError(f"{where}: INDEX {index}, expected {expected_index}")
    p1, p2, p3, p4, lat, lon, alt = (
        _float(c, where, f"column {n}") for n, c in enumerate(columns[4:11], start=5)
    )
    return MissionItem(
        seq=index,
        frame=frame,
        command=command,
        current=current,
        autocontinue=_integer(columns[11], where, "AUTOCONTINUE"),
        param1=p1,
        param2=p2,
        param3=p3,
        param4=p4,
        x=_position_int(lat, frame, where, "LAT"),
        y=_position_int(lon, frame, where, "LON"),
        z=alt,
    )


def _integer(text: str, where: str, name: str) -> int:
    """An integer column (Mission Planner writes them without decimals)."""
    try:
        return int(text)
    except ValueError:
        raise FieldError(f"{where}: {name} {text!r} is not an integer") from None


def _float(text: str, where: str, name: str) -> float:
    """A number column ('nan' allowed: PX4 missions carry it)."""
    try:
        return float(text)
    except ValueError:
        raise FieldError(f"{where}: {name} {text!r} is not a number") from None


def _position_int(value: float, frame: int, where: str, name: str) -> int:
    """LAT/LON as the MISSION_ITEM_INT integer."""
    try:
        return position_int(value, frame)
    except ValueError as exc:
        raise FieldError(f"{where}: {name} {exc}") from None
