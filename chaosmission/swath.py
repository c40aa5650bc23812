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


def capsule_runs(grid: Grid, p: np.ndarray, q: np.ndarray, radius: float
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Runs of cells within ``radius`` of legs p[k] -> q[k] (grid-frame metres).

    Returns (leg, row, first column, end column) arrays, end exclusive, clipped to the grid.
    """
    p, q = np.atleast_2d(p).astype(float), np.atleast_2d(q).astype(float)
    r = grid.resolution_m
    rows, cols = grid.shape
    lo_v = np.minimum(p[:, 1], q[:, 1]) - radius
    hi_v = np.maximum(p[:, 1], q[:, 1]) + radius
    j0 = np.clip(np.ceil((lo_v - grid.origin_v) / r - 0.5).astype(np.int64), 0, rows)
    j1 = np.clip(np.floor((hi_v - grid.origin_v) / r - 0.5).astype(np.int64) + 1, 0, rows)
    count = np.maximum(j1 - j0, 0)
    leg = np.repeat(np.arange(len(p)), count)
    row = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count) + j0[leg]
    v = grid.origin_v + (row + 0.5) * r
    u_lo, u_hi = _row_interval(p[leg], q[leg], v, radius)
    meets = u_lo <= u_hi  # a row the capsule misses has an empty (inf, -inf) interval
    u_lo, u_hi = np.where(meets, u_lo, 0.0), np.where(meets, u_hi, -1.0)
    first = np.ceil(np.clip((u_lo - grid.origin_u) / r - 0.5, -1, cols)).astype(np.int64)
    end = np.floor(np.clip((u_hi - grid.origin_u) / r - 0.5, -2, cols)).astype(np.int64) + 1
    first, end = np.clip(first, 0, cols), np.clip(end, 0, cols)
    keep = meets & (end > first)
    return leg[keep], row[keep], first[keep], end[keep]


def _row_interval(p: np.ndarray, q: np.ndarray, v: np.ndarray, radius: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The u-interval of points (u, v) within ``radius`` of segment pq, per row v.

    The capsule is the union of the two end discs and the band around the segment;
    each meets a horizontal line in an interval and the union of the three is one
    interval (the capsule is convex).
    """
    lo = np.full(len(v), np.inf)
    hi = np.full(len(v), -np.inf)
    for end in (p, q):
        dv = v - end[:, 1]
        half = np.sqrt(np.maximum(radius**2 - dv**2, 0.0))
        inside = np.abs(dv) <= radius
        lo = np.where(inside, np.minimum(lo, end[:, 0] - half), lo)
        hi = np.where(inside, np.maximum(hi, end[:, 0] + half), hi)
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


def capsule_cells(grid: Grid, p: np.ndarray, q: np.ndarray, radius: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (leg, row, column) with the cell centre within ``radius`` of the leg."""
    leg, row, first, end = capsule_runs(grid, p, q, radius)
    width = end - first
    idx = np.repeat(np.arange(len(leg)), width)
    col = np.arange(width.sum()) - np.repeat(np.cumsum(width) - width, width) + first[idx]
    return leg[idx], row[idx], col
