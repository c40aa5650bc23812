"""Transitions through safety zones, generalized to neighbours sharing part of an edge."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given
from hypothesis import strategies as st

from chaosmission.field.projection import LocalField
from chaosmission.planning.decomposition import decompose
from chaosmission.planning.grid import rasterize
from chaosmission.planning.transitions import (
    cut_to_portal,
    paper_step,
    plan_transition,
    transition_steps,
)
from tests.conftest import PAPER_FRAME

# Two wide rectangles, one above the other, sharing only u in [40, 60] of their common edge:
# the lower one spans u in [0, 60], the upper one u in [40, 100].
STEP_FIELD = LocalField(PAPER_FRAME, shapely.Polygon(
    [(0, 0), (60, 0), (60, 30), (100, 30), (100, 60), (40, 60), (40, 30), (0, 30)]), (), None)


@pytest.fixture(scope="module")
def parts():
    grid = rasterize(STEP_FIELD, 1.0, 0.0, 0.0, 0.0)
    return decompose(grid, method="top_bottom")


def test_partial_portal_cuts_the_zone_and_the_landing_part(parts):
    low = parts.region_of(10, 10)
    high = parts.region_of(90, 50)
    portal = parts.portal(low, high)
    assert (portal.axis, portal.position, portal.lo, portal.hi) == ("v", 30.0, 40.0, 60.0)
    t = plan_transition(parts, low, high)
    assert t.zone_in_source and t.zone.host == low
    assert (t.zone.rect.u0, t.zone.rect.u1, t.zone.rect.v0, t.zone.rect.v1) == (40, 60, 0, 30)
    assert (t.landing.u0, t.landing.u1, t.landing.v0, t.landing.v1) == (40, 60, 30, 60)
    assert cut_to_portal(parts.subregions[high].rect, portal) == t.landing


@given(st.floats(0, 60), st.floats(0, 30), st.floats(0.5, 50))
def test_every_transition_segment_stays_in_one_convex_free_rectangle(parts, u, v, a):
    low, high = parts.region_of(10, 10), parts.region_of(90, 50)
    free = STEP_FIELD.geofence
    for source, target, start in ((low, high, (u, v)), (high, low, (40 + u * 2 / 3, 30 + v))):
        t = plan_transition(parts, source, target)
        steps = transition_steps(t, start, paper_step(8.0 + a / 100))
        assert 1 <= len(steps) <= 2
        points = np.array([start, *steps])
        assert parts.subregions[target].rect.contains(*points[-1])
        segments = shapely.linestrings(np.stack([points[:-1], points[1:]], axis=1))
        # The naive step (iterate the target from the start) could cut the corner at (40, 30)
        # or (60, 30); the transition's legs never leave the free field.
        assert shapely.covered_by(segments, free.buffer(1e-9)).all()
