"""The default (guided) method: keyed orbits, coverage per metre, goals and completion."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
import shapely.affinity
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from chaosmission.core.errors import PlanningError
from chaosmission.field.projection import LocalField
from chaosmission.planning.chaos import iterate
from chaosmission.planning.coverage import COMPLETION, COVERAGE, ENTRY, PERIMETER
from chaosmission.planning.decomposition import Rect, decompose
from chaosmission.planning.grid import rasterize
from chaosmission.planning.guided import (
    COMPLETION_DRAWS,
    LAP_MIN_SWATHS,
    CoverageRaster,
    Draw,
    GuidedPolicy,
    KeyedOrbits,
    geometric_median,
    interior,
    key_from_seed,
    pick,
)
from chaosmission.planning.metrics import covered_cells, length_for_coverage, path_length
from chaosmission.planning.pipeline import STEALTH, PlanSettings, plan_field
from chaosmission.planning.routing import INSET_M
from tests.conftest import PAPER_FIELD, PAPER_FRAME

SQUARE = LocalField(PAPER_FRAME, shapely.box(0, 0, 100, 100), (), None)
OPEN = dict(fence_margin_m=0.0, nofly_margin_m=0.0, swath_m=5.0)
# A field of many sub-regions: two slanted no-fly zones cut staircases into the free area.
FIELD_WITH_ZONES = LocalField(PAPER_FRAME, shapely.box(0, 0, 300, 200), (
    shapely.affinity.rotate(shapely.box(60, 60, 120, 90), 30),
    shapely.affinity.rotate(shapely.box(180, 110, 240, 140), -20)), (20.0, 20.0))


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


def test_each_loop_is_a_new_pass_over_the_field():
    """An operator who asks for three loops gets three patrol passes, not one pass and two
    top-ups: each loop on its own covers most of the field, with its own lap, and the
    first loop is the one-loop patrol."""
    one = plan_field(SQUARE, PlanSettings(seed=3, **OPEN))
    three = plan_field(SQUARE, PlanSettings(seed=3, loops=3, **OPEN))
    free = three.grid.free.sum()
    for loop in range(3):
        mine = three.path.loop == loop
        assert (three.path.kind[mine] == PERIMETER).sum() == 5
        assert covered_cells(three.grid, three.path.uv[mine], 5.0).sum() > 0.8 * free
    np.testing.assert_array_equal(three.path.uv[three.path.loop == 0], one.path.uv)
    assert 2.5 < path_length(three.path.uv) / path_length(one.path.uv) < 3.5
    assert three.metrics.surveillance.cells_revisited_share > 0.9


@pytest.mark.parametrize("until, kept", [(0.97, True), (None, False)])
def test_only_a_patrol_without_a_coverage_goal_starts_afresh(until, kept):
    """With a goal, a reset would undo the progress the goal is measured on (and the loops
    would never reach it); without one, a later loop is a new pass."""
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    parts = decompose(grid, min_side_m=5.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(3), until_coverage=until)
    policy.begin((50.0, 50.0))
    policy.revisit(parts, [0])
    policy.cover(parts.subregions[0].rect, (50.0, 50.0), 20)
    covered = policy.raster.covered_cells
    policy.revisit(parts, [0])
    assert (policy.raster.covered_cells == covered) is kept
    assert policy.raster.covered_cells > 0


def test_with_a_coverage_goal_later_loops_only_finish_the_pass():
    p = plan_field(SQUARE, PlanSettings(seed=3, until_coverage=0.97, loops=3, **OPEN))
    assert (p.path.kind == PERIMETER).sum() == 5
    assert p.path.loop.max() >= 1


def test_the_default_pass_is_one_loop_then_the_completion_to_its_goal():
    """One loop of the guided iterations (N1), then the completion phase (loop -1) until
    the goal: the completion heads for what is left."""
    p = plan_field(SQUARE, PlanSettings(seed=3, until_coverage=0.97, **OPEN))
    assert set(p.path.loop.tolist()) <= {0, -1} and (p.path.loop == -1).any()
    assert p.metrics.coverage_fraction >= 0.97


def test_every_pass_laps_every_target_of_a_field_of_several_subregions():
    # Sub-regions six swaths across lapped, so that several are (the default laps fewer).
    one = plan_field(PAPER_FIELD, PlanSettings(seed=2, n1=40, lap_min_swaths=6.0, **OPEN))
    two = plan_field(PAPER_FIELD, PlanSettings(seed=2, n1=40, loops=2, order="random",
                                               lap_min_swaths=6.0, **OPEN))
    laps = one.path.kind == PERIMETER
    assert len(set(one.path.region[laps].tolist())) >= 3
    for loop in (0, 1):
        mine = (two.path.kind == PERIMETER) & (two.path.loop == loop)
        assert set(two.path.region[mine].tolist()) == set(one.path.region[laps].tolist())


def test_laps_run_inside_the_subregions():
    p = plan_field(PAPER_FIELD, PlanSettings(seed=2, n1=40, lap_min_swaths=6.0, **OPEN))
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


def test_without_a_guess_the_pick_is_greedy():
    points = np.array([[[0, 0], [10, 0], [0, 10]]], float)
    score = np.array([[1.0, 3.0, 2.0]])
    assert pick(points, score, None).tolist() == [1]


def test_the_pick_is_the_acceptable_candidate_farthest_from_the_guess():
    points = np.array([[[0, 0], [10, 0], [0, 10], [50, 50]]], float)
    score = np.array([[1.0, 3.0, 2.5, 2.0]])
    guess = np.array([0.0, 0.0])
    # (50, 50) is farthest but scores under 0.8 of the best; (10, 0) and (0, 10) tie at
    # 10 m and the first is kept.
    assert pick(points, score, guess, 0.8).tolist() == [1]
    assert pick(points, score, guess, 0.6).tolist() == [3]
    assert pick(points, score, guess, 1.0).tolist() == [1]


@given(arrays(float, (5, 6), elements=st.floats(0.0, 100.0)),
       arrays(float, (5, 6, 2), elements=st.floats(-100.0, 100.0)),
       arrays(float, (2,), elements=st.floats(-100.0, 100.0)),
       st.floats(0.05, 1.0))
def test_the_pick_never_gives_up_more_than_the_share(score, points, guess, share):
    """Whatever the guess, the flown candidate covers at least ``share`` of the best's new
    cells per metre: steering away from the observer costs at most that."""
    chosen = pick(points, score, guess, share)
    best = score.max(axis=1)
    assert (score[np.arange(5), chosen] >= share * best).all()
    distance = np.hypot(*(points - guess).transpose(2, 0, 1))
    acceptable = score >= share * best[:, None]
    far = np.where(acceptable, distance, -1).max(axis=1)
    assert np.allclose(distance[np.arange(5), chosen], far)


def test_geometric_median_of_a_symmetric_cloud_is_its_centre():
    square = np.array([[0, 0], [10, 0], [0, 10], [10, 10], [5, 5]], float)
    np.testing.assert_allclose(geometric_median(square), [5, 5], atol=1e-6)
    # One far outlier barely moves it (unlike the mean).
    assert np.hypot(*(geometric_median(np.vstack([square, [[1000, 1000]]])) - 5)) < 3


def test_the_planner_flies_the_acceptable_candidate_farthest_from_its_guess(monkeypatch):
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(3), 4)
    policy.begin((50.0, 50.0))
    draw = Draw(Rect(0, 0, 100, 100), 2.5)
    monkeypatch.setattr(policy, "guess", lambda *args, **kwargs: np.array([10.0, 10.0]))
    points = np.array([[20.0, 20.0], [90.0, 90.0], [60.0, 50.0], [12.0, 10.0]])
    score = np.array([1.0, 0.85, 0.9, 0.5])
    assert policy._take(draw, points, score) == (90.0, 90.0)
    # Greed (share 1) flies the best, and a lone acceptable candidate needs no guess.
    policy.accept_share = 1.0
    monkeypatch.setattr(policy, "guess", lambda *args, **kwargs: pytest.fail("no guess"))
    assert policy._take(draw, points, score) == (20.0, 20.0)


def test_the_observer_simulation_follows_the_bar():
    """Candidate sets whose best misses the bar are not flown, so the simulated choices
    leave them out: with an impossible bar there is nothing to simulate."""
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(4), 4)
    policy.begin((50.0, 50.0))
    rect = Rect(0, 0, 100, 100)
    rng = np.random.default_rng(0)
    assert len(policy.choices(Draw(rect, 2.5), policy.last, rng, 32)) >= 32
    assert len(policy.choices(Draw(rect, 2.5, bar=1e9), policy.last, rng, 32)) == 0
    np.testing.assert_allclose(policy.guess(Draw(rect, 2.5, bar=1e9), policy.last, rng),
                               [50, 50])


def test_the_flown_orbit_is_rekeyed_and_the_others_step_on():
    """With pooled draws the flown candidate's orbit is its index modulo the orbit count:
    that orbit gets a fresh state, the others keep the state they stepped to."""
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(9), 4)
    policy.begin((50.0, 50.0))
    draw = Draw(Rect(0, 0, 100, 100), 2.5, pooled=2)
    points, score, _per_metre = policy._draw(draw)
    stepped = policy.orbits.states.copy()
    flown = policy._take(draw, points, score)
    best = int(np.flatnonzero((points == np.asarray(flown)).all(axis=1))[0])
    changed = ~np.all(np.isclose(policy.orbits.states, stepped), axis=1)
    assert changed.tolist() == [i == best % 4 for i in range(4)]


def test_the_planners_guess_draws_come_from_the_key():
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    a, b, c = (GuidedPolicy(grid, 5.0, key_from_seed(s), 4)._guess_rng.random(4)
               for s in (7, 7, 8))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_the_observer_model_steers_away_from_a_guess():
    """Given a guess, the simulated choices move away from it; without one they are the
    greedy choices."""
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(8), 4)
    policy.begin((50.0, 50.0))
    guess = np.array([80.0, 80.0])

    def spread(with_guess):
        chosen = policy.choices(Draw(Rect(0, 0, 100, 100), 2.5), policy.last,
                                np.random.default_rng(1), 400, guess if with_guess else None)
        return np.median(np.hypot(*(chosen - guess).T))

    assert spread(True) > spread(False) + 5.0


def test_transition_steps_range_over_the_whole_zone():
    """A safety zone narrower than a swath does not pin its steps to its centre line,
    where an observer would find them: every point of it is safe."""
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(9), 4)
    policy.begin((50.0, 50.0))
    zone = Rect(40, 60, 60, 62)
    steps = np.array([policy.step(zone, policy.last) for _ in range(40)])
    assert zone.contains(*steps.T).all()
    assert steps[:, 1].min() >= 60 + INSET_M and steps[:, 1].max() <= 62 - INSET_M
    assert steps[:, 1].std() > 0.3


def test_every_completion_leg_covers_new_cells_and_ends_where_it_was_drawn_if_it_can(
        monkeypatch):
    """Each completion waypoint lies in one of the sub-regions offered and its leg covers
    at least one more cell, so the phase ends. A leg whose swath covers an uncovered cell
    ends where its candidate was drawn (at a keyed point); only a candidate whose leg covers
    nothing snaps to an uncovered cell centre. Snapping every one put each waypoint on a
    gap's cell, which an observer who knows the coverage finds within a few metres."""
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(10), 4)
    policy.begin((50.0, 50.0))
    drawn = []
    original = policy._candidates
    monkeypatch.setattr(policy, "_candidates", lambda draw: drawn.append(draw) or original(draw))
    halves = [Rect(0, 0, 50, 100), Rect(50, 0, 100, 100)]
    landed, centres = set(), 0
    while any(policy.has_gaps(r) for r in halves):
        covered = policy.raster.covered_cells
        offered = [r for r in halves if policy.has_gaps(r)]
        which, point = policy.enter(offered, policy.last, True)
        u, v = point[0]
        assert offered[which].contains(u, v) and policy.raster.covered_cells > covered
        centres += (u % 1.0, v % 1.0) == (0.5, 0.5)
        landed.add(halves.index(offered[which]))
    assert policy.raster.fraction == 1.0 and landed == {0, 1}
    assert 0 < centres < len(drawn)
    assert all(d.snap and d.pooled == COMPLETION_DRAWS * len(d.targets)
               and d.margin == INSET_M for d in drawn)


