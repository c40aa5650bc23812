"""Sorties: within the vehicle's storage and battery, safe end to end, continuing the path."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from chaosmission.core.errors import PlanningError
from chaosmission.field.projection import LocalField
from chaosmission.mission.build import MissionSettings
from chaosmission.mission.sorties import SortieError, SortieLimits, plan_sorties
from chaosmission.planning.flight_model import FlightModel
from chaosmission.planning.metrics import covered_cells
from chaosmission.planning.pipeline import PlanSettings, plan_field
from chaosmission.planning.safety import check_path
from tests.conftest import PAPER_FRAME, random_fields


def _one_leg_fits(plan, limits, mission, first):
    """Whether a sortie flying only the path's leg from waypoint ``first`` fits ``limits``."""
    from chaosmission.mission.sorties import _Splitter

    splitter = _Splitter(plan, limits, mission)
    out = splitter._leg_out(first)
    seconds = splitter._seconds(splitter._polyline(out, first, first + 1), splitter._sized_end)
    return (seconds <= splitter.max_time_s
            and splitter._sortie_items(out, first, first + 1) <= limits.max_items)


def _check_patrol(plan, patrol, limits, mission=None):
    home = np.array(patrol.home_xy)
    for k, sortie in enumerate(patrol.sorties):
        assert sortie.index == k + 1
        assert sortie.items <= limits.max_items
        assert sortie.flight_time_s <= limits.endurance_min * 60 + 1e-6
        np.testing.assert_allclose(sortie.xy[0], home, atol=1e-6)
        np.testing.assert_allclose(sortie.xy[-1], home, atol=1e-6)
        check_path(sortie.xy, plan.local, plan.settings.fence_margin_m,
                   plan.settings.nofly_margin_m)
        chaotic = sortie.uv[sortie.chaotic]
        np.testing.assert_array_equal(chaotic, plan.path.uv[sortie.path_first:sortie.path_last + 1])
    for before, after in zip(patrol.sorties, patrol.sorties[1:], strict=False):
        # Each sortie starts where the last one ended, so that the leg between them is flown
        # (past that point only when not even that leg fits a battery).
        assert after.path_first in (before.path_last, before.path_last + 1)
        assert after.path_last > after.path_first or after.path_first == before.path_last + 1
        if after.path_first == before.path_last + 1 and limits.budget_km is None:
            assert not _one_leg_fits(plan, limits, mission or MissionSettings(), before.path_last)
        assert after.coverage_after >= before.coverage_after


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(field=random_fields(), max_items=st.integers(8, 80), endurance=st.floats(1.5, 8),
       speed=st.floats(2, 12), firmware=st.sampled_from(["px4", "ardupilot"]),
       end=st.sampled_from(["land", "rtl", "loiter"]))
def test_no_sortie_exceeds_a_limit_and_every_sortie_passes_the_gate(
        field, max_items, endurance, speed, firmware, end):
    try:
        plan = plan_field(field, PlanSettings(seed=5, n1=150, resolution_m=2.0))
    except PlanningError:
        assume(False)
    limits = SortieLimits(max_items=max_items, endurance_min=endurance)
    mission = MissionSettings(speed_m_s=speed, firmware=firmware, end=end, altitude_m=20)
    try:
        patrol = plan_sorties(plan, limits, mission)
    except SortieError as exc:
        assert "sub-region" in str(exc)
        return
    _check_patrol(plan, patrol, limits, mission)
    assert patrol.sorties[-1].path_last == len(plan.path.uv) - 1
    assert patrol.stopped_by == "path end"


def _walled_field() -> LocalField:
    """Home bottom-left; a wall in the middle that only a detour over its top gets around."""
    wall = shapely.box(140, 0, 160, 75)
    return LocalField(PAPER_FRAME, shapely.box(0, 0, 300, 120), (wall,), (20.0, 20.0))


def test_rtl_is_only_used_where_the_straight_line_home_is_safe():
    plan = plan_field(_walled_field(), PlanSettings(seed=11, n1=400))
    patrol = plan_sorties(plan, SortieLimits(max_items=12, endurance_min=10),
                          MissionSettings(end="rtl"))
    _check_patrol(plan, patrol, SortieLimits(max_items=12, endurance_min=10))
    wall = plan.local.nofly[0].buffer(plan.settings.nofly_margin_m)
    used = set()
    for sortie in patrol.sorties:
        last = sortie.xy[sortie.chaotic.stop - 1]
        crosses = shapely.LineString([last, patrol.home_xy]).intersects(wall)
        assert sortie.end_used == ("land" if crosses else "rtl")
        assert sortie.end_action == "rtl"
        used.add(sortie.end_used)
        if sortie.end_used == "rtl":
            np.testing.assert_allclose(sortie.xy[-2], last)
            # PX4's RTL flies home at MPC_XY_CRUISE (5 m/s), not the mission's 8 m/s, and
            # descends to RTL_DESCEND_ALT before it lands.
            model = FlightModel("px4", 8.0)
            home_m = float(np.hypot(*(sortie.uv[-1] - sortie.uv[-2])))
            assert sortie.time.landing_s == pytest.approx(model.rtl_s(home_m, 40.0))
            assert sortie.time.landing_s > model.landing_s(40.0) + home_m / 5.0
    assert used == {"land", "rtl"}


