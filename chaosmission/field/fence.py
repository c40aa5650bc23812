"""Geofence and rally items, and fitting a fence into what a vehicle can store.

Fence items follow MAVLink's mission protocol for MAV_MISSION_TYPE_FENCE: one
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION/_EXCLUSION item per vertex (param1 = vertex count
of its polygon, no closing duplicate, MAV_FRAME_GLOBAL) and MAV_CMD_NAV_FENCE_CIRCLE_* items
(param1 = radius m). Fence and rally items are numbered, flagged and zeroed exactly as
MAVSDK's .plan importer builds them (``current`` 1 on the first, ``autocontinue`` 0, unused
params 0), so that a bundle built here and the same bundle imported by MAVSDK from our .plan
compare equal.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LinearRing, Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from chaosmission.core.errors import FieldError
from chaosmission.core.items import MAV, MissionItem, degrees_to_e7
from chaosmission.field.projection import LocalFrame, frame_centred_on
from chaosmission.field.reader import Field

VERTEX_COMMANDS = frozenset(
    {MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
)
CIRCLE_COMMANDS = frozenset(
    {MAV.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, MAV.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}
)
INCLUSION_COMMANDS = frozenset(
    {MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, MAV.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION}
)

CIRCLE_POLYGON_SIDES = 32
"""Sides of the polygon that stands in for a fence circle when shapes are needed."""


@dataclass(frozen=True)
class FenceShape:
    """One fence polygon or circle as stored in items: (lat, lon) degrees, radius in m."""

    inclusion: bool
    vertices: tuple[tuple[float, float], ...] = ()
    center: tuple[float, float] | None = None
    radius_m: float = 0.0

    @property
    def is_circle(self) -> bool:
        """Whether this is a circle (center + radius) rather than a polygon."""
        return self.center is not None


def fence_items(geofence: Polygon, nofly: Sequence[Polygon]) -> tuple[MissionItem, ...]:
    """Build fence items: the inclusion polygon, then one exclusion polygon per no-fly zone.

    Polygons are lon/lat. Holes in the geofence are areas the vehicle must not enter, so
    they become exclusion polygons too; holes in a no-fly zone are dropped (the whole zone
    is excluded), which only makes the fence stricter.
    """
    shapes = [FenceShape(True, _ring_latlon(geofence.exterior.coords, "geofence"))]
    shapes += [
        FenceShape(False, _ring_latlon(hole.coords, f"geofence hole {i}"))
        for i, hole in enumerate(geofence.interiors)
    ]
    shapes += [
        FenceShape(False, _ring_latlon(zone.exterior.coords, f"no-fly zone {i}"))
        for i, zone in enumerate(nofly)
    ]
    return shape_items(shapes)


def shape_items(shapes: Sequence[FenceShape]) -> tuple[MissionItem, ...]:
    """Turn fence shapes into numbered MAV_MISSION_TYPE_FENCE items."""
    rows: list[tuple[int, float, float, float]] = []
    for shape in shapes:
        if shape.is_circle:
            command = (
                MAV.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
                if shape.inclusion
                else MAV.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
            )
            assert shape.center is not None
            rows.append((command, float(shape.radius_m), *shape.center))
            continue
        command = (
            MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
            if shape.inclusion
            else MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        )
        rows += [(command, float(len(shape.vertices)), lat, lon) for lat, lon in shape.vertices]
    return tuple(
        MissionItem(
            seq=seq,
            frame=MAV.MAV_FRAME_GLOBAL,
            command=command,
            current=1 if seq == 0 else 0,
            autocontinue=0,
            param1=param1,
            param2=0.0,
            param3=0.0,
            param4=0.0,
            x=degrees_to_e7(lat),
            y=degrees_to_e7(lon),
            z=0.0,
            mission_type=MAV.MAV_MISSION_TYPE_FENCE,
        )
        for seq, (command, param1, lat, lon) in enumerate(rows)
    )


def _ring_latlon(
    coords: Sequence[tuple[float, ...]], where: str
) -> tuple[tuple[float, float], ...]:
    """Return the (lat, lon) vertices of a lon/lat ring without the closing duplicate.

    Vertices that coincide once rounded to the 1e-7 degree item resolution are merged, so
    no item repeats its neighbour.
    """
    vertices: list[tuple[float, float]] = []
    for lon, lat, *_ in coords:
        if not vertices or not _same_e7((lat, lon), vertices[-1]):
            vertices.append((lat, lon))
    while len(vertices) > 1 and _same_e7(vertices[0], vertices[-1]):
        vertices.pop()
    if len(vertices) < 3:
        raise FieldError(f"{where}: fewer than 3 distinct vertices at 1e-7 degree resolution")
    return tuple(vertices)


def _same_e7(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether two (lat, lon) points are the same MAVLink position."""
    return degrees_to_e7(a[0]) == degrees_to_e7(b[0]) and degrees_to_e7(a[1]) == degrees_to_e7(b[1])