def test_the_observer_snaps_from_the_point_it_guesses_from(monkeypatch):
    """The observer's simulated completion draws decide which candidates snap from its own
    view of the current point, as the planner does from the true one."""
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(10), 4)
    policy.begin((50.0, 10.0))
    seen = []
    original = policy.raster.gains
    monkeypatch.setattr(policy.raster, "gains", lambda start, ends: seen.append(
        tuple(start)) or original(start, ends))
    draw = Draw(Rect(0, 0, 100, 100), INSET_M, snap=True, targets=(Rect(0, 0, 100, 100),))
    policy.choices(draw, (20.0, 30.0), np.random.default_rng(0), 4)
    assert seen and set(seen) == {(20.0, 30.0)}


def test_gap_centres_are_kept_while_no_change_touches_their_window():
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(10), 4)
    policy.begin((10.0, 10.0))
    left, right = Rect(0, 0, 50, 100), Rect(50, 0, 100, 100)
    kept = policy._gap_centres(right)
    policy._fly((10.0, 90.0))  # a leg in the left half only
    assert policy._gap_centres(right) is kept
    assert len(policy._gap_centres(left)) == policy._cells(left).sum()
    policy._fly((90.0, 90.0))  # across both halves
    assert len(policy._gap_centres(right)) == policy._cells(right).sum() < len(kept)
    assert policy.has_gaps(right) and policy.has_gaps(left)


