"""Where the sortie really starts: the legs the vehicle flies from where it stands.

A plan starts and ends at its home, but the vehicle takes off wherever it stands, and its
own home (where an RTL brings it back) is where it was armed. So before anything is
uploaded the vehicle's position is compared with the sortie's take-off point, and the legs
it will really fly from there pass the safety gate with the plan's full margins (margin plus
tracking allowance, as the planned legs keep them):

* the climb-out and the way to the first waypoint. PX4 climbs where it stands, then flies to
  the take-off item's position (``Mission::handleTakeoff``: the climb uses the current
  position, the take-off item then becomes a waypoint); ArduCopter climbs where it stands and
  flies straight to the first waypoint (the take-off item's position is ignored);
* an RTL's way home, which goes to the vehicle's home, not to the planned one.

``--from-vehicle`` (and resuming a sortie from one of its items) re-plans the legs instead:
take-off where the vehicle stands, a routed leg to the first waypoint flown (the shortest
way through the free area kept by the full margins, a visibility graph over its corners),
and, with ``--from-vehicle``, the way back to where the vehicle stands. Whatever is routed
here is checked by the gate again, with exact distances; nothing is trusted.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import shapely
from pyproj import Geod

from chaosmission.core.errors import SafetyViolation, VehicleElsewhere
from chaosmission.core.items import (
    MAV,
    POSITIONAL_COMMANDS,
    MissionBundle,
    MissionItem,
    degrees_to_e7,
    is_ardupilot_home,
    numbered,
)
from chaosmission.field.projection import LocalField, project_field
from chaosmission.mission.build import ardupilot_home_item
from chaosmission.planning.pipeline import DEFAULT_FENCE_MARGIN_M, DEFAULT_NOFLY_MARGIN_M
from chaosmission.planning.safety import BUNDLE_TOLERANCE_M, bundle_fence_shapes, check_path
from chaosmission.vehicle.sortie import Sortie, plan_report, tracking_allowance

if TYPE_CHECKING:  # mavsdk is loaded only by the commands that talk to a vehicle
    from chaosmission.vehicle.telemetry import Fix

#: The default largest distance between the vehicle and the sortie's take-off point. GNSS
#: puts a vehicle within a few metres, and a home pin set by hand on a map is off by ten at
#: most, while another field, or another vehicle's launch point, is hundreds of metres away;
#: a leg of 30 m more also changes a sortie's time by seconds only.
DEFAULT_MAX_START_OFFSET_M = 30.0
#: Routed legs keep this much beyond the margins, so that their corners (on the edge of the
#: free area) pass the gate's exact distances despite round-off and 1e-7 degree storage.
ROUTE_SLACK_M = 0.1
_GEOD = Geod(ellps="WGS84")
_COMPASS = ("north", "north-east", "east", "south-east", "south", "south-west", "west",
            "north-west")
LatLon = tuple[float, float]


@dataclass(frozen=True)
class StartOptions:
    """How the start is checked: the largest offset, whether to check at all, whether to
    re-plan the first and last legs from the vehicle, and the item to resume from."""

    max_offset_m: float = DEFAULT_MAX_START_OFFSET_M
    check_position: bool = True
    from_vehicle: bool = False
    resume_from: int | None = None


@dataclass(frozen=True)
class Margins:
    """The clearances legs flown from the vehicle must keep (margin plus allowance)."""

    fence_m: float
    nofly_m: float
    source: str


def sortie_margins(sortie: Sortie) -> Margins:
    """The plan's margins plus its tracking allowance (its report.json); for a .plan from
    elsewhere, the defaults plus the clearance its own legs keep."""
    report = plan_report(sortie) or {}
    allowance = tracking_allowance(sortie)
    try:
        fence, nofly = float(report["fence_margin_m"]), float(report["nofly_margin_m"])
        source = "the plan's margins"
    except (KeyError, TypeError, ValueError):
        fence, nofly = DEFAULT_FENCE_MARGIN_M, DEFAULT_NOFLY_MARGIN_M
        source = "the default margins"
    if not (math.isfinite(fence) and math.isfinite(nofly)):
        fence, nofly, source = DEFAULT_FENCE_MARGIN_M, DEFAULT_NOFLY_MARGIN_M, "the defaults"
    return Margins(fence + allowance, nofly + allowance, source)


def offset(origin: LatLon, point: LatLon) -> tuple[float, float]:
    """Distance (m) and bearing (degrees from north) of ``point`` seen from ``origin``."""
    bearing, _back, distance = _GEOD.inv(origin[1], origin[0], point[1], point[0])
    return float(distance), float(bearing) % 360.0


def compass(bearing_deg: float) -> str:
    """The 8-point compass direction of a bearing."""
    return _COMPASS[int(((bearing_deg % 360.0) + 22.5) // 45.0) % 8]


def takeoff_point(bundle: MissionBundle) -> LatLon:
    """Where the sortie's take-off item is (its home when the item has no position)."""
    for item in bundle.mission:
        if item.command == MAV.MAV_CMD_NAV_TAKEOFF and (item.x or item.y):
            return item.lat_deg, item.lon_deg
    return bundle.home[0], bundle.home[1]