def fence_shapes(items: Sequence[MissionItem]) -> tuple[FenceShape, ...]:
    """Group fence items back into polygons and circles, checking vertex counts.

    A polygon is a run of ``param1`` consecutive vertex items with the same command, as
    PX4's and ArduPilot's fence loaders read them.
    """
    shapes: list[FenceShape] = []
    index = 0
    while index < len(items):
        item = items[index]
        if item.command in CIRCLE_COMMANDS:
            shapes.append(
                FenceShape(
                    item.command in INCLUSION_COMMANDS,
                    center=(item.lat_deg, item.lon_deg),
                    radius_m=item.param1,
                )
            )
            index += 1
            continue
        if item.command not in VERTEX_COMMANDS:
            raise FieldError(f"fence item {item.seq}: command {item.command} is not a fence item")
        count = _vertex_count(item)
        run = items[index : index + count]
        if len(run) < count or any(
            v.command != item.command or v.param1 != item.param1 for v in run
        ):
            raise FieldError(
                f"fence item {item.seq}: polygon announces {count} vertices but the "
                "following items do not continue it"
            )
        shapes.append(
            FenceShape(
                item.command in INCLUSION_COMMANDS,
                tuple((v.lat_deg, v.lon_deg) for v in run),
            )
        )
        index += count
    return tuple(shapes)


def _vertex_count(item: MissionItem) -> int:
    """Param1 of a vertex item as a count, or a FieldError if it is not one (>= 3)."""
    count = item.param1
    if not (math.isfinite(count) and count == int(count) and count >= 3):
        raise FieldError(f"fence item {item.seq}: vertex count {count} is not an integer >= 3")
    return int(count)


def fence_polygons(
    items: Sequence[MissionItem],
) -> tuple[tuple[Polygon, ...], tuple[Polygon, ...]]:
    """Inverse of :func:`fence_items`: (inclusion polygons, exclusion polygons), lon/lat.

    Circles become regular polygons chosen to err on the safe side: an inclusion circle
    its inscribed polygon (smaller), an exclusion circle its circumscribed one (larger).
    """
    inclusion: list[Polygon] = []
    exclusion: list[Polygon] = []
    for shape in fence_shapes(items):
        polygon = _circle_polygon(shape) if shape.is_circle else _shape_polygon(shape)
        (inclusion if shape.inclusion else exclusion).append(polygon)
    return tuple(inclusion), tuple(exclusion)


def _shape_polygon(shape: FenceShape) -> Polygon:
    """Turn a fence polygon into a lon/lat shapely polygon."""
    return Polygon([(lon, lat) for lat, lon in shape.vertices])


