"""Field input: the area to patrol, its no-fly zones and home, as read from a file.

Three formats are read, chosen by content rather than by extension (a ``.json`` may hold
GeoJSON, a renamed plan is still a plan):

* a GeoJSON FeatureCollection (RFC 7946, positions ``[lon, lat(, alt)]``), features told apart
  by ``properties.role``: ``"geofence"`` (one Polygon), ``"nofly"`` (Polygon or MultiPolygon,
  any number), ``"home"`` (one Point). A file where no feature has a role must hold exactly
  one feature, a Polygon, and that is the geofence.
* a QGroundControl ``.plan`` (``fileType`` ``"Plan"``, positions ``[lat, lon(, alt)]``):
  ``geoFence.polygons`` and ``geoFence.circles`` with ``inclusion`` true are the geofence
  (exactly one in total), with ``inclusion`` false no-fly zones; ``mission.plannedHomePosition``
  is home. Circles become polygons that are conservative both ways: an inclusion circle's
  polygon lies inside the circle, an exclusion circle's polygon contains it. Without an
  inclusion fence, a Survey item's polygon or a Corridor Scan's polyline widened by its
  ``CorridorWidth`` is the geofence; with one, the fence wins (and the notes say so).
* KML or KMZ (:mod:`chaosmission.field.kml`): Placemarks whose name or ExtendedData ``role``
  says geofence / nofly / home, as the GeoJSON roles do. Without any role, the largest
  polygon is the geofence and the polygons inside it are no-fly zones (one that crosses it or
  lies outside is refused: it could be either). Points not named home and lines (such as
  the point per waypoint and the flight path of QGroundControl's KML export) are left out,
  and the field's notes say so.

The reader is the only place where a user's geometry enters the program, so it refuses
anything it would otherwise have to guess about, with a one-line :class:`FieldError` that
names the file, the feature (GeoJSON ``feature 3``, 0-based; plan ``geoFence polygon 1`` /
``geoFence circle 0``), the vertex where one is at fault (0-based, as in the file) and the
problem. What it accepts silently: open rings (closed here), repeated consecutive vertices
(dropped), either ring orientation (returned counter-clockwise, RFC 7946's right-hand rule),
a third coordinate (ignored, except home's: see ``home_alt_amsl_m``), no-fly zones partly or
wholly outside the fence (the planner subtracts; nothing is clipped here).

Swapped latitude/longitude is the most common mistake in hand-made files and both formats
use a different order, so it is looked for in two precise ways:

1. Vertex level: a position whose latitude is outside ±90 while the exchanged pair would be a
   valid (lon, lat), i.e. ``90 < |lat| <= 180`` and ``|lon| <= 90``, is reported as swapped.
2. Field level: let ``S`` exchange the two coordinates of a geometry. A no-fly part or home
   that does not touch the geofence although ``S`` of it does is reported as swapped; when
   that holds for every one of at least two such geometries, the geofence itself is reported
   as swapped instead. A correctly ordered field can only meet this test by chance if it lies
   near the lon = lat diagonal and has a no-fly zone or home outside its fence; a geofence
   alone cannot be checked this way (any in-range pair is a valid place on Earth).
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient
from shapely.ops import unary_union
from shapely.validation import explain_validity

from chaosmission.core.errors import FieldError
from chaosmission.field import kml
from chaosmission.field.projection import LocalFrame, frame_centred_on

__all__ = ["MAX_FENCE_SIZE_M", "Field", "FieldError", "circle_polygon", "load_field"]

MAX_FENCE_SIZE_M = 50_000.0
"""Largest geofence diameter accepted: beyond it the local frame's scale error and the flight
itself stop being those of a field patrol (and a typo in a coordinate is far likelier)."""

ROLES = ("geofence", "nofly", "home")

_CIRCLE_CHORD_TOLERANCE_M = 0.25
"""Largest gap between a fence circle and its polygon: the polygon errs on the safe side
anyway, this only bounds how much area it gives away."""
_CIRCLE_SLACK_M = 0.01
"""Extra safety on top of the exact inscribed/circumscribed polygon, for float rounding and
for the planner's own frame not being centred on the circle."""
_CIRCLE_QUAD_SEGMENTS = (8, 256)
_MIN_FREE_AREA_M2 = 1.0
_ZERO_AREA_DEG2 = 1e-15
_LOCATION = re.compile(r"^(?P<reason>.*)\[(?P<x>\S+) (?P<y>\S+)\]$")


@dataclass(frozen=True)
class Field:
    """A field in WGS84 lon/lat degrees, as the user gave it (no margins applied)."""

    source: str
    geofence: Polygon
    nofly: tuple[Polygon, ...]
    home: tuple[float, float] | None = None
    home_alt_amsl_m: float | None = None
    #: What the reader chose or left out, for the output (never a problem: those refuse).
    notes: tuple[str, ...] = ()


