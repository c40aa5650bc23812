"""One sortie's flown path as GeoJSON, for GIS tools and map previews.

The file is a FeatureCollection with a single Feature: a LineString in [lon, lat] order
(RFC 7946) through the places the vehicle flies, in order: take-off at home, every
positional mission item, and home again when the sortie ends with a return to launch
(a landing at home is itself a positional item; a loiter ends where it is). Its properties
are ``sortie`` (number), ``length_m`` (path length as planned), ``flight_time_s`` (the
firmware's flight model, arming to disarming) and ``items`` (mission items uploaded, so the
track can be matched with the vehicle's item count).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from chaosmission.core.atomic import atomic_write_text
from chaosmission.core.errors import FieldError
from chaosmission.core.items import (
    MAV,
    MissionBundle,
    degrees_to_e7,
    is_ardupilot_home,
    mission_positions,
)


@dataclass(frozen=True)
class SortieTrack:
    """What a sortie GeoJSON holds: positions as (lat, lon) degrees, and its properties."""

    positions: tuple[tuple[float, float], ...]
    sortie: int
    length_m: float
    flight_time_s: float
    items: int


def sortie_path(bundle: MissionBundle) -> tuple[tuple[float, float], ...]:
    """Return the (lat, lon) points the sortie flies through, from home to its end."""
    home = (degrees_to_e7(bundle.home[0]) / 1e7, degrees_to_e7(bundle.home[1]) / 1e7)
    points = list(mission_positions(bundle.mission))
    flown = [item for item in bundle.mission if not is_ardupilot_home(item)]
    if not flown or flown[0].command != MAV.MAV_CMD_NAV_TAKEOFF:
        points.insert(0, home)
    if bundle.mission and bundle.mission[-1].command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        points.append(home)
    return tuple(points)


def write_sortie_geojson(
    bundle: MissionBundle, path: str | os.PathLike[str], sortie: int, length_m: float,
    flight_time_s: float, coverage_added: float, coverage_after: float,
) -> Path:
    """Write sortie ``sortie``'s path (``length_m`` long, ``flight_time_s`` in the air) as
    GeoJSON, atomically, with what it adds to the coverage of what the camera can reach (R)
    and the coverage after it, as fractions of R: the figures report.json gives the sortie."""
    for name, value in (("length", length_m), ("flight time", flight_time_s),
                        ("coverage added", coverage_added), ("coverage after", coverage_after)):
        if not math.isfinite(value):
            raise FieldError(f"{path}: sortie {sortie} {name} {value} is not a finite number")
    feature = {
        "type": "Feature",
        "geometry": {
            "type": "LineString",
            "coordinates": [[lon, lat] for lat, lon in sortie_path(bundle)],
        },
        "properties": {"sortie": sortie, "length_m": length_m,
                       "flight_time_s": round(flight_time_s, 1), "items": len(bundle.mission),
                       "coverage_added": coverage_added, "coverage_after": coverage_after},
    }
    collection = {"type": "FeatureCollection", "features": [feature]}
    return atomic_write_text(path, json.dumps(collection, indent=1, allow_nan=False) + "\n")


def read_sortie_geojson(path: str | os.PathLike[str]) -> SortieTrack:
    """Read a file written by :func:`write_sortie_geojson` back into a :class:`SortieTrack`."""
    where = str(path)
    root = _load(path)
    features = root.get("features") if root.get("type") == "FeatureCollection" else None
    if not isinstance(features, list) or len(features) != 1:
        raise FieldError(f"{where}: not a FeatureCollection with one sortie feature")
    feature = features[0]
    geometry = feature.get("geometry") if isinstance(feature, dict) else None
    if not isinstance(geometry, dict) or geometry.get("type") != "LineString":
        raise FieldError(f"{where}: feature 0 has no LineString geometry")
    properties = feature.get("properties")
    if not isinstance(properties, dict):
        raise FieldError(f"{where}: feature 0 has no properties")
    return SortieTrack(
        positions=_positions(geometry.get("coordinates"), where),
        sortie=_integer(properties, "sortie", where),
        length_m=_number(properties, "length_m", where),
        flight_time_s=_number(properties, "flight_time_s", where),
        items=_integer(properties, "items", where),
    )


def _load(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse the file as a JSON object, as a FieldError if it is missing or not one."""
    try:
        root = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise FieldError(f"{path}: cannot read GeoJSON ({exc.strerror or exc})") from exc
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FieldError(f"{path}: not a JSON text ({exc})") from exc
    if not isinstance(root, dict):
        raise FieldError(f"{path}: top level is not a JSON object")
    return root


def _positions(coordinates: Any, where: str) -> tuple[tuple[float, float], ...]:
    """LineString [lon, lat] positions as (lat, lon) tuples."""
    if not isinstance(coordinates, list):
        raise FieldError(f"{where}: feature 0 coordinates are not a list")
    positions = []
    for index, position in enumerate(coordinates):
        if not (
            isinstance(position, list)
            and len(position) >= 2
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in position)
        ):
            raise FieldError(f"{where}: feature 0 vertex {index} is not [lon, lat]")
        positions.append((float(position[1]), float(position[0])))
    return tuple(positions)


def _integer(properties: dict[str, Any], key: str, where: str) -> int:
    """An integer property."""
    value = properties.get(key)
    if not isinstance(value, int) or isinstance(value, bool):
        raise FieldError(f"{where}: feature 0 property {key!r} is not an integer")
    return value


def _number(properties: dict[str, Any], key: str, where: str) -> float:
    """A numeric property."""
    value = properties.get(key)
    if not isinstance(value, int | float) or isinstance(value, bool):
        raise FieldError(f"{where}: feature 0 property {key!r} is not a number")
    return float(value)
