"""Coverage connected-path and covering procedure (paper 4.4-4.5).

The connected-path is a closed walk over the sub-region adjacency graph that visits
every sub-region at least once. For ``order="cw"``/``"ccw"`` it goes, from the current
sub-region, to the nearest unvisited one (fewest graph hops, so revisits stay few), ties
broken by the next one clockwise (counter-clockwise) around the centre of the free area:
the paper's direction P on its 4-region cycle. ``order="random"`` visits the sub-regions
in a random order per loop, for more unpredictability, at the price of more transit.
Sub-regions passed through on the way between two chosen ones get transition steps only.
A policy's open walk (:func:`cover`) instead moves from stop to stop by the policy's
straight entries where it has them (see ``CoveragePolicy.enter``), and by transitions
through the sub-regions between only where it has none.

The covering procedure spends N1 iterations per loop, split in proportion to sub-region
area (largest remainder, each at least 1), at each sub-region's first visit in a loop;
after the last sub-region the paper's closed walk returns to the start sub-region, which
ends the loop (a policy's open walks, see :func:`cover`, end at their last stop).
How the waypoints inside a rectangle are chosen is a :class:`CoveragePolicy`: the paper's
(:class:`PaperPolicy`) or the default guided one (:mod:`chaosmission.planning.guided`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from chaosmission.core.arrays import smallest_first
from chaosmission.core.errors import PlanningError
from chaosmission.planning.chaos import DEFAULT_K, iterate, orbit
from chaosmission.planning.decomposition import Decomposition, Rect, distances_to, rect_bounds
from chaosmission.planning.graph import Graph, components
from chaosmission.planning.transitions import Transition, plan_transition, transition_steps

ORDERS = ("cw", "ccw", "random")
# A policy's open walk offers the move out of a sub-region to this many of the next stops.
ENTRY_STOPS = 5
# The completion phase offers each waypoint to this many of the sub-regions with gaps nearest
# to it: with five, which gap came next was easy to foresee where few were left (random-0's
# completion at 0.38 of the blind guess, the farm's at 0.64; with eight 0.73 and 0.72, for no
# more path to 99 %: bench/predictability.py --fields, 12 seeds).
COMPLETION_STOPS = 8
START, COVERAGE, TRANSITION, PERIMETER, COMPLETION, ENTRY = 0, 1, 2, 3, 4, 5
Point = tuple[float, float]


class CoveragePolicy(Protocol):
    """How waypoints are chosen inside a rectangle; the procedure around it is the paper's.

    Every point a policy returns lies in the rectangle it was given, so the safety
    argument of :mod:`chaosmission.planning.transitions` holds for every policy; an entry's leg
    from the current point into another sub-region is the one exception, and the policy
    checks each such leg against the exact free region before it offers it.
    """

    def begin(self, start: Point) -> None:
        """The path starts at ``start``."""

    def perimeter(self, rect: Rect, point: Point) -> np.ndarray:
        """Waypoints flown before the iterations of a visit of ``rect`` (the policy keeps
        track of which rectangles it has lapped, e.g. once per pass)."""

    def cover(self, rect: Rect, point: Point, n: int) -> np.ndarray:
        """Up to ``n`` waypoints covering ``rect``, from the current ``point``."""

    def step(self, rect: Rect, point: Point) -> Point:
        """One transition step into ``rect``."""

    def enter(self, rects: Sequence[Rect], point: Point, completing: bool
              ) -> tuple[int, np.ndarray]:
        """A waypoint in one of ``rects`` (and which) reached from ``point`` by one
        straight leg that the policy has checked lies in the free region, or no waypoint
        (then the procedure moves towards ``rects[0]`` by the paper's transitions).
        ``completing``: the completion phase."""

    def done(self) -> bool:
        """True once the patrol has reached its goal (e.g. a coverage level)."""

    def revisit(self, decomposition: Decomposition, targets: list[int]) -> list[int] | None:
        """The targets to visit in the next loop (in any order, from wherever the path is),
        or None for the paper's closed walk."""

    def unfinished(self, decomposition: Decomposition) -> list[int]:
        """Sub-regions that still hold uncovered free cells."""

    def has_gaps(self, rect: Rect) -> bool:
        """Whether ``rect`` still holds uncovered free cells (the completion phase comes
        back to it until it does not)."""


class PaperPolicy:
    """The paper's rule: iterate the rectangle from the current point (Eq. 3)."""

    def __init__(self, k: float = DEFAULT_K) -> None:
        self.k = k

    def begin(self, start: Point) -> None:
        """Nothing to remember."""

    def perimeter(self, rect: Rect, point: Point) -> np.ndarray:
        """The paper flies no perimeter."""
        return np.empty((0, 2))

    def cover(self, rect: Rect, point: Point, n: int) -> np.ndarray:
        """``n`` iterates of ``rect`` from ``point``."""
        return orbit(rect, point, n, self.k)

    def step(self, rect: Rect, point: Point) -> Point:
        """One iterate of ``rect`` from ``point``."""
        return iterate(rect, point, self.k)

    def enter(self, rects: Sequence[Rect], point: Point, completing: bool
              ) -> tuple[int, np.ndarray]:
        """The paper moves between sub-regions by transitions only."""
        return 0, np.empty((0, 2))

    def done(self) -> bool:
        """The paper runs its loops to the end."""
        return False

    def revisit(self, decomposition: Decomposition, targets: list[int]) -> list[int] | None:
        """Every loop is the paper's closed connected-path."""
        return None

    def unfinished(self, decomposition: Decomposition) -> list[int]:
        """The paper does not track coverage, so nothing is known to be unfinished."""
        return []

    def has_gaps(self, rect: Rect) -> bool:
        """The paper has no completion phase."""
        return False


@dataclass(frozen=True)
class CoveragePath:
    """The planned waypoints in grid-frame metres, with what produced each one.

    ``kind`` is START, COVERAGE, TRANSITION, PERIMETER, COMPLETION or ENTRY (a straight
    free leg into the next sub-region, see ``CoveragePolicy.enter``) per point; ``region``
    the sub-region a point lies in; ``loop`` its loop index. ``transitions`` lists every
    transition flown, with its number of steps, in order.
    """

    uv: np.ndarray
    kind: np.ndarray
    region: np.ndarray
    loop: np.ndarray
    transitions: tuple[tuple[Transition, int], ...]

    @property
    def nt(self) -> int:
        """NT: the number of transition steps."""
        return int((self.kind == TRANSITION).sum())

    @property
    def max_transition_steps(self) -> int:
        """The largest number of steps any transition took (0 without transitions)."""
        return max((steps for _, steps in self.transitions), default=0)


def adjacency_graph(decomposition: Decomposition) -> Graph:
    """The sub-region graph: an edge between every two sub-regions that share a portal."""
    pairs = decomposition.portal_pairs()
    return Graph.from_edges(len(decomposition.subregions), pairs[:, 0], pairs[:, 1])


def check_connected(decomposition: Decomposition) -> None:
    """Refuse a free space that falls apart: no safe flight connects the pieces."""
    pairs = decomposition.portal_pairs()
    count, labels = components(len(decomposition.subregions), pairs[:, 0], pairs[:, 1])
    if count > 1:
        sizes = np.bincount(labels, weights=[r.rect.area for r in decomposition.subregions])
        raise PlanningError(
            f"the free area falls apart into {count} disconnected pieces "
            f"({', '.join(f'{s:.0f} m2' for s in sorted(sizes, reverse=True))}) once margins "
            "are applied; a drone cannot fly between them safely"
        )


def connected_path(decomposition: Decomposition, start: int, order: str,
                   rng: np.random.Generator, targets: Sequence[int] | None = None
                   ) -> list[int]:
    """The paper's loop: a closed walk from ``start`` visiting every sub-region of
    ``targets`` (default: all), passing through others where the graph needs it, and on
    back towards ``start`` (not repeated at the end)."""
    stops = visit_order(decomposition, start, order, rng, targets)
    return _join(adjacency_graph(decomposition), stops)


def visit_order(decomposition: Decomposition, start: int, order: str,
                rng: np.random.Generator, targets: Sequence[int] | None = None) -> list[int]:
    """``start``, then every sub-region of ``targets`` (default: all) in the order the
    connected-path visits them (see the module docstring)."""
    if order not in ORDERS:
        raise PlanningError(f"order must be one of {', '.join(ORDERS)}, got {order!r}")
    graph = adjacency_graph(decomposition)
    n = graph.size
    wanted = np.zeros(n, dtype=bool)
    wanted[list(range(n)) if targets is None else list(targets)] = True
    wanted[start] = True
    if order == "random":
        return [start, *[r for r in rng.permutation(n).tolist() if r != start and wanted[r]]]
    angles = _angles(decomposition)
    sign = -1.0 if order == "cw" else 1.0
    visited = ~wanted
    visited[start] = True
    chosen = [start]
    current = start
    for _ in range(int(wanted.sum()) - 1):
        # Fewest hops first, then the smallest turn, then the lowest id. An unvisited
        # neighbour is one hop away, the fewest there are, so the search over the whole
        # graph is only needed when none is left.
        neighbours = graph.neighbours(current)
        candidates = neighbours[~visited[neighbours]]
        if len(candidates):
            hops = np.ones(len(candidates))
        else:  # the nearest unvisited ones: farther ones could not win on hops
            hops = graph.breadth_first(current, until=~visited)[0]
            candidates = np.flatnonzero(~visited)
            reached = np.isfinite(hops[candidates])
            if reached.any():  # none: all unreachable, for hop_path to refuse by name
                candidates = candidates[reached]
            hops = hops[candidates]
        turn = (sign * (angles[candidates] - angles[current])) % (2 * math.pi)
        best = candidates[np.lexsort((turn, hops))[0]]
        visited[best] = True
        chosen.append(int(best))
        current = int(best)
    return chosen


def _angles(decomposition: Decomposition) -> np.ndarray:
    centres = np.array([r.rect.centre for r in decomposition.subregions])
    areas = np.array([r.rect.area for r in decomposition.subregions])
    centroid = (centres * areas[:, None]).sum(axis=0) / areas.sum()
    return np.arctan2(centres[:, 1] - centroid[1], centres[:, 0] - centroid[0])


def _join(graph: Graph, stops: list[int]) -> list[int]:
    """Connect consecutive stops, and the last back to the first, by shortest hop paths."""
    ends = stops + stops[:1]
    walk = [stops[0]]
    for a, b in zip(ends[:-1], ends[1:], strict=True):
        walk.extend(graph.hop_path(a, b)[1:])
    return walk[:-1] if len(walk) > 1 else walk  # a closed walk ends at its start


def split_iterations(areas: np.ndarray, n1: int) -> np.ndarray:
    """N1 iterations split by area (largest remainder), each sub-region at least 1."""
    if n1 < 1:
        raise PlanningError(f"n1 must be at least 1, got {n1}")
    share = n1 * areas / areas.sum()
    counts = np.floor(share).astype(np.int64)
    remainder = n1 - counts.sum()
    order = np.argsort(-(share - counts), kind="stable")
    counts[order[:remainder]] += 1
    return np.maximum(counts, 1)


def cover(decomposition: Decomposition, start_uv: Point, n1: int, loops: int, order: str,
          rng: np.random.Generator, policy: CoveragePolicy | None = None,
          complete: bool = False, targets: Sequence[int] | None = None) -> CoveragePath:
    """Run the covering procedure from ``start_uv`` (grid frame) for ``loops`` loops.

    N1 is split among the ``targets`` (default: every sub-region, as in the paper); other
    sub-regions are only passed through. A loop is the paper's closed connected-path, or,
    when the policy names the sub-regions to visit (``policy.revisit``: the guided policy's
    next pass, or the sub-regions it has not finished), an open walk through those from
    wherever the path is. The loops stop early once
    ``policy.done()`` or when it names no sub-region to revisit; ``complete`` then walks
    through every sub-region the policy reports unfinished and
    covers whatever free cells are left (up to the policy's goal).
    """
    if loops < 1:
        raise PlanningError(f"loops must be at least 1, got {loops}")
    policy = policy or PaperPolicy()
    check_connected(decomposition)
    start = decomposition.region_of(*start_uv)
    areas = np.array([r.rect.area for r in decomposition.subregions])
    chosen = np.arange(len(areas)) if targets is None else np.array(sorted(targets), dtype=int)
    budget = np.zeros(len(areas), dtype=np.int64)
    budget[chosen] = split_iterations(areas[chosen], n1)
    builder = _PathBuilder(policy)
    builder.add([start_uv], START, start, 0)
    policy.begin(start_uv)
    walk = connected_path(decomposition, start, order, rng, targets)
    graph = adjacency_graph(decomposition)
    for loop in range(loops):
        stops = policy.revisit(decomposition, chosen.tolist())
        if stops is not None:
            if not stops:
                break
            _visit(decomposition, graph, visit_order(decomposition, builder.region, order, rng,
                                                     stops), builder, policy, loop, budget)
        else:
            if loop > 0 and order == "random":
                walk = connected_path(decomposition, start, order, rng, targets)
            _loop(decomposition, zip(walk, walk[1:] + walk[:1], strict=True), budget, builder,
                  policy, loop)
        if policy.done():
            break
    if complete:
        gaps = policy.unfinished(decomposition)
        if gaps:
            _complete(decomposition, graph,
                      visit_order(decomposition, builder.region, order, rng, gaps), builder,
                      policy)
    return builder.build()


def _loop(decomposition: Decomposition, legs: Iterable[tuple[int, int]],
          budget: np.ndarray, builder: _PathBuilder, policy: CoveragePolicy,
          loop: int) -> None:
    """One closed loop of the paper: cover each sub-region at its first visit, transit
    between neighbours."""
    seen: set[int] = set()
    for here, there in legs:
        if here not in seen and budget[here] > 0:
            rect = decomposition.subregions[here].rect
            builder.add(policy.perimeter(rect, builder.last), PERIMETER, here, loop)
            builder.add(policy.cover(rect, builder.last, int(budget[here])), COVERAGE, here,
                        loop)
            seen.add(here)
        if policy.done():
            return
        if here != there:
            builder.transit(plan_transition(decomposition, here, there), loop)


def _visit(decomposition: Decomposition, graph: Graph, stops: list[int],
           builder: _PathBuilder, policy: CoveragePolicy, loop: int,
           budget: np.ndarray) -> None:
    """One open walk of a policy through ``stops`` (in the connected-path order), covering
    each with its budget.

    The move out of a sub-region is offered to the policy's ``enter`` with the next
    ``ENTRY_STOPS`` stops of the order: the stop its waypoint lands in is the next one
    visited, so the order is the policy's (keyed) choice, not one an observer can read off
    the connected-path.
    """
    remaining = list(stops)
    while remaining:
        if builder.region in remaining:
            stop = builder.region
        else:
            stop = _enter(decomposition, graph, remaining[:ENTRY_STOPS], builder, policy,
                          loop, ENTRY)
            if stop is None:
                continue
        remaining.remove(stop)
        if budget[stop] > 0:
            rect = decomposition.subregions[stop].rect
            builder.add(policy.perimeter(rect, builder.last), PERIMETER, stop, loop)
            builder.add(policy.cover(rect, builder.last, int(budget[stop])), COVERAGE, stop,
                        loop)
        if policy.done():
            return


def _complete(decomposition: Decomposition, graph: Graph, stops: list[int],
              builder: _PathBuilder, policy: CoveragePolicy) -> None:
    """The completion phase: waypoint by waypoint until no stop has gaps left (or the
    policy's goal is met), each one the policy's choice among the current sub-region, if
    it has gaps, and the stops nearest to the current point (``COMPLETION_STOPS`` in all, ties
    in the order of ``stops``): which gap is filled next depends on the keyed candidates
    too, not only where in it.

    Nearest, not the next ones of the order: the order is fixed when the phase starts,
    and once the legs have filled gaps out of turn its next stops lie far behind or
    ahead (on missions/large the nearest of them was 107 m away, median, when some gap
    lay within 26 m), so every change of gap cost a long leg: 99 % coverage at 3.8-3.9
    A/w instead of 3.0-3.1."""
    remaining = np.array(stops, dtype=np.int64)
    bounds = rect_bounds([decomposition.subregions[r].rect for r in stops])
    while len(remaining) and not policy.done():
        away = distances_to(bounds, *builder.last)
        away[remaining == builder.region] = -1.0  # the current sub-region first, if it has gaps
        nearest = remaining[smallest_first(away, COMPLETION_STOPS)].tolist()
        filled = [r for r in nearest if not policy.has_gaps(decomposition.subregions[r].rect)]
        if filled:  # covered by legs flown since: nothing left to aim at there
            keep = ~np.isin(remaining, filled)
            remaining, bounds = remaining[keep], bounds[keep]
            continue
        _enter(decomposition, graph, nearest, builder, policy, -1, COMPLETION)


def _enter(decomposition: Decomposition, graph: Graph, offered: list[int],
           builder: _PathBuilder, policy: CoveragePolicy, loop: int, kind: int
           ) -> int | None:
    """Offer the next waypoint in one of ``offered`` to the policy (``kind`` ENTRY, or
    COMPLETION for the completion phase); return where it landed. Where the policy finds
    no straight leg, fly one paper transition towards ``offered[0]`` instead and return
    None: the offer is made again from the sub-region reached."""
    rects = [decomposition.subregions[r].rect for r in offered]
    which, entry = policy.enter(rects, builder.last, kind == COMPLETION)
    if not len(entry):
        chain = graph.hop_path(builder.region, offered[0])
        builder.transit(plan_transition(decomposition, chain[0], chain[1]), loop)
        return None
    builder.add(entry, kind, offered[which], loop)
    return offered[which]


class _PathBuilder:
    """Collects waypoints chunk by chunk (a list of arrays, stacked once at the end)."""

    def __init__(self, policy: CoveragePolicy) -> None:
        self.policy = policy
        self.chunks: list[np.ndarray] = []
        self.meta: list[tuple[int, int, int, int]] = []
        self.transitions: list[tuple[Transition, int]] = []

    @property
    def region(self) -> int:
        """The sub-region the last waypoint lies in."""
        return self.meta[-1][2]

    @property
    def last(self) -> tuple[float, float]:
        point = self.chunks[-1][-1]
        return float(point[0]), float(point[1])

    def add(self, points, kind: int, region: int, loop: int) -> None:
        points = np.asarray(points, float).reshape(-1, 2)
        if len(points):
            self.chunks.append(points)
            self.meta.append((len(points), kind, region, loop))

    def transit(self, transition: Transition, loop: int) -> None:
        steps = transition_steps(transition, self.last, self.policy.step)
        for step in steps[:-1]:
            self.add([step], TRANSITION, transition.source, loop)
        self.add([steps[-1]], TRANSITION, transition.target, loop)
        self.transitions.append((transition, len(steps)))

    def build(self) -> CoveragePath:
        counts = np.array([m[0] for m in self.meta])
        return CoveragePath(
            uv=np.vstack(self.chunks),
            kind=np.repeat([m[1] for m in self.meta], counts),
            region=np.repeat([m[2] for m in self.meta], counts),
            loop=np.repeat([m[3] for m in self.meta], counts),
            transitions=tuple(self.transitions),
        )