def load_field(path: str | os.PathLike[str]) -> Field:
    """Read a GeoJSON FeatureCollection or a QGroundControl .plan file.

    The returned geofence has no holes: holes of the fence polygon are appended to
    ``nofly`` (after the file's own no-fly zones), since to the planner they are the same
    thing. ``home_alt_amsl_m`` is the home position's third coordinate when present: a
    plan's ``plannedHomePosition`` is AMSL by QGroundControl's definition; for GeoJSON the
    value is taken as AMSL too, although RFC 7946 calls it height above the ellipsoid,
    because that is what drawing tools actually write there.

    Raises :class:`FieldError` (one line: file, feature, vertex, problem) for any input that
    is not a usable field.
    """
    source = str(path)
    try:
        raw = Path(source).read_bytes()
    except OSError as exc:
        raise _error(source, "", f"cannot read the file: {exc.strerror or exc}") from None
    if kml.is_kmz(raw) or kml.is_kml(raw):
        parsed = _parse_kml(_Context(source, lon_first=True, kind="KML"),
                            kml.read_placemarks(source, raw))
    else:
        parsed = _parse_document(source, _read_json(source, raw))
    return _checked_field(parsed)


# -- reading -------------------------------------------------------------------------------


def _read_json(source: str, raw: bytes) -> Any:
    """Parse the file's bytes as JSON; every way of failing becomes a FieldError naming the
    file."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise _error(source, "", f"not JSON: not UTF-8 text (byte {exc.start})") from None
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        problem = f"not JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
        raise _error(source, "", problem) from None
    except (ValueError, RecursionError) as exc:
        raise _error(source, "", f"not JSON ({exc})") from None


def _reject_constant(name: str) -> float:
    """Python's json accepts NaN/Infinity, JSON does not, and no coordinate may be one."""
    raise ValueError(f"{name} is not a JSON value")


def _parse_document(source: str, document: Any) -> _Parsed:
    """Dispatch on what the JSON is, not on the file name."""
    if isinstance(document, dict) and document.get("fileType") == "Plan":
        return _parse_plan(_Context(source, lon_first=False), document)
    if isinstance(document, dict) and document.get("type") == "FeatureCollection":
        return _parse_geojson(_Context(source, lon_first=True), document)
    raise _error(source, "", _not_a_field_reason(source, document))


def _not_a_field_reason(source: str, document: Any) -> str:
    """Say what the JSON looks like instead, so the user knows which format went wrong."""
    if not isinstance(document, dict):
        return (
            f"not GeoJSON: the top-level value is a JSON {_json_kind(document)}, "
            "expected a FeatureCollection object"
        )
    if "fileType" in document:
        return (
            f"not a QGroundControl plan: fileType is {_short(document['fileType'])}, "
            'expected "Plan"'
        )
    if "type" in document:
        return (
            f"not a GeoJSON FeatureCollection: type is {_short(document['type'])}; "
            "put the geometry in a FeatureCollection with properties.role"
        )
    if source.lower().endswith(".plan"):
        return 'not a QGroundControl plan: no "fileType": "Plan"'
    return 'not GeoJSON: no "type": "FeatureCollection" (nor a QGroundControl "fileType")'


# -- shared parsing context and geometry pieces ---------------------------------------------


@dataclass(frozen=True)
class _Context:
    """Which file is read and in which axis order, for positions and messages."""

    source: str
    lon_first: bool
    kind: str = ""

    @property
    def order(self) -> str:
        """The format's own position order, as the user would write it."""
        if self.kind == "KML":
            return "lon,lat"
        return "[lon, lat]" if self.lon_first else "[lat, lon]"

    @property
    def format_name(self) -> str:
        """The format's name in messages."""
        return self.kind or ("GeoJSON" if self.lon_first else "a .plan")

    def error(self, where: str, problem: str) -> FieldError:
        """Build a FieldError for this file."""
        return _error(self.source, where, problem)


@dataclass(frozen=True)
class _Area:
    """A polygon read from the file and the words that locate it in the file."""

    where: str
    polygon: Polygon
    holes: tuple[Polygon, ...] = ()


@dataclass(frozen=True)
class _Home:
    """The home position read from the file."""

    where: str
    lon: float
    lat: float
    alt: float | None


@dataclass(frozen=True)
class _Parsed:
    """Everything read from a file before the checks that need the whole field."""

    context: _Context
    fences: list[_Area]
    nofly: list[_Area]
    home: _Home | None
    no_fence_hint: str
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class _Ring:
    """A ring's distinct vertices (lon, lat) and each one's index in the file."""

    points: list[tuple[float, float]]
    indices: list[int]


def _error(source: str, where: str, problem: str) -> FieldError:
    """One line: file, place in the file, problem (control characters cannot split it)."""
    text = ": ".join(part for part in (source, where, problem) if part)
    return FieldError(re.sub(r"[\r\n\t]+", " ", text))


def _is_number(value: Any) -> bool:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an integer literal too long for a float
        return False


