"""The cells a straight leg's swath covers, rasterized row by row without a loop over cells.

A free cell is covered by a leg when its centre lies within ``radius`` (half the swath) of
the leg. The set of such centres is a capsule; on each grid row its centres form one run
of columns, whose ends follow from the row's distance to the leg in closed form. Legs are
processed in batches with ``np.repeat``, so the work is proportional to the covered area,
not to the legs' bounding boxes.
"""

from __future__ import annotations

import numpy as np

from chaosmission.grid import Grid

FLAT_RISE_M = 1e-200


def capsule_runs(grid: Grid, p: np.ndarray, q: np.ndarray, radius: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Runs of cells within ``radius`` of legs p[k] -> q[k] (grid-frame metres).

    Returns (leg, row, first column, end column) arrays, end exclusive, clipped to the grid;
    legs in order, each leg's rows ascending; rows with no cell are left out.
    """
    leg, row, first, end = capsule_spans(grid, p, q, radius)
    keep = end > first
    return leg[keep], row[keep], first[keep], end[keep]


def capsule_spans(grid: Grid, p: np.ndarray, q: np.ndarray, radius: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`capsule_runs` with every grid row a leg's capsule spans kept, as an empty run
    (end = first) where it holds no cell centre: what a count over runs needs, without the
    cost of leaving the empty ones out."""
    p, q = np.atleast_2d(p).astype(float), np.atleast_2d(q).astype(float)
    r = grid.resolution_m
    rows, cols = grid.shape
    lo_v = np.minimum(p[:, 1], q[:, 1]) - radius
    hi_v = np.maximum(p[:, 1], q[:, 1]) + radius
    j0 = np.clip(np.ceil((lo_v - grid.origin_v) / r - 0.5).astype(np.int64), 0, rows)
    j1 = np.clip(np.floor((hi_v - grid.origin_v) / r - 0.5).astype(np.int64) + 1, 0, rows)
    count = np.maximum(j1 - j0, 0)
    leg = np.repeat(np.arange(len(p)), count)
    row = np.arange(count.sum()) + np.repeat(j0 - (np.cumsum(count) - count), count)
    v = grid.origin_v + (row + 0.5) * r
    u_lo, u_hi = _row_ends(p, q, radius, leg, count, v)
    first = np.ceil(np.clip((u_lo - grid.origin_u) / r - 0.5, -1, cols)).astype(np.int64)
    end = np.floor(np.clip((u_hi - grid.origin_u) / r - 0.5, -2, cols)).astype(np.int64) + 1
    first = np.clip(first, 0, cols)
    return leg, row, first, np.clip(end, first, cols)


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
    three were evaluated and united, so a cell centre at exactly the radius falls the
    same way.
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
    ends = []
    for at, side in ((at_left, -1.0), (at_right, 1.0)):
        t = v * per_v + np.repeat(at, count)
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


def capsule_cells(grid: Grid, p: np.ndarray, q: np.ndarray, radius: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (leg, row, column) with the cell centre within ``radius`` of the leg."""
    leg, row, first, end = capsule_runs(grid, p, q, radius)
    width = end - first
    idx = np.repeat(np.arange(len(leg)), width)
    col = np.arange(width.sum()) - np.repeat(np.cumsum(width) - width, width) + first[idx]
    return leg[idx], row[idx], col
