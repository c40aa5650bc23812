"""Safe legs between two points of the free area: home to the chaotic path and back.

A sortie has to fly from home to wherever the chaotic path resumes and, at its end, back
home; a straight line between the two can cross a no-fly zone or leave the fence. The leg
goes instead through the sub-region graph, along the shortest chain of neighbours (by the
distance between their centres), and crosses each portal the way transitions.py does.
Write R|P for sub-region R cut to portal P (the part of R between the lines through P's
ends, perpendicular to P). For a move from the current point p in X to the neighbour Y:

* when p is not in X|P, go to the point of X|P nearest to p: both points lie in X, which is
  a convex free rectangle, so the segment does;
* then go to the point of Y|P nearest to p (just past the portal): both points lie in the
  rectangle X|P + Y|P, which is free and convex, so the segment does.

("Nearest" is taken in the rectangle shrunk by a few centimetres, see ``INSET_M``; a
shrunk rectangle lies inside the rectangle, so the argument is unchanged.)

The point reached lies in Y, so the same argument carries on from Y; in the last region
the final segment to the end point lies inside that region. Every segment therefore lies
inside one convex free rectangle, and a change of sub-region costs at most two points.
Nearest points make the leg short and the whole leg deterministic: the same two points
always give the same leg.

Chains through many small sub-regions (staircases along a slanted edge) give many tiny
segments, which cost mission items. :meth:`Router.route` therefore drops every interior
point whose removal leaves a segment inside the grid's exact free region (the fence shrunk
by its margin minus the no-fly zones grown by theirs, of which the free cells are an inner
approximation). A shortcut never makes the leg longer, and it is checked against the very
set the safety gate measures, which checks the finished sortie again.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import shapely

from chaosmission.core.errors import PlanningError
from chaosmission.planning.decomposition import Decomposition, Rect
from chaosmission.planning.graph import Graph
from chaosmission.planning.transitions import cut_to_portal

Point = tuple[float, float]


# Legs keep this far inside the rectangles they cross (less in rectangles narrower than four
# times it): mission items round positions to 1e-7 degrees (up to 1.1 cm), which must not
# move a leg running along a rectangle's edge into a margin.
INSET_M = 0.05


def clamp(rect: Rect, point: Point) -> Point:
    """The point of ``rect`` (shrunk by a small inset) nearest to ``point``."""
    du = min(INSET_M, rect.width / 4.0)
    dv = min(INSET_M, rect.height / 4.0)
    return (min(max(point[0], rect.u0 + du), rect.u1 - du),
            min(max(point[1], rect.v0 + dv), rect.v1 - dv))


class Router:
    """Shortest safe legs over one decomposition; shortest-path trees are cached per target."""

    def __init__(self, decomposition: Decomposition) -> None:
        self.decomposition = decomposition
        self._graph = _centre_distance_graph(decomposition)
        self._region = decomposition.grid.free_region
        shapely.prepare(self._region)
        self._tree = lru_cache(maxsize=8)(self._graph.tree_towards)

    def chain(self, source: int, target: int) -> list[int]:
        """Sub-region ids from ``source`` to ``target`` (both included), shortest by centres."""
        towards = self._tree(target)
        chain = [source]
        while chain[-1] != target:
            nxt = int(towards[chain[-1]])
            if nxt < 0:
                raise PlanningError(
                    f"sub-region {source} is not connected to sub-region {target}: "
                    "no safe leg joins them"
                )
            chain.append(nxt)
        return chain

    def rectangle_leg(self, start: Point, end: Point, start_region: int,
                      end_region: int) -> list[Point]:
        """The leg through portals (see the module docstring), without ``start``."""
        regions = self.decomposition.subregions
        chain = self.chain(start_region, end_region)
        point, leg = start, []
        for here, there in zip(chain, chain[1:], strict=False):
            portal = self.decomposition.portal(here, there)
            source_cut = cut_to_portal(regions[here].rect, portal)
            if not source_cut.contains(*point):
                point = clamp(source_cut, point)
                leg.append(point)
            nearest = clamp(cut_to_portal(regions[there].rect, portal), point)
            if nearest != point:
                leg.append(nearest)
                point = nearest
        if end != point:
            leg.append(end)
        return leg

    def route(self, start: Point, end: Point, start_region: int | None = None,
              end_region: int | None = None) -> list[Point]:
        """A safe polyline from ``start`` to ``end`` (grid frame), without ``start``.

        The regions default to those holding the points; pass them for points on a shared
        edge or on the free area's border, where the cell lookup may not find them.
        """
        start = (float(start[0]), float(start[1]))
        end = (float(end[0]), float(end[1]))
        first = self._region_of(start) if start_region is None else start_region
        last = self._region_of(end) if end_region is None else end_region
        return self.shortcut([start, *self.rectangle_leg(start, end, first, last)])[1:]

    def shortcut(self, points: list[Point]) -> list[Point]:
        """Drop interior points while the straight segment stays in the exact free region."""
        if len(points) <= 2:
            return points
        kept = [points[0]]
        anchor = 0
        while anchor < len(points) - 1:
            reach = anchor + 1
            while reach + 1 < len(points) and self._free_segment(points[anchor],
                                                                 points[reach + 1]):
                reach += 1
            kept.append(points[reach])
            anchor = reach
        return kept

    def _free_segment(self, a: Point, b: Point) -> bool:
        return bool(free_legs(self._region, np.array([a], float), np.array([b], float))[0])

    def _region_of(self, point: Point) -> int:
        try:
            return self.decomposition.region_of(*point)
        except KeyError:
            raise PlanningError(
                f"point ({point[0]:.1f}, {point[1]:.1f}) m (grid frame) is not in any "
                "sub-region: no safe leg can start or end there"
            ) from None


def free_legs(region, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Whether each straight leg starts[i] -> ends[i] (n, 2) lies in ``region``, the grid's
    exact free region (prepared once by its user, since it is asked many times): the set the
    safety gate measures, so a leg that passes here passes there."""
    return shapely.contains(region, shapely.linestrings(np.stack([starts, ends], axis=1)))


def route(decomposition: Decomposition, start_uv: Point, end_uv: Point) -> list[Point]:
    """A safe grid-frame polyline from ``start_uv`` to ``end_uv``: without start, with end."""
    return Router(decomposition).route(start_uv, end_uv)


def _centre_distance_graph(decomposition: Decomposition) -> Graph:
    """The sub-region graph weighted by the distance between neighbouring centres."""
    centres = np.array([r.rect.centre for r in decomposition.subregions]).reshape(-1, 2)
    pairs = decomposition.portal_pairs()
    weights = np.hypot(*(centres[pairs[:, 0]] - centres[pairs[:, 1]]).T)
    return Graph.from_edges(len(decomposition.subregions), pairs[:, 0], pairs[:, 1], weights)
