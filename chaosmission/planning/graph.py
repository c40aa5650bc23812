"""Sparse undirected graphs: the sub-region graph (rectangles sharing a portal) and the graph
of row runs that ``grid.label_pieces`` joins into pieces.

A plan searches them a few times: connected pieces, hop counts and hop paths for the
connected-path, shortest chains by centre distance for the legs home. These graphs are small
(up to some ten thousand nodes, a few neighbours each), so breadth-first search by levels in
numpy and Dijkstra on ``heapq`` take milliseconds; scipy.sparse.csgraph, which did this
before, cost 0.2-0.3 s to import, more than every search of a plan together.

Where shortest paths tie, the predecessor of a node is its highest-numbered neighbour one
hop closer (hops), or the first node settled that reaches it at that distance (Dijkstra,
nodes settled in order of distance, the highest-numbered first among equals). Both are
what scipy.sparse.csgraph, used before, gives: on every source of the example fields'
graphs, the 3 km field of bench/plan_bench.py and thousands of random graphs, ties
included (tests/test_graph.py keeps checking), so no plan changed with it.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from chaosmission.core.arrays import ranges, sorted_unique


@dataclass(frozen=True)
class Graph:
    """An undirected graph in compressed rows: the neighbours of node ``a`` are
    ``indices[indptr[a]:indptr[a + 1]]`` in ascending order, with ``weights`` alongside
    (None: unweighted)."""

    indptr: np.ndarray
    indices: np.ndarray
    weights: np.ndarray | None = None

    @classmethod
    def from_edges(cls, n: int, a: np.ndarray, b: np.ndarray,
                   weights: np.ndarray | None = None) -> Graph:
        """The graph on ``n`` nodes with an edge a[i] -- b[i] (weight ``weights[i]``) for
        every i; each edge is stored in both directions."""
        a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
        rows, cols = np.concatenate([a, b]), np.concatenate([b, a])
        order = np.lexsort((cols, rows))
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
        w = None if weights is None else np.concatenate([weights, weights])[order]
        return cls(indptr, cols[order], w)

    @property
    def size(self) -> int:
        """The number of nodes."""
        return len(self.indptr) - 1

    def neighbours(self, node: int) -> np.ndarray:
        """The neighbours of ``node``, ascending."""
        return self.indices[self.indptr[node]:self.indptr[node + 1]]

    def _edges_from(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(source, neighbour) of every edge leaving ``nodes``."""
        starts = self.indptr[nodes]
        owner, edge = ranges(starts, self.indptr[nodes + 1] - starts)
        return nodes[owner], self.indices[edge]

    def breadth_first(self, source: int, until: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Hops from ``source`` to every node (inf where unreachable) and each node's
        predecessor on a fewest-hop path (its highest-numbered neighbour one hop closer;
        -1 at the source and where unreachable).

        With ``until`` (a mask of nodes), the search stops after the first level that
        reaches one of them: the nodes up to that level have their hops and predecessors
        as a full search gives them, those beyond are left at inf and -1. Walks between
        sub-regions ask for the nearest ones, and a full search of a large field's
        thousands costs as much as the walk has steps."""
        hops = np.full(self.size, np.inf)
        predecessor = np.full(self.size, -1, dtype=np.int64)
        hops[source] = 0
        frontier, level = np.array([source], dtype=np.int64), 0
        while len(frontier) and not (until is not None and until[frontier].any()):
            level += 1
            src, dst = self._edges_from(frontier)
            new = np.isinf(hops[dst])
            src, dst = src[new], dst[new]
            np.maximum.at(predecessor, dst, src)
            frontier = sorted_unique(dst)
            hops[frontier] = level
        return hops, predecessor

    def hop_path(self, a: int, b: int) -> list[int]:
        """A fewest-hop path from ``a`` to ``b``, both included (see ``breadth_first``)."""
        if a == b:
            return [a]
        if b in self.neighbours(a):
            return [a, b]  # neighbours: the one shortest path, without a search
        target = np.zeros(self.size, dtype=bool)
        target[b] = True
        _, predecessor = self.breadth_first(a, until=target)
        if predecessor[b] < 0:
            raise ValueError(f"node {b} is not reachable from node {a}")
        path = [b]
        while path[-1] != a:
            path.append(int(predecessor[path[-1]]))
        return path[::-1]

    def tree_towards(self, target: int) -> np.ndarray:
        """For every node, the next node on its shortest weighted path to ``target``
        (``target`` at the target, -1 where unreachable): Dijkstra from ``target``, whose
        predecessors are the next steps since the graph is undirected. The heap holds
        negated ids, so that equal distances settle the highest id first."""
        if self.weights is None:
            raise ValueError("tree_towards needs a weighted graph")
        distance = np.full(self.size, np.inf)
        towards = np.full(self.size, -1, dtype=np.int64)
        settled = np.zeros(self.size, dtype=bool)
        distance[target], towards[target] = 0.0, target
        heap = [(0.0, -target)]
        indptr, indices, weights = self.indptr, self.indices.tolist(), self.weights.tolist()
        while heap:
            d, node = heapq.heappop(heap)
            node = -node
            if settled[node]:
                continue
            settled[node] = True
            for k in range(indptr[node], indptr[node + 1]):
                other, reach = indices[k], d + weights[k]
                if reach < distance[other]:
                    distance[other], towards[other] = reach, node
                    heapq.heappush(heap, (reach, -other))
        return towards


def components(n: int, a: np.ndarray, b: np.ndarray) -> tuple[int, np.ndarray]:
    """The connected components of the graph on ``n`` nodes with edges a[i] -- b[i]: their
    number and each node's component (numbered in the order of their lowest node).

    Union by hooking the larger root onto the smaller, then path halving to full
    compression, all in numpy: a few rounds even for long chains of row runs."""
    parent = np.arange(n, dtype=np.int64)
    a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
    while True:
        pa, pb = parent[a], parent[b]
        differ = pa != pb
        if not differ.any():
            break
        np.minimum.at(parent, np.maximum(pa, pb)[differ], np.minimum(pa, pb)[differ])
        while True:
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped
    roots, label = np.unique(parent, return_inverse=True)
    return len(roots), label.reshape(-1)

