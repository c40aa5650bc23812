"""The safety gate, and the planner's construction checked by it on random fields."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chaosmission.core.errors import PlanningError, SafetyViolation
from chaosmission.field.projection import LocalField
from chaosmission.planning.coverage import COVERAGE
from chaosmission.planning.pipeline import PlanSettings, plan_field
from chaosmission.planning.safety import check_path
from tests.conftest import PAPER_FIELD, PAPER_FRAME, random_fields


def test_a_leg_through_the_obstacle_is_a_violation():
    with pytest.raises(SafetyViolation, match="leg 1 .* enters no-fly zone 0"):
        check_path(np.array([[10, 10], [20, 20], [80, 80]]), PAPER_FIELD, 0.0, 0.0)


def test_a_leg_along_the_obstacle_edge_is_allowed_with_margin_zero():
    result = check_path(np.array([[30, 10], [30, 90], [10, 70], [90, 70]]), PAPER_FIELD, 0.0, 0.0)
    assert result.legs == 3
    assert result.min_nofly_clearance_m == 0.0


def test_a_leg_leaving_the_fence_is_a_violation():
    with pytest.raises(SafetyViolation, match="leaves the geofence"):
        check_path(np.array([[10, 10], [-5, 50]]), PAPER_FIELD, 0.0, 0.0)


def test_margins_are_exact_distances():
    ok = np.array([[5, 5], [5, 95]])
    assert check_path(ok, PAPER_FIELD, 5.0, 0.0).min_fence_clearance_m == pytest.approx(5.0)
    with pytest.raises(SafetyViolation, match="5 m margin"):
        check_path(ok - [0.01, 0], PAPER_FIELD, 5.0, 0.0)
    with pytest.raises(SafetyViolation, match="10 m margin"):
        check_path(np.array([[21, 10], [21, 90]]), PAPER_FIELD, 0.0, 10.0)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(field=random_fields(size=160.0), seed=st.integers(0, 2**64 - 1),
       fence_margin=st.sampled_from([0.0, 2.0, 5.0]), nofly_margin=st.sampled_from([0.0, 3.0]),
       order=st.sampled_from(["cw", "ccw", "random"]), method=st.sampled_from(["paper", "guided"]))
def test_random_fields_give_safe_paths_visiting_every_subregion(field, seed, fence_margin,
                                                                nofly_margin, order, method):
    try:
        plan = plan_field(field, PlanSettings(
            method=method, n1=60, loops=2, order=order, seed=seed, resolution_m=2.0,
            fence_margin_m=fence_margin, nofly_margin_m=nofly_margin))
    except PlanningError:
        return  # disconnected or empty free space: refused, not flown
    # plan_field ran the gate; run it again on the returned lon/lat path, reprojected.
    x, y = field.frame.to_local(plan.lonlat[:, 0], plan.lonlat[:, 1])
    check_path(np.column_stack([x, y]), field, fence_margin, nofly_margin)
    if method == "paper":
        visited = set(plan.path.region[plan.path.kind == COVERAGE].tolist())
        assert visited == {r.id for r in plan.decomposition.subregions}
    else:  # the guided method enters every roomy sub-region at least once
        entered = set(plan.path.region.tolist())
        roomy = {r.id for r in plan.decomposition.subregions
                 if min(r.rect.width, r.rect.height) >= plan.settings.swath_m}
        assert roomy <= entered
    assert plan.path.max_transition_steps <= 2


def test_disconnected_free_space_is_refused():
    wall = shapely.box(48, -1, 52, 101)
    field = LocalField(PAPER_FRAME, shapely.box(0, 0, 100, 100), (wall,), None)
    with pytest.raises(PlanningError, match="2 disconnected pieces"):
        plan_field(field, PlanSettings(seed=1, fence_margin_m=0, nofly_margin_m=0))


def test_home_outside_the_free_area_is_refused():
    field = LocalField(PAPER_FRAME, shapely.box(0, 0, 100, 100), (), (1.0, 1.0))
    with pytest.raises(PlanningError, match="home .* not in the free area"):
        plan_field(field, PlanSettings(seed=1, fence_margin_m=5.0))


def test_bundle_gate_refuses_the_px4_sample_whose_rtl_crosses_an_exclusion():
    """PX4's geofence-avoidance test plan returns home straight through a no-fly polygon."""
    from tests.conftest import SAMPLES

    plan = SAMPLES / "px4_multicopter_mission_geofence_avoid.plan"
    if not plan.exists():
        pytest.skip("shared/samples is not beside the repository")
    from chaosmission.mission.qgc_plan import read_plan
    from chaosmission.planning.safety import check_bundle

    with pytest.raises(SafetyViolation, match=r"item \d+ -> item \d+ RTL\) enters no-fly zone"):
        check_bundle(read_plan(plan))


