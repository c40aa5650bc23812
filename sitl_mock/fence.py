"""The vehicle's own geofence check, along the flown segments (not only at samples).

Fence items become shapely geometries in the vehicle's local metric frame: inclusion
polygons/circles (the vehicle must be inside at least one) and exclusion ones (it must be
outside all). Each flown segment is tested as a line, so a leg that cuts a corner of a
no-fly zone between two position samples is still caught.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.base import BaseGeometry

from chaosmission.core.items import MissionItem
from chaosmission.field.projection import LocalFrame
from sitl_mock.link import MAV
from sitl_mock.missions import FENCE_CIRCLE_COMMANDS, FENCE_POLYGON_COMMANDS

INCLUSION_COMMANDS = frozenset(
    {MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, MAV.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION}
)


@dataclass(frozen=True)
class Violation:
    """Where a segment first leaves the allowed area: local (x, y) and what it violated."""

    x: float
    y: float
    kind: str  # "outside inclusion" or "inside exclusion"


class Geofence:
    """Inclusion and exclusion areas built from FENCE items."""

    def __init__(self, items: list[MissionItem], frame: LocalFrame) -> None:
        inclusions: list[BaseGeometry] = []
        exclusions: list[BaseGeometry] = []
        for command, shape in _shapes(items, frame):
            (inclusions if command in INCLUSION_COMMANDS else exclusions).append(shape)
        self.inclusion = shapely.union_all(inclusions) if inclusions else None
        self.exclusion = shapely.union_all(exclusions) if exclusions else None
        for geom in (self.inclusion, self.exclusion):
            if geom is not None:
                shapely.prepare(geom)

    @property
    def empty(self) -> bool:
        """True when there is nothing to check."""
        return self.inclusion is None and self.exclusion is None

    def first_violation(
        self, start: tuple[float, float], end: tuple[float, float]
    ) -> Violation | None:
        """The first point of the segment start->end outside the allowed area, if any."""
        path: BaseGeometry = Point(start) if start == end else LineString([start, end])
        candidates: list[Violation] = []
        if self.inclusion is not None and not self.inclusion.covers(path):
            outside = path.difference(self.inclusion)
            candidates.append(_nearest_to(start, outside, "outside inclusion"))
        excluded = self.exclusion
        if excluded is not None and excluded.intersects(path) and not excluded.touches(path):
            inside = path.intersection(excluded)
            candidates.append(_nearest_to(start, inside, "inside exclusion"))
        if not candidates:
            return None
        return min(candidates, key=lambda v: np.hypot(v.x - start[0], v.y - start[1]))


def _nearest_to(start: tuple[float, float], geom: BaseGeometry, kind: str) -> Violation:
    coords = shapely.get_coordinates(geom)
    distances = np.hypot(coords[:, 0] - start[0], coords[:, 1] - start[1])
    x, y = coords[int(np.argmin(distances))]
    return Violation(float(x), float(y), kind)


def _local_xy(item: MissionItem, frame: LocalFrame) -> tuple[float, float]:
    x, y = frame.to_local(np.array([item.lon_deg]), np.array([item.lat_deg]))
    return float(x[0]), float(y[0])


def _shapes(items: list[MissionItem], frame: LocalFrame) -> list[tuple[int, BaseGeometry]]:
    """(command, geometry) per polygon (param1 consecutive vertices) or circle."""
    shapes: list[tuple[int, BaseGeometry]] = []
    index = 0
    while index < len(items):
        item = items[index]
        if item.command in FENCE_POLYGON_COMMANDS:
            count = int(item.param1)
            ring = [_local_xy(v, frame) for v in items[index : index + count]]
            shapes.append((item.command, shapely.make_valid(Polygon(ring))))
            index += max(count, 1)
            continue
        if item.command in FENCE_CIRCLE_COMMANDS:
            shapes.append((item.command, Point(_local_xy(item, frame)).buffer(item.param1, 64)))
        index += 1
    return shapes
