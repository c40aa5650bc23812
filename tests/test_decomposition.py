"""Decomposition: a partition of the free cells into rectangles, with its adjacency graph."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chaosmission.core.errors import PlanningError
from chaosmission.planning.decomposition import (
    candidate_partitions,
    chain_equal_runs,
    decompose,
    greedy_sweep,
    merge_rectangular_unions,
    row_runs,
)
from chaosmission.planning.grid import rasterize
from tests.conftest import random_fields


def assert_partition(free: np.ndarray, boxes) -> None:
    """Every free cell in exactly one rectangle, no blocked cell in any."""
    count = np.zeros(free.shape, dtype=int)
    for i0, j0, i1, j1 in boxes:
        assert i1 > i0 and j1 > j0
        count[j0:j1, i0:i1] += 1
    np.testing.assert_array_equal(count, free.astype(int))


def random_mask(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.random((12, 15)) < rng.uniform(0.3, 0.95)


masks = st.integers(0, 2**32 - 1).map(random_mask)


@settings(max_examples=100, deadline=None)
@given(masks)
def test_every_candidate_partitions_random_masks_exactly(free):
    for boxes in candidate_partitions(free).values():
        assert_partition(free, boxes)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_fields(size=150.0))
def test_random_fields_partition_exactly_with_a_consistent_adjacency(field):
    try:
        grid = rasterize(field, 2.0, 0.0, 0.0, "auto")
    except PlanningError:
        return
    parts = decompose(grid)
    assert_partition(grid.free, [(r.i0, r.j0, r.i1, r.j1) for r in parts.subregions])
    labels = parts.labels
    # Neighbours in the graph are exactly the pairs of cells touching across an edge.
    touching = set()
    for a, b in ((labels[:, :-1], labels[:, 1:]), (labels[:-1, :], labels[1:, :])):
        keep = (a >= 0) & (b >= 0) & (a != b)
        touching |= {(min(x, y), max(x, y)) for x, y in zip(a[keep], b[keep], strict=True)}
    assert touching == set(parts.portals)
    for portal in parts.portals.values():
        assert portal.length >= grid.resolution_m - 1e-9


def test_paper_merge_chains_only_identical_runs():
    free = np.ones((4, 5), dtype=bool)
    free[2, 4] = False
    boxes = chain_equal_runs(free)
    assert sorted(boxes) == [(0, 0, 5, 2), (0, 2, 4, 3), (0, 3, 5, 4)]


def test_greedy_sweep_keeps_a_big_rectangle_growing_through_a_staircase():
    free = np.ones((6, 6), dtype=bool)
    for j in range(6):
        free[j, 5 - j:] = False  # a staircase on the right
    boxes = merge_rectangular_unions(greedy_sweep(free))
    assert_partition(free, boxes)
    assert len(boxes) <= len(chain_equal_runs(free))


def test_union_merge_joins_stacked_and_side_by_side_rectangles():
    boxes = [(0, 0, 2, 1), (0, 1, 2, 3), (2, 0, 4, 3)]
    assert merge_rectangular_unions(boxes) == [(0, 0, 4, 3)]


@pytest.mark.parametrize("method", ["paper", "greedy_rows", "left_right"])
def test_methods_can_be_chosen(paper_field, method):
    grid = rasterize(paper_field, 1.0, 0.0, 0.0, 0.0)
    parts = decompose(grid, method=method)
    assert parts.method == ("top_bottom" if method == "paper" else method)
    assert len(parts.subregions) == 4


def test_small_subregions_are_reported(paper_field):
    grid = rasterize(paper_field, 1.0, 0.0, 0.0, 0.0)
    assert decompose(grid, min_side_m=35.0).small != ()
    assert decompose(grid, min_side_m=30.0).small == ()


@settings(max_examples=60, deadline=None)
@given(masks)
def test_largest_rectangle_is_the_largest(free):
    from chaosmission.planning.decomposition import largest_rectangle

    i0, j0, i1, j1 = largest_rectangle(free)
    assert free[j0:j1, i0:i1].all()
    area = (i1 - i0) * (j1 - j0)
    rows, cols = free.shape
    for a in range(rows):
        for b in range(a + 1, rows + 1):
            run = free[a:b].all(axis=0)
            best = 0
            length = 0
            for cell in run:
                length = length + 1 if cell else 0
                best = max(best, length)
            assert best * (b - a) <= area


@settings(max_examples=60, deadline=None)
@given(masks, st.integers(1, 4), st.integers(0, 2**32 - 1))
def test_rectangle_search_after_removals_is_a_fresh_search(free, min_side, seed):
    """largest_first takes rectangle after rectangle from one search: what it keeps of the
    rows a removal left alone must give what a search of the mask as it is now gives."""
    from chaosmission.planning.decomposition import RectangleSearch, largest_rectangle

    rng = np.random.default_rng(seed)
    search, mask = RectangleSearch(free, min_side), free.copy()
    rows, cols = free.shape
    for _ in range(6):
        assert search.largest() == largest_rectangle(mask, min_side)
        j0, i0 = int(rng.integers(0, rows)), int(rng.integers(0, cols))
        j1, i1 = j0 + int(rng.integers(1, 6)), i0 + int(rng.integers(1, 6))
        search.remove(j0, j1, i0, i1)
        mask[j0:j1, i0:i1] = False


def test_best_prefers_roomy_rectangles_on_slanted_fields():
    free = np.zeros((60, 80), dtype=bool)
    for j in range(60):
        free[j, j // 3: 80 - j // 2] = True  # both side edges slanted
    candidates = candidate_partitions(free, min_cells=10)
    assert_partition(free, candidates["largest_first"])
    rows = candidates["top_bottom"]
    assert max(b[3] - b[1] for b in rows) <= 2  # the paper's merge: strips of one or two rows
    big = [b for b in candidates["largest_first"] if min(b[2] - b[0], b[3] - b[1]) >= 10]
    assert sum((b[2] - b[0]) * (b[3] - b[1]) for b in big) >= 0.75 * free.sum()


def test_points_on_cell_edges_belong_to_the_free_side(paper_field):
    grid = rasterize(paper_field, 1.0, 0.0, 0.0, 0.0)
    parts = decompose(grid)
    top = parts.region_of(50.0, 100.0)  # on the fence's top edge
    assert parts.subregions[top].rect.v1 == 100.0
    assert parts.subregions[parts.region_of(30.0, 50.0)].rect.u1 == 30.0  # obstacle's edge
    assert parts.region_of(70.0, 70.0) >= 0  # obstacle's corner
    with pytest.raises(KeyError):
        parts.region_of(50.0, 50.0)  # inside the obstacle


def _greedy_sweep_by_scanning(free: np.ndarray) -> list:
    """The sweep as first written, scanning every run for every open rectangle: the
    reference the bisecting one must match box for box, in order."""
    rows, starts, ends = row_runs(free)
    boxes, open_boxes = [], {}
    bounds = np.searchsorted(rows, np.arange(free.shape[0] + 1))
    for j in range(free.shape[0] + 1):
        lo, hi = (bounds[j], bounds[j + 1]) if j < free.shape[0] else (0, 0)
        runs = list(zip(starts[lo:hi].tolist(), ends[lo:hi].tolist(), strict=True))
        still = {}
        for (a, b), first in open_boxes.items():
            if any(s <= a and b <= e for s, e in runs):
                still[(a, b)] = first
            else:
                boxes.append((a, first, b, j))
        for s, e in runs:
            cursor = s
            for a, b in sorted(k for k in still if s <= k[0] and k[1] <= e):
                if a > cursor:
                    still[(cursor, a)] = j
                cursor = b
            if cursor < e:
                still[(cursor, e)] = j
        open_boxes = still
    return boxes


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(3, 40), st.integers(3, 40), st.floats(0.2, 0.9))
def test_greedy_sweep_matches_the_scanning_sweep_in_order(seed, rows, cols, density):
    free = np.random.default_rng(seed).random((rows, cols)) < density
    assert greedy_sweep(free) == _greedy_sweep_by_scanning(free)