@pytest.fixture(scope="module")
def farm_bundle(tmp_path_factory):
    """The farm's first sortie as QGroundControl reads it, planned once for the tests that
    alter it."""
    from chaosmission.cli.main import main
    from chaosmission.mission.qgc_plan import read_plan
    from tests.conftest import MISSIONS

    out = tmp_path_factory.mktemp("bundle") / "o"
    assert main(["plan", str(MISSIONS / "farm.geojson"), "--seed", "3", "--n1", "40",
                 "--out", str(out), "--format", "plan"]) == 0
    return read_plan(out / "sortie-01.plan")


def test_bundle_gate_passes_a_planned_sortie_and_refuses_a_missing_fence(farm_bundle):
    import dataclasses

    from chaosmission.planning.safety import check_bundle

    bundle = farm_bundle
    assert check_bundle(bundle).legs >= 40
    with pytest.raises(SafetyViolation, match="no inclusion geofence"):
        check_bundle(dataclasses.replace(bundle, fence=()))


def test_points_are_checked_too_not_only_leg_lengths():
    with pytest.raises(SafetyViolation, match="leaves the geofence"):
        check_path(np.array([[500.0, 500.0], [500.0, 500.0]]), PAPER_FIELD, 0.0, 0.0)
    with pytest.raises(SafetyViolation, match="leaves the geofence"):
        check_path(np.array([[500.0, 500.0]]), PAPER_FIELD, 0.0, 0.0)
    with pytest.raises(SafetyViolation, match="no finite position"):
        check_path(np.array([[10.0, 10.0], [np.nan, 5.0]]), PAPER_FIELD, 0.0, 0.0)
    with pytest.raises(SafetyViolation, match="not a finite distance"):
        check_path(np.array([[10.0, 10.0], [20.0, 10.0]]), PAPER_FIELD, float("nan"), 0.0)


def test_bundle_gate_refuses_jumps_and_rally_points_outside_the_fence(farm_bundle):
    import dataclasses

    from chaosmission.core.items import MAV
    from chaosmission.planning.safety import check_bundle

    bundle = farm_bundle
    jump = dataclasses.replace(bundle.mission[3], command=MAV.MAV_CMD_DO_JUMP, x=0, y=0)
    mission = (*bundle.mission[:3], jump, *bundle.mission[4:])
    with pytest.raises(SafetyViolation, match="MAV_CMD_DO_JUMP"):
        check_bundle(dataclasses.replace(bundle, mission=mission))
    far = dataclasses.replace(bundle.rally[0], x=bundle.rally[0].x + 200_000)  # ~2 km north
    with pytest.raises(SafetyViolation, match="rally point 0"):
        check_bundle(dataclasses.replace(bundle, rally=(far,)))


def test_fence_fitting_is_checked_against_the_original_shapes(tmp_path):
    """Fitting farm's fence into 14 items once grew a zone across the map; every leg is now
    gated against the user's zones too, with the full margin."""
    import json

    from chaosmission.cli.main import main
    from chaosmission.field.projection import frame_centred_on
    from chaosmission.field.reader import load_field
    from tests.conftest import MISSIONS

    out = tmp_path / "fit14"
    assert main(["plan", str(MISSIONS / "farm.geojson"), "--out", str(out), "--seed", "2",
                 "--max-fence-items", "14", "--format", "geojson"]) == 0
    field = load_field(MISSIONS / "farm.geojson")
    frame = frame_centred_on(field.geofence)
    zones = shapely.union_all([frame.geometry_to_local(z) for z in field.nofly])
    for sortie in sorted(out.glob("sortie-*.geojson")):
        line = next(f for f in json.loads(sortie.read_text())["features"]
                    if f["geometry"]["type"] == "LineString")
        lon, lat = np.array(line["geometry"]["coordinates"]).T
        x, y = frame.to_local(lon, lat)
        assert shapely.distance(shapely.LineString(np.column_stack([x, y])), zones) >= 9.98
