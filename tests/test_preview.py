"""preview.png: drawn for the paper case, a field with several no-fly zones, and 10 k legs;
it names the field by its file name and says where on Earth the field lies."""

from __future__ import annotations

import time
from dataclasses import replace

import matplotlib.pyplot as plt
import numpy as np
import pytest

from chaosmission.field.projection import LocalFrame, latitude_text, longitude_text
from chaosmission.mission.preview import (
    DegreeFormatter,
    degree_decimals,
    edge_degrees,
    leg_kinds,
    preview_title,
    render_preview,
    visit_grid,
    write_preview,
)
from chaosmission.mission.sorties import plan_sorties
from chaosmission.planning.pipeline import PlanSettings, plan_field
from tests.conftest import MISSIONS, PAPER_FIELD

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def farm():
    plan = plan_field(str(MISSIONS / "farm.geojson"), PlanSettings(seed=6))
    return plan, plan_sorties(plan)


def test_the_paper_case_preview_is_a_png(tmp_path):
    plan = plan_field(PAPER_FIELD, PlanSettings(seed=1, fence_margin_m=0, nofly_margin_m=0))
    out = write_preview(plan, plan_sorties(plan), tmp_path / "preview.png")
    assert out.read_bytes()[:8] == PNG_SIGNATURE
    assert [p.name for p in tmp_path.iterdir()] == ["preview.png"]


def test_both_panels_show_what_they_claim(farm):
    plan, patrol = farm
    figure = render_preview(plan, patrol)
    field_ax, heat_ax = figure.axes[:2]
    labels = {t.get_text() for t in field_ax.get_legend().get_texts()}
    assert {"geofence", "no-fly zone", "no-fly margin 10 m", "sub-regions", "safety zones",
            "transitions", "legs to/from home", "home"} <= labels
    assert f"{patrol.coverage_after[-1]:.1%}" in heat_ax.get_title()
    assert field_ax.get_aspect() == 1.0
    plt.close(figure)
    counts, corners_x, corners_y = visit_grid(plan, patrol)
    assert corners_x.shape == (counts.shape[0] + 1, counts.shape[1] + 1)
    assert counts.max() > 0 and counts.mask.any() and not counts.mask.all()


def test_legs_home_are_not_chaotic_and_transitions_are_found(farm):
    plan, patrol = farm
    kinds = [leg_kinds(plan, s) for s in patrol.sorties]
    for sortie, (chaotic, transition) in zip(patrol.sorties, kinds, strict=True):
        assert len(chaotic) == len(sortie.xy) - 1
        assert not (transition & ~chaotic).any()
        assert chaotic.sum() == sortie.path_last - sortie.path_first
    assert any(t.any() for _, t in kinds)


def test_ten_thousand_legs_render_quickly(farm, tmp_path):
    plan, patrol = farm
    sortie = patrol.sorties[0]
    rng = np.random.default_rng(0)
    region = plan.decomposition.subregions[0].rect
    uv = np.column_stack([rng.uniform(region.u0, region.u1, 10_000),
                          rng.uniform(region.v0, region.v1, 10_000)])
    xy = np.column_stack(plan.grid.to_local(uv[:, 0], uv[:, 1]))
    long = replace(sortie, uv=uv, xy=xy, chaotic=slice(0, len(uv)), path_first=0)
    start = time.perf_counter()
    write_preview(plan, replace(patrol, sorties=(long,)), tmp_path / "long.png")
    assert time.perf_counter() - start < 10.0


def test_the_title_names_the_field_by_its_file_name_only(farm):
    plan, patrol = farm
    title = preview_title(plan, patrol)
    assert title.startswith("farm.geojson: 3 sorties, ") and title.endswith(" min as px4 flies it")
    assert str(MISSIONS) not in title and "/" not in title
    assert str(plan.seed) not in title
    figure = render_preview(plan, patrol)
    assert figure.get_suptitle() == title
    plt.close(figure)
    assert preview_title(replace(plan, field=None), patrol).startswith("field: ")


