"""Coverage metrics of a path over the free cells, vectorized.

* coverage: a free cell counts as covered when its centre lies within swath/2 of the
  path; each leg's swath is rasterized exactly, row by row (:mod:`chaosmission.planning.swath`),
  so the work is proportional to the area swept.
* evenness: the coefficient of variation of visit counts. A visit is one leg passing
  through a cell; counts are taken on swath-sized cells (a leg sweeps a strip one swath
  wide, so finer cells would count the same pass several times), over those whose
  centre is free.
* lawnmower ratio: path length over the lawnmower ideal free_area / swath.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from chaosmission.core.arrays import ranges, run_heads, run_tails, sorted_unique
from chaosmission.field.projection import LocalFrame
from chaosmission.planning.coverage import COMPLETION, TRANSITION, CoveragePath
from chaosmission.planning.flight_model import FlightModel
from chaosmission.planning.grid import Grid, piece_sizes
from chaosmission.planning.swath import capsule_cells, capsule_row_span

DEFAULT_SWATH_M = 10.0
# Legs go through the swath raster in batches of about this many cells: each cell of a
# batch costs a few dozen bytes in the passes below, so this bounds their memory (about five
# megabytes) on any field, at no cost in speed.
BATCH_CELLS = 100_000
# swath_passes' revisit tables hold this many cells' rows at a time (20 bytes a cell):
# on a 9 M-cell grid, a band rather than every cell at once is 20 MB instead of 180 at
# the command's peak, for the legs streamed once per band they reach.
BAND_CELLS = 1 << 20


@dataclass(frozen=True)
class Metrics:
    """The figures every plan reports."""

    swath_m: float
    free_area_m2: float
    waypoints: int
    path_length_m: float
    coverage_fraction: float
    lawnmower_ratio: float
    evenness_cv: float
    nt: int
    max_transition_steps: int
    transition_share: float
    completion_length_m: float
    surveillance: Surveillance


def sample_polyline(uv: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` metres or closer along each leg, and each point's leg index."""
    uv = np.asarray(uv, float)
    if len(uv) < 2:
        return uv.reshape(-1, 2), np.zeros(len(uv), dtype=np.int64)
    delta = np.diff(uv, axis=0)
    pieces = np.maximum(1, np.ceil(np.hypot(delta[:, 0], delta[:, 1]) / spacing)).astype(np.int64)
    leg, step = ranges(np.zeros(len(pieces), dtype=np.int64), pieces + 1)
    t = step / pieces[leg]
    return uv[leg] + delta[leg] * t[:, None], leg


def covered_cells(grid: Grid, uv: np.ndarray, swath_m: float) -> np.ndarray:
    """Boolean (rows, columns) mask of free cells whose centre is within swath/2 of the path."""
    covered = np.zeros(grid.shape, dtype=bool)
    mark_covered(covered, grid, uv, swath_m)
    return covered


def mark_covered(covered: np.ndarray, grid: Grid, uv: np.ndarray, swath_m: float) -> int:
    """Set ``covered`` (a (rows, columns) mask, in place) at every free cell whose centre is
    within swath/2 of the path ``uv`` (a path of one point is one leg of length 0): the
    cells :func:`first_cover_leg` finds, without the sorting that finds each one's leg.
    Returns how many cells it set that were not set (a sortie's new cells, without a count
    of the whole mask before and after)."""
    uv = np.asarray(uv, float).reshape(-1, 2)
    if len(uv) == 1:
        uv = np.vstack([uv, uv])
    flat, free = covered.reshape(-1), grid.free.reshape(-1)
    newly = 0
    for _, cells in swath_batches(grid, uv, swath_m):
        fresh = cells[free[cells] & ~flat[cells]]
        newly += len(sorted_unique(fresh))
        flat[fresh] = True
    return newly


