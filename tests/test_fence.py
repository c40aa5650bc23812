import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from shapely.geometry import Point, Polygon

from chaosmission.core.errors import FieldError
from chaosmission.core.items import MissionItem
from chaosmission.field.fence import (
    FenceShape,
    fence_item_count,
    fence_items,
    fence_polygons,
    fit_fence,
    rally_items,
    shape_items,
)
from chaosmission.field.projection import frame_centred_on
from chaosmission.field.reader import Field

MAV = mavutil.mavlink
LAT0, LON0 = 47.0, 8.0
KM_LAT = 1 / 111.2  # degrees of latitude per km
KM_LON = KM_LAT / math.cos(math.radians(LAT0))


def star(cx_km, cy_km, radius_km, n, roughness, seed):
    """A simple star-shaped polygon with n vertices and radial noise, lon/lat."""
    rng = np.random.default_rng(seed)
    angles = (np.arange(n) + rng.uniform(-0.4, 0.4, n)) * 2 * np.pi / n  # gaps < pi: simple
    radii = radius_km * (1 + roughness * rng.uniform(-1, 1, n))
    x = cx_km + radii * np.cos(angles)
    y = cy_km + radii * np.sin(angles)
    return Polygon(np.column_stack([LON0 + x * KM_LON, LAT0 + y * KM_LAT]))


def square(cx_km, cy_km, half_km):
    return Polygon(
        [
            (LON0 + (cx_km + dx) * KM_LON, LAT0 + (cy_km + dy) * KM_LAT)
            for dx, dy in [(-half_km, -half_km), (half_km, -half_km), (half_km, half_km),
                           (-half_km, half_km)]
        ]
    )


def field_of(geofence, nofly=()):
    return Field("field.geojson", geofence, tuple(nofly), (LON0, LAT0), 400.0)


def free_area_m2(field):
    free = field.geofence
    for zone in field.nofly:
        free = free.difference(zone)
    return frame_centred_on(field.geofence).geometry_to_local(free).area


