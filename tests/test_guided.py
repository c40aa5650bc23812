"""The default (guided) method: keyed orbits, coverage per metre, goals and completion."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from chaosmission.chaos import iterate
from chaosmission.coverage import COMPLETION, COVERAGE, PERIMETER
from chaosmission.decomposition import Rect
from chaosmission.errors import PlanningError
from chaosmission.guided import KeyedOrbits, interior, key_from_seed
from chaosmission.metrics import length_for_coverage
from chaosmission.pipeline import PlanSettings, plan_field
from chaosmission.projection import LocalField
from tests.conftest import PAPER_FIELD, PAPER_FRAME

SQUARE = LocalField(PAPER_FRAME, shapely.box(0, 0, 100, 100), (), None)
OPEN = dict(fence_margin_m=0.0, nofly_margin_m=0.0, swath_m=5.0)


def test_keyed_orbits_are_reproducible_and_depend_on_the_key():
    a, b = KeyedOrbits(key_from_seed(7), 4), KeyedOrbits(key_from_seed(7), 4)
    c = KeyedOrbits(key_from_seed(8), 4)
    np.testing.assert_array_equal(a.advance(), b.advance())
    assert not np.allclose(a.states, c.advance())
    before = a.states[2].copy()
    a.rekey(2)
    assert not np.allclose(a.states[2], before)
    with pytest.raises(ValueError, match="128 bits"):
        KeyedOrbits(b"short", 2)


def test_keyed_states_are_uniform_on_the_torus():
    orbits = KeyedOrbits(key_from_seed(2**100 + 5), 1)
    states = np.array([orbits._fresh() for _ in range(20000)])
    counts, _, _ = np.histogram2d(states[:, 0], states[:, 1], bins=8)
    assert counts.min() > 0.8 * counts.mean()


def test_same_seed_same_patrol_other_seed_other_patrol():
    a = plan_field(SQUARE, PlanSettings(seed=11, n1=60, **OPEN))
    b = plan_field(SQUARE, PlanSettings(seed=11, n1=60, **OPEN))
    c = plan_field(SQUARE, PlanSettings(seed=12, n1=60, **OPEN))
    np.testing.assert_array_equal(a.path.uv, b.path.uv)
    assert a.path.uv.shape != c.path.uv.shape or not np.allclose(a.path.uv, c.path.uv)


def test_a_waypoint_does_not_give_away_the_next_one():
    """The paper's observer (invert the affine map, step the map) predicts the paper's
    waypoints exactly and the guided ones no better than chance."""
    rect = Rect(0, 0, 100, 100)
    for method, bound in (("paper", None), ("guided", 30.0)):
        p = plan_field(SQUARE, PlanSettings(method=method, seed=3, n1=200, **OPEN))
        chaotic = np.flatnonzero(p.path.kind == COVERAGE)
        chaotic = chaotic[chaotic > 0]
        errors = [np.hypot(*(np.array(iterate(rect, tuple(p.path.uv[i - 1]))) - p.path.uv[i]))
                  for i in chaotic]
        if bound is None:
            assert np.median(errors) < 1e-6
        else:
            assert np.median(errors) > bound


def test_guided_covers_far_more_per_metre_than_the_paper():
    guided = plan_field(SQUARE, PlanSettings(seed=5, until_coverage=0.99, **OPEN))
    paper = plan_field(SQUARE, PlanSettings(method="paper", seed=5, n1=1500, **OPEN))
    ideal = guided.grid.free_area_m2 / 5.0
    g90, g99 = (x / ideal for x in length_for_coverage(guided.grid, guided.path.uv, 5.0,
                                                       (0.9, 0.99)))
    p90, p99 = (x / ideal for x in length_for_coverage(paper.grid, paper.path.uv, 5.0,
                                                       (0.9, 0.99)))
    assert g90 < 1.9 and g99 < 3.0
    assert g90 < p90 / 3 and g99 < p99 / 5


def test_completion_reaches_every_free_cell():
    p = plan_field(PAPER_FIELD, PlanSettings(seed=9, n1=60, complete=True, **OPEN))
    assert p.metrics.coverage_fraction == 1.0
    assert p.metrics.completion_length_m > 0
    assert (p.path.kind == COMPLETION).any()
    assert p.metrics.max_transition_steps <= 2


def test_until_coverage_stops_at_the_goal():
    p = plan_field(PAPER_FIELD, PlanSettings(seed=4, until_coverage=0.9, **OPEN))
    assert 0.9 <= p.metrics.coverage_fraction < 0.97


def test_laps_run_inside_the_subregions():
    p = plan_field(PAPER_FIELD, PlanSettings(seed=2, n1=40, **OPEN))
    laps = p.path.uv[p.path.kind == PERIMETER]
    assert len(laps) >= 5
    for (u, v), region in zip(laps, p.path.region[p.path.kind == PERIMETER], strict=True):
        assert p.decomposition.subregions[region].rect.contains(np.array(u), np.array(v))


def test_interior_collapses_short_sides_to_their_middle():
    assert interior(Rect(0, 0, 10, 4), 2.5) == Rect(2.5, 2.0, 7.5, 2.0)
    assert interior(Rect(0, 0, 10, 10), (0.0, 2.5, 2.5, 0.0)) == Rect(0.0, 2.5, 7.5, 10.0)


def test_the_paper_method_refuses_coverage_goals():
    with pytest.raises(PlanningError, match="need the guided method"):
        plan_field(SQUARE, PlanSettings(method="paper", until_coverage=0.9, seed=1, **OPEN))