def _json_kind(value: Any) -> str:
    kinds = {dict: "object", list: "array", str: "string", bool: "boolean", type(None): "null"}
    return kinds.get(type(value), "number")


def _short(value: Any, limit: int = 40) -> str:
    text = json.dumps(value, ensure_ascii=False)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _position(ctx: _Context, where: str, value: Any) -> tuple[float, float, float | None]:
    """(lon, lat, alt or None) of one position, range-checked in the format's own order."""
    if not isinstance(value, list) or len(value) < 2 or not all(map(_is_number, value[:3])):
        raise ctx.error(where, f"expected a position {ctx.order} of numbers, got {_short(value)}")
    first, second = float(value[0]), float(value[1])
    lon, lat = (first, second) if ctx.lon_first else (second, first)
    problem = _range_problem(ctx, lon, lat)
    if problem:
        raise ctx.error(where, problem)
    return lon, lat, float(value[2]) if len(value) > 2 else None


def _range_problem(ctx: _Context, lon: float, lat: float) -> str | None:
    """Why (lon, lat) is not a WGS84 position in degrees, or None if it is one."""
    if abs(lat) <= 90 and abs(lon) <= 180:
        return None
    if max(abs(lon), abs(lat)) > 360:
        return (
            f"({lon:g}, {lat:g}) are not degrees (projected coordinates?); "
            f"{ctx.format_name} needs WGS84 {ctx.order} in degrees"
        )
    if abs(lat) <= 180 and abs(lon) <= 90:
        return (
            f"latitude {lat:g} is outside ±90, but valid with the two values exchanged: "
            f"latitude and longitude look swapped ({ctx.format_name} stores {ctx.order})"
        )
    if abs(lat) > 90:
        return f"latitude {lat:g} is outside ±90"
    return f"longitude {lon:g} is outside ±180"


def _ring(ctx: _Context, where: str, value: Any) -> _Ring:
    """Read a simple ring: closed, no repeated vertices, >= 3 of them, not self-crossing."""
    if not isinstance(value, list):
        raise ctx.error(where, f"expected a ring (array of positions), got {_short(value)}")
    points: list[tuple[float, float]] = []
    indices: list[int] = []
    for index, item in enumerate(value):
        lon, lat, _ = _position(ctx, f"{where}, vertex {index}", item)
        if not points or points[-1] != (lon, lat):
            points.append((lon, lat))
            indices.append(index)
    if len(points) > 1 and points[-1] == points[0]:
        points.pop()
        indices.pop()
    distinct = len(set(points))
    if distinct < 3:
        raise ctx.error(where, f"ring has {distinct} distinct vertices, a polygon needs 3 or more")
    ring = _Ring(points, indices)
    _check_simple(ctx, where, ring)
    return ring


def _check_simple(ctx: _Context, where: str, ring: _Ring) -> None:
    """Refuse zero-area and self-intersecting rings, naming the edges that cross."""
    polygon = Polygon(ring.points)
    if polygon.convex_hull.area <= _ZERO_AREA_DEG2:
        raise ctx.error(where, "ring encloses no area (its vertices lie on one line)")
    if polygon.is_valid:
        return
    reason, location = _validity_location(polygon)
    edges = _edges_near(ring, location) if location is not None else ""
    near = f" near ({location.x:.7f}, {location.y:.7f})" if location is not None else ""
    raise ctx.error(where, f"ring crosses or touches itself{near}{edges} ({reason})")


def _validity_location(geometry: BaseGeometry) -> tuple[str, Point | None]:
    """GEOS's reason a geometry is invalid and the place it names, if it names one."""
    explanation = explain_validity(geometry)
    match = _LOCATION.match(explanation)
    if match is None:
        return explanation, None
    return match["reason"], Point(float(match["x"]), float(match["y"]))


def _edges_near(ring: _Ring, location: Point) -> str:
    """Name the ring's edges (by file vertex indices) that pass through a location."""
    count = len(ring.points)
    edges = shapely.linestrings(
        [[ring.points[i], ring.points[(i + 1) % count]] for i in range(count)]
    )
    distances = shapely.distance(edges, location)
    tolerance = 1e-9 * max(1.0, abs(location.x), abs(location.y))
    hits = [i for i in np.flatnonzero(distances <= tolerance)][:4]
    if not hits:
        return ""
    names = [f"{ring.indices[i]}-{ring.indices[(i + 1) % count]}" for i in hits]
    return f", edges {', '.join(names)}"


def _polygon_rings(ctx: _Context, where: str, coordinates: Any) -> list[_Ring]:
    """Read the rings of a GeoJSON Polygon: exterior first, then holes."""
    if not isinstance(coordinates, list) or not coordinates:
        raise ctx.error(where, f"expected Polygon coordinates (rings), got {_short(coordinates)}")
    names = ["exterior ring"] + [f"hole {k}" for k in range(len(coordinates) - 1)]
    pairs = zip(names, coordinates, strict=True)
    return [_ring(ctx, f"{where}, {name}", ring) for name, ring in pairs]