def swath_batches(grid: Grid, uv: np.ndarray, swath_m: float,
                  band: tuple[int, int] | None = None
                  ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(leg, flat cell index) of every cell whose centre lies within swath/2 of a leg of
    ``uv`` (in the grid rows [j0, j1) of ``band``, if given), legs in order and each leg's
    cells row by row, in batches of consecutive legs of about ``BATCH_CELLS`` cells
    (estimated from the legs' lengths, and the share of their rows in the band)."""
    r, cols = grid.resolution_m, grid.shape[1]
    estimate = (leg_lengths(uv) + swath_m) * (swath_m + r) / r**2
    legs = np.arange(len(estimate))
    if band is not None:
        j0, j1 = capsule_row_span(grid, uv[:-1], uv[1:], swath_m / 2.0)
        b0, b1 = np.maximum(j0, band[0]), np.minimum(j1, band[1])
        legs = np.flatnonzero(b1 > b0)
        estimate = estimate[legs] * (b1 - b0)[legs] / (j1 - j0)[legs]
    estimate = np.cumsum(estimate)
    cuts = (np.flatnonzero(np.diff(estimate // BATCH_CELLS)) + 1).tolist()
    for lo, hi in zip([0, *cuts], [*cuts, len(estimate)], strict=True):
        if hi > lo:
            ids = legs[lo:hi]
            leg, row, col = capsule_cells(grid, uv[ids], uv[ids + 1], swath_m / 2.0, band)
            yield ids[leg], row * cols + col


def swath_cells_shape(grid: Grid, size: float) -> tuple[int, int]:
    """(rows, columns) of the coarse grid of ``size``-metre cells over ``grid``."""
    rows, cols = grid.shape
    return (max(1, math.ceil(rows * grid.resolution_m / size)),
            max(1, math.ceil(cols * grid.resolution_m / size)))


def legs_per_swath_cell(grid: Grid, uv: np.ndarray, size: float) -> np.ndarray:
    """(rows, columns) count of the legs of ``uv`` passing through each ``size``-metre
    cell (a leg counts once per cell, however long it stays there)."""
    nrows, ncols = swath_cells_shape(grid, size)
    samples, leg = sample_polyline(uv, size / 4.0)
    ci = np.clip(((samples[:, 0] - grid.origin_u) // size).astype(np.int64), 0, ncols - 1)
    cj = np.clip(((samples[:, 1] - grid.origin_v) // size).astype(np.int64), 0, nrows - 1)
    # Each (leg, cell) pair once, as one integer: a sort of a million of them, where
    # np.unique of the pairs as rows takes several copies of them.
    cells = nrows * ncols
    pairs = sorted_unique(leg * cells + (cj * ncols + ci))
    return np.bincount(pairs % cells, minlength=cells).reshape(nrows, ncols)


def free_swath_cells(grid: Grid, size: float) -> np.ndarray:
    """(rows, columns) mask of the ``size``-metre cells whose centre lies on a free cell."""
    nrows, ncols = swath_cells_shape(grid, size)
    rows, cols = grid.shape
    cu = grid.origin_u + (np.arange(ncols) + 0.5) * size
    cv = grid.origin_v + (np.arange(nrows) + 0.5) * size
    fi = np.clip(((cu - grid.origin_u) // grid.resolution_m).astype(np.int64), 0, cols - 1)
    fj = np.clip(((cv - grid.origin_v) // grid.resolution_m).astype(np.int64), 0, rows - 1)
    return grid.free[np.ix_(fj, fi)]


def visit_counts(grid: Grid, uv: np.ndarray, swath_m: float) -> np.ndarray:
    """Legs passing through each swath-sized cell whose centre is free (1-D array)."""
    return legs_per_swath_cell(grid, uv, swath_m)[free_swath_cells(grid, swath_m)]


def leg_lengths(uv: np.ndarray) -> np.ndarray:
    """Length of each leg of the polyline (points as an array or a list of pairs)."""
    return np.hypot(*np.diff(np.asarray(uv, float).reshape(-1, 2), axis=0).T)


def path_length(uv: np.ndarray) -> float:
    """Length of the polyline in metres (points as an array or a list of pairs)."""
    return float(leg_lengths(uv).sum())


def cumulative_length(uv: np.ndarray) -> np.ndarray:
    """Length along the polyline at each of its points, from 0 at the first (a single 0
    for a single point or none)."""
    return np.concatenate([[0.0], np.cumsum(leg_lengths(uv))])


def cumulative_time(uv: np.ndarray, model: FlightModel) -> np.ndarray:
    """Modelled flight seconds along the polyline at each of its points, from 0 at the first
    (the path flown from rest to rest, every inner point a corner)."""
    return np.concatenate([[0.0], np.cumsum(model.leg_times(uv))])


def measure(grid: Grid, path: CoveragePath, swath_m: float, model: FlightModel,
            target: Grid | None = None) -> Metrics:
    """All metrics of a coverage path (``model`` turns legs into flight time). Coverage
    and the surveillance figures count the free cells of ``target`` (the cells the camera
    can reach, chaosmission.planning.reach; default ``grid``'s own), the visit counts and the
    lawnmower ratio ``grid``'s."""
    if not swath_m > 0:
        raise ValueError(f"swath_m must be positive, got {swath_m}")
    uv = path.uv
    legs = leg_lengths(uv)
    length = float(legs.sum())
    in_transition = path.kind[1:] == TRANSITION
    seen = grid if target is None else target
    free_cells = int(seen.free.sum())
    passes = swath_passes(seen, uv, swath_m, cumulative_time(uv, model) / 60.0)
    covered = int((passes.first >= 0).sum())
    visits = visit_counts(grid, uv, swath_m)
    mean = visits.mean() if len(visits) else 0.0
    return Metrics(
        swath_m=swath_m,
        free_area_m2=grid.free_area_m2,
        waypoints=len(uv),
        path_length_m=length,
        coverage_fraction=covered / free_cells,
        lawnmower_ratio=length / (grid.free_area_m2 / swath_m),
        evenness_cv=float(visits.std() / mean) if mean > 0 else 0.0,
        nt=path.nt,
        max_transition_steps=path.max_transition_steps,
        transition_share=float(legs[in_transition].sum() / length) if length else 0.0,
        completion_length_m=float(legs[path.kind[1:] == COMPLETION].sum()),
        surveillance=_surveillance(seen, uv, passes),
    )


def first_cover_leg(grid: Grid, uv: np.ndarray, swath_m: float) -> np.ndarray:
    """Per free cell, the index of the first leg whose swath covers its centre (-1: never).

    Returns a (rows, columns) array; blocked cells are -1 too. A path of one point is one
    leg of length 0.
    """
    first = np.full(grid.free.size, -1, dtype=np.int32)
    for cell, leg, head in _sorted_batches(grid, uv, swath_m):
        _note_first(first, cell[head], leg[head])
    return _first_on_free(first, grid)


def _sorted_batches(grid: Grid, uv: np.ndarray, swath_m: float,
                    band: tuple[int, int] | None = None
                    ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """:func:`swath_batches` of the polyline (a path of one point is one leg of length 0),
    each batch sorted by cell, then leg: (cell, leg, whether it is its cell's first)."""
    uv = np.asarray(uv, float).reshape(-1, 2)
    if len(uv) == 1:
        uv = np.vstack([uv, uv])
    for leg, cell in swath_batches(grid, uv, swath_m, band):
        order = np.lexsort((leg, cell))
        cell, leg = cell[order], leg[order]
        yield cell, leg, run_heads(cell)


def _note_first(first: np.ndarray, cells: np.ndarray, legs: np.ndarray) -> None:
    """Record ``legs`` as the first cover of ``cells`` (distinct) that have none yet:
    batches come in leg order, so the first batch to reach a cell holds its first leg."""
    fresh = first[cells] < 0
    first[cells[fresh]] = legs[fresh]


def _first_on_free(first: np.ndarray, grid: Grid) -> np.ndarray:
    first[~grid.free.ravel()] = -1
    return first.reshape(grid.shape)


def legs_reaching(grid: Grid, uv: np.ndarray, swath_m: float,
                  levels: tuple[float, ...]) -> list[int | None]:
    """Per level, the leg at whose end the covered share of free cells first reaches it
    (None where the path never does)."""
    first = first_cover_leg(grid, uv, swath_m)[grid.free]
    legs = np.sort(first[first >= 0])
    needed = [math.ceil(level * len(first)) for level in levels]
    return [int(legs[n - 1]) if 0 < n <= len(legs) else None for n in needed]


def length_for_coverage(grid: Grid, uv: np.ndarray, swath_m: float,
                        levels: tuple[float, ...]) -> list[float]:
    """Path length at which the covered share of free cells first reaches each level (nan
    where it never does)."""
    ends = cumulative_length(uv)[1:]
    return [math.nan if leg is None else float(ends[leg])
            for leg in legs_reaching(grid, uv, swath_m, levels)]


def flown_cells(grid: Grid, frame: LocalFrame, swath_m: float, lon: np.ndarray,
                lat: np.ndarray) -> np.ndarray:
    """Mask of a plan's free cells (``grid``, in local ``frame``) that a track given in
    lon/lat degrees (a vehicle's reported positions, or a sortie's planned path) covers."""
    x, y = frame.to_local(np.asarray(lon, float), np.asarray(lat, float))
    u, v = grid.to_grid_frame(x, y)
    return covered_cells(grid, np.column_stack([u, v]), swath_m)


def flown_coverage(grid: Grid, frame: LocalFrame, swath_m: float, lon: np.ndarray,
                   lat: np.ndarray) -> float:
    """Covered share of a plan's free cells by a flown track (:func:`flown_cells`)."""
    return float(flown_cells(grid, frame, swath_m, lon, lat).sum() / grid.free.sum())


@dataclass(frozen=True)
class Surveillance:
    """What a patrol looks like from one spot on the ground.

    A pass over a cell is a run of consecutive legs whose swath covers its centre; the
    revisit interval is the modelled flight time between the starts of two passes.
    """

    revisit_mean_min: float | None
    revisit_max_min: float | None
    cells_revisited_share: float
    largest_gap_m2: float
    coverage_curve: tuple[float, ...]


def surveillance(grid: Grid, uv: np.ndarray, swath_m: float, model: FlightModel
                 ) -> Surveillance:
    """Revisit intervals, the largest never-covered patch and the coverage curve (coverage
    after each tenth of the path's length)."""
    uv = np.asarray(uv, float)
    return _surveillance(grid, uv, swath_passes(grid, uv, swath_m,
                                                cumulative_time(uv, model) / 60.0))


def _surveillance(grid: Grid, uv: np.ndarray, passes: SwathPasses) -> Surveillance:
    sizes = piece_sizes(grid.free & (passes.first < 0))
    largest = int(sizes.max()) if len(sizes) else 0
    cum = cumulative_length(uv)
    # Cells reached by the end of each leg; a cell counts once its first leg is flown.
    per_leg = _first_cover_counts(grid, passes.first, max(len(cum) - 1, 1))
    reached_at = cum[np.minimum(np.arange(len(per_leg)) + 1, len(cum) - 1)]
    free_cells = int(grid.free.sum())
    curve = tuple(float(per_leg[reached_at <= cum[-1] * k / 10].sum() / free_cells)
                  for k in range(1, 11))
    return Surveillance(passes.revisit_mean_min, passes.revisit_max_min,
                        passes.cells_revisited_share, largest * grid.cell_area_m2, curve)


def _first_cover_counts(grid: Grid, first: np.ndarray, legs: int) -> np.ndarray:
    """How many free cells each of ``legs`` legs covers first (a path of one point has one
    leg, of length 0), counted ``BAND_CELLS`` cells' rows at a time: the free cells' legs
    of a 9 M-cell grid at once, and their 64-bit copy for the count, would be 90 MB."""
    per_leg = np.zeros(legs, dtype=np.int64)
    rows, cols = grid.shape
    band_rows = max(1, BAND_CELLS // cols)
    for j0 in range(0, rows, band_rows):
        band = first[j0:j0 + band_rows][grid.free[j0:j0 + band_rows]]
        per_leg += np.bincount(band[band >= 0], minlength=legs)
    return per_leg


@dataclass(frozen=True)
class SwathPasses:
    """What one stream of a path's swath cells gives: each cell's first leg
    (:func:`first_cover_leg`) and the revisit figures of :class:`Surveillance`."""

    first: np.ndarray
    revisit_mean_min: float | None
    revisit_max_min: float | None
    cells_revisited_share: float


def swath_passes(grid: Grid, uv: np.ndarray, swath_m: float, minutes: np.ndarray
                 ) -> SwathPasses:
    """First cover leg per cell, and (mean over cells of their mean revisit interval,
    largest interval, share of free cells passed over at least twice), ``minutes`` being
    the modelled time at each point, streaming the legs in batches.

    The revisit tables (a cell's last leg, the leg its last pass began on, its summed
    intervals and their count) are held for one band of ``BAND_CELLS`` cells' rows at a
    time, each band streaming the legs that reach it: a cell's figures come from its own
    passes in leg order, whichever band it is counted in, and on a 9 M-cell grid the
    tables of every cell at once would make the command's peak. The cells' mean intervals are
    kept in row-major order, so that their mean is the one of all cells at once."""
    rows, cols = grid.shape
    first = np.full(grid.free.size, -1, dtype=np.int32)
    free = grid.free.ravel()
    band_rows = max(1, BAND_CELLS // cols)
    tables = _RevisitTables(band_rows * cols)
    means = np.empty(int(free.sum()))  # the mean interval of each cell passed twice
    seen = 0
    worst = 0.0  # the largest interval of a free cell: no per-cell maximum is needed
    for j0 in range(0, rows, band_rows):
        band = (j0, min(j0 + band_rows, rows))
        tables.clear()
        offset = j0 * cols
        for cell, leg, head in _sorted_batches(grid, uv, swath_m, band):
            _note_first(first, cell[head], leg[head])
            worst = max(worst, tables.add(cell - offset, leg, head, minutes,
                                          free[cell]))
        seen += tables.means(free[offset:band[1] * cols], means[seen:])
    first = _first_on_free(first, grid)
    if not seen:
        return SwathPasses(first, None, None, 0.0)
    return SwathPasses(first, float(means[:seen].mean()), worst, float(seen / free.sum()))


class _RevisitTables:
    """Per cell of one band of rows (indices from its first cell): the last leg whose swath
    covered it, the leg its last pass began on, its summed revisit intervals and their
    count, updated batch by batch in leg order (:func:`swath_passes`)."""

    def __init__(self, cells: int) -> None:
        self.last_leg = np.empty(cells, dtype=np.int32)
        self.last_pass = np.empty(cells, dtype=np.int32)
        self.total = np.empty(cells)
        self.gaps = np.empty(cells, dtype=np.int32)

    def clear(self) -> None:
        """No cell passed over yet: the start of a band."""
        self.last_leg.fill(-2)
        self.last_pass.fill(-1)
        self.total.fill(0.0)
        self.gaps.fill(0)

    def add(self, cell: np.ndarray, leg: np.ndarray, head: np.ndarray, minutes: np.ndarray,
            on_free: np.ndarray) -> float:
        """One batch sorted by cell, then leg (``head``: a cell's first entry in it; cells
        of this band, ``on_free`` where they are free): a pass begins on a leg that does
        not follow the cell's last one, and its interval is the time since the cell's last
        pass began. Returns the largest interval of a free cell in the batch (0 if none)."""
        previous = np.empty_like(leg)
        previous[1:] = leg[:-1]
        previous[head] = self.last_leg[cell[head]]
        starts = leg - previous > 1
        pass_cell, pass_leg = cell[starts], leg[starts]
        pass_time = minutes[pass_leg]
        first_of_cell = run_heads(pass_cell)
        before = np.empty_like(pass_time)
        before[1:] = pass_time[:-1]
        earlier = self.last_pass[pass_cell[first_of_cell]]
        before[first_of_cell] = np.where(earlier >= 0, minutes[np.maximum(earlier, 0)], np.nan)
        interval = pass_time - before
        known = ~np.isnan(interval)
        if known.any():
            _accumulate(self.total, self.gaps, pass_cell[known], interval[known])
        worst = known & on_free[starts]  # swaths cross blocked cells too
        tail = run_tails(cell)
        self.last_leg[cell[tail]] = leg[tail]
        pass_tail = run_tails(pass_cell)
        self.last_pass[pass_cell[pass_tail]] = pass_leg[pass_tail]
        return float(interval[worst].max()) if worst.any() else 0.0

    def means(self, free: np.ndarray, out: np.ndarray) -> int:
        """Write the mean interval of each free cell of the band passed over at least twice
        (``free``: the band's free mask) into ``out``, in row-major order; returns their
        number."""
        seen = free & (self.gaps[:len(free)] > 0)
        count = int(seen.sum())
        np.divide(self.total[:len(free)][seen], self.gaps[:len(free)][seen], out=out[:count])
        return count


def _accumulate(total: np.ndarray, count: np.ndarray, cells: np.ndarray,
                values: np.ndarray) -> None:
    """Add ``values`` to ``total`` and one to ``count`` at ``cells`` (ascending, repeats
    allowed): np.add.at's sums in its order, a value at a time per cell, without its cost
    (a tenth of a second per million values)."""
    if not len(cells):
        return
    head = run_heads(cells)
    starts = np.flatnonzero(head)
    count[cells[starts]] += np.diff(np.append(starts, len(cells))).astype(count.dtype)
    rank = np.arange(len(cells)) - starts[np.cumsum(head) - 1]
    for k in range(int(rank.max()) + 1):
        at = rank == k
        total[cells[at]] += values[at]
