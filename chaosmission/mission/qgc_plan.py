"""QGroundControl .plan files: write a bundle, read ours and real-world plans back.

The layout follows what QGroundControl itself saves (PlanMasterController::saveToJson,
MissionController::save, SimpleMissionItem::save / MissionItem::save, GeoFenceController::save
with QGCFencePolygon / QGCFenceCircle, RallyPointController::save): top-level ``fileType``
"Plan" and ``version`` 1; ``mission`` version 2 with ``plannedHomePosition`` [lat, lon, alt
AMSL], ``firmwareType``, ``vehicleType``, ``cruiseSpeed``, ``hoverSpeed``,
``globalPlanAltitudeMode`` and the items (``params`` always 7 entries, NaN saved as null as
Qt's JSON writer does, ``doJumpId`` counting from 1 because QGC keeps home at sequence 0);
``geoFence`` version 2 with polygons (version 1, ``polygon`` [[lat, lon], ...], ``inclusion``)
and circles; ``rallyPoints`` version 2 with [[lat, lon, alt]]. Both ``geoFence`` and
``rallyPoints`` are always written: MAVSDK's importer refuses a plan lacking either.

``groundStation`` is "chaosmission", not "QGroundControl": QGroundControl only requires the
key to hold a string (JsonHelper::validateExternalQGCJsonFile) and MAVSDK ignores it, so
naming the real author costs nothing and tells whoever opens the file where it came from.

Reading interprets items the way MAVSDK's importer does (mission_import.cpp), because that
is what uploads them: null → NaN, x/y scaled by 1e7 except in MAV_FRAME_MISSION, ``current``
on the first item, survey ComplexItems flattened from ``TransectStyleComplexItem.Items``.
Fence circles of a foreign plan are kept as MAV_CMD_NAV_FENCE_CIRCLE_* items (param1 =
radius): PX4 and ArduPilot store circles natively and exactly, while turning them into
vertices would cost up to dozens of the few fence items a vehicle has.
For ArduPilot the plan does not list home as an item (QGC inserts ``plannedHomePosition`` as
item 0 at upload); :func:`read_plan` re-inserts it, so write → read gives the same bundle.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from chaosmission.core.atomic import atomic_write_text
from chaosmission.core.errors import FieldError, PlanningError
from chaosmission.core.items import (
    MAV,
    POSITIONAL_COMMANDS,
    MissionBundle,
    MissionItem,
    degrees_to_e7,
    is_ardupilot_home,
    numbered,
    position_int,
)
from chaosmission.field.fence import FenceShape, fence_shapes, rally_items, shape_items
from chaosmission.mission.build import ardupilot_home_item

PLAN_FILE_VERSION = 1
MISSION_VERSION = 2
GEOFENCE_VERSION = 2
FENCE_SHAPE_VERSION = 1
RALLY_VERSION = 2
GROUND_STATION = "chaosmission"

FIRMWARE_TYPES = {
    "px4": MAV.MAV_AUTOPILOT_PX4,
    "ardupilot": MAV.MAV_AUTOPILOT_ARDUPILOTMEGA,
}
FIRMWARE_NAMES = {code: name for name, code in FIRMWARE_TYPES.items()}

ALTITUDE_MODE_RELATIVE = 1
"""QGroundControlQmlGlobal::AltMode values as QGC saves them in ``AltitudeMode``."""
ALTITUDE_MODE_BY_FRAME = {
    MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT: ALTITUDE_MODE_RELATIVE,
    MAV.MAV_FRAME_GLOBAL: 2,
    MAV.MAV_FRAME_GLOBAL_TERRAIN_ALT: 4,
}


def write_plan(
    bundle: MissionBundle,
    path: str | os.PathLike[str],
    *,
    cruise_speed: float,
    hover_speed: float,
    vehicle_type: int = MAV.MAV_TYPE_QUADROTOR,
) -> Path:
    """Write ``bundle`` as a QGroundControl .plan at ``path`` (atomically); returns the path.

    ``cruise_speed``/``hover_speed`` (m/s) are QGC's planning speeds for time estimates.
    """
    if bundle.firmware not in FIRMWARE_TYPES:
        raise PlanningError(f"{path}: firmware {bundle.firmware!r} has no QGC firmwareType")
    plan = {
        "fileType": "Plan",
        "groundStation": GROUND_STATION,
        "version": PLAN_FILE_VERSION,
        "mission": {
            "version": MISSION_VERSION,
            "firmwareType": FIRMWARE_TYPES[bundle.firmware],
            "vehicleType": vehicle_type,
            "cruiseSpeed": cruise_speed,
            "hoverSpeed": hover_speed,
            "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
            "plannedHomePosition": planned_home(bundle.home),
            "items": [
                _simple_item_json(item, jump_id)
                for jump_id, item in enumerate(_plan_mission_items(bundle, path), start=1)
            ],
        },
        "geoFence": _geofence_json(fence_shapes(bundle.fence)),
        "rallyPoints": {
            "version": RALLY_VERSION,
            "points": [[r.lat_deg, r.lon_deg, r.z] for r in bundle.rally],
        },
    }
    text = json.dumps(plan, indent=4, sort_keys=True, allow_nan=False) + "\n"
    return atomic_write_text(path, text)


def planned_home(home: tuple[float, float, float]) -> list[float]:
    """``plannedHomePosition`` [lat, lon, alt AMSL] at the 1e-7 degree of the items: the
    take-off item at home then holds the very same numbers, and QGroundControl draws Launch
    and Takeoff as one marker only when they are equal."""
    lat, lon, alt = home
    return [degrees_to_e7(lat) / 1e7, degrees_to_e7(lon) / 1e7, float(alt)]


def _plan_mission_items(
    bundle: MissionBundle, path: str | os.PathLike[str]
) -> Sequence[MissionItem]:
    """Pick the items a .plan lists: for ArduPilot, all but home item 0 (QGC re-adds it)."""
    if bundle.firmware != "ardupilot":
        return bundle.mission
    if not bundle.mission or not is_ardupilot_home(bundle.mission[0]):
        raise PlanningError(
            f"{path}: ArduPilot mission must start with the home item (item 0, "
            "NAV_WAYPOINT in MAV_FRAME_GLOBAL)"
        )
    return bundle.mission[1:]


def _simple_item_json(item: MissionItem, jump_id: int) -> dict[str, Any]:
    """One SimpleItem as MissionItem::save and SimpleMissionItem::save write it."""
    if item.frame == MAV.MAV_FRAME_MISSION:
        lat: float = float(item.x)
        lon: float = float(item.y)
    else:
        lat, lon = item.lat_deg, item.lon_deg
    params = [item.param1, item.param2, item.param3, item.param4, lat, lon, item.z]
    saved: dict[str, Any] = {
        "autoContinue": bool(item.autocontinue),
        "command": item.command,
        "doJumpId": jump_id,
        "frame": item.frame,
        "params": [_json_number(v, item, n) for n, v in enumerate(params, start=1)],
        "type": "SimpleItem",
    }
    if item.command in POSITIONAL_COMMANDS:
        saved["Altitude"] = _json_number(item.z, item, 7)
        saved["AltitudeMode"] = ALTITUDE_MODE_BY_FRAME.get(item.frame, ALTITUDE_MODE_RELATIVE)
        saved["AMSLAltAboveTerrain"] = None
    return saved


def _json_number(value: float, item: MissionItem, param: int) -> float | None:
    """NaN as null (as QGC saves it); infinity has no JSON form and no MAVLink meaning."""
    if math.isnan(value):
        return None
    if math.isinf(value):
        raise PlanningError(f"mission item {item.seq}: param{param} is infinite")
    return value


def _geofence_json(shapes: Sequence[FenceShape]) -> dict[str, Any]:
    """Build the ``geoFence`` object: polygons and circles in item order, QGC's layout."""
    return {
        "version": GEOFENCE_VERSION,
        "polygons": [
            {
                "version": FENCE_SHAPE_VERSION,
                "inclusion": shape.inclusion,
                "polygon": [[lat, lon] for lat, lon in shape.vertices],
            }
            for shape in shapes
            if not shape.is_circle
        ],
        "circles": [
            {
                "version": FENCE_SHAPE_VERSION,
                "inclusion": shape.inclusion,
                "circle": {"center": list(shape.center or ()), "radius": shape.radius_m},
            }
            for shape in shapes
            if shape.is_circle
        ],
    }