def _circle_polygon(shape: FenceShape) -> Polygon:
    """Build a conservative regular polygon for a fence circle, in metres around its centre."""
    assert shape.center is not None
    lat0, lon0 = shape.center
    frame = LocalFrame(lon0, lat0)
    if shape.inclusion:
        radius = shape.radius_m
    else:  # circumscribed, plus a millimetre so rounding cannot leave the circle's edge out
        radius = shape.radius_m / math.cos(math.pi / CIRCLE_POLYGON_SIDES) + 1e-3
    circle = Point(0.0, 0.0).buffer(radius, quad_segs=CIRCLE_POLYGON_SIDES // 4)
    return frame.geometry_to_geo(circle)


def rally_items(points: Sequence[tuple[float, float, float]]) -> tuple[MissionItem, ...]:
    """Build MAV_MISSION_TYPE_RALLY items from (lat, lon, alt above home m) points."""
    return tuple(
        MissionItem(
            seq=seq,
            frame=MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT,
            command=MAV.MAV_CMD_NAV_RALLY_POINT,
            current=1 if seq == 0 else 0,
            autocontinue=0,
            param1=0.0,
            param2=0.0,
            param3=0.0,
            param4=0.0,
            x=degrees_to_e7(lat),
            y=degrees_to_e7(lon),
            z=float(alt),
            mission_type=MAV.MAV_MISSION_TYPE_RALLY,
        )
        for seq, (lat, lon, alt) in enumerate(points)
    )


@dataclass(frozen=True)
class FenceFit:
    """A field whose fence fits the vehicle, and what fitting it cost.

    Vertex counts are fence item counts (one item per vertex). ``free_area_lost_m2`` is the
    flyable area (fence minus the union of no-fly zones) given up, measured in the original
    field's local metric frame.
    """

    field: Field
    vertices_before: int
    vertices_after: int
    free_area_lost_m2: float


def fence_item_count(field: Field) -> int:
    """Count the fence items :func:`fence_items` makes for ``field``."""
    return len(fence_items(field.geofence, field.nofly))


def fit_fence(field: Field, max_items: int = 64) -> FenceFit:
    """Simplify ``field``'s fence conservatively until it takes at most ``max_items`` items.

    PX4 stores 64 fence vertices by default and ArduPilot also caps them, while a fence
    traced from GIS data easily has hundreds. Every change only makes the fence stricter:
    the inclusion polygon only shrinks (it stays covered by the original) and every
    exclusion only grows (it covers its original), all staying simple valid polygons. The
    vertex budget is spent where it keeps the most free area: a greedy search removes, one
    vertex at a time and across all polygons, whichever vertex loses the least free area;
    overlapping no-fly zones are merged first (that costs nothing) and an exclusion that
    cannot shrink further by single steps falls back to its convex hull, minimum rotated
    rectangle or an enclosing triangle. A field that already fits is returned unchanged.
    Geofence holes become no-fly zones of the fitted field. Home, when the field has one in
    its free area, stays in the free area (a vehicle outside its fence at take-off would
    refuse to arm or breach at once).
    """
    _check_valid(field)
    before = fence_item_count(field)
    if before <= max_items:
        return FenceFit(field, before, before, 0.0)
    free0 = free_area(field.geofence, field.nofly)
    home = Point(field.home) if field.home is not None else None
    keep_free = home if home is not None and free0.contains(home) else None
    rings = [_Ring(_ccw_coords(field.geofence.exterior), True, keep_free=keep_free)]
    rings += [
        _Ring(_ccw_coords(e.outline.exterior), False, must_cover=e.covers, keep_free=keep_free)
        for e in _exclusions(field)
    ]
    _check_can_fit(field, rings, max_items)
    _Simplifier(rings, free0, max_items).run(field.source)
    fitted = Field(
        source=field.source,
        geofence=rings[0].polygon(),
        nofly=tuple(ring.polygon() for ring in rings[1:]),
        home=field.home,
        home_alt_amsl_m=field.home_alt_amsl_m,
    )
    frame = frame_centred_on(field.geofence)
    lost = local_area(free0, frame) - local_area(
        free_area(fitted.geofence, fitted.nofly), frame
    )
    return FenceFit(fitted, before, fence_item_count(fitted), max(lost, 0.0))


def _check_valid(field: Field) -> None:
    """Refuse self-intersecting or otherwise invalid polygons: no fit is defined for them."""
    polygons = [("geofence", field.geofence)]
    polygons += [(f"no-fly zone {i}", zone) for i, zone in enumerate(field.nofly)]
    for where, polygon in polygons:
        if not polygon.is_valid or polygon.is_empty:
            raise FieldError(f"{field.source}: {where} is not a valid simple polygon")


def free_area(geofence: Polygon, nofly: Sequence[Polygon]) -> BaseGeometry:
    """The flyable region: fence minus every no-fly zone (lon/lat)."""
    return geofence.difference(unary_union(list(nofly))) if nofly else geofence


def local_area(geom: BaseGeometry, frame: LocalFrame) -> float:
    """Area in m² of a lon/lat geometry, measured in ``frame``."""
    return float(frame.geometry_to_local(geom).area)


@dataclass(frozen=True)
class _Exclusion:
    """An exclusion outline and the original zones it must keep covering."""

    outline: Polygon
    covers: tuple[Polygon, ...]


def _exclusions(field: Field) -> list[_Exclusion]:
    """No-fly zones and geofence holes that matter, overlapping ones merged.

    A zone that does not overlap the geofence constrains nothing and is dropped; zones whose
    areas overlap are replaced by the outline of their union, which excludes the same area
    in fewer vertices (holes of that union are dropped, which only excludes more). The
    union's crossing points are computed, so the outline is grown by a mitred
    OUTWARD_NUDGE_DEG to keep every original zone strictly inside it.
    """
    zones = [Polygon(hole) for hole in field.geofence.interiors]
    zones += [Polygon(zone.exterior) for zone in field.nofly]
    zones = [z for z in zones if z.intersection(field.geofence).area > 0]
    groups: list[list[Polygon]] = []
    for zone in zones:
        group = [zone]
        for other in [g for g in groups if unary_union(g).intersection(zone).area > 0]:
            groups.remove(other)
            group += other
        groups.append(group)
    return [_merged(group) for group in groups]


def _merged(group: list[Polygon]) -> _Exclusion:
    """One exclusion for a group of overlapping zones."""
    if len(group) == 1:
        return _Exclusion(group[0], (group[0],))
    union = unary_union(group)
    if isinstance(union, Polygon):
        grown = Polygon(union.exterior).buffer(
            OUTWARD_NUDGE_DEG, join_style="mitre", mitre_limit=100.0
        )
        if isinstance(grown, Polygon) and all(grown.covers(z) for z in group):
            return _Exclusion(Polygon(grown.exterior), tuple(group))
    return _Exclusion(union.convex_hull, tuple(group))


def _check_can_fit(field: Field, rings: Sequence[_Ring], max_items: int) -> None:
    """Refuse a fence whose polygons alone need more than 3 items each than the vehicle has."""
    needed = 3 * len(rings)
    if needed > max_items:
        raise FieldError(
            f"{field.source}: fence needs at least {needed} items (geofence and "
            f"{len(rings) - 1} separate no-fly zones, 3 vertices each) but the vehicle "
            f"stores {max_items}"
        )


OUTWARD_NUDGE_DEG = 1e-9
"""How far (degrees, ~0.1 mm) computed vertices of a grown exclusion are pushed outward.

A vertex computed by intersecting lines carries float rounding that could leave an original
vertex a hair outside the grown polygon; the nudge is far above rounding and far below
anything a vehicle resolves (MAVLink positions are 1e-7 degree)."""

Coord = tuple[float, float]


def _ccw_coords(ring: LinearRing) -> list[Coord]:
    """Counter-clockwise (lon, lat) vertices of a ring without the closing duplicate."""
    coords = [(float(x), float(y)) for x, y, *_ in ring.coords][:-1]
    return coords if LinearRing(coords).is_ccw else coords[::-1]


def _cross(a: Coord, b: Coord, c: Coord) -> float:
    """Z of (b - a) x (c - b): > 0 where a counter-clockwise ring turns left (convex) at b."""
    return (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])


