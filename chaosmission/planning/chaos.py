"""The chaotic path planner: the Standard map and its affine map onto a rectangle (paper 2-3).

Standard (Taylor-Chirikov) map with parameter K (the paper's K = 8, "full mapping")::

    x_n = (x_{n-1} + K sin y_{n-1}) mod 2 pi
    y_n = (y_{n-1} + x_n)           mod 2 pi

Eq. 3 maps the domain [0, 2 pi)^2 onto a rectangle with corner (a, b) and size (w, h):
X = a + c x, Y = b + d y with c = w / 2 pi, d = h / 2 pi (the text's "b + d x_n" is a typo,
see NOTES.md). "Iterating region R from a point P" maps P into R's domain with the inverse
affine map (the result may lie outside [0, 2 pi)^2), applies one map step and maps back.
The mod puts the result inside R whatever P was: the attractor property that lets the
paper enter a sub-region from outside in one step. R is a convex obstacle-free rectangle,
so every segment between two of its points is safe.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from chaosmission.planning.decomposition import Rect

TWO_PI = 2.0 * math.pi
DEFAULT_K = 8.0


def standard_map(x: float, y: float, k: float = DEFAULT_K) -> tuple[float, float]:
    """One step of the Standard map on [0, 2 pi)^2 (any real input is accepted)."""
    x_next = (x + k * math.sin(y)) % TWO_PI
    y_next = (y + x_next) % TWO_PI
    return x_next, y_next


@dataclass(frozen=True)
class AffineMap:
    """Eq. 3's affine map (a, b, c, d) between the map's domain and a rectangle."""

    a: float
    b: float
    c: float
    d: float

    @classmethod
    def onto(cls, rect: Rect) -> AffineMap:
        """The map of [0, 2 pi)^2 onto ``rect``."""
        return cls(rect.u0, rect.v0, rect.width / TWO_PI, rect.height / TWO_PI)

    def to_domain(self, u: float, v: float) -> tuple[float, float]:
        """Rectangle coordinates to map coordinates (may fall outside [0, 2 pi))."""
        return (u - self.a) / self.c, (v - self.b) / self.d

    def from_domain(self, x: float, y: float) -> tuple[float, float]:
        """Map coordinates to rectangle coordinates."""
        return self.a + self.c * x, self.b + self.d * y


def iterate(rect: Rect, point: tuple[float, float], k: float = DEFAULT_K) -> tuple[float, float]:
    """One step iterating ``rect`` from ``point``; the result lies in ``rect``."""
    affine = AffineMap.onto(rect)
    return affine.from_domain(*standard_map(*affine.to_domain(*point), k))


def orbit(rect: Rect, start: tuple[float, float], n: int, k: float = DEFAULT_K) -> np.ndarray:
    """``n`` successive iterates of ``rect`` from ``start`` (start excluded), shape (n, 2)."""
    affine = AffineMap.onto(rect)
    x, y = affine.to_domain(*start)
    out = np.empty((n, 2))
    for i in range(n):
        x, y = standard_map(x, y, k)
        out[i] = affine.from_domain(x, y)
    return out