def _degrees(label: str) -> float:
    """``47.394 N`` -> 47.394, ``33.86 S`` -> -33.86."""
    number, hemisphere = label.split()
    return float(number) * (-1 if hemisphere in "SW" else 1)


def _shown(axis) -> list:
    """The tick labels drawn on ``axis`` (the locator also labels ticks beyond its ends)."""
    low, high = sorted(axis.get_view_interval())
    return [t for t in axis.get_ticklabels() if low <= t.get_position()[
        0 if axis.axis_name == "x" else 1] <= high]


def test_the_field_panel_ticks_its_edges_in_degrees_where_they_lie(farm):
    plan, patrol = farm
    figure = render_preview(plan, patrol)
    figure.canvas.draw()
    field_ax = figure.axes[0]
    top, right = field_ax.child_axes
    x1, y1 = field_ax.get_xlim()[1], field_ax.get_ylim()[1]
    to_parent = field_ax.transData.inverted()
    lon_labels = [t.get_text() for t in _shown(top.xaxis)]
    lat_labels = [t.get_text() for t in _shown(right.yaxis)]
    assert len(lon_labels) >= 2 and all(t.endswith(" E") for t in lon_labels)
    assert len(lat_labels) >= 2 and all(t.endswith(" N") for t in lat_labels)
    assert len(set(lon_labels)) == len(lon_labels) and len(set(lat_labels)) == len(lat_labels)
    # Each tick stands where the projection puts its degree on that edge.
    for label in lon_labels:
        x = to_parent.transform(top.transData.transform((_degrees(label), 0)))[0]
        lon, _ = plan.local.frame.to_geo(np.array([x]), np.array([y1]))
        assert lon[0] == pytest.approx(_degrees(label), abs=1e-7)
    for label in lat_labels:
        y = to_parent.transform(right.transData.transform((0, _degrees(label))))[1]
        _, lat = plan.local.frame.to_geo(np.array([x1]), np.array([y]))
        assert lat[0] == pytest.approx(_degrees(label), abs=1e-7)
    # The centre plan and show print (47.39347 N, 8.54803 E) lies between the ticks.
    assert min(map(_degrees, lon_labels)) < 8.54803 < max(map(_degrees, lon_labels))
    assert min(map(_degrees, lat_labels)) < 47.39347 < max(map(_degrees, lat_labels))
    # The legend stands clear of the latitude ticks.
    legend = field_ax.get_legend().get_window_extent()
    assert all(legend.x0 > t.get_window_extent().x1 for t in _shown(right.yaxis))
    plt.close(figure)


def test_degree_labels_have_the_decimals_their_step_needs():
    assert degree_decimals([8.546, 8.548, 8.55]) == 3
    assert degree_decimals([47.3925, 47.395, 47.3975]) == 4
    assert degree_decimals([8.0, 9.0, 10.0]) == 0
    assert degree_decimals([0.1234567, 0.1234568]) == 6
    assert DegreeFormatter(latitude_text).format_ticks([-33.87, -33.86, -33.85]) == [
        "33.87 S", "33.86 S", "33.85 S"]
    assert DegreeFormatter(longitude_text).format_ticks([-70.6505, -70.65]) == [
        "70.6505 W", "70.6500 W"]


def test_edge_degrees_go_both_ways_off_the_centre_lines():
    frame = LocalFrame(-70.65, -33.45)
    lon_of, x_of = edge_degrees(frame, "x", 800.0, (-1000.0, 1000.0))
    x = np.array([-900.0, 0.0, 900.0])
    lon, _ = frame.to_geo(x, np.full(3, 800.0))
    assert lon_of(x) == pytest.approx(lon, abs=1e-8)
    assert x_of(lon_of(x)) == pytest.approx(x, abs=0.01)
    lat_of, y_of = edge_degrees(frame, "y", -800.0, (-1000.0, 1000.0))
    _, lat = frame.to_geo(np.full(3, -800.0), x)
    assert lat_of(x) == pytest.approx(lat, abs=1e-8) and (np.diff(lat_of(x)) > 0).all()
    assert y_of(lat_of(x)) == pytest.approx(x, abs=0.01)
