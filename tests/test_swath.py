"""The swath raster: a cell is covered when its centre lies within half the swath of a leg,
decided exactly wherever the geometry is exact (legs between cell centres, as the
completion phase flies them), including centres at exactly that distance."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from chaosmission.field.projection import LocalField, LocalFrame
from chaosmission.planning.grid import rasterize
from chaosmission.planning.swath import capsule_cells

GRID = rasterize(LocalField(LocalFrame(8.55, 47.40), shapely.box(0, 0, 40, 30), (), None),
                 1.0, 0.0, 0.0, 0.0)
FAR_GRID = rasterize(LocalField(LocalFrame(8.55, 47.40), shapely.box(4000, -3000, 4040, -2970),
                                (), None), 1.0, 0.0, 0.0, 0.0)
centre = st.tuples(st.integers(0, 39), st.integers(0, 29))


def exact_distance_squared(p: tuple[int, int], q: tuple[int, int], cell: tuple[int, int]
                           ) -> Fraction:
    """Squared distance from a cell centre to leg pq, all on the half-metre lattice."""
    (px, py), (qx, qy), (x, y) = ([Fraction(2 * c + 1, 2) for c in xy] for xy in (p, q, cell))
    dx, dy = qx - px, qy - py
    length2 = dx * dx + dy * dy
    t = 0 if length2 == 0 else min(1, max(0, ((x - px) * dx + (y - py) * dy) / length2))
    return (px + t * dx - x) ** 2 + (py + t * dy - y) ** 2


@settings(max_examples=200, deadline=None)
@given(p=centre, q=centre, radius=st.sampled_from([1.0, 2.0, 2.5, 5.0]),
       axis=st.sampled_from(["any", "u", "v", "point"]))
def test_capsule_cells_are_the_centres_within_the_radius_ties_included(p, q, radius, axis):
    q = {"any": q, "u": (q[0], p[1]), "v": (p[0], q[1]), "point": p}[axis]
    uv = np.array([p, q], float) + 0.5
    leg, row, col = capsule_cells(GRID, uv[:1], uv[1:], radius)
    got = set(zip(col.tolist(), row.tolist(), strict=True))
    want = {(i, j) for i in range(GRID.shape[1]) for j in range(GRID.shape[0])
            if exact_distance_squared(p, q, (i, j)) <= Fraction(radius) ** 2}
    assert got == want and (leg == 0).all()


def test_a_leg_at_three_four_five_reaches_the_tangent_cell():
    """Cells exactly a radius away from a leg's interior, by a 3-4-5 triangle."""
    p, q = (5, 5), (11, 13)  # direction (3, 4) * 2; (4, -3) is perpendicular to it
    leg, row, col = capsule_cells(GRID, np.array([p], float) + 0.5,
                                  np.array([q], float) + 0.5, 5.0)
    cells = set(zip(col.tolist(), row.tolist(), strict=True))
    assert (5 + 3 + 4, 5 + 4 - 3) in cells and (5 + 3 + 5, 5 + 4 - 3) not in cells


def test_a_leg_rising_by_a_subnormal_amount_is_a_point_not_a_box():
    """A rise of 5e-324 m (hypothesis found it) made the tangent parameter infinite, and the
    band's formula then covered the square round the point instead of its disc."""
    leg, row, col = capsule_cells(GRID, np.array([[0.5, 0.5]]), np.array([[0.5, 0.5 + 5e-324]]),
                                  1.0)
    assert set(zip(col.tolist(), row.tolist(), strict=True)) == {(0, 0), (1, 0), (0, 1)}


def exact_distance2_floats(p, q, x) -> Fraction:
    """Squared distance from point x to segment pq, exactly, for float coordinates."""
    (px, py), (qx, qy), (cx, cy) = ([Fraction(float(c)) for c in xy] for xy in (p, q, x))
    dx, dy = qx - px, qy - py
    length2 = dx * dx + dy * dy
    t = 0 if length2 == 0 else min(1, max(0, ((cx - px) * dx + (cy - py) * dy) / length2))
    return (px + t * dx - cx) ** 2 + (py + t * dy - cy) ** 2


@settings(max_examples=150, deadline=None)
@given(p=centre, steps=st.integers(-12, 12), ulps=st.integers(-4, 4), axis=st.sampled_from([0, 1]),
       radius=st.sampled_from([2.0, 2.5, 5.0]))
def test_a_nearly_flat_or_upright_leg_covers_what_its_distance_says(p, steps, ulps, axis,
                                                                      radius):
    """A leg between cell centres whose far end is a few ulps off the row or column (as
    centres computed from different rectangles are): its cells are the centres within the
    radius, decided exactly except within 1e-9 m² of the radius itself. (The tangent
    parameter's rounding once picked the band's formula there, which cancels: up to 30
    cells wrong on a row.)"""
    grid = FAR_GRID  # far from the frame's origin, where rounding is coarse
    start = np.array(p, float) + 0.5 + (grid.origin_u, grid.origin_v)
    end = start.copy()
    end[axis] += steps
    for _ in range(abs(ulps)):
        end[1 - axis] = np.nextafter(end[1 - axis], np.inf if ulps > 0 else -np.inf)
    leg, row, col = capsule_cells(grid, start[None], end[None], radius)
    got = set(zip(col.tolist(), row.tolist(), strict=True))
    r2 = Fraction(radius) ** 2
    for i in range(grid.shape[1]):
        for j in range(grid.shape[0]):
            d2 = exact_distance2_floats(start, end, (grid.origin_u + i + 0.5,
                                                     grid.origin_v + j + 0.5))
            if abs(d2 - r2) > Fraction(1, 10**9):
                assert ((i, j) in got) == (d2 <= r2), (i, j)