def test_a_completion_candidate_snaps_only_if_its_leg_covers_nothing():
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(10), 4)
    policy.begin((50.0, 10.0))
    policy._fly((50.0, 90.0))  # a covered strip 5 m wide along u = 50
    points = np.array([[50.0, 60.0], [80.0, 60.0]])  # a leg within the strip; one across
    assert (policy.raster.gains(policy.last, points) > 0).tolist() == [False, True]
    snapped, kept = policy._snapped((Rect(0, 0, 100, 100),), np.zeros(2, int), policy.last,
                                    points)
    assert (snapped % 1.0 == 0.5).all() and math.dist(snapped, (50.0, 60.0)) < 4.0
    assert policy.raster.gains(policy.last, snapped[None])[0] > 0
    assert kept.tolist() == [80.0, 60.0]


def test_the_completion_offers_the_gaps_nearest_to_the_drone(monkeypatch):
    """Each completion waypoint is chosen among the current sub-region, if it has gaps, and
    the other sub-regions with gaps nearest to the current point: not the next ones of an
    order fixed when the phase starts, which lie far away once legs have filled gaps out
    of turn (missions/large reached 99 % at 3.9 A/w instead of 3.1)."""
    import chaosmission.planning.coverage as coverage

    offers = []
    original = coverage._enter

    def spy(decomposition, graph, offered, builder, policy, loop, kind):
        if kind == COMPLETION:
            u, v = builder.last
            away = {r: math.hypot(max(t.u0 - u, 0.0, u - t.u1), max(t.v0 - v, 0.0, v - t.v1))
                    for r in policy.unfinished(decomposition)
                    for t in [decomposition.subregions[r].rect]}
            offers.append((list(offered), builder.region, away))
        return original(decomposition, graph, offered, builder, policy, loop, kind)

    monkeypatch.setattr(coverage, "_enter", spy)
    plan_field(FIELD_WITH_ZONES, PlanSettings(seed=6, until_coverage=0.99, swath_m=10.0))
    assert len(offers) > 20
    for offered, here, away in offers:
        assert len(offered) == min(coverage.COMPLETION_STOPS, len(away))
        assert set(offered) <= set(away)
        assert (offered[0] == here) == (here in away)
        others = [r for r in offered if r != here]
        left_out = [d for r, d in away.items() if r not in offered]
        assert max(away[r] for r in others) <= min(left_out, default=math.inf)


