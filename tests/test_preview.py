"""preview.png: drawn for the paper case, a field with several no-fly zones, and 10 k legs."""

from __future__ import annotations

import time
from dataclasses import replace

import matplotlib.pyplot as plt
import numpy as np
import pytest

from chaosmission.mission.preview import leg_kinds, render_preview, visit_grid, write_preview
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
