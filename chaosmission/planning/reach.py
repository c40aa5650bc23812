"""What the camera can see: the free field, what a plan may fly over, and what it can reach.

Three areas, all counted on one grid of cells aligned with the plan's grid (same angle,
same cell lattice) and spanning the whole geofence, each cell by its centre:

* W, the free field: the geofence minus the no-fly zones, without margins;
* the flyable area: W shrunk by the margins plus the tracking allowance, the set the
  planner's legs may lie in (the plan grid's exact free region);
* R, what the camera can reach: the cells of W whose centre lies within half a swath of
  the flyable area. No plan with these settings can see more than R.

A plan's coverage is the share of R within half a swath of the track it flies (every
sortie's legs, the transits to and from home included); beside it the share of W, and of
W inside the margins (the fence shrunk by its margin, the no-fly zones grown by theirs).

Each mask is built row by row without a loop over cells: the area's polygons are cut
with one horizontal line through every row's cell centres in one vectorized shapely call,
and the column ranges of the centres inside each piece are marked with a difference array.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from chaosmission.core.arrays import ranges
from chaosmission.field.projection import LocalField
from chaosmission.planning.grid import Grid, free_region, row_runs

# R is the cells within half a swath less this of the flyable cells: the planner's
# waypoints keep routing.INSET_M inside a sub-region's sides, so that every cell of R is
# within half a swath of a point it can fly to (and a leg there covers it).
REACH_SLACK_M = 0.1


def to_grid_frame(geometry: BaseGeometry, angle_deg: float) -> BaseGeometry:
    """A local-frame geometry in the grid frame of ``angle_deg`` (see :class:`Grid`)."""
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    return shapely.affinity.affine_transform(geometry, [c, s, -s, c, 0.0, 0.0])


def centres_in(region: BaseGeometry, origin_u: float, origin_v: float, resolution: float,
               shape: tuple[int, int]) -> np.ndarray:
    """(rows, columns) mask of the cells of the lattice whose centre lies in ``region``
    (grid frame; a centre on its boundary counts as in)."""
    rows, cols = shape
    mask = np.zeros((rows, cols + 1), dtype=np.int32)
    parts = shapely.get_parts(region)
    parts = parts[~shapely.is_empty(parts)] if len(parts) else parts
    if not len(parts) or not rows or not cols:
        return np.zeros(shape, dtype=bool)
    r = resolution
    bounds = shapely.bounds(parts).reshape(-1, 4)
    lo = np.clip(np.ceil((bounds[:, 1] - origin_v) / r - 0.5).astype(np.int64), 0, rows)
    hi = np.clip(np.floor((bounds[:, 3] - origin_v) / r - 0.5).astype(np.int64) + 1, 0, rows)
    part, row = ranges(lo, np.maximum(hi - lo, 0))
    if not len(part):
        return np.zeros(shape, dtype=bool)
    v = origin_v + (row + 0.5) * r
    u0, u1 = bounds[part, 0] - 1.0, bounds[part, 2] + 1.0
    lines = shapely.linestrings(np.stack([np.column_stack([u0, v]), np.column_stack([u1, v])],
                                         axis=1))
    pieces, pair = shapely.get_parts(shapely.intersection(parts[part], lines),
                                     return_index=True)
    if not len(pieces):
        return np.zeros(shape, dtype=bool)
    keep = ~shapely.is_empty(pieces)
    pieces, pair = pieces[keep], pair[keep]
    ends = shapely.bounds(pieces).reshape(-1, 4)
    first = np.clip(np.ceil((ends[:, 0] - origin_u) / r - 0.5).astype(np.int64), 0, cols)
    last = np.clip(np.floor((ends[:, 2] - origin_u) / r - 0.5).astype(np.int64) + 1, 0, cols)
    row = row[pair]
    good = last > first
    np.add.at(mask, (row[good], first[good]), 1)
    np.add.at(mask, (row[good], last[good]), -1)
    return np.cumsum(mask[:, :cols], axis=1) > 0


@dataclass(frozen=True)
class Reach:
    """The free field W, R and W inside the margins, as masks of one grid.

    ``grid`` is aligned with the plan's grid and spans the geofence; its ``free`` is R
    (what coverage counts), ``field`` is W and ``inside`` W inside the margins."""

    grid: Grid
    field: np.ndarray
    inside: np.ndarray

    @property
    def reach(self) -> np.ndarray:
        """R, the cells the camera can see from the flyable area."""
        return self.grid.free

    @property
    def field_area_m2(self) -> float:
        """The area of W."""
        return float(self.field.sum()) * self.grid.cell_area_m2

    @property
    def reach_area_m2(self) -> float:
        """The area of R."""
        return float(self.reach.sum()) * self.grid.cell_area_m2

    @property
    def inside_area_m2(self) -> float:
        """The area of W inside the margins."""
        return float(self.inside.sum()) * self.grid.cell_area_m2

    @property
    def reach_share(self) -> float:
        """R's share of W."""
        return float(self.reach.sum() / max(int(self.field.sum()), 1))

    def shares(self, covered: np.ndarray) -> tuple[float, float, float]:
        """The shares of R, W and W inside the margins that a covered-cell mask of
        ``grid`` holds."""
        return tuple(float((covered & m).sum() / max(int(m.sum()), 1))
                     for m in (self.reach, self.field, self.inside))


