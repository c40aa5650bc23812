"""The Standard map and Eq. 3's affine map: exact steps, the attractor property, chaos."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from chaosmission.planning.chaos import TWO_PI, AffineMap, iterate, orbit, standard_map
from chaosmission.planning.decomposition import Rect


def test_one_step_matches_the_equations():
    x, y = 1.0, 2.0
    x1 = (x + 8.0 * math.sin(y)) % TWO_PI
    assert standard_map(x, y) == (x1, (y + x1) % TWO_PI)


def test_affine_map_is_eq_3_with_the_y_typo_corrected():
    affine = AffineMap.onto(Rect(70, 30, 100, 70))
    assert affine.from_domain(TWO_PI, TWO_PI) == pytest.approx((100, 70))
    assert affine.to_domain(70, 30) == (0, 0)
    assert affine.from_domain(0, math.pi)[1] == pytest.approx(50)  # Y depends on y, not x


@given(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4), st.floats(0.5, 200), st.floats(0.5, 200))
def test_one_step_from_anywhere_lands_in_the_rectangle(px, py, w, h):
    rect = Rect(10.0, -5.0, 10.0 + w, -5.0 + h)
    u, v = iterate(rect, (px, py))
    assert rect.contains(np.array(u), np.array(v))


def test_orbit_is_the_iterates_from_the_start():
    rect = Rect(0, 0, 10, 10)
    points = orbit(rect, (3, 8), 3)
    assert tuple(points[0]) == iterate(rect, (3, 8))
    assert tuple(points[2]) == iterate(rect, tuple(points[1]))


def test_largest_lyapunov_exponent_is_positive_at_k_8():
    """Two orbits 1e-9 apart separate exponentially (rate ~ ln(K/2) for large K)."""
    rect = Rect(0, 0, TWO_PI, TWO_PI)
    rates = []
    for start in [(1.0, 2.0), (3.0, 0.5), (5.5, 4.2)]:
        a = orbit(rect, start, 12)
        b = orbit(rect, (start[0] + 1e-9, start[1]), 12)
        rates.append(math.log(np.hypot(*(a[-1] - b[-1])) / 1e-9) / 12)
    assert np.median(rates) > 1.0


def test_orbit_fills_the_rectangle_evenly():
    points = orbit(Rect(0, 0, 1, 1), (0.3, 0.7), 20000)
    counts, _, _ = np.histogram2d(points[:, 0], points[:, 1], bins=10, range=[[0, 1], [0, 1]])
    assert counts.min() > 0.7 * counts.mean()