def _nudged(point: Coord, away_from: Coord) -> Coord:
    """``point`` moved OUTWARD_NUDGE_DEG further from ``away_from``."""
    dx, dy = point[0] - away_from[0], point[1] - away_from[1]
    norm = math.hypot(dx, dy) or 1.0
    return (point[0] + dx / norm * OUTWARD_NUDGE_DEG, point[1] + dy / norm * OUTWARD_NUDGE_DEG)


class _Ring:
    """One fence polygon being simplified: a doubly linked ring of vertices.

    Vertex ids stay stable while neighbours are removed, so queued candidate steps can be
    recognised as stale (their vertex's ``version`` moved on) instead of being recomputed.
    """

    def __init__(
        self,
        coords: Sequence[Coord],
        inclusion: bool,
        must_cover: Sequence[Polygon] = (),
        keep_free: Point | None = None,
    ) -> None:
        self.inclusion = inclusion
        self.original = Polygon(coords)
        self.must_cover = tuple(must_cover) or (self.original,)
        self.keep_free = keep_free
        self.xy: dict[int, Coord] = {}
        self.next: dict[int, int] = {}
        self.prev: dict[int, int] = {}
        self.version: dict[int, int] = {}
        self._new_id = 0
        self.reset(coords)

    def reset(self, coords: Sequence[Coord]) -> None:
        """Replace every vertex (old ids become stale)."""
        ids = list(range(self._new_id, self._new_id + len(coords)))
        self._new_id += len(coords)
        self.xy = dict(zip(ids, coords, strict=True))
        self.next = {v: ids[(k + 1) % len(ids)] for k, v in enumerate(ids)}
        self.prev = {v: ids[k - 1] for k, v in enumerate(ids)}
        self.version = dict.fromkeys(ids, 0)

    def __len__(self) -> int:
        return len(self.xy)

    def ids(self) -> list[int]:
        """Vertex ids in ring order."""
        start = next(iter(self.xy))
        order, v = [start], self.next[start]
        while v != start:
            order.append(v)
            v = self.next[v]
        return order

    def coords(self) -> list[Coord]:
        """Vertices in ring order."""
        return [self.xy[v] for v in self.ids()]

    def polygon(self) -> Polygon:
        """The ring as a lon/lat polygon."""
        return Polygon(self.coords())

    def neighbourhood(self, v: int) -> list[int]:
        """``v`` and the two vertices either side: whose candidate steps a change at v alters."""
        around = [v]
        left = right = v
        for _ in range(2):
            left, right = self.prev[left], self.next[right]
            around += [left, right]
        return list(dict.fromkeys(around))

    def without(self, removed: Sequence[int], insert_after: int | None, point: Coord | None,
                ) -> list[Coord]:
        """Vertices after removing ``removed`` (and inserting ``point`` after one vertex)."""
        coords = []
        for v in self.ids():
            if v not in removed:
                coords.append(self.xy[v])
            if v == insert_after and point is not None:
                coords.append(point)
        return coords

    def accepts(self, coords: Sequence[Coord]) -> bool:
        """Whether a simplified ring is valid and conservative with respect to the original."""
        if len(coords) < 3:
            return False
        candidate = Polygon(coords)
        if not candidate.is_valid or candidate.area <= 0:
            return False
        if self.inclusion:
            keeps_home = self.keep_free is None or candidate.contains(self.keep_free)
            return keeps_home and self.original.covers(candidate)
        if self.keep_free is not None and candidate.intersects(self.keep_free):
            return False
        return all(candidate.covers(zone) for zone in self.must_cover)

    def remove(self, v: int) -> None:
        """Drop vertex ``v``, joining its neighbours."""
        a, b = self.prev.pop(v), self.next.pop(v)
        del self.xy[v], self.version[v]
        self.next[a], self.prev[b] = b, a

    def collapse(self, v: int, point: Coord) -> int:
        """Replace ``v`` and its successor by one vertex at ``point``; returns its id."""
        w = self.next[v]
        a, b = self.prev[v], self.next[w]
        for gone in (v, w):
            del self.xy[gone], self.next[gone], self.prev[gone], self.version[gone]
        new = self._new_id
        self._new_id += 1
        self.xy[new], self.version[new] = point, 0
        self.next[a], self.prev[new], self.next[new], self.prev[b] = new, a, b, new
        return new


