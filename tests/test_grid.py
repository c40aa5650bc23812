"""Rasterization: an exact inner approximation, aligned with the field when asked."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chaosmission.core.errors import PlanningError
from chaosmission.field.projection import LocalField
from chaosmission.planning.grid import (
    auto_grid_angle,
    free_region,
    label_pieces,
    piece_windows,
    rasterize,
)
from tests.conftest import PAPER_FRAME, random_fields, rotated_rectangle


def cell_boxes(grid, mask):
    j, i = np.nonzero(mask)
    r = grid.resolution_m
    u0, v0 = grid.origin_u + i * r, grid.origin_v + j * r
    return shapely.box(u0, v0, u0 + r, v0 + r)


@pytest.mark.parametrize("angle", [0.0, 17.0, 33.5, -40.0, 90.0])
def test_rotated_rectangle_field_gives_one_rectangle_of_cells(angle):
    field = LocalField(PAPER_FRAME, rotated_rectangle(120, 50, angle), (), None)
    grid = rasterize(field, 1.0, 0.0, 0.0, "auto")
    assert grid.free.sum() == 120 * 50
    assert grid.free.all()
    assert auto_grid_angle(field.geofence) == pytest.approx(((angle + 45) % 90) - 45, abs=1e-9)


def test_margins_shrink_the_fence_and_grow_the_zones():
    field = LocalField(PAPER_FRAME, shapely.box(0, 0, 100, 100), (shapely.box(40, 40, 60, 60),),
                       None)
    grid = rasterize(field, 1.0, 5.0, 10.0, 0.0)
    boxes = cell_boxes(grid, grid.free)
    uv = shapely.get_coordinates(boxes)
    x, y = grid.to_local(uv[:, 0], uv[:, 1])
    assert x.min() >= 5 - 1e-9 and x.max() <= 95 + 1e-9
    assert shapely.distance(shapely.points(x, y), field.nofly[0]).min() >= 10 - 1e-9


def test_fixed_angle_is_used_as_given():
    field = LocalField(PAPER_FRAME, shapely.box(0, 0, 100, 100), (), None)
    assert rasterize(field, 2.0, 0.0, 0.0, 30.0).angle_deg == 30.0


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_fields(size=120.0))
def test_free_cells_are_exactly_the_cells_inside_the_free_region(field):
    try:
        grid = rasterize(field, 2.0, 0.0, 0.0, "auto")
    except PlanningError:
        return
    assert_exact(grid)


def assert_exact(grid) -> None:
    """Free cells lie in the free region (up to the micrometre the grid snaps by) and
    blocked cells reach out of it."""
    region = grid.free_region
    free = cell_boxes(grid, grid.free)
    # Inner: every free cell lies in the free region (up to round-off).
    assert shapely.covered_by(free, region.buffer(1e-6)).all()
    # Exact: no blocked cell lies inside the free region (a cell the blocked set enters by a
    # round-off sliver, too thin for an area test, counts as entered).
    blocked = cell_boxes(grid, ~grid.free)
    assert not shapely.covered_by(blocked, region).any()


def test_a_zero_width_spike_in_the_fence_blocks_only_the_cells_it_touches():
    """Found by hypothesis: a fence whose edge doubles back along itself (a spike of
    zero width) blocks a cell that the blocked set enters by a 6e-16 m² sliver."""
    fence = shapely.Polygon([(42, 0), (-34.44917546851815, 25.734302196470132),
                             (2.970962470043522, 41.894789437370285),
                             (59, 1.1951824969957223e-113), (71, 9.090945372522058e-122)])
    grid = rasterize(LocalField(PAPER_FRAME, fence, (), None), 2.0, 0.0, 0.0, "auto")
    assert_exact(grid)
    assert grid.free.sum() > 100


def test_negative_margin_and_empty_field_are_errors():
    field = LocalField(PAPER_FRAME, shapely.box(0, 0, 10, 10), (), None)
    with pytest.raises(PlanningError, match="negative"):
        free_region(field, -1.0, 0.0)
    with pytest.raises(PlanningError, match="no free area"):
        rasterize(field, 1.0, 6.0, 0.0)


def test_a_pocket_the_margins_cut_off_is_left_out_and_said_so_but_a_split_field_is_refused():
    from chaosmission.core.errors import PlanningError
    from chaosmission.planning.grid import reachable
    from chaosmission.planning.pipeline import PlanSettings, plan_field

    # A zone 2 m from the fence's corner: with a 5 m margin each, the corner pocket beyond it
    # cannot be reached without passing within 5 m of the zone.
    zone = shapely.box(6, 6, 30, 30)
    field = LocalField(PAPER_FRAME, shapely.box(-4, -4, 200, 200), (zone,), (150.0, 150.0))
    grid = rasterize(field, 1.0, 5.0, 5.0, 0.0)
    kept = reachable(grid)
    assert kept.dropped_pieces >= 1 and 0 < kept.dropped_m2 < 0.01 * grid.free_area_m2
    assert kept.grid.free_area_m2 == pytest.approx(grid.free_area_m2 - kept.dropped_m2)
    plan = plan_field(field, PlanSettings(seed=1, n1=50, fence_margin_m=5, nofly_margin_m=5))
    assert plan.unreachable_m2 == kept.dropped_m2
    halves = LocalField(PAPER_FRAME, shapely.box(0, 0, 200, 100),
                        (shapely.box(95, -10, 105, 110),), (20.0, 20.0))
    with pytest.raises(PlanningError, match="falls apart into 2 disconnected pieces"):
        plan_field(halves, PlanSettings(seed=1, n1=50))


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 24), st.integers(1, 24), st.floats(0.0, 1.0), st.integers(0, 2**32 - 1))
def test_pieces_are_numbered_and_bounded_as_scipy_ndimage_does(rows, cols, share, seed):
    """The 4-connected pieces of a mask, labelled in the row-major order of their first cell
    with their bounding slices: what the decomposition and the metrics took from
    scipy.ndimage before, cell for cell."""
    from scipy.ndimage import find_objects, label

    mask = np.random.default_rng(seed).random((rows, cols)) < share
    want, count = label(mask)
    labels, pieces = label_pieces(mask)
    same, windows = piece_windows(mask)
    assert pieces == count and np.array_equal(labels, want) and np.array_equal(same, want)
    assert windows == find_objects(want)