def _solid_polygon(ctx: _Context, where: str, rings: list[_Ring]) -> Polygon:
    """Build a no-fly polygon with its holes (free islands), valid as a whole."""
    polygon = Polygon(rings[0].points, [ring.points for ring in rings[1:]])
    if not polygon.is_valid:
        reason, location = _validity_location(polygon)
        near = f" near ({location.x:.7f}, {location.y:.7f})" if location is not None else ""
        raise ctx.error(where, f"invalid polygon: {reason}{near}")
    return polygon


# -- GeoJSON ------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Feature:
    """One feature's place in the file, role (None when absent) and geometry object."""

    where: str
    role: str | None
    geometry: dict[str, Any]


def _parse_geojson(ctx: _Context, document: dict[str, Any],
                   places: list[str] | None = None) -> _Parsed:
    """Sort a FeatureCollection's features into fence, no-fly zones and home; ``places``
    name the features where they come from another format (KML's placemarks)."""
    features = document.get("features")
    if not isinstance(features, list):
        raise ctx.error("", 'not GeoJSON: the FeatureCollection has no "features" array')
    items = [_feature(ctx, index, value, places[index] if places else None)
             for index, value in enumerate(features)]
    if not any(item.role for item in items):
        return _parse_roleless(ctx, items)
    fences: list[_Area] = []
    nofly: list[_Area] = []
    homes: list[_Home] = []
    for item in items:
        if item.role is None:
            raise ctx.error(item.where, _missing_role_problem())
        if item.role == "geofence":
            fences.append(_geofence_area(ctx, item))
        elif item.role == "nofly":
            nofly.extend(_nofly_areas(ctx, item))
        else:
            homes.append(_home_point(ctx, item))
    if len(homes) > 1:
        raise ctx.error(homes[1].where, f"more than one home (the first is {homes[0].where})")
    hint = 'no geofence: no feature has properties.role "geofence"'
    return _Parsed(ctx, fences, nofly, homes[0] if homes else None, hint)


def _missing_role_problem() -> str:
    return (
        "no properties.role while other features have one; "
        f"give it one of {', '.join(ROLES)} (or remove it)"
    )


def _feature(ctx: _Context, index: int, value: Any, place: str | None = None) -> _Feature:
    """One feature, its role and its geometry object, structurally checked."""
    if place is not None:
        return _Feature(place, _role(ctx, place, value["properties"].get("role")),
                        value["geometry"])
    where = f"feature {index}"
    if not isinstance(value, dict) or value.get("type") != "Feature":
        kind = _short(value.get("type")) if isinstance(value, dict) else _json_kind(value)
        raise ctx.error(where, f'not a GeoJSON Feature (type is {kind}, expected "Feature")')
    properties = value.get("properties") or {}
    if not isinstance(properties, dict):
        raise ctx.error(where, f"properties must be an object, got {_short(properties)}")
    name = properties.get("name")
    if isinstance(name, str) and name:
        where = f"{where} ({_short(name)})"
    geometry = value.get("geometry")
    if not isinstance(geometry, dict):
        raise ctx.error(where, "has no geometry")
    return _Feature(where, _role(ctx, where, properties.get("role")), geometry)


def _role(ctx: _Context, where: str, value: Any) -> str | None:
    """Read the feature's role, case-insensitively; None when it has none."""
    if value is None:
        return None
    role = value.strip().lower() if isinstance(value, str) else None
    if role not in ROLES:
        raise ctx.error(where, f"unknown role {_short(value)}, expected one of {', '.join(ROLES)}")
    return role


def _geometry_type(item: _Feature) -> str:
    kind = item.geometry.get("type")
    return kind if isinstance(kind, str) else _short(kind)


def _unsupported(ctx: _Context, item: _Feature, role: str, expected: str) -> FieldError:
    problem = f"a {role} must be {expected}, got {_geometry_type(item)}"
    return ctx.error(item.where, problem)


def _parse_roleless(ctx: _Context, items: list[_Feature]) -> _Parsed:
    """Without roles the file must be just the area to cover: a single Polygon feature."""
    polygons = [item for item in items if _geometry_type(item) == "Polygon"]
    if not polygons:
        raise ctx.error("", "no geofence: no feature has properties.role and none is a Polygon")
    if len(polygons) > 1:
        raise ctx.error(
            polygons[1].where,
            f"more than one geofence: {polygons[0].where} is a Polygon too and no feature "
            'has properties.role; mark the area to cover with role "geofence"',
        )
    for item in items:
        if item is not polygons[0]:
            raise ctx.error(item.where, _missing_role_problem())
    return _Parsed(ctx, [_geofence_area(ctx, polygons[0])], [], None, "")


def _geofence_area(ctx: _Context, item: _Feature) -> _Area:
    """Read the fence: its exterior, and its holes kept apart to become no-fly areas."""
    coordinates = _fence_coordinates(ctx, item)
    rings = _polygon_rings(ctx, item.where, coordinates)
    holes = tuple(Polygon(ring.points) for ring in rings[1:])
    return _Area(item.where, Polygon(rings[0].points), holes)