def _step_at(ring: _Ring, v: int
             ) -> tuple[int, tuple[Coord, Coord, Coord], Coord | None] | None:
    """The conservative step possible at vertex ``v`` (v, the triangle of area it gives up,
    the apex that replaces v and its successor or None for a plain removal), if any."""
    a, b = ring.prev[v], ring.next[v]
    pa, pv, pb = ring.xy[a], ring.xy[v], ring.xy[b]
    turn = _cross(pa, pv, pb)
    if turn >= 0 if ring.inclusion else turn <= 0:
        return v, (pa, pv, pb), None
    if not ring.inclusion and _cross(pv, pb, ring.xy[ring.next[b]]) > 0:
        apex = _extension_apex(pa, pv, pb, ring.xy[ring.next[b]])
        if apex is not None:
            return v, (pv, apex, pb), apex
    return None


@dataclass(order=True, frozen=True)
class _Candidate:
    """A queued simplification: remove vertex ``v`` or collapse edge (v, next) to ``point``."""

    cost: float
    order: int
    ring: int = dataclasses.field(compare=False)
    v: int = dataclasses.field(compare=False)
    version: int = dataclasses.field(compare=False)
    point: Coord | None = dataclasses.field(compare=False, default=None)


class _Simplifier:
    """Greedy, free-area-aware vertex removal across all fence rings (see fit_fence)."""

    def __init__(self, rings: list[_Ring], free0: BaseGeometry, max_items: int) -> None:
        self.rings = rings
        self.free = free0
        shapely.prepare(free0)
        self.max_items = max_items
        self.heap: list[_Candidate] = []
        self.counter = 0
        for index in range(len(rings)):
            self._queue_ring(index)

    def total(self) -> int:
        """Fence items the rings take now."""
        return sum(len(ring) for ring in self.rings)

    def run(self, source: str) -> None:
        """Simplify until the rings fit, or raise a FieldError if no step is left (the
        count is taken again only when a step changed a ring: most queued steps are
        stale)."""
        total = self.total()
        while total > self.max_items:
            if self.heap:
                changed = self._try(heapq.heappop(self.heap))
            elif not (changed := self._fallback()):
                raise FieldError(
                    f"{source}: fence still needs {total} items after simplifying; "
                    f"the vehicle stores {self.max_items}"
                )
            if changed:
                total = self.total()

    def _queue_ring(self, index: int) -> None:
        """Queue candidate steps for every vertex of a ring."""
        self._queue(index, list(self.rings[index].ids()))

    def _queue(self, index: int, vertices: list[int]) -> None:
        """Queue the conservative steps possible at ``vertices``, each priced in the free
        area inside the triangle it gives up (all priced in one vectorized call)."""
        ring = self.rings[index]
        if len(ring) <= 3:
            return
        steps = [step for v in vertices if (step := _step_at(ring, v)) is not None]
        if not steps:
            return
        costs = self._free_in(shapely.polygons([triangle for _, triangle, _ in steps]))
        for (v, _, point), cost in zip(steps, costs.tolist(), strict=True):
            self.counter += 1
            heapq.heappush(self.heap, _Candidate(cost, self.counter, index, v,
                                                 ring.version[v], point))

    def _free_in(self, regions: np.ndarray) -> np.ndarray:
        """Free area (deg², only ever compared) inside each of ``regions``."""
        area = shapely.area(regions)
        cost = np.zeros(len(regions))
        meets = np.flatnonzero(area > 0)
        meets = meets[shapely.intersects(self.free, regions[meets])]
        inside = shapely.contains(self.free, regions[meets])
        cost[meets[inside]] = area[meets[inside]]
        cut = meets[~inside]
        cost[cut] = shapely.area(shapely.intersection(self.free, regions[cut]))
        return cost

    def _try(self, step: _Candidate) -> bool:
        """Apply a queued step if it is still current and keeps the ring conservative
        (whether it did)."""
        ring = self.rings[step.ring]
        if step.v not in ring.xy or ring.version[step.v] != step.version or len(ring) <= 3:
            return False
        if step.point is None:
            coords = ring.without([step.v], None, None)
        else:
            coords = ring.without([step.v, ring.next[step.v]], ring.prev[step.v], step.point)
        if not ring.accepts(coords):
            return False
        anchor = ring.prev[step.v]
        if step.point is None:
            ring.remove(step.v)
        else:
            ring.collapse(step.v, step.point)
        around = ring.neighbourhood(anchor)
        for v in around:
            ring.version[v] += 1
        self._queue(step.ring, around)
        return True

    def _fallback(self) -> bool:
        """Replace the exclusion whose outline shortcut loses least free area per vertex."""
        best: tuple[float, int, list[Coord]] | None = None
        for index, ring in enumerate(self.rings):
            if ring.inclusion or len(ring) <= 3:
                continue
            current = ring.polygon()
            for coords in _enclosing_outlines(current):
                if len(coords) >= len(ring) or not ring.accepts(coords):
                    continue
                outline = Polygon(coords).difference(current)
                cost = float(self._free_in(np.array([outline]))[0])
                cost /= len(ring) - len(coords)
                if best is None or cost < best[0]:
                    best = (cost, index, coords)
        if best is None:
            return False
        _, index, coords = best
        self.rings[index].reset(coords)
        self._queue_ring(index)
        return True


