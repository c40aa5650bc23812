"""Field input: the area to patrol, its no-fly zones and home, as read from a file.

(Interface only; the reader is being written.)
"""

from __future__ import annotations

from dataclasses import dataclass

from shapely.geometry import Polygon

from chaosmission.errors import FieldError

__all__ = ["Field", "FieldError", "load_field"]


@dataclass(frozen=True)
class Field:
    """A field in WGS84 lon/lat degrees, as the user gave it (no margins applied)."""

    source: str
    geofence: Polygon
    nofly: tuple[Polygon, ...]
    home: tuple[float, float] | None = None
    home_alt_amsl_m: float | None = None


def load_field(path: str) -> Field:
    """Read a GeoJSON FeatureCollection or a QGroundControl .plan file."""
    raise NotImplementedError