def _fence_coordinates(ctx: _Context, item: _Feature) -> Any:
    """Take a Polygon's coordinates, or a one-part MultiPolygon's (GIS tools export those)."""
    kind = _geometry_type(item)
    coordinates = item.geometry.get("coordinates")
    if kind == "Polygon":
        return coordinates
    if kind == "MultiPolygon" and isinstance(coordinates, list) and len(coordinates) == 1:
        return coordinates[0]
    if kind == "MultiPolygon":
        count = len(coordinates) if isinstance(coordinates, list) else 0
        problem = f"a geofence must be one Polygon, got a MultiPolygon of {count} parts"
        raise ctx.error(item.where, problem)
    raise _unsupported(ctx, item, "geofence", "a Polygon")


def _nofly_areas(ctx: _Context, item: _Feature) -> list[_Area]:
    """Each part of a no-fly Polygon/MultiPolygon as its own area."""
    kind = _geometry_type(item)
    coordinates = item.geometry.get("coordinates")
    if kind == "Polygon":
        rings = _polygon_rings(ctx, item.where, coordinates)
        return [_Area(item.where, _solid_polygon(ctx, item.where, rings))]
    if kind != "MultiPolygon":
        raise _unsupported(ctx, item, "no-fly zone", "a Polygon or MultiPolygon")
    if not isinstance(coordinates, list) or not coordinates:
        problem = f"expected MultiPolygon coordinates, got {_short(coordinates)}"
        raise ctx.error(item.where, problem)
    areas = []
    for part, part_coordinates in enumerate(coordinates):
        where = f"{item.where}, part {part}"
        rings = _polygon_rings(ctx, where, part_coordinates)
        areas.append(_Area(where, _solid_polygon(ctx, where, rings)))
    return areas


def _home_point(ctx: _Context, item: _Feature) -> _Home:
    if _geometry_type(item) != "Point":
        raise _unsupported(ctx, item, "home", "a Point")
    lon, lat, alt = _position(ctx, item.where, item.geometry.get("coordinates"))
    return _Home(item.where, lon, lat, alt)


# -- KML / KMZ ------------------------------------------------------------------------------


def _parse_kml(ctx: _Context, placemarks: list[kml.Placemark]) -> _Parsed:
    """Placemarks as GeoJSON features (roles from names or ExtendedData, or, without any,
    from the polygons' sizes), read with the GeoJSON rules; points and lines without a
    role are left out and said so."""
    features: list[dict[str, Any]] = []
    places: list[str] = []
    if any(p.role for p in placemarks):
        for placemark in placemarks:
            geometry = _kml_geometry(placemark, placemark.role)
            if geometry is not None:
                features.append({"type": "Feature", "geometry": geometry,
                                 "properties": {"role": placemark.role}})
                places.append(placemark.where)
    else:
        features, places = _kml_by_size(ctx, placemarks)
        if not features:
            raise ctx.error("", "no geofence: the KML holds no polygon")
    parsed = _parse_geojson(ctx, {"type": "FeatureCollection", "features": features}, places)
    hint = 'no geofence: no Placemark is named or has the ExtendedData role "geofence"'
    return _Parsed(ctx, parsed.fences, parsed.nofly, parsed.home, hint, _kml_notes(placemarks))


def _kml_geometry(placemark: kml.Placemark, role: str | None) -> dict[str, Any] | None:
    """The placemark's geometry for its role: its polygons (a MultiPolygon if several), a
    home's point; None for what is left out (points and lines without a role). A role on
    the wrong kind of geometry is passed on, for the GeoJSON rules to refuse by name."""
    polygons = [g.coordinates for g in placemark.geometries if g.kind == "Polygon"]
    points = [g.coordinates for g in placemark.geometries if g.kind == "Point"]
    lines = [g.coordinates for g in placemark.geometries if g.kind == "LineString"]
    if polygons and not (role == "home" and points):
        if len(polygons) == 1:
            return {"type": "Polygon", "coordinates": polygons[0]}
        return {"type": "MultiPolygon", "coordinates": polygons}
    if role is None:
        return None
    if points:
        return ({"type": "Point", "coordinates": points[0]} if len(points) == 1 else
                {"type": "MultiPoint", "coordinates": points})
    return {"type": "LineString", "coordinates": lines[0]} if lines else None


