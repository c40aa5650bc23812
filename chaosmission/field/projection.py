"""Local metric frame centred on the field.

Planning happens in metres. A fixed UTM zone would distort fields near a zone edge and
break across one, so each field gets its own azimuthal equidistant projection centred on
the field's bounding-box centre: distances from the centre are exact and the scale error
stays far below 0.01 % within 20 km. The pyproj transformers are built once, here, with
``always_xy=True`` so that (lon, lat) order can never be swapped silently.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import shapely
from pyproj import CRS, Transformer
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry


@functools.lru_cache(maxsize=64)
def _transformers(lon0: float, lat0: float) -> tuple[Transformer, Transformer]:
    """The frame's projection both ways. Building a transformer pair takes 20-40 ms, and
    fitting a fence to a vehicle builds frames on the same centre dozens of times."""
    local = CRS.from_proj4(
        f"+proj=aeqd +lat_0={lat0!r} +lon_0={lon0!r} +x_0=0 +y_0=0 +ellps=WGS84 +units=m "
        "+no_defs"
    )
    wgs84 = CRS.from_epsg(4326)
    return (Transformer.from_crs(wgs84, local, always_xy=True),
            Transformer.from_crs(local, wgs84, always_xy=True))


@dataclass(frozen=True)
class LocalFrame:
    """An azimuthal equidistant frame: x east, y north, metres, origin at (lon0, lat0)."""

    lon0: float
    lat0: float
    _forward: Transformer = field(init=False, repr=False, compare=False)
    _inverse: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        forward, inverse = _transformers(self.lon0, self.lat0)
        object.__setattr__(self, "_forward", forward)
        object.__setattr__(self, "_inverse", inverse)

    def to_local(self, lon: np.ndarray, lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project longitudes/latitudes (degrees) to local metres."""
        x, y = self._forward.transform(np.asarray(lon, float), np.asarray(lat, float))
        return np.asarray(x), np.asarray(y)

    def to_geo(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unproject local metres to (lon, lat) degrees."""
        lon, lat = self._inverse.transform(np.asarray(x, float), np.asarray(y, float))
        return np.asarray(lon), np.asarray(lat)

    def geometry_to_local(self, geom: BaseGeometry) -> BaseGeometry:
        """Project a lon/lat shapely geometry to the local frame."""
        return shapely.transform(
            geom, lambda xy: np.column_stack(self.to_local(xy[:, 0], xy[:, 1])))

    def geometry_to_geo(self, geom: BaseGeometry) -> BaseGeometry:
        """Unproject a local-frame shapely geometry to lon/lat."""
        return shapely.transform(geom, lambda xy: np.column_stack(self.to_geo(xy[:, 0], xy[:, 1])))


def latitude_text(lat: float, decimals: int = 5) -> str:
    """A latitude as every output writes it, ``47.39347 N``: the hemisphere as a letter, so
    that a sign lost on the way cannot move the field to the other side of the equator."""
    return f"{abs(lat):.{decimals}f} {'N' if lat >= 0 else 'S'}"


def longitude_text(lon: float, decimals: int = 5) -> str:
    """A longitude as every output writes it, ``8.54803 E`` (see :func:`latitude_text`)."""
    return f"{abs(lon):.{decimals}f} {'E' if lon >= 0 else 'W'}"


def frame_centred_on(geom_lonlat: BaseGeometry) -> LocalFrame:
    """The local frame centred on the bounding-box centre of a lon/lat geometry."""
    minx, miny, maxx, maxy = geom_lonlat.bounds
    return LocalFrame(lon0=(minx + maxx) / 2.0, lat0=(miny + maxy) / 2.0)


@dataclass(frozen=True)
class LocalField:
    """A field in the local metric frame: what every later planning stage works on."""

    frame: LocalFrame
    geofence: Polygon
    nofly: tuple[Polygon, ...]
    home: tuple[float, float] | None = None


def project_field(fence: Polygon, nofly: tuple[Polygon, ...],
                  home: tuple[float, float] | None, frame: LocalFrame | None = None) -> LocalField:
    """Project a lon/lat geofence, its no-fly zones and home (lon, lat) to a local frame.

    The frame defaults to one centred on the geofence.
    """
    frame = frame or frame_centred_on(fence)
    local_home = None
    if home is not None:
        hx, hy = frame.to_local(np.array([home[0]]), np.array([home[1]]))
        local_home = (float(hx[0]), float(hy[0]))
    return LocalField(
        frame=frame,
        geofence=frame.geometry_to_local(fence),
        nofly=tuple(frame.geometry_to_local(p) for p in nofly),
        home=local_home,
    )
