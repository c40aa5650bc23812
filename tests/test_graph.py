import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chaosmission.planning.graph import Graph, components

# scipy.sparse.csgraph did these searches before; the plans must not change with the
# replacement, so it stays the reference here (a test dependency only).
csgraph = pytest.importorskip("scipy.sparse.csgraph")
sparse = pytest.importorskip("scipy.sparse")


@st.composite
def graphs(draw, weighted: bool = False):
    """A random simple undirected graph (isolated nodes and several components allowed);
    weighted graphs get small integer weights, so that shortest paths tie often."""
    n = draw(st.integers(1, 40))
    edges = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)),
                          max_size=3 * n))
    pairs = np.array(sorted({(min(a, b), max(a, b)) for a, b in edges if a != b}),
                     dtype=np.int64).reshape(-1, 2)
    weights = None
    if weighted:
        weights = np.array(draw(st.lists(st.integers(1, 3), min_size=len(pairs),
                                         max_size=len(pairs))), float)
    return n, pairs, weights


def _matrix(graph: Graph, values: np.ndarray | None = None):
    n = graph.size
    data = np.ones(len(graph.indices)) if values is None else values
    return sparse.csr_matrix((data, graph.indices, graph.indptr), shape=(n, n))


def _scipy_predecessors(predecessors: np.ndarray) -> np.ndarray:
    out = predecessors.astype(np.int64)
    out[out < 0] = -1
    return out


@settings(max_examples=200, deadline=None)
@given(graphs())
def test_breadth_first_gives_scipys_hops_and_predecessors(graph) -> None:
    """Hop counts and, where fewest-hop paths tie, the same predecessor as scipy's
    unweighted search: hop paths, and so the plans, are unchanged by the replacement."""
    n, pairs, _ = graph
    g = Graph.from_edges(n, pairs[:, 0], pairs[:, 1])
    for source in range(n):
        hops, predecessor = g.breadth_first(source)
        want_hops, want_pred = csgraph.shortest_path(_matrix(g), unweighted=True,
                                                     indices=source,
                                                     return_predecessors=True)
        np.testing.assert_array_equal(hops, want_hops)
        np.testing.assert_array_equal(predecessor, _scipy_predecessors(want_pred))


@settings(max_examples=100, deadline=None)
@given(graphs(), st.integers(0, 2**32 - 1))
def test_a_search_stopped_at_the_nearest_wanted_node_agrees_with_a_full_one(graph, seed):
    """Walks ask only for the nearest of some nodes: the search stops at the first level
    that reaches one, and every node up to that level has the full search's hops and
    predecessor (so the hop paths and the visit order, and the plans, are unchanged)."""
    n, pairs, _ = graph
    g = Graph.from_edges(n, pairs[:, 0], pairs[:, 1])
    rng = np.random.default_rng(seed)
    for source in range(n):
        wanted = rng.random(n) < 0.2
        full_hops, full_pred = g.breadth_first(source)
        hops, predecessor = g.breadth_first(source, until=wanted)
        reached = np.isfinite(full_hops[wanted])
        stop = full_hops[wanted][reached].min() if reached.any() else np.inf
        near = full_hops <= stop
        np.testing.assert_array_equal(hops[near], full_hops[near])
        np.testing.assert_array_equal(predecessor[near], full_pred[near])
        assert np.isinf(hops[~near]).all() and (predecessor[~near] == -1).all()


@settings(max_examples=200, deadline=None)
@given(graphs(weighted=True))
def test_tree_towards_gives_scipys_dijkstra_with_ties(graph) -> None:
    n, pairs, weights = graph
    g = Graph.from_edges(n, pairs[:, 0], pairs[:, 1], weights)
    for target in range(n):
        _, want = csgraph.shortest_path(_matrix(g, g.weights), directed=False, indices=target,
                                        return_predecessors=True)
        want = _scipy_predecessors(want)
        want[target] = target
        np.testing.assert_array_equal(g.tree_towards(target), want)


@settings(max_examples=200, deadline=None)
@given(graphs())
def test_components_number_nodes_as_scipy_does(graph) -> None:
    n, pairs, _ = graph
    count, label = components(n, pairs[:, 0], pairs[:, 1])
    want_count, want_label = csgraph.connected_components(
        _matrix(Graph.from_edges(n, pairs[:, 0], pairs[:, 1])), directed=False)
    assert count == want_count
    np.testing.assert_array_equal(label, want_label)


def test_components_of_a_long_chain_in_reverse_order() -> None:
    """A chain numbered against the hooking order still ends as one component."""
    n = 5000
    nodes = np.arange(n)[::-1]
    count, label = components(n, nodes[:-1], nodes[1:])
    assert count == 1 and not label.any()


def test_hop_path_walks_neighbours_to_the_end() -> None:
    # From 0 to 3: three hops through 1 and 2, two through 4.
    g = Graph.from_edges(5, np.array([0, 1, 2, 0, 4]), np.array([1, 2, 3, 4, 3]))
    assert g.hop_path(0, 3) == [0, 4, 3]
    assert g.hop_path(2, 2) == [2]
    assert g.hop_path(1, 2) == [1, 2]
    with pytest.raises(ValueError, match="not reachable"):
        Graph.from_edges(3, np.array([0]), np.array([1])).hop_path(0, 2)