def refuse_position(sortie: Sortie, fix: Fix, options: StartOptions) -> None:
    """Refuse a vehicle without a 3D fix, or farther from the take-off point than allowed
    (unless the legs are re-planned from where it stands)."""
    name = str(sortie.path)
    if not fix.has_position:
        raise VehicleElsewhere(
            f"{name}: the vehicle reports no position (GPS fix {fix.fix_type}, "
            f"{fix.satellites} satellites), so where the sortie starts cannot be checked; "
            "not uploaded (wait for a 3D fix, or --no-position-check)")
    if options.from_vehicle:
        return
    start = takeoff_point(sortie.bundle)
    distance, bearing = offset(start, (fix.lat, fix.lon))
    if distance > options.max_offset_m:
        raise VehicleElsewhere(
            f"{name}: the vehicle stands {distance:.0f} m {compass(bearing)} (bearing "
            f"{round(bearing) % 360} deg) of the sortie's take-off point {start[0]:.7f}, "
            f"{start[1]:.7f}, farther than --max-start-offset-m {options.max_offset_m:g}; not "
            "uploaded (wrong field or wrong vehicle? --from-vehicle re-plans the first and last "
            "legs from where it stands)")


def _end_index(mission: list[MissionItem]) -> int | None:
    """The index of the landing / RTL / loiter that ends the mission, if it has one."""
    ends = (MAV.MAV_CMD_NAV_LAND, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV.MAV_CMD_NAV_LOITER_UNLIM)
    return len(mission) - 1 if mission and mission[-1].command in ends else None


def _flown(item: MissionItem) -> bool:
    return (item.command in POSITIONAL_COMMANDS and not is_ardupilot_home(item)
            and item.command != MAV.MAV_CMD_NAV_TAKEOFF)


def _first_waypoint(mission: list[MissionItem]) -> int:
    for index, item in enumerate(mission):
        if _flown(item):
            return index
    raise SafetyViolation("the mission flies to no waypoint; nothing to start from")


def start_legs(bundle: MissionBundle, vehicle: LatLon) -> tuple[list[LatLon], list[LatLon]]:
    """The vehicle's own legs as the firmware flies them from ``vehicle``: out to the first
    waypoint, and (when the mission ends in RTL) from the last place back to ``vehicle``."""
    mission = list(bundle.mission)
    first = mission[_first_waypoint(mission)]
    out = [vehicle]
    if bundle.firmware == "px4":
        out.append(takeoff_point(bundle))
    out.append((first.lat_deg, first.lon_deg))
    back: list[LatLon] = []
    if mission[-1].command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        last = [i for i in mission if _flown(i)][-1]
        back = [(last.lat_deg, last.lon_deg), vehicle]
    return out, back


