"""The paper's case (section 5), reproduced in exact local metres (1 paper unit = 10 m)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from chaosmission.mission.outputs import safety_zones
from chaosmission.planning.chaos import TWO_PI, AffineMap
from chaosmission.planning.coverage import COVERAGE, TRANSITION, connected_path
from chaosmission.planning.pipeline import PlanSettings, plan_field

PAPER = dict(method="paper", fence_margin_m=0.0, nofly_margin_m=0.0, resolution_m=1.0,
             grid_angle=0.0)
# NOTES.md's table, x 10: corner (a, b) and size (w, h) of each sub-region.
SUBREGIONS = {"ABC": (0, 70, 100, 30), "H": (0, 30, 30, 40), "D": (70, 30, 30, 40),
              "EFG": (0, 0, 100, 30)}
# Tables 2-3: the safety zones (corner) and the sub-region each lies in.
SAFETY_ZONES = {(70, 70): "ABC", (70, 0): "EFG", (0, 0): "EFG", (0, 70): "ABC"}


def plan(paper_field, start, n1=420, loops=1, seed=1):
    return plan_field(paper_field, PlanSettings(n1=n1, loops=loops, seed=seed, start_xy=start,
                                                **PAPER))


def region_names(p) -> dict[int, str]:
    by_box = {v: k for k, v in SUBREGIONS.items()}
    return {r.id: by_box[(r.rect.u0, r.rect.v0, r.rect.width, r.rect.height)]
            for r in p.decomposition.subregions}


def test_four_subregions_with_the_papers_corners_and_sizes(paper_field):
    p = plan(paper_field, (30, 80))
    boxes = {(r.rect.u0, r.rect.v0, r.rect.width, r.rect.height)
             for r in p.decomposition.subregions}
    assert boxes == set(SUBREGIONS.values())
    assert p.decomposition.method in ("top_bottom", "bottom_top", "left_right", "right_left")


def test_affine_parameters_of_table_1(paper_field):
    p = plan(paper_field, (30, 80))
    names = region_names(p)
    for r in p.decomposition.subregions:
        a, b, w, h = SUBREGIONS[names[r.id]]
        affine = AffineMap.onto(r.rect)
        assert (affine.a, affine.b) == (a, b)
        assert affine.c == pytest.approx(w / TWO_PI, rel=1e-15)
        assert affine.d == pytest.approx(h / TWO_PI, rel=1e-15)


def test_safety_zones_of_tables_2_and_3(paper_field):
    p = plan(paper_field, (30, 80))
    names = region_names(p)
    zones = {(z.rect.u0, z.rect.v0): names[z.host] for z in safety_zones(p)}
    assert zones == SAFETY_ZONES
    assert all((z.rect.width, z.rect.height) == (30, 30) for z in safety_zones(p))


def test_iterations_split_150_60_60_150_for_n1_420(paper_field):
    p = plan(paper_field, (30, 80))
    names = region_names(p)
    counts = {names[int(r)]: int(n) for r, n in zip(*np.unique(
        p.path.region[p.path.kind == COVERAGE], return_counts=True), strict=True)}
    assert counts == {"ABC": 150, "H": 60, "D": 60, "EFG": 150}


@pytest.mark.parametrize("start", [(30, 80), (80, 20)])
def test_one_loop_takes_4_to_6_transition_steps(paper_field, start):
    p = plan(paper_field, start)
    assert p.path.nt in (4, 5, 6)
    assert p.metrics.nt == p.path.nt
    assert len(p.path.transitions) == 4
    assert p.path.max_transition_steps <= 2
    assert len(p.path.uv) == 1 + 420 + p.path.nt


@pytest.mark.parametrize("start", [(30, 80), (80, 20)])
def test_100_loops_of_84_take_500_to_570_transition_steps(paper_field, start):
    p = plan(paper_field, start, n1=84, loops=100)
    assert 500 <= p.path.nt <= 570
    assert p.path.max_transition_steps <= 2


@pytest.mark.parametrize("n1,loops", [(420, 1), (8400, 1), (84, 100)])
def test_no_segment_touches_the_obstacle_interior(paper_field, n1, loops):
    p = plan(paper_field, (30, 80), n1=n1, loops=loops)
    segments = shapely.linestrings(np.stack([p.xy[:-1], p.xy[1:]], axis=1))
    inside = shapely.length(shapely.intersection(segments, shapely.box(30, 30, 70, 70)))
    assert inside.max() < 1e-9
    assert p.gate.legs == len(p.xy) - 1
    assert p.metrics.max_transition_steps <= 2


def test_the_path_starts_at_the_start_point_and_is_reproducible(paper_field):
    a, b = plan(paper_field, (30, 80)), plan(paper_field, (30, 80))
    assert tuple(a.xy[0]) == pytest.approx((30, 80))
    np.testing.assert_array_equal(a.xy, b.xy)


def test_transitions_are_counted_as_nt(paper_field):
    p = plan(paper_field, (80, 20), n1=84, loops=3)
    assert p.path.nt == int((p.path.kind == TRANSITION).sum())
    assert p.path.nt == sum(steps for _, steps in p.path.transitions)


def test_the_paper_case_file_gives_the_same_decomposition():
    pytest.importorskip("chaosmission.field.reader")
    path = Path(__file__).resolve().parents[1] / "missions" / "paper_case.geojson"
    p = plan_field(str(path), PlanSettings(method="paper", n1=420, seed=3, fence_margin_m=0.0,
                                           nofly_margin_m=0.0, resolution_m=1.0))
    boxes = sorted((round(r.rect.u0 - p.grid.origin_u, 6), round(r.rect.v0 - p.grid.origin_v, 6),
                    round(r.rect.width, 6), round(r.rect.height, 6))
                   for r in p.decomposition.subregions)
    assert boxes == sorted(SUBREGIONS.values())
    assert math.isclose(p.grid.free_area_m2, 8400.0)
    assert p.path.nt in (4, 5, 6)


@pytest.mark.parametrize("order", ["cw", "ccw", "random"])
def test_the_closed_walk_heads_back_to_its_start(paper_field, order):
    parts = plan(paper_field, (50, 85), n1=8).decomposition
    top, bottom = parts.region_of(50, 85), parts.region_of(50, 15)
    rng = np.random.default_rng(0)
    sides = {parts.region_of(15, 50), parts.region_of(85, 50)}
    closed = connected_path(parts, top, order, rng, [bottom])
    assert closed[0] == top and closed[2] == bottom and {closed[1], closed[3]} <= sides
    assert len(closed) == 4
