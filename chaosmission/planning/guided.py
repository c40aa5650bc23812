"""The default method: secret-keyed Standard-map orbits, chosen by coverage (beyond the paper).

Why not the paper's rule as it stands. Measured on a 100 m square with a 5 m swath, the
paper's waypoints need 6 x the lawnmower length for 90 % coverage and 27 x for 99 %: a
straight leg between two points of a convex region touches its border only at its ends,
so the strip of half a swath along every edge is swept many times less than the centre.
And in the paper the waypoint *is* the map's state (through a known affine map): an
observer who knows the method and K and sees one waypoint computes every following one.

What this policy does instead, keeping the paper's decomposition, connected-path,
safety zones and transitions of at most two steps:

* ``candidates`` independent Standard-map orbits run on the torus [0, 2 pi)^2. Each step,
  every orbit's next state goes through an arcsine warp (x -> pi (1 - cos(x / 2)), which
  crowds points towards the edges, as Li et al.'s earlier planners did) and Eq. 3's
  affine map onto the target rectangle shrunk by half a swath (a side too short for that
  collapses to its centre line).
* The choice plays the observer against itself. Every candidate within ``ACCEPT_SHARE``
  of the best new-cells-per-metre is acceptable (within its square in a sub-region under
  ``NARROW_SWATHS`` across and in the completion, where the waypoints have less room); if
  more than one is, the planner
  estimates where an observer who knows all of this and the coverage so far (but not the
  key) would guess the next waypoint: the geometric median of the greedy choices among
  ``GUESS_SETS`` candidate sets drawn uniformly on the torus. It flies the acceptable
  candidate farthest from that guess. Greed alone sends the waypoint where the most
  ground is left, which an observer who knows the coverage can work out too; within the
  acceptable set, going where the observer would not look costs little coverage (a leg
  gives up at most a fraction 1 - share of the best candidate's new cells per metre) and
  spreads the waypoints. More candidates cover
  faster but make the choice easier to guess: the knob trades coverage per metre against
  predictability (``bench/predictability.py`` prints the curve).
* A draw whose best candidate would add less than ``LEAVE_BELOW`` of fresh ground's cells
  per metre is not flown; after ``PATIENCE`` such draws in a row the sub-region is left.
* Loops. A patrol of several loops flies several passes: each loop after the first starts
  the coverage afresh (every free cell counts as uncovered again, laps included), so each
  pass covers the whole field again and the revisit interval of a cell is about a pass.
  With a coverage goal (``until_coverage``) the loops instead finish one pass: later loops
  visit only sub-regions with more than ``REVISIT_SHARE`` of their reachable cells
  uncovered, and the bar drops by ``BAR_DECAY`` per loop.
* The first visit in a pass of a sub-region at least ``LAP_MIN_SWATHS`` swaths across
  flies one lap of its rectangle, half a swath inside the sides that border blocked cells
  and on the sides shared with free neighbours: the lap sweeps the edge strips (which
  straight legs between interior points touch only at their ends) once, the chaotic legs
  do the rest. A smaller sub-region gets no lap (its corners would be many of its
  waypoints, and an observer who sees a lap start knows them); instead ``EDGE_CANDIDATES``
  of every draw lie on that lap rectangle's border, one of them on the side the drone is
  on, so that the choice rule can sweep an edge strip when that pays.
* The secret. Every orbit state comes from BLAKE2b used as a keyed pseudo-random function,
  keyed with the plan's seed (128 bits from ``secrets`` unless the operator gives one):
  ``state = PRF(key, counter)``. The orbits of candidates that are not flown are never
  shown; the orbit whose candidate is flown is revealed by that waypoint, so it is at once
  re-keyed from the PRF with a fresh counter. An observer thus only ever sees iterates of
  states it has never seen, drawn from PRF outputs: recovering the key from them would
  mean distinguishing BLAKE2b's keyed output from random, and the waypoints it did see
  carry no information about the next state of any orbit. The lap directions come from
  the PRF too, and so does the random generator behind the planner's estimate of the
  observer's guess. What the observer can still exploit is the choice rule itself (it
  knows the coverage so far), which is why the number of candidates is kept moderate and
  the choice steers away from its guess.
* Every waypoint is a Standard-map iterate (K = 8, largest Lyapunov exponent > 0) of its
  orbit, through a fixed smooth warp; every point of every sub-region can be drawn, since
  the map is onto the torus.
* Entries. The move to the next sub-region is, where it can be, one straight leg to a
  keyed candidate of one of the next ``coverage.ENTRY_STOPS`` stops of the walk, the stop
  drawn with the key among those a candidate's leg reaches inside the grid's exact free
  region (the set the safety gate measures), the candidate chosen by the rule: no walk
  through the slivers between, whose hops an observer could foresee, and no order it can
  read off the connected-path. Where no candidate's leg is free, the move takes one paper
  transition towards the first of those stops and tries again from there. The
  completion phase moves the same way, waypoint by waypoint, among the
  ``coverage.COMPLETION_STOPS``
  sub-regions with gaps left nearest to it, the gap chosen by the rule (the stop is not
  drawn there: keyed stops made the completion wander).
  Transitions use the same keyed candidates (``TRANSITION_DRAWS`` draws, steered like the
  rest) mapped anywhere onto the safety zone and then onto the landing part of the
  target: any point of those rectangles is safe (see :mod:`chaosmission.planning.transitions`), so
  the safety argument is unchanged.
* ``until_coverage`` stops the loops once the coverage of the free cells reaches it; the
  completion phase then flies to the gaps: each waypoint is an entry (see above) whose
  candidates stay where they were drawn if their leg's swath covers an uncovered cell, and
  otherwise snap to the uncovered cell centre nearest to them, so every leg covers at
  least one more cell (100 % in finite length) and both the gap filled next and where the
  leg ends stay secret. Snapping every candidate put the waypoint on a gap's cell, which
  an observer who knows the coverage finds within a few metres (the random fields'
  completion at 0.73-1.04 of the blind guess, 1.10-1.47 with legs that end where they
  were drawn; bench/predictability.py --fields, 12 seeds).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np
import shapely

from chaosmission.core.arrays import sorted_unique
from chaosmission.planning.chaos import DEFAULT_K, TWO_PI, AffineMap
from chaosmission.planning.decomposition import Decomposition, Rect, distances_to, rect_bounds
from chaosmission.planning.flight_model import FlightModel
from chaosmission.planning.grid import Grid
from chaosmission.planning.reach import REACH_SLACK_M
from chaosmission.planning.routing import INSET_M, free_legs
from chaosmission.planning.swath import capsule_cells, capsule_columns, capsule_rows, row_spans

DEFAULT_CANDIDATES = 4
# A sub-region counts as done (left, and not visited again by the later loops of a coverage
# goal) once less than this share of the cells its waypoints can reach is uncovered: the
# last few cells cost the most flight, and the completion phase covers them with short legs.
REVISIT_SHARE = 0.08
# A draw is flown only if its best candidate adds at least this share of fresh ground's new
# cells per metre; after PATIENCE draws in a row that do not, the sub-region is left.
LEAVE_BELOW = 0.25
PATIENCE = 3
BAR_DECAY = 0.7
MAX_GUIDED_LOOPS = 20
# The completion phase picks among this many draws of the keyed candidates: more choice
# shortens its legs, but with few cells left to aim at it also makes them easy to guess
# (bench/predictability.py: 0.79 -> 0.90 on the square's completion going from 2 to 1).
COMPLETION_DRAWS = 1
# Candidates within this share of the best new cells per metre are all acceptable; the one
# flown is the acceptable candidate farthest from the observer's likely guess.
ACCEPT_SHARE = 0.8
# A transition step picks among this many draws, anywhere in its safety zone or landing set
# (but for a few centimetres, see routing.INSET_M): a zone is small, and more choice keeps
# the hop short.
TRANSITION_DRAWS = 2
# An entry into the next sub-region picks among this many draws of the keyed candidates,
# those whose straight leg from the current point stays in the free region.
ENTRY_DRAWS = 1
# Candidate sets drawn to estimate that guess, and the rounds of drawing allowed when too
# few sets pass the bar.
GUESS_SETS = 16
GUESS_ROUNDS = 8
# A sub-region is lapped only when both its sides span at least this many swaths: there a
# lap is a small share of its waypoints and pays for itself in coverage per metre (the
# square, 20 swaths across: 90 % at 1.58 A/w with its lap, 1.74 without). In a smaller one
# the lap's corners, which an observer who sees the lap start knows, cost more than the
# path they save: at 6 swaths, laps were 2-7 % of the random fields' and the farm's
# waypoints, all guessed exactly, and they held the fields' score at 0.53-0.66; the edge
# candidates sweep those edge strips instead, for about 0.1 A/w more path to 90 %
# (bench/predictability.py --fields, docs/benchmarks.md).
LAP_MIN_SWATHS = 12.0
# A sub-region narrower than this many swaths is a corridor: a path there sweeps it end to
# end whatever it does, with little room to hide where along it the drone goes next (the
# plan's score reports the share of the free area in corridors). Only with ``corridor_laps``
# (--stealth low) is one at least CORRIDOR_LAP_SWATHS long lapped: a lap is its cheapest
# sweep, but its corners are known once it starts. Lapped, missions/paper_case scored 0 of
# the blind guess and the random fields' laps 0; chaotic legs score 0.30 there (random-0 and
# random-1 0.70 -> 0.73 and 0.76 -> 0.80) for more path to 99 % (paper_case 3.34 A/w against
# 2.22, within its 3.5 now that the completion's legs end where they were drawn; 90 % at
# 1.93-2.14 against 2.02-2.05; bench/predictability.py --fields, bench/coverage.py).
CORRIDOR_SWATHS = 2.0
CORRIDOR_LAP_SWATHS = 6.0
# In a sub-region narrower than this many swaths that is not lapped, and in the completion,
# a candidate is acceptable within the square of the share (0.64 at the default 0.8; greed
# stays greed): there a waypoint has little room (a swath or two to vary in, a few gaps
# left), and the choice among the best few alone was easy to foresee (the random fields'
# coverage phase at 0.57-0.71 and completion at 0.37-0.71 of the blind guess). Wider
# sub-regions keep the share: looser there, missions/large took more path to 90 % than its
# goal allows (2.01-2.02 A/w against 2.00; bench/predictability.py, docs/benchmarks.md).
NARROW_SWATHS = 6.0
# Of each draw of the candidates in a sub-region that is not lapped, this many lie on the
# border of its lap rectangle (the first on the side the last waypoint lies on, if any): a
# leg along that border sweeps the edge strip a lap would have swept, when that pays most.
EDGE_CANDIDATES = 1
# An entry's candidates keep this many swaths from the target's sides (a quarter: room to
# vary in a small sub-region, which half a swath would collapse to its centre).
ENTRY_INSET_SWATHS = 0.25
# Columns per tile of the coverage raster's running counts (see CoverageRaster): a count
# within a tile is less than this, so it fits the counts' COUNT_WITHIN type.
COUNT_TILE = 128
COUNT_WITHIN = np.uint8
# Distances computed at once when snapping points to their nearest gap (see nearest).
NEAREST_BLOCK = 1 << 18
# The covered share from which a leg's gain skips the rows with no uncovered cell near it:
# before, most rows hold one and the test costs more than it saves (legs of up to 170 m on a
# 3 km square: 1.25 x the time at 41 % covered, the same at 88 %, 0.8 x at 94 %, 0.6 x at 98 %).
SPARSE_FROM = 0.9
# Changes of the coverage raster looked through to tell whether a window's derived data
# still holds (CoverageRaster.changed_within); past them it is derived again.
KEPT_VERSIONS = 64
# A leg end's two coordinates as one key of the raster's kept gains (their 16 bytes).
LEG_KEY = np.dtype((np.void, 16))
Point = tuple[float, float]


@dataclass(frozen=True)
class Draw:
    """What a set of candidates is drawn for: the rectangle and its inset, how many draws of
    every orbit are pooled, whether a candidate whose leg covers no uncovered cell snaps to
    the nearest uncovered cell centre (completion), the least new cells per metre the best
    candidate must add for the set to be flown (0: any), whether some candidates lie on the
    lap border (see ``EDGE_CANDIDATES``), and the rectangles of an entry into another
    sub-region: the pooled blocks of one point per orbit go to them in turn (else all go to
    ``rect``), and only candidates whose straight leg lies in the free region may be flown;
    ``keyed``: the candidate flown is the rule's choice among those of one of them, drawn
    uniformly with the key among those with a leg that may be flown (else among all);
    ``accept_share``: the share of the best score a candidate needs to be acceptable, if not
    the policy's (see ``NARROW_SWATHS``)."""

    rect: Rect
    margin: float
    pooled: int = 1
    snap: bool = False
    bar: float = 0.0
    edges: bool = False
    targets: tuple[Rect, ...] = ()
    keyed: bool = False
    accept_share: float | None = None