def _kml_by_size(ctx: _Context, placemarks: list[kml.Placemark]
                 ) -> tuple[list[dict[str, Any]], list[str]]:
    """Without roles: the largest polygon is the geofence, the polygons inside it no-fly
    zones; one that crosses it or lies outside it could be either, and is refused."""
    found = [(p, g.coordinates) for p in placemarks for g in p.geometries if g.kind == "Polygon"]
    if not found:
        return [], []
    shapes = [Polygon(_polygon_rings(ctx, p.where, rings)[0].points) for p, rings in found]
    frame = frame_centred_on(unary_union(shapes).envelope)
    areas = [frame.geometry_to_local(shape).area for shape in shapes]
    largest = int(np.argmax(areas))
    fence, fence_where = shapes[largest], found[largest][0].where
    features, places = [], []
    for k, ((placemark, rings), shape) in enumerate(zip(found, shapes, strict=True)):
        role = "geofence" if k == largest else "nofly"
        if k != largest and not fence.contains(shape):
            how = "crosses" if fence.intersects(shape) else "lies outside"
            raise ctx.error(placemark.where, (
                f"a polygon without a role that {how} the geofence ({fence_where}, the largest "
                "polygon) could be either; name it (or give it the ExtendedData role) "
                "geofence or nofly"))
        features.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": rings},
                         "properties": {"role": role}})
        places.append(placemark.where)
    return features, places


def _kml_notes(placemarks: list[kml.Placemark]) -> tuple[str, ...]:
    """Say what was left out: points not named home, lines."""
    points = sum(1 for p in placemarks if p.role is None
                 for g in p.geometries if g.kind == "Point")
    lines = sum(1 for p in placemarks if p.role is None
                for g in p.geometries if g.kind == "LineString")
    notes = []
    if points:
        notes.append(f"left out {points} point(s) not named home (QGroundControl's KML export "
                     "writes one per waypoint); name the take-off point home to use it")
    if lines:
        notes.append(f"left out {lines} line(s) (a flight path is not part of a field)")
    return tuple(notes)


# -- QGroundControl .plan ---------------------------------------------------------------------


def _parse_plan(ctx: _Context, document: dict[str, Any]) -> _Parsed:
    """Fence areas, no-fly areas and home from a plan's geoFence and mission sections."""
    fence = document.get("geoFence")
    fences: list[_Area] = []
    nofly: list[_Area] = []
    if isinstance(fence, dict) and fence.get("version", 1) != 1:
        _check_plan_fence_version(ctx, fence)
        for inclusion, area in _plan_polygons(ctx, fence) + _plan_circles(ctx, fence):
            (fences if inclusion else nofly).append(area)
    mission = document.get("mission")
    home_value = mission.get("plannedHomePosition") if isinstance(mission, dict) else None
    home = None
    if home_value is not None:
        lon, lat, alt = _position(ctx, "mission.plannedHomePosition", home_value)
        home = _Home("mission.plannedHomePosition", lon, lat, alt)
    areas = _plan_survey_areas(ctx, mission) if isinstance(mission, dict) else []
    notes: tuple[str, ...] = ()
    if areas and fences:
        notes = (f"the plan's inclusion fence ({fences[0].where}) is the geofence; "
                 f"{_listed(a.where for a in areas)} {_are(areas)} not used",)
    elif areas:
        fences = areas
        notes = (f"the geofence is {_listed(a.where for a in areas)}",)
    hint = ("no geofence: the plan's geoFence has no inclusion polygon or circle and its "
            "mission no Survey or Corridor Scan")
    return _Parsed(ctx, fences, nofly, home, hint, notes)


def _listed(names: Any) -> str:
    return ", ".join(names)


def _are(items: list[Any]) -> str:
    return "is" if len(items) == 1 else "are"


def _plan_survey_areas(ctx: _Context, mission: dict[str, Any]) -> list[_Area]:
    """The areas of a plan's Survey items (their polygon) and Corridor Scans (their polyline
    widened by ``CorridorWidth``, half on each side, square ends and mitred corners, as
    QGroundControl draws it)."""
    items = mission.get("items")
    areas = []
    for index, item in enumerate(items if isinstance(items, list) else []):
        if not isinstance(item, dict) or item.get("type") != "ComplexItem":
            continue
        kind = item.get("complexItemType")
        if kind == "survey":
            where = f"the Survey area of mission item {index}"
            areas.append(_Area(where, Polygon(_ring(ctx, where, item.get("polygon")).points)))
        elif kind == "CorridorScan":
            where = f"the Corridor Scan of mission item {index}"
            areas.append(_Area(where, _corridor(ctx, where, item)))
    return areas


def _corridor(ctx: _Context, where: str, item: dict[str, Any]) -> Polygon:
    """A Corridor Scan's area: its polyline buffered by half its width in local metres."""
    width = item.get("CorridorWidth")
    if not _is_number(width) or width <= 0:
        raise ctx.error(where, f"CorridorWidth must be a positive number of metres, got "
                               f"{_short(width)}")
    line = item.get("polyline")
    if not isinstance(line, list) or len(line) < 2:
        raise ctx.error(where, "expected a polyline of at least 2 [lat, lon] positions")
    points = [_position(ctx, f"{where}, vertex {k}", value)[:2] for k, value in enumerate(line)]
    path = shapely.LineString(points)
    if path.length == 0:
        raise ctx.error(where, "the polyline has no length")
    frame = frame_centred_on(path)
    area = frame.geometry_to_local(path).buffer(float(width) / 2.0, cap_style="flat",
                                                join_style="mitre")
    return orient(Polygon(frame.geometry_to_geo(area).exterior), 1.0)


