"""Safe legs between any two points of the free area, checked by the independent gate."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from chaosmission.core.errors import PlanningError, SafetyViolation
from chaosmission.planning.pipeline import PlanSettings, plan_field
from chaosmission.planning.routing import Router, route
from chaosmission.planning.safety import check_path
from tests.conftest import PAPER_FIELD, random_fields


def _gate(plan, start, leg):
    uv = np.array([start, *leg])
    xy = np.column_stack(plan.grid.to_local(uv[:, 0], uv[:, 1]))
    return check_path(xy, plan.local, plan.settings.fence_margin_m, plan.settings.nofly_margin_m)


def test_a_leg_around_the_paper_obstacle_is_safe_where_the_straight_line_is_not():
    plan = plan_field(PAPER_FIELD, PlanSettings(seed=1, fence_margin_m=5, nofly_margin_m=10))
    u, v = plan.grid.to_grid_frame(np.array([10.0, 90.0]), np.array([10.0, 90.0]))
    start, end = (float(u[0]), float(v[0])), (float(u[1]), float(v[1]))
    leg = route(plan.decomposition, start, end)
    assert leg[-1] == end and leg[0] != start
    _gate(plan, start, leg)
    with pytest.raises(SafetyViolation, match="no-fly"):
        _gate(plan, start, [end])


def test_each_change_of_sub_region_costs_at_most_two_points():
    plan = plan_field("missions/farm.geojson", PlanSettings(seed=2))
    router = Router(plan.decomposition)
    regions = plan.decomposition.subregions
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = rng.choice(len(regions), 2, replace=False)
        ra, rb = regions[a].rect, regions[b].rect
        start, end = ra.centre, rb.centre
        chain = router.chain(int(a), int(b))
        raw = router.rectangle_leg(start, end, int(a), int(b))
        assert len(raw) <= 2 * (len(chain) - 1) + 1
        _gate(plan, start, raw)
        short = router.route(start, end, int(a), int(b))
        assert len(short) <= len(raw)
        _gate(plan, start, short)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(field=random_fields(), picks=st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)),
                                             min_size=2, max_size=6))
def test_routed_legs_between_random_path_points_pass_the_gate(field, picks):
    try:
        plan = plan_field(field, PlanSettings(seed=3, n1=60, resolution_m=2.0))
    except PlanningError:
        assume(False)
    router = Router(plan.decomposition)
    n = len(plan.path.uv)
    for a, b in picks:
        i, j = int(a * (n - 1)), int(b * (n - 1))
        start, end = tuple(plan.path.uv[i]), tuple(plan.path.uv[j])
        leg = router.route(start, end, int(plan.path.region[i]), int(plan.path.region[j]))
        assert not leg or leg[-1] == (float(end[0]), float(end[1]))
        _gate(plan, start, leg or [start])
