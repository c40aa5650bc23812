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
violation raises :class:`~chaosmission.errors.SafetyViolation`: nothing unsafe is ever
returned, written or uploaded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon

from chaosmission.errors import SafetyViolation
from chaosmission.fence import fence_polygons
from chaosmission.items import MAV, MissionBundle
from chaosmission.mission import POSITIONAL_COMMANDS, is_ardupilot_home, mission_positions
from chaosmission.projection import LocalField, frame_centred_on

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
               nofly_margin_m: float, describe=None) -> GateResult:
    """Check every leg of a local-frame polyline; raise SafetyViolation on the first bad one.

    ``describe(i)`` may name leg ``i`` for the message (e.g. its lon/lat and sortie).
    """
    segs = legs(points_xy)
    if len(segs) == 0:
        return GateResult(0, float("inf"), float("inf"))
    fence = local.geofence
    shapely.prepare(fence)
    outside = shapely.length(shapely.difference(segs, fence))
    fence_clear = shapely.distance(segs, fence.boundary)
    bad_fence = (outside > TOLERANCE_M) | (fence_clear < fence_margin_m - TOLERANCE_M)
    _raise_first(bad_fence, "leaves the geofence" if fence_margin_m == 0 else
                 f"comes closer than the {fence_margin_m:g} m margin to the geofence edge "
                 "or leaves it", segs, fence_clear, describe)
    nofly_clear = np.full(len(segs), np.inf)
    for index, zone in enumerate(local.nofly):
        shapely.prepare(zone)
        clear = shapely.distance(segs, zone)
        if nofly_margin_m > 0:
            bad = clear < nofly_margin_m - TOLERANCE_M
        else:
            bad = shapely.intersects(segs, zone.buffer(-TOLERANCE_M, join_style="mitre"))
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



def check_bundle(bundle: MissionBundle) -> GateResult:
    """Re-run the gate on what is about to be sent to a vehicle, also for a foreign .plan.

    The legs are home, every item the mission flies to, and home again after an RTL; they
    are checked against the bundle's own fence (what the vehicle will enforce), with no
    extra margin, since a foreign plan does not say which margins it was planned with.
    """
    inclusion, exclusion = fence_polygons(bundle.fence)
    if not inclusion:
        raise SafetyViolation("the mission carries no inclusion geofence, so its legs cannot "
                              "be checked; refusing to send an unchecked mission")
    fence = shapely.union_all(inclusion)
    if not isinstance(fence, Polygon):
        raise SafetyViolation("the inclusion geofences do not form one area; refusing to send")
    stops = _flown_stops(bundle)
    frame = frame_centred_on(fence)
    local = LocalField(frame, frame.geometry_to_local(fence),
                       tuple(frame.geometry_to_local(z) for z in exclusion), None)
    lat = np.array([s[1] for s in stops])
    lon = np.array([s[2] for s in stops])
    xy = np.column_stack(frame.to_local(lon, lat))
    return check_path(xy, local, 0.0, 0.0,
                      describe=lambda i: f"({stops[i][0]} -> {stops[i + 1][0]})")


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