def geometric_median(points: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Weiszfeld's iteration: the point with the least summed distance to ``points``,
    the best single guess of a point drawn from them."""
    guess = points.mean(axis=0)
    for _ in range(iterations):
        d = np.maximum(np.hypot(*(points - guess).T), 1e-9)
        guess = (points / d[:, None]).sum(axis=0) / (1.0 / d).sum()
    return guess


def nearest(centres: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The index of the centre nearest to each point (the first of equals), a block of
    points at a time: a sub-region's gaps can number tens of thousands, and one table of
    every point's distance to each would take hundreds of megabytes."""
    rows = max(1, NEAREST_BLOCK // len(centres))
    return np.concatenate([
        np.argmin(np.hypot(centres[None, :, 0] - block[:, None, 0],
                           centres[None, :, 1] - block[:, None, 1]), axis=1)
        for block in np.split(points, range(rows, len(points), rows))])


def acceptable(score: np.ndarray, accept_share: float = ACCEPT_SHARE) -> np.ndarray:
    """Which candidates of each set (the last axis of ``score``) are within
    ``accept_share`` of their set's best score."""
    return score >= accept_share * score.max(axis=-1, keepdims=True)


def pick(points: np.ndarray, score: np.ndarray, guess: np.ndarray | None,
         accept_share: float = ACCEPT_SHARE) -> np.ndarray:
    """Per candidate set (rows of ``points`` (s, k, 2) and ``score`` (s, k)), the index
    of the candidate flown: the best if ``guess`` is None, else the acceptable candidate
    (see ``acceptable``) farthest from ``guess``."""
    if guess is None:
        return score.argmax(axis=1)
    distance = np.hypot(points[..., 0] - guess[0], points[..., 1] - guess[1])
    return np.where(acceptable(score, accept_share), distance, -1.0).argmax(axis=1)


class KeyedOrbits:
    """``count`` Standard-map orbits whose states are drawn from a keyed BLAKE2b PRF."""

    def __init__(self, key: bytes, count: int, k: float = DEFAULT_K) -> None:
        if len(key) < 16:
            raise ValueError("the key must have at least 128 bits")
        self._key = key[:64]
        self._counter = 0
        self.k = k
        self.states = np.array([self._fresh() for _ in range(count)])

    def _digest(self) -> bytes:
        digest = hashlib.blake2b(self._counter.to_bytes(16, "big"), key=self._key,
                                 digest_size=16).digest()
        self._counter += 1
        return digest

    def _fresh(self) -> tuple[float, float]:
        digest = self._digest()
        a, b = int.from_bytes(digest[:8], "big"), int.from_bytes(digest[8:], "big")
        return a / 2**64 * TWO_PI, b / 2**64 * TWO_PI

    def advance(self) -> np.ndarray:
        """Step every orbit once; returns the new states (count, 2)."""
        x, y = self.states[:, 0], self.states[:, 1]
        x = np.mod(x + self.k * np.sin(y), TWO_PI)
        y = np.mod(y + x, TWO_PI)
        self.states = np.column_stack([x, y])
        return self.states

    def generator(self) -> np.random.Generator:
        """A random generator seeded from the PRF (secret like the states)."""
        return np.random.default_rng(int.from_bytes(self._digest(), "big"))

    def coin(self) -> bool:
        """A secret fair coin from the PRF."""
        return self._fresh()[0] < math.pi

    def uniform(self) -> float:
        """A secret uniform number in [0, 1) from the PRF."""
        return self._fresh()[0] / TWO_PI

    def rekey(self, index: int) -> None:
        """Replace a revealed orbit's state by a fresh PRF output."""
        self.states[index] = self._fresh()


def key_from_seed(seed: int) -> bytes:
    """The PRF key: the seed's bytes (at least 16, so small seeds still key the PRF)."""
    return seed.to_bytes(max(16, (seed.bit_length() + 7) // 8), "big")


def interior(rect: Rect, margin: float | tuple[float, float, float, float]) -> Rect:
    """``rect`` shrunk by ``margin`` (or per side: left, bottom, right, top); an extent too
    short for its two offsets collapses to the point between them, inside ``rect``.
    """
    left, bottom, right, top = (margin,) * 4 if isinstance(margin, (int, float)) else margin
    u0, u1 = _shrink(rect.u0, rect.u1, left, right)
    v0, v1 = _shrink(rect.v0, rect.v1, bottom, top)
    return Rect(u0, v0, u1, v1)


def _shrink(lo: float, hi: float, a: float, b: float) -> tuple[float, float]:
    if hi - lo > a + b:
        return lo + a, hi - b
    middle = lo + (hi - lo) * (a / (a + b) if a + b > 0 else 0.5)
    return middle, middle


class CoverageRaster:
    """Which free cells the path flown so far covers (centre within ``radius``).

    Beside the mask it keeps running counts of uncovered cells along each grid row, so
    that a candidate leg's new cells are a difference of two counts per row its swath
    crosses (:func:`~chaosmission.planning.swath.row_spans`) instead of a look-up per cell: the
    observer's guess scores dozens of legs per waypoint. The counts restart every
    ``COUNT_TILE`` columns (with each row's tile totals summed apart), so that flying a
    leg recounts only the tiles it touched, not whole rows of a wide field.

    ``version`` changes whenever a cell does, and the gains of the legs rated since are
    kept: a completion candidate's leg is rated to decide whether it snaps, then again to
    score it, and both would rasterize the same capsule. The cells each change touched are
    noted as a box (``changed_within``), so that what is derived from a window of the mask
    is kept for as long as no change touched that window.
    """

    def __init__(self, grid: Grid, radius: float) -> None:
        self.grid = grid
        self.radius = radius
        self.free_cells = int(grid.free.sum())
        self.version = 0
        self.passes = 0
        self._boxes: list[tuple[int, int, int, int]] = [(0, 0, 0, 0)]
        self.reset()

    def reset(self) -> None:
        """Every free cell uncovered: the start of a pass (``passes`` counts them)."""
        self.passes += 1
        self.uncovered = self.grid.free.copy()
        self.covered_cells = 0
        rows, cols = self.uncovered.shape
        self._changed((0, rows, 0, cols))
        tiles = -(-cols // COUNT_TILE)
        # _within[r, c]: uncovered cells of row r from the start of c's tile up to column c
        # (0 at every tile start), a byte each (a tile's count is at most COUNT_TILE - 1):
        # on a 9 M-cell grid 9 MB, in the planner and again in the observer's replay;
        # _tiles[r, t]: tile t's count; _before[r, t]: the counts of the tiles left of t.
        self._within = np.zeros((rows, cols + 1), dtype=COUNT_WITHIN)
        self._tiles = np.zeros((rows, tiles), dtype=np.int32)
        self._before = np.zeros((rows, cols // COUNT_TILE + 1), dtype=np.int32)
        self._recount(np.arange(rows))

    def _changed(self, box: tuple[int, int, int, int]) -> None:
        """A new ``version``, its cells in rows [j0, j1) and columns [i0, i1) (``box``):
        the gains kept so far no longer hold."""
        self.version += 1
        self._boxes.append(box)
        self._known: dict[bytes, dict[bytes, float]] = {}

    def changed_within(self, since: int, window: tuple[int, int, int, int]) -> bool:
        """Whether a cell of ``window`` (columns [i0, i1) and rows [j0, j1), as
        ``GuidedPolicy._window`` gives it) may have changed after version ``since``: a
        change's box meets it, or more than ``KEPT_VERSIONS`` changes came since (looking
        through them would cost more than what is kept saves)."""
        if self.version - since > KEPT_VERSIONS:
            return True
        i0, i1, j0, j1 = window
        return any(b_j0 < j1 and j0 < b_j1 and b_i0 < i1 and i0 < b_i1
                   for b_j0, b_j1, b_i0, b_i1 in self._boxes[since + 1:])

    def _recount(self, rows: np.ndarray) -> None:
        """Recount ``rows`` in every tile (a leg flown recounts only its tiles: fly_legs)."""
        for tile in range(self._tiles.shape[1]):
            self._recount_tile(rows, tile)
        self._sum_tiles(rows)

    def _recount_tile(self, rows: np.ndarray, tile: int) -> None:
        """Recount ``rows`` in one tile (their tile totals summed apart: ``_sum_tiles``)."""
        cols = self.uncovered.shape[1]
        start = tile * COUNT_TILE
        stop = min(start + COUNT_TILE, cols)
        running = np.cumsum(self.uncovered[rows, start:stop], axis=1, dtype=np.int32)
        self._within[rows, start + 1:stop] = running[:, :-1]
        self._tiles[rows, tile] = running[:, -1]
        if stop == cols and cols % COUNT_TILE:
            self._within[rows, cols] = running[:, -1]

    def _sum_tiles(self, rows: np.ndarray) -> None:
        """The counts of the tiles left of each tile, for ``rows``."""
        self._before[rows, 1:] = np.cumsum(self._tiles[rows], axis=1, dtype=np.int32)[
            :, :self._before.shape[1] - 1]

    def _between(self, row: np.ndarray, first: np.ndarray, end: np.ndarray) -> np.ndarray:
        """Uncovered cells of each ``row`` in columns ``first`` to ``end`` (exclusive, up to
        the width; ``end`` >= ``first``).

        Flat indices into the raveled tables, each row's offsets computed once: a 2-D fancy
        index costs half as much again on the gains' hundreds of thousands of runs."""
        before, within = self._before.reshape(-1), self._within.reshape(-1)
        by_tile, by_cell = row * self._before.shape[1], row * self._within.shape[1]
        return ((np.take(before, by_tile + end // COUNT_TILE) + np.take(within, by_cell + end))
                - (np.take(before, by_tile + first // COUNT_TILE)
                   + np.take(within, by_cell + first)))

    def gains(self, start: Point, ends: np.ndarray) -> np.ndarray:
        """Uncovered free cells each leg start -> ends[i] would cover: those of legs rated
        since the last change as they were (keyed by the coordinates' bits), the others
        counted in one batch."""
        start = np.asarray(start, float)
        ends = np.ascontiguousarray(ends, float).reshape(-1, 2)
        known = self._known.setdefault(start.tobytes(), {})
        keys = ends.view(LEG_KEY).ravel().tolist()
        fresh = [k for k, key in enumerate(keys) if key not in known]
        if fresh:
            known.update(zip((keys[k] for k in fresh),
                             self._counted(start, ends[fresh]).tolist(), strict=True))
        return np.array([known[key] for key in keys], dtype=float)

    def _counted(self, start: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Uncovered free cells each leg start -> ends[i] covers, counted by rows. Once
        ``SPARSE_FROM`` of the cells are covered, a row with none uncovered in the leg's
        stretch of columns (``capsule_columns``) is left out before its run is computed:
        it adds nothing, and late in a pass most rows a leg crosses are such rows."""
        starts = np.repeat(start[None, :], len(ends), axis=0)
        leg, row = capsule_rows(self.grid, starts, ends, self.radius)
        if self.fraction >= SPARSE_FROM:
            first, end = capsule_columns(self.grid, starts, ends, self.radius)
            some = self._between(row, first[leg], end[leg]) > 0
            leg, row = leg[some], row[some]
        first, end = row_spans(self.grid, starts, ends, self.radius, leg, row)
        return np.bincount(leg, weights=self._between(row, first, end), minlength=len(ends))

    def fly(self, start: Point, end: Point) -> None:
        """Mark the cells a leg covers."""
        self.fly_legs(np.asarray([start], float), np.asarray([end], float))

    def fly_legs(self, starts: np.ndarray, ends: np.ndarray) -> None:
        """Mark the cells legs starts[k] -> ends[k] cover (as flying them one by one
        does), recounting each tile only in the rows where it lost a cell: the observer's
        replay of the coverage flies hundreds of legs between two guesses."""
        _, row, col = capsule_cells(self.grid, np.asarray(starts, float).reshape(-1, 2),
                                    np.asarray(ends, float).reshape(-1, 2), self.radius)
        rows, cols = self.uncovered.shape
        lost = self.uncovered[row, col]
        row, col = row[lost], col[lost]  # a cell twice where two legs cover it
        self.uncovered[row, col] = False
        self.covered_cells += len(sorted_unique(row * cols + col))
        if len(row):
            self._changed((int(row.min()), int(row.max()) + 1, int(col.min()),
                           int(col.max()) + 1))
        tiles, tile_rows = np.divmod(sorted_unique((col // COUNT_TILE) * rows + row), rows)
        cuts = np.flatnonzero(np.diff(tiles)) + 1
        for tile, touched in zip(np.split(tiles, cuts), np.split(tile_rows, cuts), strict=True):
            if len(tile):
                self._recount_tile(touched, int(tile[0]))
        if len(tile_rows):
            self._sum_tiles(sorted_unique(tile_rows))

    @property
    def fraction(self) -> float:
        """Covered share of the free cells."""
        return self.covered_cells / self.free_cells


class GuidedPolicy:
    """Keyed candidate orbits chosen by new coverage per second of modelled flight, or per
    metre without a flight model (see the module docstring)."""

    def __init__(self, grid: Grid, swath_m: float, key: bytes, candidates: int = DEFAULT_CANDIDATES,
                 k: float = DEFAULT_K, perimeter: bool = True,
                 until_coverage: float | None = None, warp: bool = True,
                 accept_share: float = ACCEPT_SHARE,
                 flight_model: FlightModel | None = None,
                 lap_min_swaths: float = LAP_MIN_SWATHS,
                 edge_candidates: int = EDGE_CANDIDATES, corridor_laps: bool = False,
                 target: Grid | None = None) -> None:
        if candidates < 1:
            raise ValueError(f"candidates must be at least 1, got {candidates}")
        if not 0 <= edge_candidates <= candidates:
            raise ValueError(f"edge_candidates must be in [0, {candidates}], got "
                             f"{edge_candidates}")
        if not 0.0 < accept_share <= 1.0:
            raise ValueError(f"accept_share must be in (0, 1], got {accept_share}")
        self.margin = swath_m / 2.0
        # With a target (the cells the camera can reach, chaosmission.planning.reach: a grid on the
        # same cell lattice, spanning the fence), coverage counts its cells, the strip
        # between the flyable area's edge and R's edge included, and a sub-region's sides
        # that border blocked cells are flown on (routing.INSET_M inside), not half a
        # swath inside: that strip is seen only from there.
        self._band = target is not None
        target = grid if target is None else target
        self.raster = CoverageRaster(target, swath_m / 2.0)
        self._plan_offset = (round((grid.origin_u - target.origin_u) / grid.resolution_m),
                             round((grid.origin_v - target.origin_v) / grid.resolution_m))
        self._window_pad = math.ceil(self.margin / grid.resolution_m) if self._band else 0
        self._blocked_offset = INSET_M if self._band else self.margin
        self.orbits = KeyedOrbits(key, candidates, k)
        self._guess_rng = self.orbits.generator()
        self.min_leg = swath_m
        self.revisit_share = REVISIT_SHARE
        self.flight_model = flight_model
        self.fresh_rate = swath_m / grid.resolution_m**2  # new cells per metre, fresh ground
        self.leave_below = LEAVE_BELOW
        self.accept_share = accept_share
        self._loops = 0
        self.lap = perimeter
        self.lap_min_side = lap_min_swaths * swath_m
        self.corridor_laps = corridor_laps
        self.corridor_side = CORRIDOR_SWATHS * swath_m
        self.corridor_lap_side = CORRIDOR_LAP_SWATHS * swath_m
        self.narrow_side = NARROW_SWATHS * swath_m
        self.loose_share = accept_share**2
        self.edge_candidates = edge_candidates
        self.warp = warp
        self.until = until_coverage
        self.last: Point = (math.nan, math.nan)
        self.previous: Point | None = None
        self._free_region = grid.free_region
        shapely.prepare(self._free_region)
        self._reach_cache: dict[Rect, np.ndarray] = {}
        self._offsets_cache: dict[Rect, tuple[float, float, float, float]] = {}
        self._lapped: set[Rect] = set()
        self._affines: dict[tuple[Rect, float], tuple[float, float, float, float]] = {}
        self._gaps_of: CoverageRaster | None = None
        self._gaps_pass = 0
        # Per rectangle: the raster's version, its gap centres and their cells' flat indices.
        self._gaps: dict[Rect, tuple[int, np.ndarray, np.ndarray]] = {}
        self._free_padded = np.pad(grid.free, 1)  # outside the grid counts as blocked

    def _fly(self, point: Point) -> Point:
        self.raster.fly(self.last, point)
        if point != self.last:
            self.previous = self.last
        self.last = point
        return point

    def begin(self, start: Point) -> None:
        """The path starts at ``start`` (from rest): its swath counts as covered."""
        self.last = start
        self.previous = None
        self._fly(start)

    def place(self, states: np.ndarray, draw: Draw, start: Point) -> np.ndarray:
        """Torus states (n, 2) as candidate waypoints of ``draw``: the arcsine warp (the
        waypoints crowd towards the edges, as in Li et al.), Eq. 3's affine map onto the
        rectangle shrunk by the draw's margin (a collapsed side has scale 0, so the
        candidates lie on its centre line) and, in the completion, the snap to the nearest
        uncovered cell centre of those whose leg from ``start`` covers nothing."""
        raw = states
        if self.warp:
            states = np.pi * (1.0 - np.cos(states / 2.0))
        rects = draw.targets or (draw.rect,)
        block = self._blocks(draw, len(states))
        a, b, c, d = np.array([self._affine(rect, draw.margin) for rect in rects])[block].T
        points = np.column_stack([a + c * states[:, 0], b + d * states[:, 1]])
        if draw.snap:
            points = self._snapped(rects, block, start, points)
        if draw.edges and self.edge_candidates and not self._lapped_rect(draw.rect):
            position = np.arange(len(points)) % len(self.orbits.states)
            on_edge = position < self.edge_candidates
            points[on_edge] = self._on_border(draw.rect, raw[on_edge, 0], states[on_edge, 0],
                                              position[on_edge] == 0)
        return points

    def _affine(self, rect: Rect, margin: float) -> tuple[float, float, float, float]:
        """Eq. 3's map (a, b, c, d) onto ``rect`` shrunk as ``place`` shrinks it, each
        candidate's point being (a + c x, b + d y) as ``AffineMap.from_domain`` gives it
        (kept: an entry's draws go to a handful of rectangles, the same ones for many
        waypoints)."""
        key = (rect, margin)
        if key not in self._affines:
            affine = AffineMap.onto(interior(rect, self._place_offsets(rect, margin)))
            self._affines[key] = (affine.a, affine.b, affine.c, affine.d)
        return self._affines[key]

    def _place_offsets(self, rect: Rect, margin: float
                       ) -> float | tuple[float, float, float, float]:
        """How far inside each side of ``rect`` candidates drawn with ``margin`` lie:
        ``margin``, but with a target a coverage draw's candidates go up to the sides
        that border blocked cells (``INSET_M`` inside), whose far strip only a leg along
        them sees."""
        if not self._band or margin != self.margin:
            return margin
        return tuple(o if o > 0 else margin for o in self._lap_offsets(rect))

    def _blocks(self, draw: Draw, n: int) -> np.ndarray:
        """The index in ``draw.targets`` (0 without targets) of each of ``n`` candidates:
        the pooled blocks of one point per orbit go to the targets in turn."""
        return (np.arange(n) // len(self.orbits.states)) % max(len(draw.targets), 1)

    def _on_border(self, rect: Rect, x: np.ndarray, warped: np.ndarray, first: np.ndarray
                   ) -> np.ndarray:
        """Torus coordinates as points of the border of ``rect``'s lap rectangle, where a
        lap would run (see ``_lap_rect``): the ``first`` edge candidate of each draw on the
        side the last waypoint lies on, if it lies on one (``warped``, so that it crowds
        towards the ends of that side like the interior candidates towards the edges: a
        leg along the whole side is among the candidates), the others anywhere around it
        (``x`` / 2 pi of the way round, counter-clockwise from (u0, v0))."""
        t = self._lap_rect(rect)
        w, h = t.width, t.height
        s = x / TWO_PI * 2 * (w + h)
        side = self._border_side(t)
        if side is not None:
            start = (0.0, w, w + h, 2 * w + h)[side]
            s = np.where(first, start + warped / TWO_PI * (w if side % 2 == 0 else h), s)
        u = np.select([s < w, s < w + h, s < 2 * w + h], [t.u0 + s, t.u1, t.u1 - (s - w - h)],
                      t.u0)
        v = np.select([s < w, s < w + h, s < 2 * w + h], [t.v0, t.v0 + (s - w), t.v1],
                      t.v1 - (s - 2 * w - h))
        return np.column_stack([u, v])

    def _border_side(self, t: Rect) -> int | None:
        """The side of ``t`` (0 bottom, 1 right, 2 top, 3 left) the last waypoint lies on."""
        u, v = self.last
        if not t.contains(u, v):
            return None
        near = np.abs([v - t.v0, u - t.u1, v - t.v1, u - t.u0]) < 1e-6
        return int(np.argmax(near)) if near.any() else None

    def _snapped(self, rects: tuple[Rect, ...], block: np.ndarray, start: Point,
                 points: np.ndarray) -> np.ndarray:
        """Each point whose leg from ``start`` covers no new cell moved to the uncovered
        cell centre of its rectangle (``rects[block]``) nearest to it; the others as they
        are. Every leg is rated in one call, not one per rectangle."""
        idle = self.raster.gains(start, points) == 0
        points = points.copy()
        for k, rect in enumerate(rects):
            mine = idle & (block == k)
            if mine.any():
                points[mine] = self._snap(rect, points[mine])
        return points

    def _snap(self, rect: Rect, points: np.ndarray) -> np.ndarray:
        """``points`` (those whose leg covers no new cell) moved to the uncovered cell
        centres of ``rect`` nearest to them; as they are if it has none."""
        centres = self._gap_centres(rect)
        if not len(centres):
            return points
        return centres[nearest(centres, points)]

    def _gap_centres(self, rect: Rect) -> np.ndarray:
        """The uncovered cell centres of ``rect``'s window (those it reaches, with a
        target), a cell beyond its sides seen from the nearest point inside: where its
        completion candidates snap to. Kept until a change of the raster touches the
        window: a completion entry and the guess that steers it snap into the same few
        rectangles, waypoint after waypoint, and a leg changes the cells of one or two.
        After such a change only the kept cells still uncovered stay, in their order: a
        pass only ever covers more cells, so they are the window's gaps as a new look at
        it would find them, at the cost of the gaps alone instead of the whole window."""
        raster = self.raster
        if self._gaps_of is not raster or self._gaps_pass != raster.passes:
            self._gaps_of, self._gaps_pass, self._gaps = raster, raster.passes, {}
        if rect in self._gaps:
            since, centres, cells = self._gaps[rect]
            if raster.changed_within(since, self._window(rect)):
                left = np.take(raster.uncovered.reshape(-1), cells)
                if not left.all():
                    centres, cells = centres[left], cells[left]
            self._gaps[rect] = (raster.version, centres, cells)
            return centres
        window = self._cells(rect)
        if self._band:
            window = window & self._reach(rect)
        j, i = np.nonzero(window)
        g = self.raster.grid
        i0, _, j0, _ = self._window(rect)
        r = g.resolution_m
        centres = np.column_stack([g.origin_u + (i0 + i + 0.5) * r,
                                   g.origin_v + (j0 + j + 0.5) * r])
        if self._band:
            t = interior(rect, INSET_M)
            centres = np.column_stack([np.clip(centres[:, 0], t.u0, t.u1),
                                       np.clip(centres[:, 1], t.v0, t.v1)])
        cells = (j0 + j) * raster.uncovered.shape[1] + (i0 + i)
        self._gaps[rect] = (raster.version, centres, cells)
        return centres

    def _candidates(self, draw: Draw) -> np.ndarray:
        """The next keyed candidates: ``pooled`` steps of every orbit."""
        states = np.vstack([self.orbits.advance() for _ in range(draw.pooled)])
        return self.place(states, draw, self.last)

    def _draw(self, draw: Draw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The next keyed candidates, their scores and their new cells per metre."""
        points = self._candidates(draw)
        return points, *self.scored(draw, self.last, points)

    def scored(self, draw: Draw, start: Point, points: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """``rates`` of the legs from ``start``, with the score of a leg an entry may not
        fly (one that leaves the free region, see ``Draw.targets``) set to -1, below every
        leg it may."""
        if not draw.targets:
            return self.rates(start, points)
        return self._rated(start, points, self._flyable(draw, start, points))

    def _flyable(self, draw: Draw, start: Point, points: np.ndarray) -> np.ndarray:
        """Which legs from ``start`` an entry may fly: those in the free region."""
        # A leg inside one rectangle is free (rectangles are convex): only the others are
        # tested against the region.
        inside = np.array([t.contains(*start) for t in draw.targets])
        flyable = inside[self._blocks(draw, len(points))]
        rest = ~flyable
        if rest.any():
            starts = np.broadcast_to(np.asarray(start, float), (int(rest.sum()), 2))
            flyable[rest] = free_legs(self._free_region, starts, points[rest])
        return flyable

    def _rated(self, start: Point, points: np.ndarray, flyable: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """``rates`` of the ``flyable`` legs, -1 (below every leg that may be flown) for
        the others: each leg's rates are its own, so only those are rated."""
        score, per_metre = np.full(len(points), -1.0), np.full(len(points), -1.0)
        if flyable.any():
            score[flyable], per_metre[flyable] = self.rates(start, points[flyable])
        return score, per_metre

    def rates(self, start: Point, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The score of each leg from ``start`` and its new cells per metre.

        The score is new cells per second as the flight model flies the leg after arriving
        from the previous waypoint (the turn at ``start`` included): a sharp reversal costs
        seconds that its length does not show. Without a flight model it is new cells per
        metre. Per metre is what the bar for leaving a sub-region is measured in (how much
        of a leg still finds fresh ground). A leg counts at least as long as a swath, and
        at least as long in time as a swath at the cruise speed."""
        gains = self.raster.gains(start, points)
        per_metre = gains / np.maximum(np.hypot(*(points - np.asarray(start)).T), self.min_leg)
        if self.flight_model is None:
            return per_metre, per_metre
        seconds = self.flight_model.candidate_times(start, self.previous, points)
        return gains / np.maximum(seconds, self.min_leg / self.flight_model.cruise_m_s), per_metre

    def choices(self, draw: Draw, start: Point, rng: np.random.Generator, sets: int,
                away_from: np.ndarray | None = None) -> np.ndarray:
        """Where the choice rule goes from ``start`` with candidate sets drawn from
        ``rng`` instead of the key (uniform on the torus, as the keyed states are to
        anyone without the key): the greedy choice if ``away_from`` is None, else the
        acceptable candidate farthest from ``away_from``. Sets
        whose best fails the draw's bar are not flown, so they are dropped. This is what
        an observer can simulate."""
        k = len(self.orbits.states) * draw.pooled
        chosen: list[np.ndarray] = []
        for _ in range(GUESS_ROUNDS):
            points = self.place(rng.uniform(0.0, TWO_PI, (sets * k, 2)), draw, start)
            if draw.keyed:
                flyable = self._flyable(draw, start, points).reshape(sets, k)
                flyable = self._one_target(draw, flyable, rng.uniform(size=sets))
                rated = self._rated(start, points, flyable.reshape(-1))
            else:
                rated = self.scored(draw, start, points)
            score, per_metre = (r.reshape(sets, k) for r in rated)
            points = points.reshape(sets, k, 2)
            # A keyed set's per_metre is its chosen target's alone; with the bar of 0 every
            # keyed draw (an entry) has, it passes exactly where any candidate may be flown.
            flown = (per_metre.max(axis=1) >= draw.bar) & (score.max(axis=1) >= 0.0)
            index = pick(points[flown], score[flown], away_from, self._share(draw))
            chosen.append(points[flown][np.arange(len(index)), index])
            if sum(map(len, chosen)) >= sets:
                break
        return np.vstack(chosen)

    def guess(self, draw: Draw, start: Point, rng: np.random.Generator,
              sets: int | None = None, away_from: np.ndarray | None = None) -> np.ndarray:
        """The best single guess of the next waypoint from ``start``: the geometric median
        of ``choices`` among ``sets`` candidate sets (default ``GUESS_SETS``; the
        rectangle's centre if no set passes the bar). Without ``away_from`` that is where
        the greedy choice goes, the planner's estimate of an observer's guess."""
        chosen = self.choices(draw, start, rng, GUESS_SETS if sets is None else sets,
                              away_from)
        return geometric_median(chosen) if len(chosen) else np.array(draw.rect.centre)

    def _one_target(self, draw: Draw, flyable: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``flyable`` (sets, k) with the candidates of all targets but one per set left
        out: the one is uniform (by ``u`` in [0, 1) per set) among the targets with a
        candidate that may be flown. Drawn before the candidates are rated, so that only
        the chosen target's are: a walk's entry offers up to a handful of next stops."""
        block = self._blocks(draw, flyable.shape[1])
        one_hot = block[None, :] == np.arange(len(draw.targets))[:, None]  # (targets, k)
        open_ = (flyable[:, None, :] & one_hot[None]).any(axis=2)
        rank = np.floor(u * np.maximum(open_.sum(axis=1), 1)).astype(int)
        target = np.argmax(np.cumsum(open_, axis=1) > rank[:, None], axis=1)
        return flyable & (block[None, :] == target[:, None])

    def _take(self, draw: Draw, points: np.ndarray, score: np.ndarray) -> Point:
        """Fly the candidate the choice rule picks and re-key the orbit it came from
        (draws are pooled in blocks of one point per orbit, so that is its index modulo
        the number of orbits)."""
        guess, share = None, self._share(draw)
        if acceptable(score, share).sum() > 1:
            guess = self.guess(draw, self.last, self._guess_rng)
        best = int(pick(points[None], score[None], guess, share)[0])
        self.orbits.rekey(best % len(self.orbits.states))
        return self._fly((float(points[best, 0]), float(points[best, 1])))

    def _share(self, draw: Draw) -> float:
        """The acceptance share of ``draw``: its own, or the policy's."""
        return self.accept_share if draw.accept_share is None else draw.accept_share

    def _lap_offsets(self, rect: Rect) -> tuple[float, float, float, float]:
        """Half a swath inside a side that borders blocked cells, 0 on a side between free
        cells: a lap on that side also sweeps the neighbour's edge strip. With a target,
        a blocked side's offset is half a swath less how far the target's cells reach
        beyond it (at least ``INSET_M``): on the side when the strip beyond is to be seen
        (the margins are wider than half a swath), half a swath inside when nothing
        beyond is (no margins).
        """
        if rect in self._offsets_cache:
            return self._offsets_cache[rect]
        t0, t1, u0, u1 = self._span(rect)
        i0, i1 = t0 - self._plan_offset[0], t1 - self._plan_offset[0]
        j0, j1 = u0 - self._plan_offset[1], u1 - self._plan_offset[1]
        free = self._free_padded
        sides = (free[j0 + 1:j1 + 1, i0], free[j0, i0 + 1:i1 + 1],
                 free[j0 + 1:j1 + 1, i1 + 1], free[j1 + 1, i0 + 1:i1 + 1])
        offsets = [0.0 if side.mean() >= 0.5 else self._blocked_offset for side in sides]
        if self._band:
            seen, pad = self.raster.grid.free, self._window_pad
            rows, cols = seen.shape
            beyond = (seen[u0:u1, max(t0 - pad, 0):t0].sum(axis=1),
                      seen[max(u0 - pad, 0):u0, t0:t1].sum(axis=0),
                      seen[u0:u1, t1:min(t1 + pad, cols)].sum(axis=1),
                      seen[u1:min(u1 + pad, rows), t0:t1].sum(axis=0))
            r = self.raster.grid.resolution_m
            offsets = [o if o == 0.0 else max(INSET_M, self.margin - float(
                np.mean(b) if len(b) else 0.0) * r) for o, b in zip(offsets, beyond,
                                                                    strict=True)]
        self._offsets_cache[rect] = tuple(offsets)
        return self._offsets_cache[rect]

    def _lap_rect(self, rect: Rect) -> Rect:
        """Where a lap of ``rect`` runs (see ``_lap_offsets``), at least ``INSET_M`` inside
        every side: a side shared with a free neighbour may also run along the fence in
        part, and a leg along it must stay inside once mission items round it."""
        return interior(rect, tuple(max(o, INSET_M) for o in self._lap_offsets(rect)))

    def _lapped_rect(self, rect: Rect) -> bool:
        """Whether ``rect`` gets a lap (see ``LAP_MIN_SWATHS`` and ``CORRIDOR_SWATHS``)."""
        short, long = sorted((rect.width, rect.height))
        corridor = (self.corridor_laps and short < self.corridor_side
                    and long >= self.corridor_lap_side)
        return self.lap and (short >= self.lap_min_side or corridor)

    def perimeter(self, rect: Rect, point: Point) -> np.ndarray:
        """One lap of the rectangle (see ``_lap_offsets``) from its corner nearest ``point``,
        on its first visit in the pass."""
        if not self._lapped_rect(rect) or rect in self._lapped:
            return np.empty((0, 2))
        self._lapped.add(rect)
        t = self._lap_rect(rect)
        corners = np.array([(t.u0, t.v0), (t.u1, t.v0), (t.u1, t.v1), (t.u0, t.v1)])
        corners = np.unique(corners, axis=0) if (t.width == 0 or t.height == 0) else corners
        nearest = int(np.argmin(np.hypot(*(corners - np.asarray(point)).T)))
        lap = np.roll(corners, -nearest, axis=0)
        if len(lap) == 4:
            if self.orbits.coin():  # the lap's direction is secret too
                lap = np.vstack([lap[:1], lap[:0:-1]])
            lap = np.vstack([lap, lap[:1]])
        for p in lap:
            self._fly((float(p[0]), float(p[1])))
        return lap

    def cover(self, rect: Rect, point: Point, n: int) -> np.ndarray:
        """Up to ``n`` chosen candidates in ``rect``. A draw whose best candidate would add
        less than ``leave_below`` of fresh ground's new cells per metre is not flown (its
        candidates stay unrevealed); after ``PATIENCE`` such draws in a row the sub-region
        is left for one with more to gain. It is also left once it is finished (see
        ``revisit``) or the coverage goal is met."""
        points: list[Point] = []
        misses = 0
        narrow = min(rect.width, rect.height) < self.narrow_side
        loose = self.loose_share if narrow and not self._lapped_rect(rect) else None
        while (len(points) < n and misses < PATIENCE and not self.done()
               and not self._finished(rect)):
            draw = Draw(rect, self.margin, bar=self.leave_below * self.fresh_rate, edges=True,
                        accept_share=loose)
            candidates, score, per_metre = self._draw(draw)
            if per_metre.max() < draw.bar:
                misses += 1
                continue
            misses = 0
            points.append(self._take(draw, candidates, score))
        return np.array(points).reshape(-1, 2)

    def _finished(self, rect: Rect) -> bool:
        """Less than the revisit share of the cells within a swath's reach is uncovered."""
        uncovered, reach = self._cells(rect), self._reach(rect)
        return bool(uncovered[reach].sum() < self.revisit_share * max(reach.sum(), 1))

    def _span(self, rect: Rect) -> tuple[int, int, int, int]:
        """The cell columns [i0, i1) and rows [j0, j1) of a sub-region's rectangle."""
        g = self.raster.grid
        i0, i1 = (round((u - g.origin_u) / g.resolution_m) for u in (rect.u0, rect.u1))
        j0, j1 = (round((v - g.origin_v) / g.resolution_m) for v in (rect.v0, rect.v1))
        return i0, i1, j0, j1

    def _window(self, rect: Rect) -> tuple[int, int, int, int]:
        """The target cells [i0, i1) x [j0, j1) a sub-region's waypoints may cover: its
        rectangle's, and with a target the cells within half a swath around it."""
        i0, i1, j0, j1 = self._span(rect)
        pad = self._window_pad
        if not pad:
            return i0, i1, j0, j1
        rows, cols = self.raster.uncovered.shape
        return max(i0 - pad, 0), min(i1 + pad, cols), max(j0 - pad, 0), min(j1 + pad, rows)

    def _cells(self, rect: Rect) -> np.ndarray:
        """The uncovered-cell mask of a sub-region's window (a live view, see
        ``_window``)."""
        i0, i1, j0, j1 = self._window(rect)
        return self.raster.uncovered[j0:j1, i0:i1]

    def _reach(self, rect: Rect) -> np.ndarray:
        """Cells of ``rect`` whose centre is within half a swath of its lap rectangle, the
        most its waypoints can cover (cached: sub-regions do not change).
        """
        if rect not in self._reach_cache:
            g = self.raster.grid
            i0, i1, j0, j1 = self._window(rect)
            if self._band:  # the window's target cells a point of the sub-region sees
                lap, radius = interior(rect, INSET_M), self.margin - REACH_SLACK_M / 5
            else:
                lap, radius = interior(rect, self._lap_offsets(rect)), self.margin
            u = g.origin_u + (np.arange(i0, i1) + 0.5) * g.resolution_m
            v = g.origin_v + (np.arange(j0, j1) + 0.5) * g.resolution_m
            du = np.maximum(np.maximum(lap.u0 - u, u - lap.u1), 0.0)
            dv = np.maximum(np.maximum(lap.v0 - v, v - lap.v1), 0.0)
            reach = np.hypot(dv[:, None], du[None, :]) <= radius
            if self._band:
                reach &= self.raster.grid.free[j0:j1, i0:i1]
            self._reach_cache[rect] = reach
        return self._reach_cache[rect]

    def step(self, rect: Rect, point: Point) -> Point:
        """One transition step: the rule's choice (steered) among ``TRANSITION_DRAWS``
        draws of the keyed candidates anywhere in ``rect`` but ``INSET_M`` from its
        sides."""
        draw = Draw(rect, INSET_M, pooled=TRANSITION_DRAWS)
        return self._take(draw, *self._draw(draw)[:2])

    def enter(self, rects: list[Rect], point: Point, completing: bool
              ) -> tuple[int, np.ndarray]:
        """The next waypoint, in one of ``rects`` (the next stops of the walk), flown
        straight from ``point``. ``ENTRY_DRAWS`` draws of the keyed candidates go to each;
        only candidates whose leg lies in the grid's exact free region (the set the safety
        gate measures) may be flown. Moving on, one of the stops they reach is drawn
        uniformly with the key and the rule chooses among its candidates: which stop comes
        next is as secret as where in it. ``completing``, the candidates go anywhere in
        their sub-region but ``INSET_M`` from its sides (a leg ending on a side that borders
        the margin must not cross it once mission items round it), those whose leg covers
        nothing snap to uncovered cells, and the rule chooses among all of them: a keyed
        stop there made the completion wander (99 % coverage on missions/farm at 3.4-3.7
        A/w instead of 3.1, bench/predictability.py). When no leg is free it returns no
        point."""
        inset = INSET_M if completing else ENTRY_INSET_SWATHS * 2 * self.margin
        draws = COMPLETION_DRAWS if completing else ENTRY_DRAWS
        draw = Draw(rects[0], inset, pooled=draws * len(rects), snap=completing,
                    targets=tuple(rects), keyed=not completing,
                    accept_share=self.loose_share if completing else None)
        points = self._candidates(draw)
        flyable = self._flyable(draw, self.last, points)
        if not flyable.any():
            return 0, np.empty((0, 2))
        if draw.keyed:
            flyable = self._one_target(draw, flyable[None], np.array([self.orbits.uniform()]))[0]
        score, _ = self._rated(self.last, points, flyable)
        u, v = self._take(draw, points, score)
        # The stop whose rectangle holds the point (candidates are inset or snapped to
        # cell centres, so it lies inside one; the nearest, should it sit on a shared side).
        which = int(np.argmin(distances_to(rect_bounds(rects), u, v)))
        return which, np.array([(u, v)])

    def done(self) -> bool:
        """True once the coverage goal, if any, is reached."""
        return self.until is not None and self.raster.fraction >= self.until

    def revisit(self, decomposition: Decomposition, targets: list[int]) -> list[int]:
        """The targets of the next loop. Without a coverage goal a loop after the first is
        a new pass (see ``new_pass``): every target. With one, the targets not yet
        finished: a loop through nearly covered sub-regions costs transitions and gains
        little, and what little is left there goes to the completion phase; the bar a
        candidate must pass to be flown drops by ``BAR_DECAY`` each loop, and after
        ``MAX_GUIDED_LOOPS`` loops every target counts as finished.
        """
        if self.until is None and self._loops > 0:
            self.new_pass()
            return list(targets)
        self.leave_below = LEAVE_BELOW * BAR_DECAY**self._loops
        self._loops += 1
        if self._loops > MAX_GUIDED_LOOPS:
            return []
        return [t for t in targets if not self._finished(decomposition.subregions[t].rect)]

    def new_pass(self) -> None:
        """Start the coverage afresh from the current point, laps included: a patrol's
        next pass covers the whole field again, not only what the last one missed."""
        self.raster.reset()
        self._lapped.clear()
        self.raster.fly(self.last, self.last)  # the vehicle flies on: no new start

    def unfinished(self, decomposition: Decomposition) -> list[int]:
        """Sub-regions that still hold uncovered free cells."""
        if self._band:
            return [r.id for r in decomposition.subregions if self.has_gaps(r.rect)]
        labels = decomposition.labels[self.raster.uncovered]
        return np.unique(labels[labels >= 0]).tolist()

    def has_gaps(self, rect: Rect) -> bool:
        """Whether ``rect`` still holds uncovered free cells (with a target, cells it
        reaches): whether it has gap centres to snap to, which are kept."""
        return len(self._gap_centres(rect)) > 0