def field_reach(local: LocalField, plan_grid: Grid, swath_m: float, fence_margin_m: float,
                nofly_margin_m: float) -> Reach:
    """W, R and W inside the margins of a field whose flyable area is ``plan_grid``'s
    free region, on a grid with ``plan_grid``'s angle and cell lattice spanning the fence.

    The flyable area is the planner's: the plan grid's free cells (the exact free region
    rasterized as an inner approximation, without the pockets the margins cut off), so
    that every cell of R can be seen from a point the planner can fly to."""
    angle, r = plan_grid.angle_deg, plan_grid.resolution_m
    fence = to_grid_frame(local.geofence, angle)
    umin, vmin, umax, vmax = fence.bounds
    i0 = math.floor((umin - plan_grid.origin_u) / r)
    j0 = math.floor((vmin - plan_grid.origin_v) / r)
    i1 = math.ceil((umax - plan_grid.origin_u) / r)
    j1 = math.ceil((vmax - plan_grid.origin_v) / r)
    origin_u, origin_v = plan_grid.origin_u + i0 * r, plan_grid.origin_v + j0 * r
    shape = (max(j1 - j0, 1), max(i1 - i0, 1))
    nofly = shapely.union_all([to_grid_frame(z, angle) for z in local.nofly]) if (
        local.nofly) else None
    field_region = fence.difference(nofly) if nofly is not None else fence
    field = centres_in(field_region, origin_u, origin_v, r, shape)
    inside_region = to_grid_frame(free_region(local, fence_margin_m, nofly_margin_m), angle)
    inside = centres_in(inside_region, origin_u, origin_v, r, shape) & field
    reach = cells_within(plan_grid.free, (-j0, -i0), shape, r,
                         swath_m / 2.0 - REACH_SLACK_M) & field
    grid = Grid(angle, origin_u, origin_v, r, reach, field_region)
    return Reach(grid, field, inside)


def cells_within(free: np.ndarray, offset: tuple[int, int], shape: tuple[int, int],
                 resolution: float, radius: float) -> np.ndarray:
    """(rows, columns) mask of the cells of a lattice of ``shape`` whose centre lies within
    ``radius`` of a cell of ``free`` (a mask of the same lattice, its cell (0, 0) at cell
    ``offset`` (row, column) of this one): each row run of ``free`` grown, row by row, by
    the half-width of the disc at that row's distance from the run."""
    rows, cols = shape
    run_row, start, end = row_runs(free)
    reach = math.floor(radius / resolution + 0.5)
    d = np.arange(-reach, reach + 1)
    gap = np.maximum(np.abs(d) - 0.5, 0.0) * resolution
    keep = gap <= radius
    d, half = d[keep], np.sqrt(np.maximum(radius**2 - gap[keep]**2, 0.0)) / resolution
    row = (run_row[:, None] + offset[0] + d[None, :]).ravel()
    first = np.ceil((start[:, None] + offset[1]) - 0.5 - half[None, :]).ravel()
    last = np.floor((end[:, None] + offset[1]) - 0.5 + half[None, :]).ravel() + 1
    first = np.clip(first, 0, cols).astype(np.int64)
    last = np.clip(last, 0, cols).astype(np.int64)
    good = (row >= 0) & (row < rows) & (last > first)
    marks = np.zeros((rows, cols + 1), dtype=np.int32)
    np.add.at(marks, (row[good], first[good]), 1)
    np.add.at(marks, (row[good], last[good]), -1)
    return np.cumsum(marks[:, :cols], axis=1) > 0


def _used_parts(plan_grid: Grid) -> BaseGeometry:
    """The parts of the plan grid's free region that hold one of its free cells."""
    parts = shapely.get_parts(plan_grid.free_region)
    if len(parts) <= 1:
        return plan_grid.free_region
    rows, cols = np.nonzero(plan_grid.free)
    r = plan_grid.resolution_m
    u = plan_grid.origin_u + (cols + 0.5) * r
    v = plan_grid.origin_v + (rows + 0.5) * r
    step = max(1, len(u) // 20_000)
    points = shapely.points(u[::step], v[::step])
    tree = shapely.STRtree(parts)
    hit = np.unique(tree.query(points, predicate="within")[1])
    return shapely.union_all(parts[hit]) if len(hit) else plan_grid.free_region