@settings(max_examples=25, deadline=None)
@given(width=st.integers(20, 400), seed=st.integers(0, 1000))
def test_raster_counts_new_cells_exactly_as_a_cell_by_cell_count(width, seed):
    """The running per-row counts (tiled) give every leg's new cells exactly, after any
    sequence of flown legs, also across tile edges and a partial last tile."""
    from chaosmission.planning.swath import capsule_cells

    rng = np.random.default_rng(seed)
    field = LocalField(PAPER_FRAME, shapely.box(0, 0, width, 60), (), None)
    grid = rasterize(field, 1.0, 0.0, 0.0, 0.0)
    raster = CoverageRaster(grid, 4.0)
    for _ in range(12):
        start = tuple(rng.uniform([0, 0], [width, 60]))
        ends = rng.uniform([0, 0], [width, 60], size=(5, 2))
        leg, row, col = capsule_cells(grid, np.repeat([start], 5, axis=0), ends, 4.0)
        want = np.bincount(leg, weights=raster.uncovered[row, col], minlength=5)
        np.testing.assert_array_equal(raster.gains(start, ends), want)
        raster.fly(start, tuple(ends[0]))


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 1000))
def test_raster_gains_late_in_a_pass_and_kept_ones_are_the_cell_by_cell_count(seed):
    """Past SPARSE_FROM covered (rows with no uncovered cell near a leg skipped), and for
    legs rated before (the gains kept until the raster changes), every leg's new cells
    are still exactly a cell-by-cell count."""
    from chaosmission.planning.guided import SPARSE_FROM
    from chaosmission.planning.swath import capsule_cells

    rng = np.random.default_rng(seed)
    field = LocalField(PAPER_FRAME, shapely.box(0, 0, 300, 80), (), None)
    grid = rasterize(field, 1.0, 0.0, 0.0, 0.0)
    raster = CoverageRaster(grid, 4.0)
    while raster.fraction < SPARSE_FROM:
        raster.fly_legs(rng.uniform([0, 0], [300, 80], (20, 2)),
                        rng.uniform([0, 0], [300, 80], (20, 2)))
    for _ in range(6):
        start = tuple(rng.uniform([0, 0], [300, 80]))
        ends = rng.uniform([0, 0], [300, 80], size=(8, 2))
        leg, row, col = capsule_cells(grid, np.repeat([start], 8, axis=0), ends, 4.0)
        want = np.bincount(leg, weights=raster.uncovered[row, col], minlength=8)
        np.testing.assert_array_equal(raster.gains(start, ends), want)
        np.testing.assert_array_equal(raster.gains(start, ends[::-1]), want[::-1])
        raster.fly(start, tuple(ends[0]))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([50, 128, 300]), st.integers(1, 40))