def read_plan(path: str | os.PathLike[str]) -> MissionBundle:
    """Read a .plan (ours or QGroundControl's, PX4 or ArduPilot) into a bundle.

    Every problem is a one-line :class:`FieldError` naming the file and the item.
    """
    where = str(path)
    root = _load_json(path)
    if root.get("fileType") != "Plan":
        raise FieldError(f"{where}: fileType is {root.get('fileType')!r}, expected 'Plan'")
    _check_version(root, PLAN_FILE_VERSION, where)
    mission = _section(root, "mission", MISSION_VERSION, where)
    firmware = _firmware(mission, where)
    home = _home(mission, where)
    items = _mission_items(mission, where)
    if firmware == "ardupilot":
        items.insert(0, ardupilot_home_item(home))
    fence = shape_items(_fence_shapes_json(_section(root, "geoFence", GEOFENCE_VERSION, where),
                                           where))
    rally = _rally_items_json(_section(root, "rallyPoints", RALLY_VERSION, where), where)
    return MissionBundle(
        mission=numbered(items),
        fence=fence,
        rally=numbered(rally),
        firmware=firmware,
        home=home,
    )


def _load_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse the file as a JSON object, as a FieldError if it is missing or not one."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise FieldError(f"{path}: cannot read plan ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        raise FieldError(f"{path}: not a UTF-8 text file (byte {exc.start})") from exc
    try:
        root = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FieldError(
            f"{path}: not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}"
        ) from exc
    if not isinstance(root, dict):
        raise FieldError(f"{path}: top level is not a JSON object")
    return root


