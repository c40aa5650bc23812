"""The cells a straight leg's swath covers, rasterized row by row without a loop over cells.

A free cell is covered by a leg when its centre lies within ``radius`` (half the swath) of
the leg. The set of such centres is a capsule; on each grid row its centres form one run
of columns, whose ends follow from the row's distance to the leg in closed form. Legs are
processed in batches with ``np.repeat``, so the work is proportional to the covered area,
not to the legs' bounding boxes.
"""

from __future__ import annotations

import numpy as np

from chaosmission.core.arrays import ranges
from chaosmission.planning.grid import Grid

FLAT_RISE_M = 1e-200
# Row ends this close to a cell centre (in cells), and tangent parameters this uncertain,
# are settled by uniting the three pieces (see capsule_spans).
CENTRE_TOLERANCE = 1e-9
PIECE_TOLERANCE = 1e-7


def capsule_runs(grid: Grid, p: np.ndarray, q: np.ndarray, radius: float,
                 band: tuple[int, int] | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Runs of cells within ``radius`` of legs p[k] -> q[k] (grid-frame metres).

    Returns (leg, row, first column, end column) arrays, end exclusive, clipped to the grid
    (and to the rows [j0, j1) of ``band``, if given); legs in order, each leg's rows
    ascending; rows with no cell are left out.
    """
    leg, row, first, end = capsule_spans(grid, p, q, radius, band)
    keep = end > first
    return leg[keep], row[keep], first[keep], end[keep]


def capsule_spans(grid: Grid, p: np.ndarray, q: np.ndarray, radius: float,
                  band: tuple[int, int] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`capsule_runs` with every grid row a leg's capsule spans kept, as an empty run
    (end = first) where it holds no cell centre: what a count over runs needs, without the
    cost of leaving the empty ones out."""
    p, q = _legs(p, q)
    leg, row = capsule_rows(grid, p, q, radius, band)
    return leg, row, *row_spans(grid, p, q, radius, leg, row)


def _legs(p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Leg ends as (n, 2) float arrays (no copy of those that are)."""
    return (np.atleast_2d(p).astype(float, copy=False),
            np.atleast_2d(q).astype(float, copy=False))


def capsule_rows(grid: Grid, p: np.ndarray, q: np.ndarray, radius: float,
                 band: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(leg, row) for every grid row the capsule of a leg p[k] -> q[k] spans (of the rows
    [j0, j1) of ``band``, if given): legs in order, each leg's rows ascending."""
    j0, j1 = capsule_row_span(grid, p, q, radius, band)
    return ranges(j0, np.maximum(j1 - j0, 0))


def capsule_row_span(grid: Grid, p: np.ndarray, q: np.ndarray, radius: float,
                     band: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The grid rows [j0, j1) per leg p[k] -> q[k] that its capsule spans, clipped to the
    grid and to the rows of ``band`` (j1 <= j0 where it spans none of them)."""
    p, q = _legs(p, q)
    r = grid.resolution_m
    low, high = (0, grid.shape[0]) if band is None else band
    lo_v = np.minimum(p[:, 1], q[:, 1]) - radius
    hi_v = np.maximum(p[:, 1], q[:, 1]) + radius
    j0 = np.clip(np.ceil((lo_v - grid.origin_v) / r - 0.5).astype(np.int64), low, high)
    j1 = np.clip(np.floor((hi_v - grid.origin_v) / r - 0.5).astype(np.int64) + 1, low, high)
    return j0, j1


def capsule_columns(grid: Grid, p: np.ndarray, q: np.ndarray, radius: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Columns [first, end) per leg that hold every cell of its capsule, with a cell to
    spare on either side (the bounding box's): a cheap bound to rule rows out with before
    their runs are computed."""
    p, q = _legs(p, q)
    r, cols = grid.resolution_m, grid.shape[1]
    lo = (np.minimum(p[:, 0], q[:, 0]) - radius - grid.origin_u) / r - 0.5
    hi = (np.maximum(p[:, 0], q[:, 0]) + radius - grid.origin_u) / r - 0.5
    first = np.clip(np.floor(lo).astype(np.int64) - 1, 0, cols)
    return first, np.clip(np.ceil(hi).astype(np.int64) + 2, first, cols)


def row_spans(grid: Grid, p: np.ndarray, q: np.ndarray, radius: float, leg: np.ndarray,
              row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The run of columns [first, end) of leg[k]'s capsule on row[k] (``leg`` ascending,
    as :func:`capsule_rows` gives it, or any part of that), empty (end = first) where it
    holds no cell centre: each pair's run is the same whichever others are asked with it."""
    p, q = _legs(p, q)
    r = grid.resolution_m
    cols = grid.shape[1]
    v = grid.origin_v + (row + 0.5) * r
    u_lo, u_hi = _row_ends(p, q, radius, leg, np.bincount(leg, minlength=len(p)), v)
    x_lo, x_hi = _in_cells(u_lo, grid.origin_u, r), _in_cells(u_hi, grid.origin_u, r)
    # Where a row end lies at a cell centre, or the leg's piece choice is not reliable, the
    # ends come from all three pieces united, as they did before the choice: ties at exactly
    # the radius then fall the same way, and a nearly flat leg is exact.
    unsure = _at_centre(x_lo) | _at_centre(x_hi) | _unsure_legs(p, q, radius, grid)[leg]
    if unsure.any():
        u_lo, u_hi = _united_ends(p[leg[unsure]], q[leg[unsure]], v[unsure], radius)
        x_lo[unsure], x_hi[unsure] = (_in_cells(u, grid.origin_u, r) for u in (u_lo, u_hi))
    first = np.ceil(np.minimum(np.maximum(x_lo, -1.0), cols)).astype(np.int64)
    end = np.floor(np.minimum(np.maximum(x_hi, -2.0), cols)).astype(np.int64) + 1
    first = np.minimum(np.maximum(first, 0), cols)
    return first, np.minimum(np.maximum(end, first), cols)


def _in_cells(u: np.ndarray, origin: float, resolution: float) -> np.ndarray:
    """Grid-frame u in cells from the first cell's centre (an integer at a centre)."""
    with np.errstate(invalid="ignore"):
        return (u - origin) / resolution - 0.5


def _at_centre(x: np.ndarray) -> np.ndarray:
    """Whether each x (:func:`_in_cells`) lies within ``CENTRE_TOLERANCE`` cells of a cell
    centre (where an end's last bits decide whether that cell is in)."""
    with np.errstate(invalid="ignore"):
        return np.abs(x - np.round(x)) < CENTRE_TOLERANCE


def _unsure_legs(p: np.ndarray, q: np.ndarray, radius: float, grid: Grid) -> np.ndarray:
    """Legs so nearly flat that the tangent parameter's rounding (the row heights over the
    rise, times the machine epsilon) could pick the wrong piece, or whose band formula
    cancels: those rows are evaluated united."""
    rise = np.abs(q[:, 1] - p[:, 1])
    scale = (np.abs(p[:, 1]) + np.abs(q[:, 1]) + abs(grid.origin_v)
             + grid.shape[0] * grid.resolution_m + radius)
    with np.errstate(divide="ignore", over="ignore"):
        return (rise > FLAT_RISE_M) & (scale * np.finfo(float).eps / rise > PIECE_TOLERANCE)


def _row_ends(p: np.ndarray, q: np.ndarray, radius: float, leg: np.ndarray,
              count: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The u-interval of the capsule of each leg p[k] -> q[k] on the rows at heights ``v``
    (``count[k]`` rows of leg k, in order: ``leg``), empty (inf, -inf) on a row the capsule
    misses.

    On a row, the capsule's leftmost point is x(t) - sqrt(r^2 - (v - y(t))^2) minimised
    over the leg's parameter t in [0, 1]. That function is convex, and its free minimum is
    where the leg's direction is tangent to the circle round x(t): t = (v - py - s) / dy
    with s = r dx sgn(dy) / L. So the clamped tangent parameter tells which one of the three
    pieces of the capsule holds the end, and only that piece is evaluated per row: the band
    round the leg on most rows (t inside), where the value is (dx (v - py) - r L sgn(dy)) /
    dy + px, and the disc round p (t <= 0) or q (t >= 1) on the few rows near the ends. A
    flat leg's extremes are at its left and right ends, a point leg's at itself. The
    rightmost point is the same with s negated. Each piece is computed as it was when all
    three were evaluated and united; where the choice could matter for a cell (an end at
    a cell centre, a nearly flat leg), :func:`capsule_spans` unites the three again.
    """
    d = q - p
    length = np.hypot(d[:, 0], d[:, 1])
    # A leg rising less than FLAT_RISE_M is flat: its tangent parameter would overflow
    # (1 / dy of a subnormal rise is infinite), and its extremes are its ends anyway.
    sloped = np.abs(d[:, 1]) > FLAT_RISE_M
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        per_v = np.where(sloped, 1.0 / np.where(sloped, d[:, 1], 1.0), 0.0)
        tangent = np.where(length > 0, radius * d[:, 0] / length, 0.0) * np.abs(per_v)
    leftward = d[:, 0] < 0
    at_left = np.where(sloped, -tangent - p[:, 1] * per_v, np.where(leftward, 1.0, 0.0))
    at_right = np.where(sloped, tangent - p[:, 1] * per_v, np.where(leftward, 0.0, 1.0))
    band = radius * length * np.sign(d[:, 1])
    px, py, dx, dy, per_v = (np.repeat(x, count) for x in (p[:, 0], p[:, 1], d[:, 0],
                                                          d[:, 1], per_v))
    band = np.repeat(band, count)
    across = dx * (v - py)
    rising = v * per_v
    ends = []
    for at, side in ((at_left, -1.0), (at_right, 1.0)):
        t = rising + np.repeat(at, count)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            end = (across + side * band) / dy + px
        near = np.flatnonzero((t <= 0.0) | (t >= 1.0))
        centre = np.where((t[near] >= 1.0)[:, None], q[leg[near]], p[leg[near]])
        end[near] = _disc(centre[:, 0], v[near] - centre[:, 1], radius, side)
        ends.append(end)
    return ends[0], ends[1]


def _disc(centre: np.ndarray, dv: np.ndarray, radius: float, side: float) -> np.ndarray:
    """The left (``side`` -1) or right (+1) end of a disc of ``radius`` round (centre,
    v - dv) on row v: +-inf, an empty interval, where the row passes farther than the
    radius."""
    half = np.sqrt(np.maximum(radius**2 - dv**2, 0.0))
    return np.where(np.abs(dv) <= radius, centre + side * half, -side * np.inf)


def _united_ends(p: np.ndarray, q: np.ndarray, v: np.ndarray, radius: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The u-interval of points (u, v) within ``radius`` of segment pq, per row v (p, q
    per row): all three pieces evaluated and united, the capsule being convex. The exact
    reference :func:`_row_ends` falls back on where it cannot be sure of its piece."""
    lo = np.minimum(_disc(p[:, 0], v - p[:, 1], radius, -1.0),
                    _disc(q[:, 0], v - q[:, 1], radius, -1.0))
    hi = np.maximum(_disc(p[:, 0], v - p[:, 1], radius, 1.0),
                    _disc(q[:, 0], v - q[:, 1], radius, 1.0))
    d = q - p
    length = np.hypot(d[:, 0], d[:, 1])
    moving = length > 0
    # Band: points whose projection falls on the segment and whose distance is <= radius.
    # On the line v, u ranges where |cross| <= radius * length and 0 <= dot <= length^2.
    # A nearly vertical or horizontal leg overflows a quotient to +-inf: the right limit.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ux, uy = d[:, 0], d[:, 1]
        dv = v - p[:, 1]
        # |ux * dv - uy * (u - px)| <= radius * length  ->  u in [a, b] when uy != 0
        c1 = (ux * dv - radius * length) / np.where(uy == 0, np.nan, uy)
        c2 = (ux * dv + radius * length) / np.where(uy == 0, np.nan, uy)
        # 0 <= ux (u - px) + uy dv <= length^2  ->  u in [e, f] when ux != 0
        e1 = (-uy * dv) / np.where(ux == 0, np.nan, ux)
        e2 = (length**2 - uy * dv) / np.where(ux == 0, np.nan, ux)
        bounds = [np.minimum(c1, c2), np.maximum(c1, c2), np.minimum(e1, e2), np.maximum(e1, e2)]
    a_lo, a_hi, b_lo, b_hi = (b + p[:, 0] for b in bounds)
    # Horizontal legs (uy == 0): the band is |dv| <= radius; vertical legs (ux == 0): the
    # projection condition is 0 <= uy dv <= length^2.
    horizontal = uy == 0
    a_lo = np.where(horizontal, np.where(np.abs(dv) <= radius, -np.inf, np.inf), a_lo)
    a_hi = np.where(horizontal, np.where(np.abs(dv) <= radius, np.inf, -np.inf), a_hi)
    vertical = ux == 0
    on = (uy * dv >= 0) & (uy * dv <= length**2)
    b_lo = np.where(vertical, np.where(on, -np.inf, np.inf), b_lo)
    b_hi = np.where(vertical, np.where(on, np.inf, -np.inf), b_hi)
    band_lo = np.where(moving, np.maximum(a_lo, b_lo), np.inf)
    band_hi = np.where(moving, np.minimum(a_hi, b_hi), -np.inf)
    band = band_hi >= band_lo
    lo = np.where(band, np.minimum(lo, band_lo), lo)
    hi = np.where(band, np.maximum(hi, band_hi), hi)
    return lo, hi


def capsule_cells(grid: Grid, p: np.ndarray, q: np.ndarray, radius: float,
                  band: tuple[int, int] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (leg, row, column) with the cell centre within ``radius`` of the leg (in the
    rows [j0, j1) of ``band``, if given)."""
    leg, row, first, end = capsule_runs(grid, p, q, radius, band)
    idx, col = ranges(first, end - first)
    return leg[idx], row[idx], col