def test_legs_flown_in_a_batch_leave_the_raster_as_flown_one_by_one(seed, width, batch):
    """The observer's replay flies legs in batches: the mask, the covered count and every
    running count must be those of flying them one by one, and those of counting the
    mask afresh."""
    rng = np.random.default_rng(seed)
    grid = rasterize(LocalField(PAPER_FRAME, shapely.box(0, 0, width, 60), (), None),
                     1.0, 0.0, 0.0, 0.0)
    one, many, fresh = (CoverageRaster(grid, 4.0) for _ in range(3))
    points = rng.uniform([0, 0], [width, 60], size=(batch + 1, 2))
    for start, end in zip(points[:-1], points[1:], strict=True):
        one.fly(tuple(start), tuple(end))
    many.fly_legs(points[:-1], points[1:])
    fresh.uncovered = many.uncovered.copy()
    fresh._recount(np.arange(60))
    for raster in (many, fresh):
        for table in ("uncovered", "_within", "_tiles", "_before"):
            np.testing.assert_array_equal(getattr(raster, table), getattr(one, table))
    assert many.covered_cells == one.covered_cells == int(grid.free.sum() - one.uncovered.sum())


def test_entries_are_straight_legs_inside_the_free_region():
    """On a field with no-fly zones most moves between sub-regions are one straight leg,
    not a walk through slivers, and each lies in the exact free region (the set the safety
    gate measures), as does the whole path."""
    p = plan_field(FIELD_WITH_ZONES, PlanSettings(seed=6, until_coverage=0.95, swath_m=10.0))
    entries = np.flatnonzero(p.path.kind == ENTRY)
    assert len(entries) > len(p.path.transitions)
    legs = shapely.linestrings(np.stack([p.path.uv[entries - 1], p.path.uv[entries]], axis=1))
    assert shapely.contains(p.grid.free_region, legs).all()
    regions = [p.decomposition.subregions[r].rect for r in p.path.region[entries]]
    assert all(r.contains(*uv) for r, uv in zip(regions, p.path.uv[entries], strict=True))
    assert p.gate.min_fence_clearance_m >= 5.0 and p.gate.min_nofly_clearance_m >= 10.0