def _check_plan_fence_version(ctx: _Context, fence: dict[str, Any]) -> None:
    """QGroundControl itself ignores version 1 fences and reads only version 2."""
    if fence.get("version") != 2:
        problem = f"geoFence version {_short(fence.get('version'))} is not supported (only 2)"
        raise ctx.error("", problem)


def _plan_entries(ctx: _Context, fence: dict[str, Any], key: str, label: str) -> list[Any]:
    entries = fence.get(key, [])
    if not isinstance(entries, list):
        raise ctx.error(f"geoFence {key}", f"expected an array, got {_short(entries)}")
    for index, entry in enumerate(entries):
        where = f"geoFence {label} {index}"
        if not isinstance(entry, dict) or not isinstance(entry.get("inclusion"), bool):
            raise ctx.error(where, 'expected an object with a boolean "inclusion"')
    return entries


def _plan_polygons(ctx: _Context, fence: dict[str, Any]) -> list[tuple[bool, _Area]]:
    areas = []
    for index, entry in enumerate(_plan_entries(ctx, fence, "polygons", "polygon")):
        where = f"geoFence polygon {index}"
        ring = _ring(ctx, where, entry.get("polygon"))
        areas.append((entry["inclusion"], _Area(where, Polygon(ring.points))))
    return areas


def _plan_circles(ctx: _Context, fence: dict[str, Any]) -> list[tuple[bool, _Area]]:
    areas = []
    for index, entry in enumerate(_plan_entries(ctx, fence, "circles", "circle")):
        where = f"geoFence circle {index}"
        circle = entry.get("circle")
        if not isinstance(circle, dict):
            raise ctx.error(where, 'expected a "circle" object with "center" and "radius"')
        lon, lat, _ = _position(ctx, f"{where}, center", circle.get("center"))
        radius = circle.get("radius")
        if not _is_number(radius) or radius <= 0:
            raise ctx.error(where, f"radius must be a positive number of metres, got {radius!r}")
        polygon = circle_polygon(lon, lat, float(radius), inside=entry["inclusion"])
        areas.append((entry["inclusion"], _Area(where, polygon)))
    return areas


def circle_polygon(lon: float, lat: float, radius_m: float, *, inside: bool) -> Polygon:
    """Approximate a circle by a lon/lat polygon, inscribed (``inside``) or circumscribed.

    An inclusion circle must not grow (the vehicle would be sent past the real fence) and an
    exclusion circle must not shrink, so the polygon's vertices sit on a circle of radius
    ``r - slack`` (inscribed), or its edges are tangent to one of radius ``r + slack``
    (circumscribed, vertices at ``(r + slack) / cos(pi / n)``). The number of segments keeps
    the gap to the true circle within about 25 cm.
    """
    quad_segments = _circle_quad_segments(radius_m)
    segments = 4 * quad_segments
    if inside:
        vertex_radius = radius_m - _CIRCLE_SLACK_M
    else:
        vertex_radius = (radius_m + _CIRCLE_SLACK_M) / math.cos(math.pi / segments)
    frame = LocalFrame(lon0=lon, lat0=lat)
    local = Point(0.0, 0.0).buffer(vertex_radius, quad_segs=quad_segments)
    return frame.geometry_to_geo(local)


def _circle_quad_segments(radius_m: float) -> int:
    """Segments per quarter circle for a chord gap of ``_CIRCLE_CHORD_TOLERANCE_M``."""
    low, high = _CIRCLE_QUAD_SEGMENTS
    if radius_m <= _CIRCLE_CHORD_TOLERANCE_M:
        return low
    segments = math.pi / math.acos(1.0 - _CIRCLE_CHORD_TOLERANCE_M / radius_m)
    return min(high, max(low, math.ceil(segments / 4.0)))


# -- whole-field checks -------------------------------------------------------------------


def _checked_field(parsed: _Parsed) -> Field:
    """Run the checks that need the whole field, then build the Field."""
    ctx = parsed.context
    fence_area = _single_fence(parsed)
    frame = _check_fence_extent(ctx, fence_area)
    _check_swapped(ctx, fence_area, parsed.nofly, parsed.home)
    fence = fence_area.polygon
    holes = [
        _Area(f"{fence_area.where}, hole {k}", hole) for k, hole in enumerate(fence_area.holes)
    ]
    nofly = parsed.nofly + holes
    _check_free_area(ctx, frame, fence_area, nofly)
    if parsed.home is not None:
        _check_home(ctx, frame, fence_area, nofly, parsed.home)
    home = parsed.home
    return Field(
        source=ctx.source,
        geofence=orient(fence, 1.0),
        nofly=tuple(orient(area.polygon, 1.0) for area in nofly),
        home=(home.lon, home.lat) if home is not None else None,
        home_alt_amsl_m=home.alt if home is not None else None,
        notes=parsed.notes,
    )


