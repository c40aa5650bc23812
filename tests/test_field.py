"""Field input: what load_field accepts, what it returns, and how it refuses bad files."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pyproj import Geod
from shapely.geometry import Point, Polygon
from shapely.ops import unary_union

from chaosmission.core.errors import ChaosmissionError, FieldError
from chaosmission.field.projection import LocalFrame, frame_centred_on
from chaosmission.field.reader import Field, circle_polygon, load_field

REPO = Path(__file__).resolve().parents[1]
SAMPLES = Path(__file__).resolve().parents[2] / "shared" / "samples"
GEOD = Geod(ellps="WGS84")

# A ~300 m x 330 m square near Zurich, [lon, lat], counter-clockwise, closed.
FENCE = [[8.540, 47.390], [8.544, 47.390], [8.544, 47.393], [8.540, 47.393], [8.540, 47.390]]
POND = [[8.541, 47.391], [8.542, 47.391], [8.542, 47.392], [8.541, 47.392]]
HOME = [8.5405, 47.3905]

# Planner's default margins (fence shrunk, no-fly zones grown) and the clearance required of
# an example's home point beyond them.
FENCE_MARGIN_M, NOFLY_MARGIN_M, HOME_CLEARANCE_M = 5.0, 10.0, 15.0


def feature(role: str | None, kind: str, coordinates: Any, name: str | None = None) -> dict:
    properties: dict[str, Any] = {}
    if role is not None:
        properties["role"] = role
    if name is not None:
        properties["name"] = name
    geometry = {"type": kind, "coordinates": coordinates}
    return {"type": "Feature", "properties": properties, "geometry": geometry}


def collection(*features: dict) -> dict:
    return {"type": "FeatureCollection", "features": list(features)}


def fence(ring: Any = FENCE, *holes: Any) -> dict:
    return feature("geofence", "Polygon", [ring, *holes], name="field")


def nofly(ring: Any = POND, name: str = "pond") -> dict:
    return feature("nofly", "Polygon", [ring], name=name)


def home(position: Any = HOME) -> dict:
    return feature("home", "Point", position)


def write(tmp_path: Path, document: Any, name: str = "field.geojson") -> Path:
    path = tmp_path / name
    path.write_text(document if isinstance(document, str) else json.dumps(document))
    return path


def field_error(tmp_path: Path, document: Any, name: str = "field.geojson") -> str:
    """Load a bad file and return the message, checking it is one line naming the file."""
    path = write(tmp_path, document, name)
    with pytest.raises(FieldError) as caught:
        load_field(path)
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    return message


def swap(ring: list[list[float]]) -> list[list[float]]:
    return [[lat, lon] for lon, lat in ring]


def plan(polygons: list[dict] = (), circles: list[dict] = (), home_position: Any = None) -> dict:
    mission: dict[str, Any] = {"items": [], "version": 2, "firmwareType": 12}
    mission["plannedHomePosition"] = home_position or [HOME[1], HOME[0], 488.0]
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "geoFence": {"version": 2, "polygons": list(polygons), "circles": list(circles)},
        "mission": mission,
        "rallyPoints": {"version": 2, "points": []},
    }


def plan_polygon(ring_lonlat: list[list[float]], inclusion: bool) -> dict:
    ring = swap(ring_lonlat[:-1] if ring_lonlat[0] == ring_lonlat[-1] else ring_lonlat)
    return {"inclusion": inclusion, "polygon": ring, "version": 1}


def plan_circle(lon: float, lat: float, radius: Any, inclusion: bool) -> dict:
    circle = {"center": [lat, lon], "radius": radius}
    return {"circle": circle, "inclusion": inclusion, "version": 1}


# -- accepted input ------------------------------------------------------------------------


def test_full_geojson_field(tmp_path: Path) -> None:
    loaded = load_field(write(tmp_path, collection(fence(), nofly(), home([*HOME, 512.5]))))
    assert isinstance(loaded, Field)
    assert loaded.source == str(tmp_path / "field.geojson")
    assert loaded.geofence.equals(Polygon(FENCE))
    assert len(loaded.nofly) == 1 and loaded.nofly[0].equals(Polygon(POND))
    assert loaded.home == (HOME[0], HOME[1])
    assert loaded.home_alt_amsl_m == 512.5


def test_single_polygon_without_roles_is_the_fence(tmp_path: Path) -> None:
    document = collection(feature(None, "Polygon", [FENCE]))
    loaded = load_field(write(tmp_path, document))
    assert loaded.geofence.equals(Polygon(FENCE))
    assert loaded.nofly == () and loaded.home is None and loaded.home_alt_amsl_m is None


def test_open_clockwise_ring_with_repeats_and_altitudes_is_normalised(tmp_path: Path) -> None:
    clockwise = [[lon, lat, 420.0] for lon, lat in reversed(FENCE[:-1])]
    clockwise.insert(2, list(clockwise[1]))
    loaded = load_field(write(tmp_path, collection(fence(clockwise))))
    exterior = loaded.geofence.exterior
    assert exterior.is_ccw
    assert len(exterior.coords) == 5  # 4 distinct vertices + closing one
    assert not loaded.geofence.has_z
    assert loaded.geofence.equals(Polygon(FENCE))


def test_fence_holes_become_nofly_zones(tmp_path: Path) -> None:
    hole = [[8.543, 47.391], [8.5435, 47.391], [8.5435, 47.3915], [8.543, 47.3915]]
    loaded = load_field(write(tmp_path, collection(fence(FENCE, hole), nofly())))
    assert list(loaded.geofence.interiors) == []
    assert len(loaded.nofly) == 2
    assert loaded.nofly[0].equals(Polygon(POND)) and loaded.nofly[1].equals(Polygon(hole))


def test_multipolygon_nofly_gives_one_zone_per_part(tmp_path: Path) -> None:
    shed = [[8.5430, 47.3920], [8.5433, 47.3920], [8.5433, 47.3922], [8.5430, 47.3922]]
    zones = feature("nofly", "MultiPolygon", [[POND], [shed]], name="sheds")
    loaded = load_field(write(tmp_path, collection(fence(), zones)))
    assert len(loaded.nofly) == 2
    assert loaded.nofly[1].equals(Polygon(shed))


def test_nofly_partly_or_wholly_outside_fence_is_kept_unclipped(tmp_path: Path) -> None:
    straddling = [[8.5435, 47.3925], [8.5450, 47.3925], [8.5450, 47.3940], [8.5435, 47.3940]]
    far_away = [[8.550, 47.400], [8.551, 47.400], [8.551, 47.401]]
    document = collection(fence(), nofly(straddling, "trees"), nofly(far_away, "quarry"))
    loaded = load_field(write(tmp_path, document))
    assert loaded.nofly[0].equals(Polygon(straddling))
    assert loaded.nofly[1].equals(Polygon(far_away))


def test_content_decides_the_format_not_the_extension(tmp_path: Path) -> None:
    geojson = load_field(write(tmp_path, collection(fence()), "area.json"))
    qgc = load_field(write(tmp_path, plan([plan_polygon(FENCE, True)]), "fence.json"))
    assert geojson.geofence.equals(qgc.geofence)


def test_role_names_are_case_insensitive(tmp_path: Path) -> None:
    zone = nofly()
    zone["properties"]["role"] = " NoFly "
    assert len(load_field(write(tmp_path, collection(fence(), zone))).nofly) == 1


# -- QGroundControl plans --------------------------------------------------------------------


def test_plan_fence_polygons_circle_and_home(tmp_path: Path) -> None:
    document = plan(
        [plan_polygon(FENCE, True), plan_polygon(POND, False)],
        [plan_circle(8.5432, 47.3922, 20.0, False)],
        [HOME[1], HOME[0], 491.25],
    )
    loaded = load_field(write(tmp_path, document, "field.plan"))
    assert loaded.geofence.equals(Polygon(FENCE))
    assert loaded.nofly[0].equals(Polygon(POND))
    assert loaded.nofly[1].contains(Point(8.5432, 47.3922))
    assert loaded.home == (HOME[0], HOME[1]) and loaded.home_alt_amsl_m == 491.25


def test_plan_inclusion_circle_is_the_fence(tmp_path: Path) -> None:
    document = plan(circles=[plan_circle(8.542, 47.3915, 250.0, True)])
    loaded = load_field(write(tmp_path, document, "circle.plan"))
    assert loaded.geofence.contains(Point(*HOME))
    assert loaded.nofly == ()


def _geodesic_from(lon: float, lat: float, polygon: Polygon) -> np.ndarray:
    xy = np.asarray(polygon.exterior.coords)
    count = len(xy)
    _, _, distance = GEOD.inv(np.full(count, lon), np.full(count, lat), xy[:, 0], xy[:, 1])
    return np.asarray(distance)


@pytest.mark.parametrize("radius_m", [3.0, 111.05, 2500.0])
def test_circle_polygons_are_conservative_both_ways(radius_m: float) -> None:
    lon, lat = 8.54286777893347, 47.395306422855064
    inside = circle_polygon(lon, lat, radius_m, inside=True)
    around = circle_polygon(lon, lat, radius_m, inside=False)
    assert _geodesic_from(lon, lat, inside).max() <= radius_m
    azimuths = np.linspace(0.0, 360.0, 3600, endpoint=False)
    count = len(azimuths)
    circle_lon, circle_lat, _ = GEOD.fwd(
        np.full(count, lon), np.full(count, lat), azimuths, np.full(count, radius_m)
    )
    circle = Polygon(np.column_stack([circle_lon, circle_lat]))
    frame = LocalFrame(lon0=lon, lat0=lat)
    around_local = frame.geometry_to_local(around)
    circle_local = frame.geometry_to_local(circle)
    assert around_local.contains(circle_local)
    assert frame.geometry_to_local(circle).contains(frame.geometry_to_local(inside))
    # ... and close to the circle: the user's fence is not thrown away.
    assert around_local.area / circle_local.area < 1.0 + 0.6 / radius_m + 1e-3


def test_px4_sample_plan_with_fence_circle_and_polygons() -> None:
    sample = SAMPLES / "px4_multicopter_mission_geofence_avoid.plan"
    if not sample.exists():
        pytest.skip(f"shared samples not found at {SAMPLES} (CI keeps shared/ beside the repo)")
    loaded = load_field(sample)
    document = json.loads(sample.read_text())
    fence_entry = document["geoFence"]["polygons"][1]
    assert loaded.geofence.equals(Polygon([(lon, lat) for lat, lon in fence_entry["polygon"]]))
    assert len(loaded.nofly) == 2  # one exclusion polygon, one exclusion circle
    centre_lat, centre_lon = document["geoFence"]["circles"][0]["circle"]["center"]
    radius = document["geoFence"]["circles"][0]["circle"]["radius"]
    assert _geodesic_from(centre_lon, centre_lat, loaded.nofly[1]).min() >= radius
    assert loaded.home == (8.5455918, 47.3977444)
    assert loaded.home_alt_amsl_m == pytest.approx(489.338)


@pytest.mark.parametrize(
    "name",
    [
        "mavsdk_qgroundcontrol_sample.plan",
        "qgc_PX4SITL-PX4-MultiRotor.plan",
    ],
)
def test_sample_plans_without_fence_say_no_geofence(name: str) -> None:
    sample = SAMPLES / name
    if not sample.exists():
        pytest.skip(f"shared samples not found at {SAMPLES} (CI keeps shared/ beside the repo)")
    with pytest.raises(FieldError, match=r"no geofence"):
        load_field(sample)


# -- example fields in missions/ -----------------------------------------------------------


def _local(loaded: Field) -> tuple[LocalFrame, Polygon, list[Polygon], Point]:
    frame = frame_centred_on(loaded.geofence)
    zones = [frame.geometry_to_local(zone) for zone in loaded.nofly]
    assert loaded.home is not None
    return frame, frame.geometry_to_local(loaded.geofence), zones, frame.geometry_to_local(
        Point(loaded.home)
    )


def _home_clearance_after_margins(fence_local: Polygon, zones: list[Polygon], at: Point) -> float:
    free = fence_local.buffer(-FENCE_MARGIN_M).difference(
        unary_union([zone.buffer(NOFLY_MARGIN_M) for zone in zones])
    )
    assert free.contains(at)
    return float(free.boundary.distance(at))


def _size_m(polygon: Polygon) -> tuple[float, float]:
    minx, miny, maxx, maxy = polygon.bounds
    return maxx - minx, maxy - miny


def _decimals_at_most_7(path: Path) -> bool:
    def walk(value: Any) -> bool:
        if isinstance(value, float):
            return round(value, 7) == value
        if isinstance(value, list):
            return all(walk(item) for item in value)
        return True

    document = json.loads(path.read_text())
    return all(walk(item["geometry"]["coordinates"]) for item in document["features"])


def test_farm_example() -> None:
    path = REPO / "missions" / "farm.geojson"
    loaded = load_field(path)
    _, fence_local, zones, at = _local(loaded)
    width, height = _size_m(fence_local)
    assert 350 <= width <= 450 and 250 <= height <= 350
    assert 6 <= len(loaded.geofence.exterior.coords) - 1 <= 12
    assert fence_local.convex_hull.area > fence_local.area * 1.02  # concave outline
    assert len(zones) == 3 and all(fence_local.contains(zone) for zone in zones)
    mast = min(zones, key=lambda zone: zone.area)
    assert 6 <= _size_m(mast)[0] <= 10
    assert _home_clearance_after_margins(fence_local, zones, at) >= HOME_CLEARANCE_M
    names = [item["properties"]["name"] for item in json.loads(path.read_text())["features"]]
    assert all(names)
    assert _decimals_at_most_7(path)


def test_large_example() -> None:
    path = REPO / "missions" / "large.geojson"
    loaded = load_field(path)
    _, fence_local, zones, at = _local(loaded)
    width, height = _size_m(fence_local)
    assert 1800 <= width <= 2200 and 1300 <= height <= 1700
    assert 20 <= len(zones) <= 30
    assert min(fence_local.exterior.distance(zone) for zone in zones) >= 40.0
    assert all(fence_local.contains(zone) for zone in zones)
    gaps = [a.distance(b) for i, a in enumerate(zones) for b in zones[i + 1 :]]
    assert min(gaps) >= 40.0
    free = fence_local.buffer(-FENCE_MARGIN_M).difference(
        unary_union([zone.buffer(NOFLY_MARGIN_M) for zone in zones])
    )
    assert free.geom_type == "Polygon"  # connected
    assert _home_clearance_after_margins(fence_local, zones, at) >= HOME_CLEARANCE_M
    assert _decimals_at_most_7(path)


# -- refused input: one line naming file, feature, vertex and problem -------------------------


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.geojson"
    with pytest.raises(FieldError, match=r"nowhere\.geojson: cannot read the file: No such file"):
        load_field(path)


def test_unreadable_file_is_a_field_error_with_exit_code(tmp_path: Path) -> None:
    with pytest.raises(ChaosmissionError, match=r"cannot read the file") as caught:
        load_field(tmp_path)  # a directory
    assert caught.value.exit_code == FieldError.exit_code


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("{not json", r"not JSON \(line 1, column 2"),
        ("", r"not JSON \(line 1, column 1"),
        ('{"type": "FeatureCollection", "features": [NaN]}', r"not JSON \(NaN"),
    ],
)
def test_not_json(tmp_path: Path, text: str, expected: str) -> None:
    assert re.search(expected, field_error(tmp_path, text))


@pytest.mark.parametrize(
    ("document", "name", "expected"),
    [
        ({"features": []}, "f.geojson", 'not GeoJSON: no "type": "FeatureCollection"'),
        ([1, 2], "f.json", "not GeoJSON: the top-level value is a JSON array"),
        (fence(), "f.geojson", 'not a GeoJSON FeatureCollection: type is "Feature"'),
        ({"type": "FeatureCollection"}, "f.geojson", 'has no "features" array'),
        ({"fileType": "Mission"}, "f.plan", 'not a QGroundControl plan: fileType is "Mission"'),
        ({"mission": {}}, "f.plan", 'not a QGroundControl plan: no "fileType": "Plan"'),
    ],
)
def test_not_geojson_nor_plan(tmp_path: Path, document: Any, name: str, expected: str) -> None:
    assert expected in field_error(tmp_path, document, name)


def test_feature_that_is_not_a_feature(tmp_path: Path) -> None:
    message = field_error(tmp_path, collection(fence(), {"type": "Polygon"}))
    assert 'feature 1: not a GeoJSON Feature (type is "Polygon"' in message


def test_no_geofence(tmp_path: Path) -> None:
    message = field_error(tmp_path, collection(nofly(), home()))
    assert 'no geofence: no feature has properties.role "geofence"' in message
    message = field_error(tmp_path, collection(feature(None, "Point", HOME)))
    assert "no geofence" in message


def test_plan_without_inclusion_area(tmp_path: Path) -> None:
    message = field_error(tmp_path, plan([plan_polygon(FENCE, False)]), "f.plan")
    assert "no geofence: the plan's geoFence has no inclusion polygon or circle" in message


def test_more_than_one_geofence(tmp_path: Path) -> None:
    message = field_error(tmp_path, collection(fence(), nofly(), fence()))
    assert 'feature 2 ("field"): more than one geofence (the first is feature 0' in message
    roleless = collection(feature(None, "Polygon", [FENCE]), feature(None, "Polygon", [POND]))
    assert "feature 1: more than one geofence" in field_error(tmp_path, roleless)
    two_areas = plan([plan_polygon(FENCE, True)], [plan_circle(8.542, 47.3915, 50.0, True)])
    message = field_error(tmp_path, two_areas, "f.plan")
    assert "geoFence circle 0: more than one geofence (the first is geoFence polygon 0)" in message


def test_ring_with_fewer_than_three_distinct_vertices(tmp_path: Path) -> None:
    ring = [[8.541, 47.391], [8.542, 47.391], [8.542, 47.391], [8.541, 47.391]]
    message = field_error(tmp_path, collection(fence(), nofly(ring)))
    assert 'feature 1 ("pond"), exterior ring: ring has 2 distinct vertices' in message
    message = field_error(tmp_path, plan([plan_polygon(FENCE[:2], True)]), "f.plan")
    assert "geoFence polygon 0: ring has 2 distinct vertices" in message


def test_collinear_ring(tmp_path: Path) -> None:
    ring = [[8.541, 47.391], [8.542, 47.391], [8.543, 47.391]]
    assert "ring encloses no area" in field_error(tmp_path, collection(fence(), nofly(ring)))


def test_self_intersecting_ring_names_the_crossing_edges(tmp_path: Path) -> None:
    bowtie = [[8.540, 47.390], [8.544, 47.393], [8.544, 47.390], [8.540, 47.393], [8.540, 47.390]]
    message = field_error(tmp_path, collection(fence(bowtie)))
    assert 'feature 0 ("field"), exterior ring: ring crosses or touches itself' in message
    assert "near (8.5420000, 47.3915000), edges 0-1, 2-3" in message


def test_self_intersecting_hole_names_the_hole(tmp_path: Path) -> None:
    bowtie = [[8.541, 47.391], [8.542, 47.392], [8.542, 47.391], [8.541, 47.392]]
    message = field_error(tmp_path, collection(fence(FENCE, bowtie)))
    assert 'feature 0 ("field"), hole 0: ring crosses or touches itself' in message


@pytest.mark.parametrize(
    ("vertex", "expected"),
    [
        ([100.0, 91.0], "vertex 2: latitude 91 is outside ±90"),
        ([181.0, 47.39], "vertex 2: longitude 181 is outside ±180"),
        ([8.542, "47.39"], 'vertex 2: expected a position [lon, lat] of numbers, got [8.542, "4'),
        ([2700000.0, 1250000.0], "vertex 2: (2.7e+06, 1.25e+06) are not degrees"),
    ],
)
def test_bad_vertex_is_named(tmp_path: Path, vertex: list, expected: str) -> None:
    ring = [FENCE[0], FENCE[1], vertex, FENCE[3]]
    message = field_error(tmp_path, collection(fence(ring)))
    assert f'feature 0 ("field"), exterior ring, {expected}' in message


def test_vertex_with_swapped_lat_lon_out_of_range(tmp_path: Path) -> None:
    # A field near Shanghai (121.5 E, 31.2 N) typed as [lat, lon] in GeoJSON.
    ring = [[31.20, 121.50], [31.20, 121.51], [31.21, 121.51]]
    message = field_error(tmp_path, collection(fence(ring)))
    assert "vertex 0: latitude 121.5 is outside ±90, but valid with the two values exchanged" in (
        message
    )
    assert "look swapped (GeoJSON stores [lon, lat])" in message
    # ... and the same field typed as [lon, lat] in a .plan.
    entry = {"inclusion": True, "polygon": [[121.50, 31.20], [121.51, 31.20], [121.51, 31.21]]}
    message = field_error(tmp_path, plan([entry]), "f.plan")
    assert "geoFence polygon 0, vertex 0: latitude 121.5 is outside ±90" in message
    assert "a .plan stores [lat, lon]" in message


def test_whole_fence_swapped(tmp_path: Path) -> None:
    document = collection(fence(swap(FENCE)), nofly(), home())
    message = field_error(tmp_path, document)
    assert 'feature 0 ("field"): the geofence looks lat/lon swapped' in message


def test_single_nofly_zone_swapped(tmp_path: Path) -> None:
    document = collection(fence(), nofly(), nofly(swap(POND), "shed"), home())
    message = field_error(tmp_path, document)
    assert 'feature 2 ("shed"): it looks lat/lon swapped' in message


def test_fence_larger_than_50_km(tmp_path: Path) -> None:
    huge = [[8.0, 47.0], [8.8, 47.0], [8.8, 47.3], [8.0, 47.3]]
    message = field_error(tmp_path, collection(fence(huge)))
    assert 'feature 0 ("field"): geofence is 69.' in message
    assert "km across, larger than the 50 km limit" in message


def test_nofly_leaving_no_free_area(tmp_path: Path) -> None:
    cover = [[8.539, 47.389], [8.545, 47.389], [8.545, 47.394], [8.539, 47.394]]
    message = field_error(tmp_path, collection(fence(), nofly(cover, "everything")))
    assert 'feature 1 ("everything"): no free area: this no-fly zone covers the whole' in message
    west = [[8.539, 47.389], [8.542, 47.389], [8.542, 47.394], [8.539, 47.394]]
    east = [[8.542, 47.389], [8.545, 47.389], [8.545, 47.394], [8.542, 47.394]]
    message = field_error(tmp_path, collection(fence(), nofly(west, "w"), nofly(east, "e")))
    assert 'feature 0 ("field"): no free area: the no-fly zones together cover' in message


def test_home_outside_the_free_area(tmp_path: Path) -> None:
    message = field_error(tmp_path, collection(fence(), home([8.5460, 47.3915])))
    expected = "feature 1: home (8.5460000, 47.3915000) is outside the geofence (151 m from it)"
    assert expected in message
    message = field_error(tmp_path, collection(fence(), nofly(), home([8.5415, 47.3915])))
    expected = 'feature 2: home (8.5415000, 47.3915000) is inside the no-fly zone feature 1 ("p'
    assert expected in message
    message = field_error(tmp_path, collection(fence(FENCE, POND), home([8.5415, 47.3915])))
    assert 'inside the no-fly zone feature 0 ("field"), hole 0' in message
    document = plan([plan_polygon(FENCE, True)], home_position=[47.3915, 8.5460, 400.0])
    message = field_error(tmp_path, document, "f.plan")
    assert "mission.plannedHomePosition: home (8.5460000, 47.3915000) is outside" in message


@pytest.mark.parametrize(
    ("document", "expected"),
    [
        (
            collection(feature("geofence", "LineString", FENCE)),
            "feature 0: a geofence must be a Polygon, got LineString",
        ),
        (
            collection(feature("geofence", "MultiPolygon", [[FENCE], [POND]])),
            "feature 0: a geofence must be one Polygon, got a MultiPolygon of 2 parts",
        ),
        (
            collection(fence(), feature("nofly", "Point", HOME)),
            "feature 1: a no-fly zone must be a Polygon or MultiPolygon, got Point",
        ),
        (
            collection(fence(), feature("home", "Polygon", [POND])),
            "feature 1: a home must be a Point, got Polygon",
        ),
        (
            collection(fence(), {"type": "Feature", "properties": {"role": "nofly"}}),
            "feature 1: has no geometry",
        ),
        (
            collection(fence(), feature("tower", "Polygon", [POND])),
            'feature 1: unknown role "tower", expected one of geofence, nofly, home',
        ),
        (
            collection(fence(), feature(None, "Polygon", [POND])),
            "feature 1: no properties.role while other features have one",
        ),
        (
            collection(fence(), home(), home()),
            "feature 2: more than one home (the first is feature 1)",
        ),
    ],
)
def test_unsupported_geometry_or_role(tmp_path: Path, document: dict, expected: str) -> None:
    assert expected in field_error(tmp_path, document)


@pytest.mark.parametrize(
    ("circle", "expected"),
    [
        (plan_circle(8.542, 47.3915, 0.0, False), "geoFence circle 0: radius must be a positive"),
        (plan_circle(8.542, 47.3915, "50", False), "geoFence circle 0: radius must be a positive"),
        (plan_circle(8.542, 95.0, 50.0, False), "geoFence circle 0, center: latitude 95 is"),
        ({"inclusion": "yes", "circle": {}}, "geoFence circle 0: expected an object with a bool"),
    ],
)
def test_bad_plan_circle(tmp_path: Path, circle: dict, expected: str) -> None:
    document = plan([plan_polygon(FENCE, True)], [circle])
    assert expected in field_error(tmp_path, document, "f.plan")


def test_unsupported_plan_fence_version(tmp_path: Path) -> None:
    document = plan([plan_polygon(FENCE, True)])
    document["geoFence"]["version"] = 3
    assert "geoFence version 3 is not supported" in field_error(tmp_path, document, "f.plan")


def test_circle_segment_count_is_bounded() -> None:
    # Huge exclusion circles stay cheap (and still contain the circle by construction).
    polygon = circle_polygon(8.54, 47.39, 20_000.0, inside=False)
    assert len(polygon.exterior.coords) - 1 <= 1024
    assert math.isclose(polygon.centroid.x, 8.54, abs_tol=1e-6)