def test_only_subregions_many_swaths_across_are_lapped():
    """A lap's corners are foreseeable, so only a sub-region where they are a small share
    of the waypoints gets one; in the others some candidates lie on the lap's border."""
    p = plan_field(FIELD_WITH_ZONES, PlanSettings(seed=6, until_coverage=0.95, swath_m=5.0))
    lapped = {int(r) for r in p.path.region[p.path.kind == PERIMETER]}
    sides = {r.id: sorted((r.rect.width, r.rect.height)) for r in p.decomposition.subregions}
    roomy = {r for r in sides if sides[r][0] >= LAP_MIN_SWATHS * 5.0}
    assert lapped and lapped <= roomy
    low = plan_field(FIELD_WITH_ZONES, PlanSettings(seed=6, until_coverage=0.95, swath_m=5.0,
                                                    **STEALTH["low"]))
    assert len({int(r) for r in low.path.region[low.path.kind == PERIMETER]}) > len(lapped)


def test_edge_candidates_lie_on_the_lap_border_one_on_the_current_side():
    """In every candidate set, the planner's own and those the observer simulates alike."""
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(12), 4, lap_min_swaths=100.0)
    policy.begin((2.5, 40.0))  # on the left side of the lap rectangle (2.5 m inside)
    draw = Draw(Rect(0, 0, 100, 100), 2.5, edges=True)
    border = shapely.box(2.5, 2.5, 97.5, 97.5).boundary
    sets = policy.place(np.random.default_rng(0).uniform(0, 2 * np.pi, (40, 2)), draw,
                        policy.last)
    for first, *others in sets.reshape(10, 4, 2):
        assert first[0] == pytest.approx(2.5) and 2.5 <= first[1] <= 97.5
        assert all(border.distance(shapely.Point(*p)) > 1e-6 for p in others)


def test_edge_candidates_keep_off_a_side_shared_with_a_neighbour():
    """A lap runs on a side shared with a free neighbour (its own swath covers the
    neighbour's edge strip), but an edge candidate keeps a few centimetres inside it: that
    side may also run along the fence, and rounded mission items must not leave it."""
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(12), 4, lap_min_swaths=100.0)
    policy.begin((50.0, 50.0))
    rect = Rect(0, 0, 50, 100)  # its right side borders free cells
    points = policy.place(np.random.default_rng(1).uniform(0, 2 * np.pi, (400, 2)),
                          Draw(rect, 2.5, edges=True), policy.last)
    assert points[:, 0].max() <= 50.0 - INSET_M + 1e-9


@settings(max_examples=50, deadline=None)
@given(u=st.floats(0.0, 0.999999), open_targets=st.lists(st.booleans(), min_size=3,
                                                         max_size=3).filter(any))
