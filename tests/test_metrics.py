"""Coverage metrics against brute force, and the lawnmower yardstick."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import example, given, settings
from hypothesis import strategies as st

from chaosmission.field.projection import LocalField
from chaosmission.planning.coverage import COVERAGE, CoveragePath
from chaosmission.planning.flight_model import FlightModel
from chaosmission.planning.grid import rasterize
from chaosmission.planning.metrics import covered_cells, measure, sample_polyline
from tests.conftest import PAPER_FRAME

FIELD = LocalField(PAPER_FRAME, shapely.box(0, 0, 60, 40), (shapely.box(20, 10, 30, 30),), None)


def path_distance(grid, uv) -> np.ndarray:
    """Distance from every cell centre to the polyline, leg by leg with the clamped
    projection (shapely's distance to a line whose legs are a subnormal length long is nan,
    which hypothesis found)."""
    cu, cv = grid.cell_centres()
    best = np.full(cu.shape, np.inf)
    for (px, py), (qx, qy) in zip(uv[:-1], uv[1:], strict=True):
        dx, dy = qx - px, qy - py
        length2 = dx * dx + dy * dy
        t = 0.0 if length2 == 0 else np.clip(((cu - px) * dx + (cv - py) * dy) / length2, 0, 1)
        best = np.minimum(best, np.hypot(px + t * dx - cu, py + t * dy - cv))
    return best


def brute_force(grid, uv, swath):
    return (path_distance(grid, uv) <= swath / 2) & grid.free


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 60), st.floats(0, 40)), min_size=2, max_size=12),
       st.floats(1.0, 12.0))
def test_coverage_matches_brute_force_distance(points, swath):
    grid = rasterize(FIELD, 1.0, 0.0, 0.0, 0.0)
    uv = np.array(points)
    got = covered_cells(grid, uv, swath)
    want = brute_force(grid, uv, swath)
    # Cells within a millimetre of the swath's edge may go either way.
    edge = np.abs(path_distance(grid, uv) - swath / 2) < 1.1e-3
    assert np.array_equal(got & ~edge, want & ~edge)


def test_a_leg_a_subnormal_length_long_covers_the_disc_round_its_point():
    grid = rasterize(FIELD, 1.0, 0.0, 0.0, 0.0)
    uv = np.array([(0.0, 0.0), (0.0, 5e-324)])
    assert np.array_equal(covered_cells(grid, uv, 2.0), brute_force(grid, uv, 2.0))
    assert covered_cells(grid, uv, 2.0).sum() == 1  # the centre (0.5, 0.5), 0.71 m away


def test_lawnmower_path_has_ratio_near_one_and_full_coverage():
    field = LocalField(PAPER_FRAME, shapely.box(0, 0, 100, 100), (), None)
    grid = rasterize(field, 1.0, 0.0, 0.0, 0.0)
    swath = 10.0
    rows = np.arange(5, 100, swath)
    uv = np.array([p for k, v in enumerate(rows)
                   for p in (((0, v), (100, v)) if k % 2 == 0 else ((100, v), (0, v)))], float)
    path = CoveragePath(uv, np.full(len(uv), COVERAGE), np.zeros(len(uv), int),
                        np.zeros(len(uv), int), ())
    m = measure(grid, path, swath, FlightModel("px4", 8.0))
    assert m.coverage_fraction == 1.0
    assert m.lawnmower_ratio == pytest.approx(1.0 + 90 / 1000, abs=1e-9)
    assert m.evenness_cv < 0.35  # only the turns at both ends visit a cell twice


def test_samples_include_every_vertex_and_respect_spacing():
    uv = np.array([[0, 0], [10, 0], [10, 5]], float)
    samples, leg = sample_polyline(uv, 1.0)
    assert {tuple(p) for p in uv} <= {tuple(p) for p in samples}
    assert np.hypot(*np.diff(samples, axis=0).T).max() <= 1.0 + 1e-12
    assert set(leg.tolist()) == {0, 1}


def test_revisit_intervals_gaps_and_coverage_curve():
    from chaosmission.planning.metrics import cumulative_time, surveillance

    field = LocalField(PAPER_FRAME, shapely.box(0, 0, 20, 20), (), None)
    grid = rasterize(field, 1.0, 0.0, 0.0, 0.0)
    # Along y = 10, up and back along y = 18, down, and along y = 10 again.
    uv = np.array([[0, 10], [20, 10], [20, 18], [0, 18], [0, 10], [20, 10]], float)
    model = FlightModel("px4", 1.0)
    s = surveillance(grid, uv, 2.0, model)
    # Cells on y = 10 are passed by legs 0 and 4; cells near (0, 10) by legs 0 and 3.
    # Consecutive legs are one pass; intervals are the flight model's time between starts.
    minutes = cumulative_time(uv, model) / 60
    assert s.revisit_max_min == pytest.approx(minutes[4] - minutes[0])
    assert minutes[3] - minutes[0] <= s.revisit_mean_min <= minutes[4] - minutes[0]
    # Swath 2 m covers rows 9-10 and 17-18 and columns 0 and 19 between them.
    assert s.largest_gap_m2 == pytest.approx(9 * 20)  # rows 0-8, below the first line
    assert s.coverage_curve[-1] == pytest.approx(covered_cells(grid, uv, 2.0).mean())
    assert list(s.coverage_curve) == sorted(s.coverage_curve)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 30), st.floats(-1e6, 1e6)), max_size=200))
def test_revisit_sums_are_np_add_at_to_the_last_bit(entries):
    """The revisit stream's per-cell sums and counts, taken without np.add.at, are
    np.add.at's (same order of additions: the report's figures do not move)."""
    from chaosmission.planning.metrics import _accumulate

    entries.sort(key=lambda e: e[0])  # cells ascending, a cell's values in their order
    cells = np.array([c for c, _ in entries], dtype=np.int64)
    values = np.array([v for _, v in entries], dtype=float)
    start = np.random.default_rng(len(entries)).uniform(-1e3, 1e3, 31)
    total, count = start.copy(), np.zeros(31, dtype=np.int32)
    _accumulate(total, count, cells, values)
    expect_total, expect_count = start.copy(), np.zeros(31, np.int32)
    np.add.at(expect_total, cells, values)
    np.add.at(expect_count, cells, 1)
    assert total.tobytes() == expect_total.tobytes()
    np.testing.assert_array_equal(count, expect_count)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 60), st.floats(0, 40)), min_size=2, max_size=8))
# In the no-fly zone at the start and the end, far apart in time; free cells passed soon again.
@example([(25, 20), (25, 20.1), (5, 5), (5, 5.1), (5, 5), (55, 35), (25, 20)])
def test_revisit_intervals_are_those_of_free_cells_counted_one_by_one(points):
    """The revisit figures against a count cell by cell: a pass over a cell is a run of
    consecutive legs whose swath covers its centre, an interval the modelled time between
    two passes' first legs; only free cells count, though swaths cross the no-fly zone."""
    from chaosmission.planning.metrics import cumulative_time, surveillance
    from chaosmission.planning.swath import capsule_cells

    grid = rasterize(FIELD, 1.0, 0.0, 0.0, 0.0)
    uv = np.array(points, float)
    model = FlightModel("px4", 8.0)
    minutes = cumulative_time(uv, model) / 60.0
    legs_of: dict[tuple[int, int], list[int]] = {}
    for k in range(len(uv) - 1):
        _, row, col = capsule_cells(grid, uv[k:k + 1], uv[k + 1:k + 2], 2.0)
        for cell in zip(row.tolist(), col.tolist(), strict=True):
            if grid.free[cell]:
                legs_of.setdefault(cell, []).append(k)
    intervals, means = [], []
    for legs in legs_of.values():
        starts = [leg for i, leg in enumerate(legs) if i == 0 or leg - legs[i - 1] > 1]
        gaps = [minutes[b] - minutes[a] for a, b in zip(starts[:-1], starts[1:], strict=True)]
        intervals += gaps
        if gaps:
            means.append(sum(gaps) / len(gaps))
    s = surveillance(grid, uv, 4.0, model)
    if not intervals:
        assert s.revisit_max_min is None and s.cells_revisited_share == 0.0
        return
    assert s.revisit_max_min == max(intervals)
    assert s.revisit_mean_min == pytest.approx(np.mean(means), rel=1e-12)
    assert s.cells_revisited_share == len(means) / grid.free.sum()


@pytest.mark.parametrize("band_cells", [1, 97, 1000])
def test_metrics_counted_in_bands_of_rows_are_those_of_every_cell_at_once(
        band_cells, monkeypatch):
    """The revisit tables and first-cover counts are held one band of rows at a time; a
    leg crossing bands, and a cell counted in a later band, give the same figures."""
    from chaosmission.planning import metrics

    field = LocalField(PAPER_FRAME, shapely.box(0, 0, 60, 40),
                       (shapely.box(20, 10, 30, 25),), None)
    grid = rasterize(field, 1.0, 2.0, 2.0, 0.0)
    rng = np.random.default_rng(3)
    uv = rng.uniform((0, 0), (60, 40), (80, 2))
    path = CoveragePath(uv, np.full(len(uv), COVERAGE), np.zeros(len(uv), int),
                        np.zeros(len(uv), int), ())
    model = FlightModel("px4", 8.0)
    whole = metrics.measure(grid, path, 5.0, model)
    monkeypatch.setattr(metrics, "BAND_CELLS", band_cells)
    banded = metrics.measure(grid, path, 5.0, model)
    assert banded == whole
    assert grid.free.shape[1] > 1 and band_cells < grid.free.size