def _check_version(obj: dict[str, Any], expected: int, where: str) -> None:
    """Refuse versions we do not know, as QGC and MAVSDK do."""
    version = obj.get("version")
    if version != expected or isinstance(version, bool):
        raise FieldError(f"{where}: version {version!r} not supported, expected {expected}")


def _section(root: dict[str, Any], key: str, version: int, where: str) -> dict[str, Any]:
    """Get a required, versioned top-level object (mission, geoFence, rallyPoints)."""
    section = root.get(key)
    if not isinstance(section, dict):
        raise FieldError(f"{where}: no {key!r} object (QGC and MAVSDK require it)")
    _check_version(section, version, f"{where}: {key}")
    return section


def _firmware(mission: dict[str, Any], where: str) -> str:
    """Firmware name from ``firmwareType`` (MAV_AUTOPILOT)."""
    code = mission.get("firmwareType")
    if code not in FIRMWARE_NAMES or isinstance(code, bool):
        raise FieldError(
            f"{where}: mission firmwareType {code!r} not supported "
            f"(PX4 {MAV.MAV_AUTOPILOT_PX4}, ArduPilot {MAV.MAV_AUTOPILOT_ARDUPILOTMEGA})"
        )
    return FIRMWARE_NAMES[code]


def _home(mission: dict[str, Any], where: str) -> tuple[float, float, float]:
    """``plannedHomePosition`` as (lat, lon, alt AMSL)."""
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) == 3 and all(_is_number(v) for v in home)):
        raise FieldError(f"{where}: mission plannedHomePosition is not [lat, lon, alt]")
    lat, lon, alt = (float(v) for v in home)
    _check_latlon(lat, lon, f"{where}: plannedHomePosition")
    return (lat, lon, alt)


def _mission_items(mission: dict[str, Any], where: str) -> list[MissionItem]:
    """SimpleItems, and ComplexItems flattened from their embedded items, in order."""
    json_items = mission.get("items")
    if not isinstance(json_items, list):
        raise FieldError(f"{where}: mission has no 'items' list")
    items: list[MissionItem] = []
    for index, obj in enumerate(json_items):
        item_where = f"{where}: mission item {index}"
        if not isinstance(obj, dict):
            raise FieldError(f"{item_where}: not a JSON object")
        kind = obj.get("type")
        if kind == "SimpleItem":
            items.append(_simple_item(obj, item_where))
        elif kind == "ComplexItem":
            items += _complex_items(obj, item_where)
        else:
            raise FieldError(f"{item_where}: type {kind!r} is neither SimpleItem nor ComplexItem")
    return items


def _complex_items(obj: dict[str, Any], where: str) -> list[MissionItem]:
    """Flatten a survey-style ComplexItem into its TransectStyleComplexItem.Items."""
    transect = obj.get("TransectStyleComplexItem")
    embedded = transect.get("Items") if isinstance(transect, dict) else None
    if not isinstance(embedded, list) or not embedded:
        raise FieldError(
            f"{where}: ComplexItem {obj.get('complexItemType')!r} carries no "
            "TransectStyleComplexItem.Items; convert it to simple items in QGroundControl"
        )
    items = []
    for sub_index, sub in enumerate(embedded):
        sub_where = f"{where} sub-item {sub_index}"
        if not isinstance(sub, dict) or sub.get("type") != "SimpleItem":
            raise FieldError(f"{sub_where}: not a SimpleItem")
        items.append(_simple_item(sub, sub_where))
    return items


def _simple_item(obj: dict[str, Any], where: str) -> MissionItem:
    """Read a SimpleItem as MAVSDK's import_simple_mission_item reads it."""
    command, frame = obj.get("command"), obj.get("frame")
    if not (_is_int(command) and _is_int(frame)):
        raise FieldError(f"{where}: 'command' and 'frame' must be integers")
    auto = obj.get("autoContinue")
    if not isinstance(auto, bool):
        raise FieldError(f"{where}: 'autoContinue' must be true or false")
    params = obj.get("params")
    if not (isinstance(params, list) and len(params) == 7):
        raise FieldError(f"{where}: 'params' must be a list of 7 numbers or nulls")
    for n, value in enumerate(params, start=1):
        if value is not None and not _is_number(value):
            raise FieldError(f"{where}: param{n} is {value!r}, not a number or null")
    values = [math.nan if v is None else float(v) for v in params]
    return MissionItem(
        seq=0,
        frame=int(frame),
        command=int(command),
        current=0,
        autocontinue=int(auto),
        param1=values[0],
        param2=values[1],
        param3=values[2],
        param4=values[3],
        x=_position_int(params[4], frame, f"{where}: param5"),
        y=_position_int(params[5], frame, f"{where}: param6"),
        z=values[6],
    )