# How far past v and w (in lengths of the edges extended) an apex may lie: nearly parallel
# edges meet thousands of kilometres away, which would "grow" a zone across the map.
MAX_APEX_REACH = 2.0


def _extension_apex(a: Coord, v: Coord, w: Coord, b: Coord) -> Coord | None:
    """Where edges (a, v) and (w, b), extended past v and w, meet; None if they diverge.

    Replacing v and w by that apex removes one vertex and only adds area (for a
    counter-clockwise ring convex at v and w), so it is a growing step for exclusions.
    """
    d1 = (v[0] - a[0], v[1] - a[1])
    d2 = (w[0] - b[0], w[1] - b[1])
    det = d1[0] * d2[1] - d1[1] * d2[0]
    if det == 0:
        return None
    rx, ry = w[0] - v[0], w[1] - v[1]
    t = (rx * d2[1] - ry * d2[0]) / det
    s = (rx * d1[1] - ry * d1[0]) / det
    if not (0 < t <= MAX_APEX_REACH and 0 < s <= MAX_APEX_REACH):
        return None  # diverging, or nearly parallel edges meeting far out of the field
    apex = (v[0] + t * d1[0], v[1] + t * d1[1])
    return _nudged(apex, ((v[0] + w[0]) / 2, (v[1] + w[1]) / 2))