def test_the_budget_stops_the_patrol():
    plan = plan_field("missions/farm.geojson", PlanSettings(seed=4))
    full = plan_sorties(plan)
    budget_km = full.total_length_m / 1000 / 2
    patrol = plan_sorties(plan, SortieLimits(budget_km=budget_km))
    assert patrol.stopped_by == "budget"
    assert patrol.total_length_m <= budget_km * 1000
    assert patrol.sorties[-1].path_last < full.sorties[-1].path_last
    _check_patrol(plan, patrol, SortieLimits(budget_km=budget_km))
    far_start = plan_field(_walled_field(), PlanSettings(seed=3, start_xy=(250.0, 100.0)))
    with pytest.raises(SortieError, match=r"budget 0.01 km is less than .* sub-region \d+"):
        plan_sorties(far_start, SortieLimits(budget_km=0.01))


def test_a_region_out_of_reach_is_named_with_its_distance():
    plan = plan_field(_walled_field(), PlanSettings(seed=11, n1=100))
    with pytest.raises(SortieError, match=r"sub-region \d+ \(path waypoint \d+\) is [\d.]+ km"):
        plan_sorties(plan, SortieLimits(endurance_min=0.9), MissionSettings(speed_m_s=2,
                                                                            altitude_m=20))
    with pytest.raises(SortieError, match="mission items"):
        plan_sorties(plan, SortieLimits(max_items=5), MissionSettings(firmware="ardupilot"))


def test_without_home_the_path_start_is_home_and_said_so():
    field = LocalField(PAPER_FRAME, shapely.box(0, 0, 100, 100), (shapely.box(30, 30, 70, 70),))
    plan = plan_field(field, PlanSettings(seed=2))
    patrol = plan_sorties(plan)
    assert "path start" in patrol.home_source
    grid_home = plan.grid.to_grid_frame(*patrol.home_xy)
    np.testing.assert_allclose(np.ravel(grid_home), plan.path.uv[0], atol=1e-9)


def test_coverage_after_the_last_sortie_is_that_of_the_whole_flown_path():
    plan = plan_field("missions/farm.geojson", PlanSettings(seed=8))
    patrol = plan_sorties(plan)
    flown = np.vstack([s.uv for s in patrol.sorties])
    seen = plan.coverage_grid  # R: what the camera can reach
    exact = covered_cells(seen, flown, plan.settings.swath_m).sum() / seen.free.sum()
    assert patrol.coverage_after[-1] == pytest.approx(exact, abs=1e-4)
    added = sum(s.coverage_added for s in patrol.sorties)
    assert added == pytest.approx(patrol.coverage_after[-1])


def test_the_sorties_see_every_cell_the_path_sees():
    """The leg between two sorties is flown by the second, so that a complete pass's figure
    is what the tracks see (dropping it cost lshape's complete pass 0.3 points of R)."""
    plan = plan_field("missions/farm.geojson", PlanSettings(seed=8, until_coverage=0.995,
                                                            score_predictability=False))
    patrol = plan_sorties(plan, SortieLimits(endurance_min=8.0))
    assert len(patrol.sorties) >= 5
    seen = plan.coverage_grid
    by_path = covered_cells(seen, plan.path.uv, plan.settings.swath_m)
    by_sorties = np.zeros_like(by_path)
    for sortie in patrol.sorties:
        by_sorties |= covered_cells(seen, sortie.uv, plan.settings.swath_m)
    assert not (by_path & ~by_sorties).any()
    assert patrol.path_waypoints_flown == len(plan.path.uv)


def test_only_a_leg_that_fits_no_sortie_of_its_own_is_left_out():
    """With room for a single waypoint per sortie, a sortie cannot always fly on from where
    the last one ended; then, and only then, the next starts one waypoint later."""
    plan = plan_field("missions/farm.geojson", PlanSettings(seed=5, until_coverage=0.5,
                                                            score_predictability=False))
    limits = SortieLimits(max_items=6)
    patrol = plan_sorties(plan, limits)
    _check_patrol(plan, patrol, limits)
    pairs = list(zip(patrol.sorties, patrol.sorties[1:], strict=False))
    assert any(after.path_first == before.path_last + 1 for before, after in pairs)
    assert any(after.path_first == before.path_last for before, after in pairs)
    assert patrol.sorties[-1].path_last == len(plan.path.uv) - 1


@pytest.mark.parametrize(("name", "seed"), [("farm", 5), ("farm", 7), ("lshape", 5)])
def test_sorties_are_even_and_as_few_as_the_greedy_split(name, seed):
    """Sortie by sortie the longest run that fits gave 19.8, 19.9 and 10.4 min on the farm
    (seed 5): the last one a stub. The same number, evened out, fly within a tenth."""
    from chaosmission.mission.sorties import _Splitter
    from tests.conftest import MISSIONS

    plan = plan_field(str(MISSIONS / f"{name}.geojson"),
                      PlanSettings(seed=seed, score_predictability=False,
                                   tracking_allowance_m=3.0))
    limits, mission = SortieLimits(), MissionSettings()
    patrol = plan_sorties(plan, limits, mission)
    greedy = _Splitter(plan, limits, mission)._ends(0, limits.endurance_min * 60)
    assert len(patrol.sorties) == len(greedy) >= 3
    times = [s.flight_time_s for s in patrol.sorties]
    assert min(times) >= 0.9 * max(times), times
    _check_patrol(plan, patrol, limits)


def test_a_sortie_adding_almost_nothing_is_named():
    from chaosmission.mission.sorties import meagre, meagre_note

    assert meagre([0.4, 0.3, 0.05]) == [3] and meagre([0.4, 0.3, 0.2]) == [] and meagre([0.1]) == []
    assert meagre_note([0.4, 0.3, 0.05], [1190.0, 1180.0, 306.0]) == (
        "sortie 3 adds 5.0% in 5.1 min: less than a quarter of the 25.0% a sortie adds on "
        "average (it flies over ground the others have seen)")
