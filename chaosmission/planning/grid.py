"""Rasterize the free space onto a metric grid, as an inner approximation.

A cell is free only if it lies entirely inside the geofence shrunk by ``fence_margin_m``
and entirely outside every no-fly zone grown by ``nofly_margin_m``. Everything later
(sub-regions, safety zones, waypoints) is built from free cells, so this inner
approximation is what makes the path safe by construction; the safety gate checks it
again independently.

How it is exact without a Python loop over cells: the blocked set (the grid's bounding box
minus the free region) is cut into one horizontal strip per grid row with one vectorized
shapely call. Each connected piece of a strip spans the whole strip height at most, so a
cell of that row meets the piece's interior exactly when the cell's open column interval
overlaps the piece's open x-extent. Marking those column ranges is a difference array
and a cumulative sum in numpy. Obstacle edges lying exactly on grid lines therefore block
nothing on their free side: the paper's case (margins 0) rasterizes exactly.

Grid frame: (u, v) is the local frame (x east, y north) rotated by ``angle_deg``
counter-clockwise, so that a field aligned at that angle has axis-aligned cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from chaosmission.core.arrays import ranges
from chaosmission.core.errors import PlanningError
from chaosmission.field.projection import LocalField
from chaosmission.planning.graph import components

# Blocked shapes within this distance of a grid line are taken to end on it, so that
# round-off in the projection (1e-9 m) does not block a whole row or column of cells. It
# is half the safety gate's tolerance, so the gate still sees every snapped cell as safe.
SNAP_M = 0.5e-6
# Buffering replaces arcs by chords; growing a margin by 1 % more than asked keeps the
# rasterized margin conservative for the default 8 segments per quarter circle (chord
# error 0.5 %).
MARGIN_INFLATION = 1.01
# About 4 GB of working memory in planning; a 9 km x 9 km field at 1 m.
MAX_CELLS = 80_000_000


@dataclass(frozen=True)
class Grid:
    """The free cells of a field; cell (row j, column i) is the square
    [u0 + i r, u0 + (i+1) r] x [v0 + j r, v0 + (j+1) r] in the grid frame.
    """

    angle_deg: float
    origin_u: float
    origin_v: float
    resolution_m: float
    free: np.ndarray
    free_region: BaseGeometry

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns)."""
        return self.free.shape  # type: ignore[return-value]

    @property
    def cell_area_m2(self) -> float:
        """The area of one cell."""
        return self.resolution_m**2

    @property
    def free_area_m2(self) -> float:
        """The rasterized free area (free cells times cell area)."""
        return float(self.free.sum()) * self.cell_area_m2

    def to_grid_frame(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Local frame (x, y) to grid frame (u, v)."""
        c, s = _cos_sin(self.angle_deg)
        x, y = np.asarray(x, float), np.asarray(y, float)
        return x * c + y * s, -x * s + y * c

    def to_local(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grid frame (u, v) to local frame (x, y)."""
        c, s = _cos_sin(self.angle_deg)
        u, v = np.asarray(u, float), np.asarray(v, float)
        return u * c - v * s, u * s + v * c

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Grid-frame centres (u, v) of every cell, as two (rows, columns) arrays."""
        rows, cols = self.shape
        r = self.resolution_m
        u = self.origin_u + (np.arange(cols) + 0.5) * r
        v = self.origin_v + (np.arange(rows) + 0.5) * r
        return np.meshgrid(u, v)


def _cos_sin(angle_deg: float) -> tuple[float, float]:
    a = math.radians(angle_deg)
    return math.cos(a), math.sin(a)


def auto_grid_angle(fence: Polygon) -> float:
    """The angle in (-45, 45] degrees of the fence's minimum rotated rectangle.

    Aligning the grid with it turns a rotated rectangular field into one rectangle of
    cells instead of a staircase.
    """
    envelope = shapely.oriented_envelope(fence)
    coords = np.asarray(envelope.exterior.coords)
    dx, dy = coords[1] - coords[0]
    angle = math.degrees(math.atan2(dy, dx)) % 90.0
    return angle - 90.0 if angle > 45.0 else angle


def free_region(local: LocalField, fence_margin_m: float, nofly_margin_m: float) -> BaseGeometry:
    """The fence shrunk by its margin minus every no-fly zone grown by its margin (local frame)."""
    if not (fence_margin_m >= 0 and nofly_margin_m >= 0) or not math.isfinite(
            fence_margin_m + nofly_margin_m):
        raise PlanningError(f"margins must be finite and not negative (fence {fence_margin_m} m, "
                            f"no-fly {nofly_margin_m} m)")
    inside = local.geofence
    if fence_margin_m > 0:
        inside = inside.buffer(-fence_margin_m * MARGIN_INFLATION)
    blocked = [z.buffer(nofly_margin_m * MARGIN_INFLATION) if nofly_margin_m > 0 else z
               for z in local.nofly]
    return inside.difference(shapely.union_all(blocked)) if blocked else inside


def rasterize(local: LocalField, resolution_m: float, fence_margin_m: float,
              nofly_margin_m: float, grid_angle: float | str = "auto") -> Grid:
    """Rasterize the field's free space (see the module docstring for the method)."""
    if not (resolution_m > 0 and math.isfinite(resolution_m)):
        raise PlanningError(f"resolution_m must be a positive number, got {resolution_m}")
    angle = auto_grid_angle(local.geofence) if grid_angle == "auto" else float(grid_angle)
    if not math.isfinite(angle):
        raise PlanningError(f"grid angle must be a finite number of degrees, got {grid_angle}")
    region_local = free_region(local, fence_margin_m, nofly_margin_m)
    if region_local.is_empty:
        raise PlanningError("no free area is left once the fence and no-fly margins are applied")
    c, s = _cos_sin(angle)
    # shapely's affine_transform takes [a, b, d, e, xoff, yoff]: u = a x + b y, v = d x + e y.
    region = shapely.affinity.affine_transform(region_local, [c, s, -s, c, 0.0, 0.0])
    umin, vmin, umax, vmax = region.bounds
    snap = SNAP_M / resolution_m
    cols = max(1, math.ceil((umax - umin) / resolution_m - snap))
    rows = max(1, math.ceil((vmax - vmin) / resolution_m - snap))
    if rows * cols > MAX_CELLS:
        raise PlanningError(f"a {resolution_m:g} m grid over this field has {rows * cols:,} cells "
                            f"(at most {MAX_CELLS:,}); use a coarser --resolution-m")
    free = _free_cells(region, umin, vmin, resolution_m, rows, cols)
    if not free.any():
        raise PlanningError(
            f"no grid cell of {resolution_m} m fits in the free area; use a finer --resolution-m"
        )
    return Grid(angle, umin, vmin, resolution_m, free, region)


def _free_cells(region: BaseGeometry, u0: float, v0: float, r: float,
                rows: int, cols: int) -> np.ndarray:
    """Mark cells whose interior misses the blocked set (difference array per row strip)."""
    frame_box = shapely.box(u0 - r, v0 - r, u0 + (cols + 1) * r, v0 + (rows + 1) * r)
    # Shrinking the blocked set by the snap tolerance removes round-off slivers along grid
    # lines (which would otherwise join into one piece spanning a whole row).
    blocked = frame_box.difference(region).buffer(-SNAP_M, join_style="mitre")
    row_v = v0 + np.arange(rows) * r
    strips = shapely.box(u0 - r, row_v, u0 + (cols + 1) * r, row_v + r)
    # Each part of the blocked set meets only the strips across its own bounds: cut it
    # with those alone (cutting the whole set with every strip costs rows x vertices).
    parts = shapely.get_parts(blocked)
    bounds = shapely.bounds(parts).reshape(-1, 4)
    lo = np.clip(np.floor((bounds[:, 1] - v0) / r).astype(np.int64) - 1, 0, rows)
    hi = np.clip(np.ceil((bounds[:, 3] - v0) / r).astype(np.int64) + 1, 0, rows)
    part, strip = ranges(lo, hi - lo)
    pieces, pair = shapely.get_parts(shapely.intersection(parts[part], strips[strip]),
                                     return_index=True)
    row = strip[pair]
    solid = shapely.area(pieces) > 0
    bounds, row = shapely.bounds(pieces[solid]).reshape(-1, 4), row[solid]
    first = np.clip(np.floor((bounds[:, 0] - u0) / r).astype(np.int64), 0, cols)
    last = np.clip(np.ceil((bounds[:, 2] - u0) / r).astype(np.int64), 0, cols)
    marks = np.zeros((rows, cols + 1), dtype=np.int32)
    np.add.at(marks, (row, first), 1)
    np.add.at(marks, (row, last), -1)
    return np.cumsum(marks[:, :cols], axis=1) == 0


def row_runs(free: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maximal runs of free cells per row: (row, first column, end column), row-major."""
    padded = np.pad(free.astype(np.int8), ((0, 0), (1, 1)))
    step = np.diff(padded, axis=1)
    rows, starts = np.nonzero(step == 1)
    _, ends = np.nonzero(step == -1)
    return rows, starts, ends


def label_pieces(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """The 4-connected pieces of ``mask``: a label per cell (0 outside; 1, 2, ... in the
    row-major order of each piece's first cell) and their number, as ``scipy.ndimage.label``
    gives them. Built on the row runs, two of which in consecutive rows join when they share
    a column, so the work is in the runs, not the cells, and scipy.ndimage (a tenth of a
    second to import) is not needed."""
    labels, count, _ = _pieces(mask)
    return labels, count


def piece_windows(mask: np.ndarray) -> tuple[np.ndarray, list[tuple[slice, slice]]]:
    """:func:`label_pieces`' labels and each piece's bounding (rows, columns) slices, as
    ``scipy.ndimage.find_objects`` gives them."""
    labels, _, (rows, starts, ends, run_label) = _pieces(mask)
    if not len(rows):
        return labels, []
    order = np.argsort(run_label, kind="stable")
    heads = np.flatnonzero(np.diff(run_label[order], prepend=0))
    bounds = [np.minimum.reduceat(rows[order], heads), np.maximum.reduceat(rows[order], heads),
              np.minimum.reduceat(starts[order], heads), np.maximum.reduceat(ends[order], heads)]
    return labels, [(slice(int(j0), int(j1) + 1), slice(int(i0), int(i1)))
                    for j0, j1, i0, i1 in zip(*bounds, strict=True)]


def piece_sizes(mask: np.ndarray) -> np.ndarray:
    """The cell count of each 4-connected piece of ``mask``, in :func:`label_pieces`' order
    (piece 1 first): from the row runs, without the table of a label per cell (on a 9 M-cell
    grid that table and its painting cost 70 MB)."""
    _, starts, ends, run_label, pieces = _run_pieces(mask)
    return np.bincount(run_label, weights=ends - starts, minlength=pieces + 1)[1:].astype(
        np.int64)


def _pieces(mask: np.ndarray) -> tuple[np.ndarray, int, tuple[np.ndarray, ...]]:
    """Labels, their number, and the row runs with each run's label."""
    labels = np.zeros(mask.shape, dtype=np.int32)
    rows, starts, ends, run_label, pieces = _run_pieces(mask)
    if not len(rows):
        return labels, 0, (rows, starts, ends, rows)
    # Painted as steps: + label where a run starts, - where it ends, summed along the rows.
    steps = np.zeros(mask.size + 1, dtype=np.int32)
    np.add.at(steps, rows * mask.shape[1] + starts, run_label)
    np.add.at(steps, rows * mask.shape[1] + ends, -run_label)
    np.cumsum(steps[:-1], out=labels.reshape(-1))
    return labels, pieces, (rows, starts, ends, run_label)


def _run_pieces(mask: np.ndarray) -> tuple[np.ndarray, ...]:
    """The row runs of ``mask`` (row, first column, end column), each run's piece label (1,
    2, ... in the row-major order of each piece's first cell) and the number of pieces."""
    rows, starts, ends = row_runs(mask)
    if not len(rows):
        return rows, starts, ends, rows.astype(np.int32), 0
    width = mask.shape[1] + 1
    # The runs of the row above that overlap each run form one index range [lo, hi).
    lo = np.searchsorted(rows * width + ends, (rows - 1) * width + starts, side="right")
    hi = np.searchsorted(rows * width + starts, (rows - 1) * width + ends, side="left")
    below, above = ranges(lo, np.maximum(hi - lo, 0))
    pieces, piece = components(len(rows), below, above)
    # Number the pieces by their first run, which holds their first cell in row-major order.
    first_run = np.full(pieces, len(rows))
    np.minimum.at(first_run, piece, np.arange(len(rows)))
    rank = np.empty_like(first_run)
    rank[np.argsort(first_run)] = np.arange(pieces)
    run_label = (rank[piece] + 1).astype(np.int32)
    return rows, starts, ends, run_label, pieces


# Unreachable pockets of free cells (cut off from the rest by the margins) are dropped when
# together they hold at most this share of the free area; a field split into larger parts
# is refused (coverage.check_connected), since no safe flight joins them.
MAX_UNREACHABLE_SHARE = 0.01


@dataclass(frozen=True)
class Reachable:
    """The grid with only its largest connected piece of free cells, and what was dropped."""

    grid: Grid
    dropped_m2: float
    dropped_pieces: int


def reachable(grid: Grid, max_share: float = MAX_UNREACHABLE_SHARE) -> Reachable:
    """Keep the largest edge-connected piece of free cells when the others are pockets.

    The margins (with the tracking allowance) can cut a few square metres off behind a
    no-fly zone's corner; a drone cannot reach them safely, and refusing the whole field
    for them helps nobody. Larger parts are kept, for the planner to refuse by name.
    """
    labels, count = label_pieces(grid.free)
    if count <= 1:
        return Reachable(grid, 0.0, 0)
    sizes = np.bincount(labels.ravel())[1:]
    main = int(np.argmax(sizes)) + 1
    dropped = int(sizes.sum() - sizes[main - 1])
    if dropped > max_share * sizes.sum():
        return Reachable(grid, 0.0, 0)
    return Reachable(replace(grid, free=labels == main), dropped * grid.cell_area_m2, count - 1)