def _fence(bundle: MissionBundle) -> LocalField:
    return project_field(*bundle_fence_shapes(tuple(bundle.fence)), None)


def check_start_legs(sortie: Sortie, bundle: MissionBundle, legs: list[list[LatLon]],
                     margins: Margins, what: str) -> None:
    """Gate the vehicle's own legs with the full margins; name them on failure."""
    local = _fence(bundle)
    for polyline in (leg for leg in legs if len(leg) > 1):
        lat = np.array([p[0] for p in polyline])
        lon = np.array([p[1] for p in polyline])
        xy = np.column_stack(local.frame.to_local(lon, lat))
        try:
            check_path(xy, local, margins.fence_m, margins.nofly_m,
                       tolerance_m=BUNDLE_TOLERANCE_M)
        except SafetyViolation as exc:
            raise SafetyViolation(
                f"{sortie.path}: {what} from where the vehicle stands does not keep "
                f"{margins.source} plus the tracking allowance ({margins.fence_m:g} m from the "
                f"geofence, {margins.nofly_m:g} m from no-fly zones): {exc}; not uploaded"
            ) from None


# -- re-planning from the vehicle ----------------------------------------------------------

def free_route(local: LocalField, margins: Margins, start: np.ndarray,
               end: np.ndarray) -> list[np.ndarray] | None:
    """The shortest polyline from ``start`` to ``end`` (local metres) inside the area that
    keeps the margins, without ``start``, with ``end``; None when there is none. The area's
    corners are the only places a shortest path bends, so a graph over them (and the two
    ends) with the straight segments that stay in the area finds it."""
    area = local.geofence.buffer(-(margins.fence_m + ROUTE_SLACK_M), join_style="mitre")
    for zone in local.nofly:
        area = area.difference(zone.buffer(margins.nofly_m + ROUTE_SLACK_M, join_style="mitre"))
    if area.is_empty or not (area.covers(shapely.Point(start)) and area.covers(
            shapely.Point(end))):
        return None
    rings = [geom.exterior for geom in getattr(area, "geoms", [area])]
    rings += [ring for geom in getattr(area, "geoms", [area]) for ring in geom.interiors]
    corners = np.vstack([np.asarray(ring.coords)[:-1] for ring in rings])
    nodes = np.vstack([start, end, corners])
    i, j = np.triu_indices(len(nodes), k=1)
    shapely.prepare(area)
    visible = shapely.covers(area, shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1)))
    edges: dict[int, list[tuple[int, float]]] = {}
    for a, b in zip(i[visible], j[visible], strict=True):
        length = float(np.hypot(*(nodes[a] - nodes[b])))
        edges.setdefault(int(a), []).append((int(b), length))
        edges.setdefault(int(b), []).append((int(a), length))
    return _shortest(nodes, edges)


def _shortest(nodes: np.ndarray, edges: dict[int, list[tuple[int, float]]]
              ) -> list[np.ndarray] | None:
    """Dijkstra from node 0 to node 1."""
    best = {0: 0.0}
    previous: dict[int, int] = {}
    queue = [(0.0, 0)]
    while queue:
        cost, node = heapq.heappop(queue)
        if node == 1:
            path = [1]
            while path[-1] != 0:
                path.append(previous[path[-1]])
            return [nodes[k] for k in reversed(path[:-1])]
        if cost > best.get(node, math.inf):
            continue
        for other, length in edges.get(node, ()):
            if cost + length < best.get(other, math.inf):
                best[other] = cost + length
                previous[other] = node
                heapq.heappush(queue, (cost + length, other))
    return None


def _at(item: MissionItem, point: LatLon) -> MissionItem:
    return replace(item, x=degrees_to_e7(point[0]), y=degrees_to_e7(point[1]))


@dataclass(frozen=True)
class Replanned:
    """A sortie re-planned from where the vehicle stands, and the legs that are new."""

    bundle: MissionBundle
    legs: list[list[LatLon]]
    routed_m: float


