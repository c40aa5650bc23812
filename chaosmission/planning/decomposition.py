"""Decomposition of the free cells into rectangular iterative sub-regions (paper 4.1-4.2).

On a grid the paper's construction reads as follows. A cut line runs along every
horizontal obstacle (or fence) edge and extends until it meets an obstacle or the fence;
between two adjacent horizontal cut lines every row of free cells has the same extent, so
Algorithm 1's merge of all cells S_x between two adjacent parallel lines, per connected
run, is: take the maximal runs of free cells in each row and chain a run with the run in
the next row whenever both have exactly the same extent. Merging from top to bottom or
from bottom to top chains the same runs (only the order in which sub-regions are found
and numbered differs), and likewise left to right and right to left on columns; all four
directions are computed and the one with the fewest sub-regions is kept, as the paper
asks.

Beyond the paper: a run chaining partition is closed under merging two neighbours whose
union is a rectangle, but it cuts a staircase (any edge not aligned with the grid) into
one strip per row. The greedy sweep below lets a rectangle grow into the next row
whenever that row's run contains it and starts new rectangles only for what is left
over; its leftovers are then merged with neighbours wherever the union is a rectangle.
All candidates are kept to the same invariant (every free cell in exactly one
sub-region) and the one with the fewest sub-regions wins, the paper's on a tie.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from chaosmission.core.arrays import run_heads, run_tails
from chaosmission.core.errors import PlanningError
from chaosmission.core.forked import run_forked
from chaosmission.planning.grid import Grid, piece_windows, row_runs

PAPER_DIRECTIONS = ("top_bottom", "bottom_top", "left_right", "right_left")


@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle in grid-frame metres."""

    u0: float
    v0: float
    u1: float
    v1: float

    @property
    def width(self) -> float:
        """Extent along u."""
        return self.u1 - self.u0

    @property
    def height(self) -> float:
        """Extent along v."""
        return self.v1 - self.v0

    @property
    def area(self) -> float:
        """Area in square metres."""
        return self.width * self.height

    @property
    def centre(self) -> tuple[float, float]:
        """The centre (u, v)."""
        return (self.u0 + self.u1) / 2, (self.v0 + self.v1) / 2

    def contains(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Whether points lie in the closed rectangle (vectorized)."""
        return (u >= self.u0) & (u <= self.u1) & (v >= self.v0) & (v <= self.v1)

    def intersection(self, other: Rect) -> Rect:
        """The (possibly degenerate) overlap of two rectangles."""
        return Rect(max(self.u0, other.u0), max(self.v0, other.v0),
                    min(self.u1, other.u1), min(self.v1, other.v1))


def rect_bounds(rects: Sequence[Rect]) -> np.ndarray:
    """(n, 4) array of the rectangles' (u0, v0, u1, v1)."""
    return np.array([(r.u0, r.v0, r.u1, r.v1) for r in rects], float).reshape(-1, 4)


def distances_to(bounds: np.ndarray, u: float, v: float) -> np.ndarray:
    """Distance from (u, v) to each rectangle of ``bounds`` (:func:`rect_bounds`), 0 on or
    inside it."""
    return np.hypot(np.maximum(np.maximum(bounds[:, 0] - u, u - bounds[:, 2]), 0.0),
                    np.maximum(np.maximum(bounds[:, 1] - v, v - bounds[:, 3]), 0.0))


@dataclass(frozen=True)
class SubRegion:
    """An iterative sub-region SI_x: a free rectangle of cells [i0, i1) x [j0, j1)."""

    id: int
    i0: int
    j0: int
    i1: int
    j1: int
    rect: Rect

    @property
    def cells(self) -> int:
        """Number of grid cells."""
        return (self.i1 - self.i0) * (self.j1 - self.j0)


@dataclass(frozen=True)
class Portal:
    """The boundary segment two neighbouring sub-regions share, in grid-frame metres.

    ``axis`` is "u" for a vertical edge (at u = ``position``, spanning v in [lo, hi]) and
    "v" for a horizontal one (at v = ``position``, spanning u in [lo, hi]).
    """

    a: int
    b: int
    axis: str
    position: float
    lo: float
    hi: float

    @property
    def length(self) -> float:
        """Length of the shared segment in metres."""
        return self.hi - self.lo


@dataclass(frozen=True)
class Decomposition:
    """Sub-regions, their adjacency graph with portals, and the method that produced them."""

    grid: Grid
    subregions: tuple[SubRegion, ...]
    portals: dict[tuple[int, int], Portal]
    method: str
    small: tuple[int, ...]

    def neighbours(self, region_id: int) -> list[int]:
        """Ids of the sub-regions sharing a portal with ``region_id``, ascending."""
        return self._adjacency[region_id]

    def portal_pairs(self) -> np.ndarray:
        """(n, 2) ids of the two sub-regions of every portal (lower id first), in the
        portals' order: the sub-region graph's edges."""
        return np.array(list(self.portals), dtype=np.int64).reshape(-1, 2)

    def portal(self, a: int, b: int) -> Portal:
        """The portal between two neighbours (either order)."""
        return self.portals[(a, b) if a < b else (b, a)]

    def region_of(self, u: float, v: float) -> int:
        """The id of a sub-region containing grid-frame point (u, v).

        A point on a cell edge (a lap along a sub-region's side, a corner) belongs to the
        cells on both sides; the first free one is taken.
        """
        g = self.grid
        rows, cols = g.shape
        fi, fj = (u - g.origin_u) / g.resolution_m, (v - g.origin_v) / g.resolution_m
        for i in dict.fromkeys((math.floor(fi), math.ceil(fi) - 1)):
            for j in dict.fromkeys((math.floor(fj), math.ceil(fj) - 1)):
                if 0 <= i < cols and 0 <= j < rows and self.labels[j, i] >= 0:
                    return int(self.labels[j, i])
        raise KeyError(f"point ({u:.2f}, {v:.2f}) is not in any sub-region")

    @property
    def labels(self) -> np.ndarray:
        """Per-cell sub-region id, -1 for blocked cells."""
        return self._labels

    def __reduce__(self):
        """Pickled as its fields: the adjacency and the per-cell labels (tens of megabytes
        on a large field, for the preview worker) are derived again when unpickled."""
        return Decomposition, (self.grid, self.subregions, self.portals, self.method,
                               self.small)

    def __post_init__(self) -> None:
        adjacency: dict[int, list[int]] = {r.id: [] for r in self.subregions}
        for a, b in self.portals:
            adjacency[a].append(b)
            adjacency[b].append(a)
        for ids in adjacency.values():
            ids.sort()
        object.__setattr__(self, "_adjacency", adjacency)
        labels = np.full(self.grid.shape, -1, dtype=np.int32)
        for r in self.subregions:
            labels[r.j0:r.j1, r.i0:r.i1] = r.id
        object.__setattr__(self, "_labels", labels)


Box = tuple[int, int, int, int]  # (i0, j0, i1, j1) in cells, ends exclusive


def chain_equal_runs(free: np.ndarray) -> list[Box]:
    """The paper's merge along rows: chain runs of identical extent in consecutive rows."""
    rows, starts, ends = row_runs(free)
    order = np.lexsort((rows, ends, starts))
    rows, starts, ends = rows[order], starts[order], ends[order]
    same = np.zeros(len(rows), dtype=bool)
    same[1:] = (starts[1:] == starts[:-1]) & (ends[1:] == ends[:-1]) & (rows[1:] == rows[:-1] + 1)
    group = np.cumsum(~same) - 1
    n = int(group[-1]) + 1 if len(group) else 0
    j0 = np.full(n, np.iinfo(np.int64).max)
    j1 = np.zeros(n, dtype=np.int64)
    np.minimum.at(j0, group, rows)
    np.maximum.at(j1, group, rows + 1)
    i0 = np.zeros(n, dtype=np.int64)
    i1 = np.zeros(n, dtype=np.int64)
    i0[group], i1[group] = starts, ends
    return [(int(a), int(b), int(c), int(d)) for a, b, c, d in zip(i0, j0, i1, j1, strict=True)]


def greedy_sweep(free: np.ndarray) -> list[Box]:
    """Grow each open rectangle into the next row while that row's run contains it.

    Row by row on arrays of the open rectangles (in the order they opened): the one run
    that can contain a rectangle is found by one ``searchsorted`` on the runs' starts; the
    rectangles it does not contain close, in that order; the parts of each run that no
    continuing rectangle covers open new ones, run by run from the left."""
    rows, starts, ends = row_runs(free)
    bounds = np.searchsorted(rows, np.arange(free.shape[0] + 1))
    none = np.zeros(0, dtype=np.int64)
    first_col, end_col, first_row = none, none, none
    closed: list[np.ndarray] = []
    for j in range(free.shape[0] + 1):
        lo, hi = (bounds[j], bounds[j + 1]) if j < free.shape[0] else (0, 0)
        run_starts, run_ends = starts[lo:hi], ends[lo:hi]
        run = np.searchsorted(run_starts, first_col, side="right") - 1  # -1: none to the left
        run_end = run_ends[np.maximum(run, 0)] if len(run_ends) else np.zeros_like(run)
        inside = (run >= 0) & (end_col <= run_end)
        if not inside.all():
            out = ~inside
            closed.append(np.column_stack([first_col[out], first_row[out], end_col[out],
                                           np.full(int(out.sum()), j)]))
        first_col, end_col, first_row = first_col[inside], end_col[inside], first_row[inside]
        new_first, new_end = _uncovered_parts(run_starts, run_ends, run[inside], first_col,
                                              end_col)
        first_col = np.concatenate([first_col, new_first])
        end_col = np.concatenate([end_col, new_end])
        first_row = np.concatenate([first_row, np.full(len(new_first), j)])
    boxes = np.concatenate(closed) if closed else np.zeros((0, 4), dtype=np.int64)
    return [(int(a), int(b), int(c), int(d)) for a, b, c, d in boxes]


def _uncovered_parts(run_starts: np.ndarray, run_ends: np.ndarray, run: np.ndarray,
                     first: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The parts of each run (``run_starts``/``run_ends``) not covered by the disjoint
    intervals [first, end) lying in run ``run``, ordered by run, then from the left."""
    order = np.lexsort((first, run))
    run, first, end = run[order], first[order], end[order]
    opens = run_heads(run)
    before = np.empty_like(end)
    before[1:] = end[:-1]
    before[opens] = run_starts[run[opens]]  # the cursor each interval starts from
    closes = run_tails(run)
    cursor = run_starts.copy()
    cursor[run[closes]] = end[closes]  # where each run's last interval leaves it
    lo = np.concatenate([before, cursor])
    hi = np.concatenate([first, run_ends])
    owner = np.concatenate([run, np.arange(len(run_starts))])
    keep = hi > lo
    lo, hi, owner = lo[keep], hi[keep], owner[keep]
    order = np.lexsort((lo, owner))
    return lo[order], hi[order]


def merge_rectangular_unions(boxes: list[Box]) -> list[Box]:
    """Merge neighbours whose union is a rectangle until no such pair is left."""
    boxes = list(boxes)
    while True:
        merged = _merge_pass(boxes)
        if len(merged) == len(boxes):
            return merged
        boxes = merged


def _merge_pass(boxes: list[Box]) -> list[Box]:
    """One pass: each box absorbs the box directly above or right of it with the same span."""
    above = {(i0, i1, j0): k for k, (i0, j0, i1, _) in enumerate(boxes)}
    right = {(j0, j1, i0): k for k, (i0, j0, _, j1) in enumerate(boxes)}
    alive = [True] * len(boxes)
    for k, (i0, j0, i1, j1) in enumerate(boxes):
        if not alive[k]:
            continue
        up, side = above.get((i0, i1, j1)), right.get((j0, j1, i1))
        if up is not None and alive[up]:
            boxes[k], alive[up] = (i0, j0, i1, boxes[up][3]), False
        elif side is not None and alive[side]:
            boxes[k], alive[side] = (i0, j0, boxes[side][2], j1), False
    return [b for b, keep in zip(boxes, alive, strict=True) if keep]


def largest_rectangle(mask: np.ndarray, min_side: int = 1) -> Box | None:
    """The largest-area rectangle of True cells with both sides at least ``min_side``
    (:class:`RectangleSearch` on ``mask``; None if there is none)."""
    return RectangleSearch(mask, min_side).largest()


class RectangleSearch:
    """The largest-area rectangle of True cells with both sides at least ``min_side``, in a
    mask that only loses cells: searched again after each loss without redoing the rows
    the loss leaves alone.

    The histogram-stack method on each row (the bottom row of a rectangle). It meets every
    maximal rectangle, and a best rectangle with a minimum side can always be grown to a
    maximal one that keeps it, so filtering the maximal ones by side is exact. Each row's
    best is bounded from above by its runs of non-zero heights (run length times tallest
    bar), and rows are searched in order of that bound until no bound can beat the best
    found: most rows are never searched. A row's best is kept until its heights change.
    Ties go to the topmost row, then the first rectangle its stack closes, as in one pass
    over the rows from the top.
    """

    def __init__(self, mask: np.ndarray, min_side: int) -> None:
        self.mask = mask.copy()
        self.min_side = min_side
        self.heights = _heights(self.mask)
        self.bound = _row_bounds(self.heights, min_side)
        self.searched: dict[int, tuple[int, Box | None]] = {}

    def largest(self) -> Box | None:
        """The best rectangle (i0, j0, i1, j1) now, None if no rectangle is large enough."""
        rows = len(self.bound)
        best, best_area, best_row = None, 0, rows
        for j in np.lexsort((np.arange(rows), -self.bound)).tolist():
            bound = int(self.bound[j])
            if bound == 0 or bound < best_area:
                break
            if bound == best_area and j > best_row:
                continue  # can only tie, and a higher row has won the tie already
            if j not in self.searched:
                self.searched[j] = _row_best(self.heights[j].tolist(), j, self.min_side)
                self.bound[j] = self.searched[j][0]  # exact from now on
            area, box = self.searched[j]
            if area > best_area or (area == best_area and j < best_row):
                best, best_area, best_row = box, area, j
        return best

    def remove(self, j0: int, j1: int, i0: int, i1: int) -> None:
        """Take rows j0:j1, columns i0:i1 out of the mask."""
        self.mask[j0:j1, i0:i1] = False
        heights = _heights(self.mask)
        changed = np.flatnonzero((heights != self.heights).any(axis=1))
        self.heights = heights
        for j in changed.tolist():
            self.searched.pop(j, None)
        self.bound[changed] = _row_bounds(heights[changed], self.min_side)


def _heights(mask: np.ndarray) -> np.ndarray:
    """Per cell, how many True cells end there going down its column (0 on a False)."""
    above = np.arange(mask.shape[0])[:, None]
    return above - np.maximum.accumulate(np.where(mask, -1, above), axis=0)


def _row_bounds(heights: np.ndarray, min_side: int) -> np.ndarray:
    """Per row, the largest run length times its tallest bar, over the runs of non-zero
    heights both at least ``min_side``: no rectangle with that bottom row is larger."""
    rows, cols = heights.shape
    padded = np.zeros((rows, cols + 1), dtype=np.int64)
    padded[:, :cols] = heights
    flat = padded.ravel()
    on = flat > 0
    starts = np.flatnonzero(on & ~np.concatenate(([False], on[:-1])))
    bound = np.zeros(rows, dtype=np.int64)
    if len(starts):
        tallest = np.maximum.reduceat(flat, starts)
        width = np.add.reduceat(on, starts)
        roomy = (tallest >= min_side) & (width >= min_side)
        np.maximum.at(bound, starts // (cols + 1), np.where(roomy, tallest * width, 0))
    return bound


def _row_best(heights: list[int], j: int, min_side: int) -> tuple[int, Box | None]:
    """The largest rectangle with bottom row ``j`` over these heights (area, box): the
    first one the stack closes among the largest."""
    best, best_area = None, 0
    h = [*heights, 0]
    stack: list[int] = []
    for i in range(len(h)):
        while stack and h[stack[-1]] >= h[i]:
            height = h[stack.pop()]
            left = stack[-1] + 1 if stack else 0
            width = i - left
            if height * width > best_area and min(height, width) >= min_side:
                best_area, best = height * width, (left, j - height + 1, i, j + 1)
        stack.append(i)
    return best_area, best


# Coarse cells for the largest-rectangle search: a block is free when all its cells are.
MAX_COARSE_CELLS = 20_000


def largest_first(free: np.ndarray, min_cells: int, max_block: int | None = None) -> list[Box]:
    """Take the largest free rectangles with both sides at least ``min_cells`` first, then
    cut what is left by the paper's run chaining.

    The search runs on coarse blocks (exact: a free block has only free cells), each
    rectangle found is grown cell by cell while a whole side stays free, and every
    connected piece of what is left is searched again on blocks half as large, down to
    single cells. What remains is a band along the boundary thinner than ``min_cells``.
    """
    rows, cols = free.shape
    block = max(1, int(np.ceil(np.sqrt(rows * cols / MAX_COARSE_CELLS))))
    block = min(block, max_block) if max_block else block
    crow, ccol = rows // block, cols // block
    coarse = free[:crow * block, :ccol * block].reshape(crow, block, ccol, block).all(axis=(1, 3))
    rest = free.copy()
    boxes: list[Box] = []
    search = RectangleSearch(coarse, max(1, int(np.ceil(min_cells / block))))
    while (found := search.largest()) is not None:
        i0, j0, i1, j1 = box = _grow(tuple(v * block for v in found), rest)
        rest[j0:j1, i0:i1] = False
        # The blocks the box touches are no longer free.
        search.remove(j0 // block, -(-j1 // block), i0 // block, -(-i1 // block))
        boxes.append(box)
    if block > 1:
        return boxes + _search_pieces(rest, min_cells, block // 2)
    leftovers = min((chain_equal_runs(rest), _transpose(chain_equal_runs(rest.T))), key=len)
    return boxes + merge_rectangular_unions(leftovers)


def _search_pieces(rest: np.ndarray, min_cells: int, max_block: int) -> list[Box]:
    """largest_first on each connected piece of ``rest`` (cropped), in grid coordinates."""
    pieces, windows = piece_windows(rest)
    boxes: list[Box] = []
    for k, window in enumerate(windows, start=1):
        rows, cols = window
        sub = pieces[window] == k
        boxes += [(i0 + cols.start, j0 + rows.start, i1 + cols.start, j1 + rows.start)
                  for i0, j0, i1, j1 in largest_first(sub, min_cells, max_block)]
    return boxes


def _grow(box: Box, open_cells: np.ndarray) -> Box:
    """Grow a free box one row or column at a time while the whole new side is open."""
    i0, j0, i1, j1 = box
    rows, cols = open_cells.shape
    grew = True
    while grew:
        grew = False
        if j1 < rows and open_cells[j1, i0:i1].all():
            j1, grew = j1 + 1, True
        if j0 > 0 and open_cells[j0 - 1, i0:i1].all():
            j0, grew = j0 - 1, True
        if i1 < cols and open_cells[j0:j1, i1].all():
            i1, grew = i1 + 1, True
        if i0 > 0 and open_cells[j0:j1, i0 - 1].all():
            i0, grew = i0 - 1, True
    return i0, j0, i1, j1


def _transpose(boxes: list[Box]) -> list[Box]:
    return [(j0, i0, j1, i1) for i0, j0, i1, j1 in boxes]


# Grids from this many cells on are decomposed in two processes when asked (a tenth of a
# second and more of work; below it the fork's few milliseconds would not pay).
PARALLEL_CELLS = 1_000_000


def candidate_partitions(free: np.ndarray, min_cells: int = 1, parallel: bool = False
                         ) -> dict[str, list[Box]]:
    """Every partition considered, by name: the paper's four directions, the greedy sweeps
    and largest-first (whose big rectangles have sides of at least ``min_cells``). With
    ``parallel``, on a grid of at least ``PARALLEL_CELLS`` cells, largest-first is searched
    by a forked child (:mod:`chaosmission.core.forked`) while this process makes the others:
    the second core is idle then. On 9 M cells that is 0.2 s of work against 0.5 s here,
    the split that measured best: with the greedy column sweep in the child too (0.4 s
    against 0.3 s) this process waited for it, and the stage took 0.78 s instead of 0.70
    (1.06 s in one process)."""
    def aside() -> dict[str, list[Box]]:
        return {"largest_first": largest_first(free, min_cells)}

    child = run_forked(aside, "chaosmission-decompose", "decomposition") if (
        parallel and free.size >= PARALLEL_CELLS) else None
    try:
        rows = chain_equal_runs(free)
        cols = _transpose(chain_equal_runs(free.T))
        partitions = {
            "top_bottom": sorted(rows, key=lambda b: (-b[3], b[0])),
            "bottom_top": sorted(rows, key=lambda b: (b[1], b[0])),
            "left_right": sorted(cols, key=lambda b: (b[0], -b[3])),
            "right_left": sorted(cols, key=lambda b: (-b[2], -b[3])),
            "greedy_rows": merge_rectangular_unions(greedy_sweep(free)),
            "greedy_columns": merge_rectangular_unions(_transpose(greedy_sweep(free.T))),
        }
        return {**partitions, **(aside() if child is None else child.answer(
            PlanningError, "cannot search the partitions")[0])}
    finally:
        if child is not None:
            child.close()


def decompose(grid: Grid, min_side_m: float = 0.0, method: str = "best",
              parallel: bool = False) -> Decomposition:
    """Partition the free cells into sub-regions and build their adjacency graph.

    ``method`` is "paper" (fewest sub-regions over the paper's four directions), "best" or
    a candidate's name. "best" keeps the candidate that puts the largest share of the free
    area into sub-regions with both sides at least ``min_side_m`` (room for a useful
    pattern), then the fewest sub-regions, the paper's on a tie: on a field with slanted
    edges the paper's merge cuts everything into one-row strips, which no chaotic pattern
    covers well. Sub-regions with a side shorter than ``min_side_m`` are reported in
    ``small``. ``parallel``: see :func:`candidate_partitions`.
    """
    min_cells = max(1, int(np.ceil(min_side_m / grid.resolution_m - 1e-9)))
    candidates = candidate_partitions(grid.free, min_cells, parallel)
    if method == "paper":
        method = min(PAPER_DIRECTIONS, key=lambda n: len(candidates[n]))
    elif method == "best":
        method = min(candidates, key=lambda n: (-round(_roomy_share(candidates[n], min_cells), 3),
                                                len(candidates[n])))
    boxes = candidates[method]
    regions = tuple(_subregion(k, box, grid) for k, box in enumerate(boxes))
    small = tuple(r.id for r in regions if min(r.rect.width, r.rect.height) < min_side_m)
    return Decomposition(grid, regions, find_portals(regions, grid), method, small)


def _roomy_share(boxes: list[Box], min_cells: int) -> float:
    """Share of the cells in boxes whose both sides have at least ``min_cells`` cells."""
    sizes = np.array([(i1 - i0, j1 - j0) for i0, j0, i1, j1 in boxes]).reshape(-1, 2)
    area = sizes.prod(axis=1)
    return float(area[sizes.min(axis=1) >= min_cells].sum() / max(area.sum(), 1))


def _subregion(k: int, box: Box, grid: Grid) -> SubRegion:
    i0, j0, i1, j1 = box
    r, u0, v0 = grid.resolution_m, grid.origin_u, grid.origin_v
    return SubRegion(k, i0, j0, i1, j1, Rect(u0 + i0 * r, v0 + j0 * r, u0 + i1 * r, v0 + j1 * r))


def find_portals(regions: tuple[SubRegion, ...], grid: Grid) -> dict[tuple[int, int], Portal]:
    """Neighbours share an edge segment at least one cell long; one portal per pair."""
    portals: dict[tuple[int, int], Portal] = {}
    r = grid.resolution_m
    for axis, origin, span_origin in (("u", grid.origin_u, grid.origin_v),
                                      ("v", grid.origin_v, grid.origin_u)):
        ending: dict[int, list[tuple[int, int, int]]] = defaultdict(list)
        starting: dict[int, list[tuple[int, int, int]]] = defaultdict(list)
        for s in regions:
            if axis == "u":
                ending[s.i1].append((s.j0, s.j1, s.id))
                starting[s.i0].append((s.j0, s.j1, s.id))
            else:
                ending[s.j1].append((s.i0, s.i1, s.id))
                starting[s.j0].append((s.i0, s.i1, s.id))
        for line, left in ending.items():
            for lo, hi, a, b in _overlaps(sorted(left), sorted(starting.get(line, []))):
                key = (a, b) if a < b else (b, a)
                portals[key] = Portal(key[0], key[1], axis, origin + line * r,
                                      span_origin + lo * r, span_origin + hi * r)
    return portals


def _overlaps(first: list[tuple[int, int, int]], second: list[tuple[int, int, int]]):
    """Pairs of intervals, one from each sorted list, overlapping by at least one cell."""
    k = 0
    for lo_a, hi_a, a in first:
        while k < len(second) and second[k][1] <= lo_a:
            k += 1
        m = k
        while m < len(second) and second[m][0] < hi_a:
            lo, hi = max(lo_a, second[m][0]), min(hi_a, second[m][1])
            if hi > lo:
                yield lo, hi, a, second[m][2]
            m += 1
