"""KML and KMZ files (Google Earth, QGroundControl's KML export, GIS tools) as placemarks.

Only what a field needs is read: each Placemark's name, its role (ExtendedData ``Data`` or
``SimpleData`` named ``role``), and its Polygons (outer and inner boundaries), Points and
LineStrings, also inside MultiGeometry, in document order. Coordinates stay as written, in
KML's own ``lon,lat[,alt]`` order, so that :mod:`chaosmission.field.reader` checks them with
the very rules and messages it applies to GeoJSON (a value that is not a number is kept as
text and refused there, with its vertex). A KMZ is a zip holding one KML (``doc.kml`` by
convention, else the first ``.kml`` at the top).

The standard library's ElementTree reads this: the subset is six elements and a text
format, and the places an error must name (Placemark, ring, vertex) are the raw elements
themselves, which a KML object model (fastkml 1.x, which also brings pygeoif and arrow)
turns into geometries before they could be named. Its expat (2.4.1 and later) is not open
to entity expansion attacks and never fetches external entities; a document type
declaration, which KML never needs, is refused all the same.
"""

from __future__ import annotations

import io
import re
import zipfile
from dataclasses import dataclass, field
from xml.etree import ElementTree

from chaosmission.core.errors import FieldError

#: Placemark names that give a role, as the GeoJSON ``role`` values do (compared without
#: case, spaces, hyphens and underscores: "No-fly", "no_fly" and "NOFLY" are all nofly).
NAME_ROLES = ("geofence", "nofly", "home")
MAX_KMZ_KML_BYTES = 64 * 1024 * 1024
ZIP_MAGIC = b"PK\x03\x04"


@dataclass(frozen=True)
class Geometry:
    """One geometry of a placemark: ``kind`` Polygon (rings), Point (a position) or
    LineString (positions); positions are lists ``[lon, lat(, alt)]`` of floats, or of
    the text as written where a value is not a number."""

    kind: str
    coordinates: list


@dataclass(frozen=True)
class Placemark:
    """A Placemark's index (0-based, in document order), name, role and geometries."""

    index: int
    name: str | None
    role: str | None
    geometries: list[Geometry] = field(default_factory=list)

    @property
    def where(self) -> str:
        """The placemark as an error message names it."""
        return f"Placemark {self.index}" + (f' ("{self.name}")' if self.name else "")


def is_kmz(data: bytes) -> bool:
    """Whether the bytes are a zip archive (a KMZ)."""
    return data.startswith(ZIP_MAGIC)


def is_kml(data: bytes) -> bool:
    """Whether the bytes look like an XML document with a ``kml`` element."""
    head = data[:4096].lstrip(b"\xef\xbb\xbf \t\r\n")
    return head.startswith(b"<") and re.search(rb"<(\w+:)?kml[\s>/]", data[:65536]) is not None


def read_placemarks(source: str, data: bytes) -> list[Placemark]:
    """Every Placemark of a KML or KMZ file's bytes; a FieldError naming the file if the
    bytes are neither."""
    if is_kmz(data):
        data = _kml_in_kmz(source, data)
    if re.search(rb"<!DOCTYPE|<!ENTITY", data[:65536]):
        raise FieldError(f"{source}: not read: a KML file has no document type declaration "
                         "(<!DOCTYPE or <!ENTITY)")
    try:
        root = ElementTree.fromstring(data)
    except ElementTree.ParseError as exc:
        line, column = exc.position
        raise FieldError(f"{source}: not KML: XML error at line {line}, column {column + 1}"
                         ) from None
    if _local(root.tag) != "kml":
        raise FieldError(f"{source}: not KML: the top element is <{_local(root.tag)}>, "
                         "expected <kml>")
    return [_placemark(index, element)
            for index, element in enumerate(e for e in root.iter() if _local(e.tag) == "Placemark")]


def _kml_in_kmz(source: str, data: bytes) -> bytes:
    """The KML a KMZ carries: doc.kml, else the first .kml at the top of the archive."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            names = [n for n in archive.namelist() if n.lower().endswith(".kml")]
            top = [n for n in names if "/" not in n]
            chosen = next((n for n in top if n.lower() == "doc.kml"), (top or names or [None])[0])
            if chosen is None:
                raise FieldError(f"{source}: a KMZ without a .kml file inside")
            if archive.getinfo(chosen).file_size > MAX_KMZ_KML_BYTES:
                raise FieldError(f"{source}: {chosen} inside the KMZ is larger than "
                                 f"{MAX_KMZ_KML_BYTES // 2 ** 20} MiB")
            return archive.read(chosen)
    except zipfile.BadZipFile as exc:
        raise FieldError(f"{source}: not a KMZ: {exc}") from None


def _local(tag: str) -> str:
    """An element's name without its namespace (KML 2.2, 2.1, Google's gx, or none)."""
    return tag.rsplit("}", 1)[-1]


def _children(element: ElementTree.Element, name: str) -> list[ElementTree.Element]:
    return [child for child in element if _local(child.tag) == name]


def _text(element: ElementTree.Element | None) -> str | None:
    if element is None or element.text is None:
        return None
    return element.text.strip() or None


def _placemark(index: int, element: ElementTree.Element) -> Placemark:
    names = _children(element, "name")
    name = _text(names[0]) if names else None
    role = _extended_role(element)
    if role is None and name is not None:
        normalized = re.sub(r"[\s_-]+", "", name).lower()
        role = normalized if normalized in NAME_ROLES else None
    geometries: list[Geometry] = []
    for child in element:
        geometries += _geometries(child)
    return Placemark(index, name, role, geometries)


def _extended_role(element: ElementTree.Element) -> str | None:
    """``role`` from ExtendedData: <Data name="role"><value> or <SimpleData name="role">."""
    for data in _children(element, "ExtendedData"):
        for item in data.iter():
            if item.get("name", "").strip().lower() != "role":
                continue
            if _local(item.tag) == "Data":
                values = [v for v in item if _local(v.tag) == "value"]
                return _text(values[0]) if values else None
            if _local(item.tag) == "SimpleData":
                return _text(item)
    return None


def _geometries(element: ElementTree.Element) -> list[Geometry]:
    kind = _local(element.tag)
    if kind == "MultiGeometry":
        return [g for child in element for g in _geometries(child)]
    if kind == "Polygon":
        rings = []
        for boundary in ("outerBoundaryIs", "innerBoundaryIs"):
            for part in _children(element, boundary):
                for ring in _children(part, "LinearRing"):
                    rings.append(_coordinates(ring))
        return [Geometry("Polygon", rings)]
    if kind == "Point":
        positions = _coordinates(element)
        return [Geometry("Point", positions[0] if len(positions) == 1 else positions)]
    if kind in ("LineString", "LinearRing"):
        return [Geometry("LineString", _coordinates(element))]
    return []


def _coordinates(element: ElementTree.Element) -> list:
    """The positions of an element's <coordinates>: "lon,lat[,alt]" tuples apart by blanks."""
    found = _children(element, "coordinates")
    text = _text(found[0]) if found else None
    if text is None:
        return []
    return [[_number(value) for value in chunk.split(",")] for chunk in text.split()]


def _number(text: str) -> float | str:
    try:
        return float(text)
    except ValueError:
        return text