def replan(sortie: Sortie, fix: Fix, margins: Margins, *, from_item: int | None,
           back_to_vehicle: bool) -> Replanned:
    """Take off where the vehicle stands, fly a routed leg to the first waypoint (or to item
    ``from_item``: the rest of the sortie from there), then the rest; with
    ``back_to_vehicle`` the mission ends where the vehicle stands instead of the planned
    home. Refuses when no safe way exists."""
    bundle, name = sortie.bundle, str(sortie.path)
    vehicle = (fix.lat, fix.lon)
    mission = list(bundle.mission)
    first = _first_waypoint(mission)
    end = _end_index(mission)
    if from_item is not None:
        valid = [k for k, item in enumerate(mission) if _flown(item) and k != end]
        if from_item not in valid:
            raise VehicleElsewhere(f"{name}: item {from_item} is not a waypoint of the sortie "
                                   f"(its waypoints are items {valid[0]}..{valid[-1]}); "
                                   "nothing uploaded")
        mission = mission[:first] + mission[from_item:]
        end = _end_index(mission)
    local = _fence(bundle)

    def route(a: LatLon, b: LatLon, what: str) -> list[LatLon]:
        xy = np.column_stack(local.frame.to_local(np.array([a[1], b[1]]),
                                                  np.array([a[0], b[0]])))
        path = free_route(local, margins, xy[0], xy[1])
        if path is None:
            raise SafetyViolation(
                f"{name}: no safe way {what} keeps {margins.source} plus the tracking allowance "
                f"({margins.fence_m:g} m from the geofence, {margins.nofly_m:g} m from no-fly "
                "zones); not uploaded")
        lon, lat = local.frame.to_geo(np.array([p[0] for p in path]),
                                      np.array([p[1] for p in path]))
        return [(float(la), float(lo)) for la, lo in zip(lat, lon, strict=True)]

    target = mission[first]
    out = route(vehicle, (target.lat_deg, target.lon_deg),
                f"from where the vehicle stands to item {from_item or target.seq}")
    head = []
    for item in mission[:first]:
        if is_ardupilot_home(item):
            item = ardupilot_home_item((fix.lat, fix.lon, fix.alt_amsl_m))
        elif item.command == MAV.MAV_CMD_NAV_TAKEOFF:
            item = _at(item, vehicle)
        head.append(item)
    body = [*(_at(target, p) for p in out[:-1]), *mission[first:]]
    legs = [[vehicle, *out]]
    if back_to_vehicle and end is not None:
        body, back = _route_back(body, vehicle, route)
        legs.append(back)
    elif mission[-1].command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        last = [i for i in body if _flown(i)][-1]
        legs.append([(last.lat_deg, last.lon_deg), vehicle])
    new = replace(bundle, mission=numbered([*head, *body]),
                  home=(fix.lat, fix.lon, fix.alt_amsl_m))
    routed = sum(_length(leg) for leg in legs)
    return Replanned(new, legs, routed)


def _route_back(body: list[MissionItem], vehicle: LatLon, route) -> tuple[
        list[MissionItem], list[LatLon]]:
    """End the mission where the vehicle stands: a routed leg from the last place it flies
    to, then the landing (or hold) there, or the RTL."""
    end = body[-1]
    flown = [i for i in body[:-1] if _flown(i)]
    last = flown[-1]
    start = (last.lat_deg, last.lon_deg)
    back = route(start, vehicle, "back to where the vehicle stands")
    waypoints = [_at(last, p) for p in back[:-1]]
    if end.command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return [*body[:-1], *waypoints, end], [start, *back]
    return [*body[:-1], *waypoints, _at(end, vehicle)], [start, *back]


def _length(polyline: list[LatLon]) -> float:
    return sum(offset(a, b)[0] for a, b in zip(polyline, polyline[1:], strict=False))
