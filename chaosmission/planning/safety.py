"""The independent safety gate: every straight leg is checked against the real polygons.

Construction keeps every waypoint in a free rectangle and every leg inside one convex
free set, but construction is code and code has bugs. This gate does not trust it: it
takes the final legs in the local metric frame and tests each one with shapely against
the original (unrasterized) geofence and no-fly polygons, with the margins measured as
exact distances (no buffered, chord-approximated shapes). A leg is a violation when

* any part of it lies outside the geofence, or it comes closer than ``fence_margin_m`` to
  the fence's boundary, or
* it comes closer than ``nofly_margin_m`` to a no-fly zone; with a margin of 0, when it
  reaches more than the tolerance into a zone's interior (running along an edge is
  allowed, as in the paper's case).

A tolerance of ``TOLERANCE_M`` (1 micrometre) absorbs floating-point round-off of the
projection and grid rotation; it is far below any position a vehicle can hold. A
violation raises :class:`~chaosmission.core.errors.SafetyViolation`: nothing unsafe is ever
returned, written or uploaded.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

from chaosmission.core.errors import SafetyViolation
from chaosmission.core.items import (
    MAV,
    POSITIONAL_COMMANDS,
    MissionBundle,
    MissionItem,
    is_ardupilot_home,
    mission_positions,
)
from chaosmission.field.fence import fence_polygons
from chaosmission.field.projection import LocalField, project_field

TOLERANCE_M = 1e-6


@dataclass(frozen=True)
class GateResult:
    """What the gate checked: number of legs and the smallest clearances seen (metres)."""

    legs: int
    min_fence_clearance_m: float
    min_nofly_clearance_m: float


def legs(points: np.ndarray) -> np.ndarray:
    """Consecutive point pairs as shapely LineStrings (zero-length legs included)."""
    points = np.asarray(points, float)
    pairs = np.stack([points[:-1], points[1:]], axis=1)
    return shapely.linestrings(pairs)


def check_path(points_xy: np.ndarray, local: LocalField, fence_margin_m: float,
               nofly_margin_m: float, describe=None,
               tolerance_m: float = TOLERANCE_M) -> GateResult:
    """Check every leg of a local-frame polyline; raise SafetyViolation on the first bad one.

    Every point is checked too (a zero-length leg or a one-point path has no length to
    measure outside the fence). ``describe(i)`` may name leg ``i`` for the message.
    """
    points = np.asarray(points_xy, float).reshape(-1, 2)
    for name, margin in (("fence", fence_margin_m), ("no-fly", nofly_margin_m)):
        if not (math.isfinite(margin) and margin >= 0):
            raise SafetyViolation(f"safety gate: the {name} margin {margin} m is not a finite "
                                  "distance >= 0")
    if not np.isfinite(points).all():
        bad = int(np.flatnonzero(~np.isfinite(points).all(axis=1))[0])
        raise SafetyViolation(f"safety gate: waypoint {bad} has no finite position")
    if len(points) == 0:
        return GateResult(0, float("inf"), float("inf"))
    segs = legs(np.vstack([points, points[-1:]]) if len(points) == 1 else points)
    fence = local.geofence
    shapely.prepare(fence)
    outside = shapely.length(shapely.difference(segs, fence))
    outside_point = ~shapely.covered_by(shapely.points(points), fence.buffer(tolerance_m))
    stray = np.zeros(len(segs), dtype=bool)
    stray[np.minimum(np.flatnonzero(outside_point), len(segs) - 1)] = True
    fence_clear = shapely.distance(segs, fence.boundary)
    bad_fence = stray | (outside > tolerance_m) | (fence_clear < fence_margin_m - tolerance_m)
    _raise_first(bad_fence, "leaves the geofence" if fence_margin_m == 0 else
                 f"comes closer than the {fence_margin_m:g} m margin to the geofence edge "
                 "or leaves it", segs, fence_clear, describe)
    nofly_clear = np.full(len(segs), np.inf)
    for index, zone in enumerate(local.nofly):
        shapely.prepare(zone)
        clear = shapely.distance(segs, zone)
        if nofly_margin_m > 0:
            bad = clear < nofly_margin_m - tolerance_m
        else:
            bad = shapely.intersects(segs, zone.buffer(-tolerance_m, join_style="mitre"))
        _raise_first(bad, f"enters no-fly zone {index}" + (
            f" or its {nofly_margin_m:g} m margin" if nofly_margin_m > 0 else ""),
            segs, clear, describe)
        nofly_clear = np.minimum(nofly_clear, clear)
    return GateResult(len(segs), float(fence_clear.min()), float(nofly_clear.min()))


def _raise_first(bad: np.ndarray, what: str, segs: np.ndarray, clearance: np.ndarray,
                 describe) -> None:
    if not bad.any():
        return
    i = int(np.flatnonzero(bad)[0])
    where = describe(i) if describe else _leg_text(segs[i])
    raise SafetyViolation(
        f"safety gate: leg {i} {where} {what} (clearance {clearance[i]:.2f} m); "
        f"{int(bad.sum())} leg(s) fail"
    )


def _leg_text(seg) -> str:
    (x0, y0), (x1, y1) = np.asarray(seg.coords)
    return f"({x0:.1f}, {y0:.1f}) -> ({x1:.1f}, {y1:.1f}) m"



# Commands a bundle may hold besides the positional ones: they do not move the vehicle.
# Anything else (DO_JUMP, DO_REPOSITION, DO_LAND_START, ...) changes where it flies in a way
# the gate cannot follow, so a mission holding one is refused.
STATIONARY_COMMANDS = frozenset({
    MAV.MAV_CMD_DO_CHANGE_SPEED, MAV.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
    MAV.MAV_CMD_DO_DIGICAM_CONTROL, MAV.MAV_CMD_DO_MOUNT_CONTROL, MAV.MAV_CMD_DO_SET_SERVO,
    MAV.MAV_CMD_DO_SET_RELAY, MAV.MAV_CMD_NAV_DELAY, MAV.MAV_CMD_CONDITION_DELAY,
    MAV.MAV_CMD_CONDITION_YAW, MAV.MAV_CMD_IMAGE_START_CAPTURE,
    MAV.MAV_CMD_IMAGE_STOP_CAPTURE, MAV.MAV_CMD_VIDEO_START_CAPTURE,
    MAV.MAV_CMD_VIDEO_STOP_CAPTURE, MAV.MAV_CMD_DO_SET_ROI_LOCATION,
    MAV.MAV_CMD_DO_SET_ROI_NONE, MAV.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
})
MAV_CMD_NAMES = {value: entry.name for value, entry in MAV.enums["MAV_CMD"].items()}
# Positions in mission items are stored to 1e-7 degree (up to 1.1 cm): the bundle gate
# allows that much, no more.
BUNDLE_TOLERANCE_M = 0.02


def check_bundle(bundle: MissionBundle) -> GateResult:
    """Re-run the gate on what is about to be sent to a vehicle, also for a foreign .plan.

    The legs are home, every item the mission flies to, and after an RTL the legs to home
    and to every rally point (a vehicle returns to the nearest one); every rally point must
    lie in the free area too. They are checked against the bundle's own fence (what the
    vehicle will enforce), with no extra margin, since a foreign plan does not say which
    margins it was planned with. A command that moves the vehicle in a way the gate cannot
    follow (a jump, a reposition) is refused.
    """
    local = _bundle_fence(tuple(bundle.fence))
    _refuse_unfollowable(bundle)

    def check(stops: list[tuple[str, float, float]]) -> GateResult:
        lat = np.array([s[1] for s in stops])
        lon = np.array([s[2] for s in stops])
        xy = np.column_stack(local.frame.to_local(lon, lat))
        return check_path(xy, local, 0.0, 0.0, tolerance_m=BUNDLE_TOLERANCE_M,
                          describe=lambda i: f"({stops[i][0]} -> "
                                             f"{stops[min(i + 1, len(stops) - 1)][0]})")

    stops = _flown_stops(bundle)
    result = check(stops)
    rally = [(f"rally point {item.seq}", item.lat_deg, item.lon_deg) for item in bundle.rally]
    for point in rally:
        check([point])
    for k, stop in enumerate(stops[1:], start=1):
        if stop[0].endswith("RTL"):
            for point in rally:
                check([stops[k - 1], point])
    return result


@functools.lru_cache(maxsize=8)
def bundle_fence_shapes(fence_items: tuple[MissionItem, ...]
                        ) -> tuple[Polygon, tuple[Polygon, ...]]:
    """A bundle's own fence in lon/lat: the one area its inclusion fences form, and its
    exclusion zones. Every sortie of a plan carries the same fence items, so the polygons
    are rebuilt from them once (cached on the items)."""
    inclusion, exclusion = fence_polygons(fence_items)
    if not inclusion:
        raise SafetyViolation("the mission carries no inclusion geofence, so its legs cannot "
                              "be checked; refusing to send an unchecked mission")
    fence = shapely.union_all(inclusion)
    if not isinstance(fence, Polygon):
        raise SafetyViolation("the inclusion geofences do not form one area; refusing to send")
    return fence, tuple(exclusion)


def _bundle_fence(fence_items: tuple[MissionItem, ...]) -> LocalField:
    """A bundle's own fence as a local field, in a frame centred on it."""
    return project_field(*bundle_fence_shapes(fence_items), None)


def _refuse_unfollowable(bundle: MissionBundle) -> None:
    for item in bundle.mission:
        if item.command in POSITIONAL_COMMANDS or item.command in STATIONARY_COMMANDS or (
                item.command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            continue
        name = MAV_CMD_NAMES.get(item.command, str(item.command))
        raise SafetyViolation(f"mission item {item.seq}: {name} changes where the vehicle "
                              "flies in a way the safety gate cannot follow; refusing to send")


def _flown_stops(bundle: MissionBundle) -> list[tuple[str, float, float]]:
    """(label, lat, lon) of every place the mission flies through, from home back home."""
    home_lat, home_lon, _ = bundle.home
    stops = [("home", home_lat, home_lon)]
    positions = iter(mission_positions(bundle.mission))
    for item in bundle.mission:
        if item.command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            stops.append((f"item {item.seq} RTL", home_lat, home_lon))
        elif item.command in POSITIONAL_COMMANDS and not is_ardupilot_home(item):
            lat, lon = next(positions)
            stops.append((f"item {item.seq}", lat, lon))
    return stops
