"""Coverage connected-path and covering procedure (paper 4.4-4.5).

The connected-path is a closed walk over the sub-region adjacency graph that visits
every sub-region at least once. For ``order="cw"``/``"ccw"`` it goes, from the current
sub-region, to the nearest unvisited one (fewest graph hops, so revisits stay few), ties
broken by the next one clockwise (counter-clockwise) around the centre of the free area:
the paper's direction P on its 4-region cycle. ``order="random"`` visits the sub-regions
in a random order per loop, for more unpredictability, at the price of more transit.
Sub-regions passed through on the way between two chosen ones get transition steps only.

The covering procedure spends N1 iterations per loop, split in proportion to sub-region
area (largest remainder, each at least 1), at each sub-region's first visit in a loop;
after the last sub-region the walk returns to the start sub-region, which ends the loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, shortest_path

from chaosmission.chaos import DEFAULT_K, orbit
from chaosmission.decomposition import Decomposition
from chaosmission.errors import PlanningError
from chaosmission.transitions import Transition, plan_transition, transition_steps

ORDERS = ("cw", "ccw", "random")
START, COVERAGE, TRANSITION = 0, 1, 2


@dataclass(frozen=True)
class CoveragePath:
    """The planned waypoints in grid-frame metres, with what produced each one.

    ``kind`` is START, COVERAGE or TRANSITION per point; ``region`` the sub-region a point
    lies in; ``loop`` its loop index. ``transitions`` lists every transition flown, with
    its number of steps, in order.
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


def adjacency_matrix(decomposition: Decomposition) -> csr_matrix:
    """The sub-region graph as a sparse symmetric matrix."""
    n = len(decomposition.subregions)
    pairs = np.array(list(decomposition.portals), dtype=np.int64).reshape(-1, 2)
    rows = np.concatenate([pairs[:, 0], pairs[:, 1]])
    cols = np.concatenate([pairs[:, 1], pairs[:, 0]])
    return csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))


def check_connected(decomposition: Decomposition) -> None:
    """Refuse a free space that falls apart: no safe flight connects the pieces."""
    graph = adjacency_matrix(decomposition)
    count, labels = connected_components(graph, directed=False)
    if count > 1:
        sizes = np.bincount(labels, weights=[r.rect.area for r in decomposition.subregions])
        raise PlanningError(
            f"the free area falls apart into {count} disconnected pieces "
            f"({', '.join(f'{s:.0f} m2' for s in sorted(sizes, reverse=True))}) once margins "
            "are applied; a drone cannot fly between them safely"
        )


def connected_path(decomposition: Decomposition, start: int, order: str,
                   rng: np.random.Generator) -> list[int]:
    """A closed walk from ``start`` visiting every sub-region (``start`` not repeated)."""
    if order not in ORDERS:
        raise PlanningError(f"order must be one of {', '.join(ORDERS)}, got {order!r}")
    graph = adjacency_matrix(decomposition)
    n = graph.shape[0]
    if order == "random":
        rest = [r for r in rng.permutation(n).tolist() if r != start]
        return _join(graph, [start, *rest])
    angles = _angles(decomposition)
    sign = -1.0 if order == "cw" else 1.0
    visited = np.zeros(n, dtype=bool)
    visited[start] = True
    chosen = [start]
    current = start
    for _ in range(n - 1):
        hops = shortest_path(graph, unweighted=True, indices=current)
        turn = (sign * (angles - angles[current])) % (2 * math.pi)
        candidates = np.flatnonzero(~visited)
        best = candidates[np.lexsort((turn[candidates], hops[candidates]))[0]]
        visited[best] = True
        chosen.append(int(best))
        current = int(best)
    return _join(graph, chosen)


def _angles(decomposition: Decomposition) -> np.ndarray:
    centres = np.array([((r.rect.u0 + r.rect.u1) / 2, (r.rect.v0 + r.rect.v1) / 2)
                        for r in decomposition.subregions])
    areas = np.array([r.rect.area for r in decomposition.subregions])
    centroid = (centres * areas[:, None]).sum(axis=0) / areas.sum()
    return np.arctan2(centres[:, 1] - centroid[1], centres[:, 0] - centroid[0])


def _join(graph: csr_matrix, stops: list[int]) -> list[int]:
    """Connect consecutive stops (and the last back to the first) by shortest hop paths."""
    walk = [stops[0]]
    for a, b in zip(stops, stops[1:] + stops[:1], strict=True):
        walk.extend(_hop_path(graph, a, b)[1:])
    return walk[:-1] if len(walk) > 1 else walk  # the walk's end is its start


def _hop_path(graph: csr_matrix, a: int, b: int) -> list[int]:
    if a == b:
        return [a]
    _, pred = shortest_path(graph, unweighted=True, indices=a, return_predecessors=True)
    path = [b]
    while path[-1] != a:
        path.append(int(pred[path[-1]]))
    return path[::-1]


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


def cover(decomposition: Decomposition, start_uv: tuple[float, float], n1: int, loops: int,
          order: str, rng: np.random.Generator, k: float = DEFAULT_K) -> CoveragePath:
    """Run the covering procedure from ``start_uv`` (grid frame) for ``loops`` loops."""
    if loops < 1:
        raise PlanningError(f"loops must be at least 1, got {loops}")
    check_connected(decomposition)
    start = decomposition.region_of(*start_uv)
    areas = np.array([r.rect.area for r in decomposition.subregions])
    budget = split_iterations(areas, n1)
    builder = _PathBuilder(k)
    builder.add([start_uv], START, start, 0)
    walk = connected_path(decomposition, start, order, rng)
    for loop in range(loops):
        if loop > 0 and order == "random":
            walk = connected_path(decomposition, start, order, rng)
        seen: set[int] = set()
        for here, there in zip(walk, walk[1:] + walk[:1], strict=True):
            if here not in seen:
                rect = decomposition.subregions[here].rect
                builder.add(orbit(rect, builder.last, int(budget[here]), k), COVERAGE, here, loop)
                seen.add(here)
            if here != there:
                builder.transit(plan_transition(decomposition, here, there), loop)
    return builder.build()


class _PathBuilder:
    """Collects waypoints chunk by chunk (a list of arrays, stacked once at the end)."""

    def __init__(self, k: float) -> None:
        self.k = k
        self.chunks: list[np.ndarray] = []
        self.meta: list[tuple[int, int, int, int]] = []
        self.transitions: list[tuple[Transition, int]] = []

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
        steps = transition_steps(transition, self.last, self.k)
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
