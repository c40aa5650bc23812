"""The local metric frame: sub-millimetre round trips, < 0.01 % distance error at 20 km."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from pyproj import Geod

from chaosmission.field.projection import LocalFrame, frame_centred_on

GEOD = Geod(ellps="WGS84")


@pytest.mark.parametrize("lon0,lat0", [(8.55, 47.4), (-122.4, 37.8), (2.99, 0.0),
                                       (179.5, -33.0), (15.0, 78.2)])
def test_round_trip_below_a_millimetre_and_distances_within_0_01_percent(lon0, lat0):
    frame = LocalFrame(lon0, lat0)
    rng = np.random.default_rng(7)
    radius = rng.uniform(0, 20_000, 400)
    bearing = rng.uniform(0, 360, 400)
    lon, lat, _ = GEOD.fwd(np.full(400, lon0), np.full(400, lat0), bearing, radius)
    x, y = frame.to_local(lon, lat)
    lon2, lat2 = frame.to_geo(x, y)
    _, _, back = GEOD.inv(lon, lat, lon2, lat2)
    assert back.max() < 1e-3
    a, b = slice(0, 200), slice(200, 400)
    _, _, true = GEOD.inv(lon[a], lat[a], lon[b], lat[b])
    local = np.hypot(x[a] - x[b], y[a] - y[b])
    keep = true > 10
    assert (np.abs(local[keep] - true[keep]) / true[keep]).max() < 1e-4


def test_frame_is_centred_on_the_field_not_a_utm_zone():
    field = shapely.box(5.999, 47.0, 6.001, 47.002)  # straddles the UTM 31/32 zone edge
    frame = frame_centred_on(field)
    assert (frame.lon0, frame.lat0) == pytest.approx((6.0, 47.001))
    x, y = frame.to_local(np.array([6.0]), np.array([47.001]))
    assert abs(x[0]) < 1e-9 and abs(y[0]) < 1e-9
