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

from chaosmission.errors import SafetyViolation
from chaosmission.projection import LocalField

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
        f"{int(bad.sum())} leg(s) fail; nothing was written"
    )


def _leg_text(seg) -> str:
    (x0, y0), (x1, y1) = np.asarray(seg.coords)
    return f"({x0:.1f}, {y0:.1f}) -> ({x1:.1f}, {y1:.1f}) m"