def test_fence_items_one_per_vertex_inclusion_first():
    geofence = Polygon([(8.0, 47.0), (8.01, 47.0), (8.01, 47.01), (8.0, 47.01)])
    zone = Polygon([(8.004, 47.004), (8.006, 47.004), (8.005, 47.006)])
    items = fence_items(geofence, [zone])
    assert [i.command for i in items] == (
        [MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 4
        + [MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION] * 3
    )
    assert [i.param1 for i in items] == [4] * 4 + [3] * 3
    assert [i.seq for i in items] == list(range(7))
    assert [i.current for i in items] == [1] + [0] * 6
    assert all(i.frame == MAV.MAV_FRAME_GLOBAL for i in items)
    assert all(i.mission_type == MAV.MAV_MISSION_TYPE_FENCE for i in items)
    assert (items[1].x, items[1].y) == (470000000, 80100000)  # lat first, 1e7 integers
    inclusions, exclusions = fence_polygons(items)
    assert inclusions[0].equals(geofence) and exclusions[0].equals(zone)


def test_geofence_holes_become_exclusions():
    outer = [(8.0, 47.0), (8.01, 47.0), (8.01, 47.01), (8.0, 47.01)]
    hole = [(8.004, 47.004), (8.006, 47.004), (8.005, 47.006)]
    items = fence_items(Polygon(outer, [hole]), [])
    assert [i.command for i in items[4:]] == [MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION] * 3


def test_inconsistent_vertex_counts_are_errors():
    items = list(fence_items(square(0, 0, 1), []))
    items[2] = MissionItem(**{**vars(items[2]), "param1": 5.0})
    with pytest.raises(FieldError, match="fence item"):
        fence_polygons(items)


def test_circles_stand_in_conservatively():
    items = shape_items(
        [FenceShape(True, center=(LAT0, LON0), radius_m=500.0),
         FenceShape(False, center=(LAT0, LON0), radius_m=100.0)]
    )
    assert [i.command for i in items] == [MAV.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                                          MAV.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION]
    (inclusion,), (exclusion,) = fence_polygons(items)
    frame = frame_centred_on(Point(LON0, LAT0).buffer(0.01))
    disc_in = Point(frame.to_local(LON0, LAT0)).buffer(500, quad_segs=64)
    disc_out = Point(frame.to_local(LON0, LAT0)).buffer(100, quad_segs=64)
    assert disc_in.buffer(1e-6).covers(frame.geometry_to_local(inclusion))
    assert frame.geometry_to_local(exclusion).covers(disc_out)


def test_rally_items():
    items = rally_items([(47.1, 8.1, 30.0), (47.2, 8.2, 25.0)])
    assert [(i.seq, i.current, i.x, i.y, i.z) for i in items] == [
        (0, 1, 471000000, 81000000, 30.0),
        (1, 0, 472000000, 82000000, 25.0),
    ]
    assert all(i.command == MAV.MAV_CMD_NAV_RALLY_POINT for i in items)
    assert all(i.frame == MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT for i in items)
    assert all(i.mission_type == MAV.MAV_MISSION_TYPE_RALLY for i in items)


def test_fitting_field_comes_back_unchanged():
    field = field_of(star(0, 0, 1, 40, 0.1, 1), [square(0.2, 0.2, 0.1)])
    fit = fit_fence(field, 64)
    assert fit.field is field
    assert (fit.vertices_before, fit.vertices_after, fit.free_area_lost_m2) == (44, 44, 0.0)


def assert_conservative(original, fit, max_items):
    fitted = fit.field
    assert fit.vertices_after == fence_item_count(fitted) <= max_items
    assert fitted.geofence.is_valid and original.geofence.covers(fitted.geofence)
    for zone in fitted.nofly:
        assert zone.is_valid and not zone.interiors
    grown = fitted.nofly
    for zone in original.nofly:
        if zone.intersection(original.geofence).area > 0:
            assert any(g.covers(zone) for g in grown), "a no-fly zone lost cover"
    assert fit.free_area_lost_m2 == pytest.approx(
        free_area_m2(original) - free_area_m2(fitted), rel=1e-6, abs=1e-3
    )
    assert (fitted.source, fitted.home, fitted.home_alt_amsl_m) == (
        original.source, original.home, original.home_alt_amsl_m)


def test_gis_sized_fence_fits_64_items_with_little_area_lost():
    geofence = star(0, 0, 1.0, 400, 0.02, 7)
    zones = [star(0.4, 0.0, 0.12, 60, 0.05, 8), star(-0.4, 0.2, 0.12, 60, 0.05, 9),
             star(0.0, -0.5, 0.1, 60, 0.05, 10)]
    field = field_of(geofence, zones)
    started = time.perf_counter()
    fit = fit_fence(field, 64)
    elapsed = time.perf_counter() - started
    assert fit.vertices_before == 580
    assert_conservative(field, fit, 64)
    assert fit.free_area_lost_m2 < 0.04 * free_area_m2(field)
    assert elapsed < 5


def test_overlapping_zones_merge_and_outside_zones_drop():
    geofence = star(0, 0, 1.0, 100, 0.02, 3)
    a, b = square(0.3, 0.0, 0.15), square(0.45, 0.1, 0.15)  # overlapping
    outside = square(3.0, 3.0, 0.1)
    field = field_of(geofence, [a, b, outside])
    fit = fit_fence(field, 20)
    assert_conservative(field, fit, 20)
    assert len(fit.field.nofly) == 1 and fit.field.nofly[0].covers(a.union(b))


def test_too_many_separate_zones_cannot_fit():
    zones = [square(-0.6 + 0.3 * i, 0.0, 0.05) for i in range(5)]
    field = field_of(square(0, 0, 1), zones)
    with pytest.raises(FieldError, match="needs at least 18 items") as err:
        fit_fence(field, 15)
    assert "field.geojson" in str(err.value)


@settings(
    max_examples=25,
    deadline=None,
    derandomize=True,  # the same examples every run, so the suite cannot flake
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    n_fence=st.integers(20, 150),
    roughness=st.floats(0.0, 0.3),
    seed=st.integers(0, 10_000),
    zones=st.lists(
        st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.integers(3, 40)),
        max_size=3,
    ),
    max_items=st.integers(16, 40),
)
def test_fit_is_conservative_and_fits(n_fence, roughness, seed, zones, max_items):
    geofence = star(0, 0, 1.0, n_fence, roughness, seed)
    nofly = [star(x, y, 0.15, n, 0.3, seed + k + 1) for k, (x, y, n) in enumerate(zones)]
    field = field_of(geofence, nofly)
    fit = fit_fence(field, max_items)
    assert_conservative(field, fit, max_items)


def test_home_near_the_edge_stays_inside_the_fitted_fence():
    geofence = star(0, 0, 1.0, 200, 0.0, 5)
    vertex_lon, vertex_lat = geofence.exterior.coords[0]
    home = (LON0 + (vertex_lon - LON0) * 0.99, LAT0 + (vertex_lat - LAT0) * 0.99)
    zone = star(0.3, 0.3, 0.2, 50, 0.1, 6)
    field = Field("field.geojson", geofence, (zone,), home, 400.0)
    fit = fit_fence(field, 10)
    assert_conservative(field, fit, 10)
    assert fit.field.geofence.contains(Point(home))