def test_an_entry_flies_to_one_open_target_drawn_uniformly(u, open_targets):
    """Which of the offered stops comes next is drawn (with the key) among those that a
    candidate's free leg reaches, each equally likely: the rule then chooses within it."""
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(13), 4)
    targets = (Rect(0, 0, 10, 10), Rect(10, 0, 20, 10), Rect(20, 0, 30, 10))
    draw = Draw(targets[0], 0.0, pooled=3, targets=targets)
    flyable = np.repeat(np.array(open_targets, dtype=bool), 4)
    kept = policy._one_target(draw, flyable[None], np.array([u]))[0]
    block = np.arange(12) // 4
    chosen = set(block[kept].tolist())
    opened = [k for k, is_open in enumerate(open_targets) if is_open]
    assert chosen == {opened[int(u * len(opened))]}


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), start=st.tuples(st.floats(5, 95), st.floats(5, 95)))
def test_an_entry_rates_only_its_chosen_target_and_scores_as_rating_all(seed, start):
    """The target of a keyed entry is drawn before its candidates are rated, so only the
    chosen one's are: the scores are those of rating every candidate that may be flown and
    leaving out the other targets' after (as the policy did before), to the last bit."""
    field = LocalField(PAPER_FRAME, shapely.box(0, 0, 100, 100),
                       (shapely.box(40, 40, 60, 60),), None)
    grid = rasterize(field, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(seed % 1000), 4,
                          flight_model=PlanSettings().flight_model)
    policy.begin((float(start[0]), float(start[1])) if not (
        35 < start[0] < 65 and 35 < start[1] < 65) else (10.0, 10.0))
    targets = (Rect(0, 0, 40, 100), Rect(60, 0, 100, 100), Rect(40, 60, 60, 100))
    draw = Draw(targets[0], 1.0, pooled=len(targets), targets=targets, keyed=True)
    rng = np.random.default_rng(seed)
    points = policy.place(rng.uniform(0.0, 2 * math.pi, (16 * 12, 2)), draw, policy.last)
    u = rng.uniform(size=16)
    rated = []
    rates = policy.rates
    policy.rates = lambda start, legs: rated.append(len(legs)) or rates(start, legs)
    flyable = policy._flyable(draw, policy.last, points).reshape(16, 12)
    chosen = policy._one_target(draw, flyable, u)
    score, _ = policy._rated(policy.last, points, chosen.reshape(-1))
    every = policy.scored(draw, policy.last, points)[0].reshape(16, 12)
    assert rated[0] == chosen.sum() and rated[1] == flyable.sum()
    assert np.array_equal(score.reshape(16, 12), np.where(chosen, every, -1.0))
    assert (chosen.sum(axis=1) <= 4).all()  # one target's four candidates at most per set


def test_only_a_subregion_twelve_swaths_across_is_lapped():
    """A lap's corners are known once it starts: a corridor or a small sub-region gets
    edge candidates instead, and only --stealth low laps them."""
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(14), 4)
    low = GuidedPolicy(grid, 5.0, key_from_seed(14), 4, **STEALTH["low"])
    for corridor in (Rect(0, 0, 100, 8), Rect(0, 0, 100, 4)):  # 1.6 and 0.8 swaths wide
        assert not policy._lapped_rect(corridor) and low._lapped_rect(corridor)
    assert not low._lapped_rect(Rect(0, 0, 20, 4))  # a corridor, but short
    assert not policy._lapped_rect(Rect(0, 0, 25, 25))  # 5 swaths: edge candidates
    assert not policy._lapped_rect(Rect(0, 0, 55, 200))  # 11 swaths: edge candidates
    assert policy._lapped_rect(Rect(0, 0, 60, 60))
    assert not GuidedPolicy(grid, 5.0, key_from_seed(14), 4, perimeter=False)._lapped_rect(
        Rect(0, 0, 60, 60))


def test_narrow_subregions_and_the_completion_accept_more_candidates():
    """Where a waypoint has little room (a sub-region under NARROW_SWATHS across, the
    completion's gaps), a candidate is acceptable within the square of the share; a wider
    sub-region keeps the share, so its coverage per metre does not suffer."""
    grid = rasterize(SQUARE, 1.0, 0.0, 0.0, 0.0)
    policy = GuidedPolicy(grid, 5.0, key_from_seed(15), 4, accept_share=0.8)
    shares = []

    def take(draw, points, score):
        shares.append(draw.accept_share)
        return (float(points[0, 0]), float(points[0, 1]))

    policy._take = take
    policy.begin((10.0, 10.0))
    policy.cover(Rect(0, 0, 25, 100), (10.0, 10.0), 1)  # 5 swaths across
    policy.cover(Rect(0, 0, 40, 40), (10.0, 10.0), 1)  # 8 swaths: not narrow
    policy.enter([Rect(0, 0, 100, 100)], (10.0, 10.0), completing=True)
    policy.enter([Rect(0, 0, 100, 100)], (10.0, 10.0), completing=False)
    assert shares == [pytest.approx(0.64), None, pytest.approx(0.64), None]
    assert policy._share(Draw(Rect(0, 0, 1, 1), 0.0)) == 0.8


def test_a_tile_of_the_coverage_raster_counts_within_its_count_type():
    """The running counts within a tile are stored in COUNT_WITHIN; a tile wider than its
    range would wrap them silently."""
    from chaosmission.planning.guided import COUNT_TILE, COUNT_WITHIN

    assert np.iinfo(COUNT_WITHIN).max >= COUNT_TILE - 1