def _enclosing_outlines(polygon: Polygon) -> list[list[Coord]]:
    """Fewer-vertex outlines that contain ``polygon``: hull, rotated rectangle, triangle."""
    hull = _ccw_coords(polygon.convex_hull.exterior)
    rectangle = _ccw_coords(polygon.minimum_rotated_rectangle.exterior)
    return [hull, _pushed_out(rectangle), _pushed_out(_triangle_around(rectangle))]


def _triangle_around(rectangle: Sequence[Coord]) -> list[Coord]:
    """A triangle of twice the area containing a rectangle (corners c0..c3).

    Its base extends edge c0-c1 by half its length each way and its apex sits two heights
    above the base's middle, so its sides pass through c3 and c2.
    """
    c0, c1, _, c3 = rectangle
    u = (c1[0] - c0[0], c1[1] - c0[1])
    h = (c3[0] - c0[0], c3[1] - c0[1])
    base0 = (c0[0] - u[0] / 2, c0[1] - u[1] / 2)
    base1 = (c1[0] + u[0] / 2, c1[1] + u[1] / 2)
    apex = (c0[0] + u[0] / 2 + 2 * h[0], c0[1] + u[1] / 2 + 2 * h[1])
    return [base0, base1, apex]


def _pushed_out(convex: Sequence[Coord]) -> list[Coord]:
    """A convex outline with every vertex nudged away from its centroid (contains it)."""
    cx = sum(x for x, _ in convex) / len(convex)
    cy = sum(y for _, y in convex) / len(convex)
    return [_nudged(p, (cx, cy)) for p in convex]