def _single_fence(parsed: _Parsed) -> _Area:
    if not parsed.fences:
        raise parsed.context.error("", parsed.no_fence_hint)
    if len(parsed.fences) > 1:
        first, second = parsed.fences[0], parsed.fences[1]
        problem = f"more than one geofence (the first is {first.where}); exactly one is needed"
        raise parsed.context.error(second.where, problem)
    return parsed.fences[0]


def _check_fence_extent(ctx: _Context, fence: _Area) -> LocalFrame:
    """Refuse fences across the antimeridian and fences larger than MAX_FENCE_SIZE_M;
    returns the local frame centred on the fence that the later checks measure in."""
    min_lon, _, max_lon, _ = fence.polygon.bounds
    if max_lon - min_lon > 180.0:
        problem = "geofence spans more than 180° of longitude (the antimeridian is not supported)"
        raise ctx.error(fence.where, problem)
    frame = frame_centred_on(fence.polygon)
    hull = frame.geometry_to_local(fence.polygon.convex_hull)
    size_m = _diameter(np.asarray(hull.exterior.coords)[:-1])
    if size_m > MAX_FENCE_SIZE_M:
        problem = (
            f"geofence is {size_m / 1000.0:.1f} km across, larger than the "
            f"{MAX_FENCE_SIZE_M / 1000.0:.0f} km limit (a coordinate typo?)"
        )
        raise ctx.error(fence.where, problem)
    return frame


def _diameter(points: np.ndarray, block: int = 256) -> float:
    """Largest distance between two points, a block of rows at a time so memory stays O(n)."""
    starts = range(0, len(points), block)
    return max(float(np.hypot(points[i:i + block, None, 0] - points[None, :, 0],
                              points[i:i + block, None, 1] - points[None, :, 1]).max())
               for i in starts)


def _swapped(geometry: BaseGeometry) -> BaseGeometry:
    return shapely.transform(geometry, lambda xy: xy[:, ::-1])


def _check_swapped(ctx: _Context, fence: _Area, nofly: list[_Area], home: _Home | None) -> None:
    """Run the field-level swap test of the module docstring (heuristic 2)."""
    others = [(area.where, area.polygon) for area in nofly]
    if home is not None:
        others.append((home.where, Point(home.lon, home.lat)))
    if not others:
        return
    outline = fence.polygon
    suspects = [
        where
        for where, geometry in others
        if not outline.intersects(geometry) and outline.intersects(_swapped(geometry))
    ]
    if not suspects:
        return
    if len(suspects) == len(others) >= 2:
        problem = (
            f"the geofence looks lat/lon swapped: none of the {len(others)} no-fly zones/home "
            f"touch it, all do with its coordinates exchanged ({ctx.format_name} stores "
            f"{ctx.order})"
        )
        raise ctx.error(fence.where, problem)
    blame = "it (or the geofence)" if len(others) == 1 else "it"
    problem = (
        f"{blame} looks lat/lon swapped: it lies outside the geofence but inside it with its "
        f"coordinates exchanged ({ctx.format_name} stores {ctx.order})"
    )
    raise ctx.error(suspects[0], problem)


def _check_free_area(ctx: _Context, frame: LocalFrame, fence: _Area, nofly: list[_Area]) -> None:
    """Refuse a field whose no-fly zones leave nothing of the fence to patrol."""
    if not nofly:
        return
    fence_local = frame.geometry_to_local(fence.polygon)
    zones_local = [frame.geometry_to_local(area.polygon) for area in nofly]
    free = fence_local.difference(unary_union(zones_local))
    if free.area >= _MIN_FREE_AREA_M2:
        return
    for area, zone in zip(nofly, zones_local, strict=True):
        if zone.covers(fence_local):
            raise ctx.error(area.where, "no free area: this no-fly zone covers the whole geofence")
    raise ctx.error(fence.where, "no free area: the no-fly zones together cover the geofence")


def _check_home(
    ctx: _Context, frame: LocalFrame, fence_area: _Area, nofly: list[_Area], home: _Home
) -> None:
    """Home must lie strictly inside the free area: take-off and return happen there."""
    fence = fence_area.polygon
    point = Point(home.lon, home.lat)
    at = f"home ({home.lon:.7f}, {home.lat:.7f})"
    if not fence.contains(point):
        distance_m = frame.geometry_to_local(point).distance(frame.geometry_to_local(fence))
        if fence_area.where.startswith("the "):  # a Survey or Corridor Scan area
            raise ctx.error(home.where, f"{at} is {distance_m:.0f} m outside the geofence, "
                                        f"{fence_area.where}; move the planned home into it, "
                                        "or draw an inclusion fence around both")
        raise ctx.error(home.where, f"{at} is outside the geofence ({distance_m:.0f} m from it)")
    for area in nofly:
        if area.polygon.intersects(point):
            raise ctx.error(home.where, f"{at} is inside the no-fly zone {area.where}")
