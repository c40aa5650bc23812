"""What the camera can reach: the masks of planning.reach and plans measured on them."""

from __future__ import annotations

import math

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from chaosmission.field.projection import LocalField, LocalFrame
from chaosmission.mission.sorties import plan_sorties
from chaosmission.planning.metrics import covered_cells
from chaosmission.planning.pipeline import PlanSettings, plan_field
from chaosmission.planning.reach import cells_within, centres_in, field_reach

FRAME = LocalFrame(8.55, 47.40)


def _brute_within(free, offset, shape, r, radius):
    rows, cols = shape
    j, i = np.nonzero(free)
    u0, v0 = (i + offset[1]) * r, (j + offset[0]) * r
    out = np.zeros(shape, dtype=bool)
    for row in range(rows):
        for col in range(cols):
            cu, cv = (col + 0.5) * r, (row + 0.5) * r
            du = np.maximum(np.maximum(u0 - cu, cu - (u0 + r)), 0.0)
            dv = np.maximum(np.maximum(v0 - cv, cv - (v0 + r)), 0.0)
            out[row, col] = bool((np.hypot(du, dv) <= radius).any())
    return out


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.3, 4.0), st.sampled_from([0.5, 1.0, 2.0]),
       st.integers(0, 4), st.integers(0, 4))
def test_cells_within_is_the_cells_whose_centre_lies_within_the_radius_of_a_free_cell(
        seed, radius, r, dj, di):
    free = np.random.default_rng(seed).random((9, 11)) < 0.1
    shape = (9 + 2 * dj + 1, 11 + 2 * di)
    got = cells_within(free, (dj, di), shape, r, radius)
    assert (got == _brute_within(free, (dj, di), shape, r, radius)).all()


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_centres_in_matches_a_point_in_polygon_test_of_every_centre(seed):
    rng = np.random.default_rng(seed)
    shape = shapely.Polygon(rng.uniform(0, 30, (7, 2))).buffer(0)
    holes = shapely.Point(rng.uniform(5, 25, 2)).buffer(rng.uniform(1, 5))
    region = shapely.difference(shape, holes)
    origin = rng.uniform(-3, 3, 2)
    got = centres_in(region, origin[0], origin[1], 0.7, (50, 48))
    u = origin[0] + (np.arange(48) + 0.5) * 0.7
    v = origin[1] + (np.arange(50) + 0.5) * 0.7
    uu, vv = np.meshgrid(u, v)
    inside = shapely.contains_xy(region, uu, vv)
    boundary = shapely.intersects_xy(region.boundary, uu, vv) if not region.is_empty else inside
    assert ((got == inside) | boundary).all()


def _paper_field() -> LocalField:
    fence = shapely.box(0, 0, 100, 100)
    return LocalField(FRAME, fence, (shapely.box(30, 30, 70, 70),), (5.0, 5.0))


def test_the_paper_case_without_margins_can_be_seen_whole():
    plan = plan_field(_paper_field(), PlanSettings(fence_margin_m=0, nofly_margin_m=0,
                                                   grid_angle=0.0, seed=1,
                                                   score_predictability=False))
    reach = plan.reach
    assert reach.field_area_m2 == 8400.0
    assert reach.reach_area_m2 == 8400.0
    assert reach.inside_area_m2 == 8400.0
    assert reach.reach_share == 1.0


def test_r_is_the_field_within_half_a_swath_of_the_flyable_cells():
    plan = plan_field(_paper_field(), PlanSettings(fence_margin_m=2, nofly_margin_m=4,
                                                   tracking_allowance_m=1, grid_angle=0.0,
                                                   seed=1, score_predictability=False))
    reach = plan.reach
    # Flyable: the plan's free cells, inside [3, 97]^2 minus [25, 75]^2; R: the field's
    # cell centres within 4.9 m of them.
    assert reach.field_area_m2 == 8400.0
    g = plan.grid
    j, i = np.nonzero(g.free)
    cells = shapely.union_all(shapely.box(g.origin_u + i, g.origin_v + j, g.origin_u + i + 1,
                                          g.origin_v + j + 1))
    r = reach.grid
    u, v = np.meshgrid(r.origin_u + np.arange(r.shape[1]) + 0.5,
                       r.origin_v + np.arange(r.shape[0]) + 0.5)
    near = shapely.dwithin(cells, shapely.points(u, v), 4.9)
    assert (reach.reach == (near & reach.field)).all()
    assert cells.bounds[0] >= 3 and cells.bounds[2] <= 97
    inside = shapely.box(2, 2, 98, 98).difference(shapely.box(26, 26, 74, 74)).area
    assert math.isclose(reach.inside_area_m2, inside, rel_tol=0.01)
    assert reach.reach_share < 1.0


def test_a_plan_until_a_coverage_of_r_reaches_it_and_complete_sees_all_of_r():
    field = _paper_field()
    base = dict(fence_margin_m=2, nofly_margin_m=4, tracking_allowance_m=1, seed=3,
                score_predictability=False)
    until = plan_field(field, PlanSettings(until_coverage=0.95, **base))
    assert until.metrics.coverage_fraction >= 0.95
    complete = plan_field(field, PlanSettings(complete=True, **base))
    assert complete.metrics.coverage_fraction == 1.0
    seen = covered_cells(complete.reach.grid, complete.path.uv, 10.0)
    assert seen.sum() == complete.reach.grid.free.sum()
    patrol = plan_sorties(complete)
    assert patrol.coverage_after[-1] == 1.0
    of_reach, of_field, inside = patrol.coverage_shares
    assert of_reach == 1.0 and of_field == complete.reach.reach_share and inside > 0.99


def test_the_paper_method_is_measured_on_r_too():
    plan = plan_field(_paper_field(), PlanSettings(method="paper", fence_margin_m=2,
                                                   nofly_margin_m=4, seed=2, n1=420,
                                                   score_predictability=False))
    seen = covered_cells(plan.reach.grid, plan.path.uv, 10.0)
    assert plan.metrics.coverage_fraction == seen.sum() / plan.reach.grid.free.sum()
    assert field_reach(plan.local, plan.grid, 10.0, 2, 4).reach_area_m2 == (
        plan.reach.reach_area_m2)