def _position_int(value: float | None, frame: int, where: str) -> int:
    """MISSION_ITEM_INT x/y of a .plan param (None, QGC's null, is 0)."""
    if value is None:
        return 0
    try:
        return position_int(value, frame)
    except ValueError as exc:
        raise FieldError(f"{where}: {exc}") from None


def _fence_shapes_json(geofence: dict[str, Any], where: str) -> list[FenceShape]:
    """Polygons then circles, as MAVSDK's importer orders them."""
    polygons, circles = geofence.get("polygons", []), geofence.get("circles", [])
    if not (isinstance(polygons, list) and isinstance(circles, list)):
        raise FieldError(f"{where}: geoFence 'polygons' and 'circles' must be lists")
    shapes = [_fence_polygon(p, f"{where}: geoFence polygon {i}") for i, p in enumerate(polygons)]
    shapes += [_fence_circle(c, f"{where}: geoFence circle {i}") for i, c in enumerate(circles)]
    return shapes


def _fence_polygon(obj: Any, where: str) -> FenceShape:
    """One fence polygon; a missing ``inclusion`` means inclusion (as MAVSDK reads it)."""
    if not isinstance(obj, dict):
        raise FieldError(f"{where}: not a JSON object")
    vertices = obj.get("polygon")
    if not isinstance(vertices, list) or len(vertices) < 3:
        raise FieldError(f"{where}: 'polygon' must list at least 3 [lat, lon] vertices")
    latlons = tuple(_latlon(v, f"{where} vertex {n}") for n, v in enumerate(vertices))
    return FenceShape(_inclusion(obj, where), latlons)


def _fence_circle(obj: Any, where: str) -> FenceShape:
    """One fence circle: centre [lat, lon] and a positive radius in metres."""
    circle = obj.get("circle") if isinstance(obj, dict) else None
    if not isinstance(circle, dict):
        raise FieldError(f"{where}: no 'circle' object")
    radius = circle.get("radius")
    if not (_is_number(radius) and math.isfinite(radius) and radius > 0):
        raise FieldError(f"{where}: radius {radius!r} is not a positive number")
    center = _latlon(circle.get("center"), f"{where} center")
    return FenceShape(_inclusion(obj, where), center=center, radius_m=float(radius))


def _inclusion(obj: dict[str, Any], where: str) -> bool:
    """Read the ``inclusion`` flag, true when absent."""
    inclusion = obj.get("inclusion", True)
    if not isinstance(inclusion, bool):
        raise FieldError(f"{where}: 'inclusion' must be true or false")
    return inclusion


def _rally_items_json(rally: dict[str, Any], where: str) -> list[MissionItem]:
    """Rally points [lat, lon, alt above home] as MAVSDK builds their items."""
    points = rally.get("points", [])
    if not isinstance(points, list):
        raise FieldError(f"{where}: rallyPoints 'points' must be a list")
    checked = []
    for index, point in enumerate(points):
        point_where = f"{where}: rally point {index}"
        if not (isinstance(point, list) and len(point) == 3 and _is_number(point[2])):
            raise FieldError(f"{point_where}: not [lat, lon, alt]")
        checked.append((*_latlon(point[:2], point_where), float(point[2])))
    return list(rally_items(checked))


def _latlon(value: Any, where: str) -> tuple[float, float]:
    """Read a [lat, lon] (or [lat, lon, alt]) JSON list as checked degrees."""
    if not (isinstance(value, list) and len(value) in (2, 3) and all(map(_is_number, value))):
        raise FieldError(f"{where}: not a [lat, lon] pair of numbers")
    lat, lon = float(value[0]), float(value[1])
    _check_latlon(lat, lon, where)
    return (lat, lon)


def _check_latlon(lat: float, lon: float, where: str) -> None:
    """Latitude within +-90 and longitude within +-180 degrees."""
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise FieldError(f"{where}: ({lat}, {lon}) is not a valid latitude/longitude")


def _is_number(value: Any) -> bool:
    """Tell a JSON number (bool is an int in Python, but not a number in JSON)."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_int(value: Any) -> bool:
    """Tell a JSON integer (also 16.0, which some writers produce)."""
    return _is_number(value) and float(value).is_integer()
