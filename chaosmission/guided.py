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
  of the best new-cells-per-metre is acceptable; if more than one is, the planner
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
* The first visit of a sub-region in a pass flies one lap of its rectangle, half a swath
  inside the sides that border blocked cells and on the sides shared with free
  neighbours: the lap sweeps the edge strips (which straight legs between interior points
  touch only at their ends) once, the chaotic legs do the rest.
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
* Transitions use the same keyed candidates (the best of ``TRANSITION_DRAWS`` draws, no
  steering: a hop inside a small zone hides little and its length recurs at every change
  of sub-region), mapped onto the safety zone and then onto the landing part of the
  target: any point of those rectangles is safe (see :mod:`chaosmission.transitions`), so
  the safety argument is unchanged.
* ``until_coverage`` stops the loops once the coverage of the free cells reaches it; the
  completion phase then flies, sub-region by sub-region, to uncovered cell centres: each
  waypoint is chosen, by the same rule, among the uncovered centres nearest to a few
  draws of the keyed candidates, so every leg covers at least one more cell (100 % in
  finite length) and the order stays secret.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from chaosmission.chaos import DEFAULT_K, TWO_PI, AffineMap
from chaosmission.decomposition import Decomposition, Rect, SubRegion
from chaosmission.flight_model import FlightModel
from chaosmission.grid import Grid
from chaosmission.swath import capsule_cells, capsule_runs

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
# The completion phase picks among this many draws of the keyed candidates: it has few
# cells left to aim at, and more choice shortens its legs.
COMPLETION_DRAWS = 2
# Candidates within this share of the best new cells per metre are all acceptable; the one
# flown is the acceptable candidate farthest from the observer's likely guess.
ACCEPT_SHARE = 0.8
# A transition step takes the best of this many draws instead: it is a short hop inside a
# small safety zone, where steering away from a guess hides little and costs length at every
# change of sub-region.
TRANSITION_DRAWS = 2
# Candidate sets drawn to estimate that guess, and the rounds of drawing allowed when too
# few sets pass the bar.
GUESS_SETS = 16
GUESS_ROUNDS = 8
# Columns per tile of the coverage raster's running counts (see CoverageRaster).
COUNT_TILE = 128
Point = tuple[float, float]


@dataclass(frozen=True)
class Draw:
    """What a set of candidates is drawn for: the rectangle and its inset, how many
    draws of every orbit are pooled, whether each candidate snaps to the nearest uncovered
    cell centre (completion), the least new cells per metre the best candidate must add
    for the set to be flown (0: any), and whether the choice steers away from the
    observer's guess (else it is greedy)."""

    rect: Rect
    margin: float
    pooled: int = 1
    snap: bool = False
    bar: float = 0.0
    steer: bool = True


def geometric_median(points: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Weiszfeld's iteration: the point with the least summed distance to ``points``,
    the best single guess of a point drawn from them."""
    guess = points.mean(axis=0)
    for _ in range(iterations):
        d = np.maximum(np.hypot(*(points - guess).T), 1e-9)
        guess = (points / d[:, None]).sum(axis=0) / (1.0 / d).sum()
    return guess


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
    crosses (:func:`~chaosmission.swath.capsule_runs`) instead of a look-up per cell: the
    observer's guess scores dozens of legs per waypoint. The counts restart every
    ``COUNT_TILE`` columns (with each row's tile totals summed apart), so that flying a
    leg recounts only the tiles it touched, not whole rows of a wide field.
    """

    def __init__(self, grid: Grid, radius: float) -> None:
        self.grid = grid
        self.radius = radius
        self.free_cells = int(grid.free.sum())
        self.reset()

    def reset(self) -> None:
        """Every free cell uncovered: the start of a pass."""
        self.uncovered = self.grid.free.copy()
        self.covered_cells = 0
        rows, cols = self.uncovered.shape
        tiles = -(-cols // COUNT_TILE)
        # _within[r, c]: uncovered cells of row r from the start of c's tile up to column c
        # (0 at every tile start); _tiles[r, t]: tile t's count; _before[r, t]: the counts
        # of the tiles left of tile t.
        self._within = np.zeros((rows, cols + 1), dtype=np.int32)
        self._tiles = np.zeros((rows, tiles), dtype=np.int32)
        self._before = np.zeros((rows, cols // COUNT_TILE + 1), dtype=np.int32)
        self._recount(np.arange(rows), 0, max(cols - 1, 0))

    def _recount(self, rows: np.ndarray, first_col: int, last_col: int) -> None:
        """Recount ``rows`` in the tiles that columns ``first_col``..``last_col`` fall in."""
        cols = self.uncovered.shape[1]
        for tile in range(first_col // COUNT_TILE, min(last_col // COUNT_TILE + 1,
                                                        self._tiles.shape[1])):
            start = tile * COUNT_TILE
            stop = min(start + COUNT_TILE, cols)
            running = np.cumsum(self.uncovered[rows, start:stop], axis=1, dtype=np.int32)
            self._within[rows, start + 1:stop] = running[:, :-1]
            self._tiles[rows, tile] = running[:, -1]
            if stop == cols and cols % COUNT_TILE:
                self._within[rows, cols] = running[:, -1]
        self._before[rows, 1:] = np.cumsum(self._tiles[rows], axis=1, dtype=np.int32)[
            :, :self._before.shape[1] - 1]

    def _count(self, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        """Uncovered cells of each ``row`` left of column ``col`` (``col`` up to the width)."""
        return self._before[row, col // COUNT_TILE] + self._within[row, col]

    def gains(self, start: Point, ends: np.ndarray) -> np.ndarray:
        """Uncovered free cells each leg start -> ends[i] would cover."""
        starts = np.repeat(np.asarray(start, float)[None, :], len(ends), axis=0)
        leg, row, first, end = capsule_runs(self.grid, starts, ends, self.radius)
        fresh = self._count(row, end) - self._count(row, first)
        return np.bincount(leg, weights=fresh, minlength=len(ends))

    def fly(self, start: Point, end: Point) -> None:
        """Mark the cells a leg covers."""
        _, row, col = capsule_cells(self.grid, np.asarray([start], float),
                                    np.asarray([end], float), self.radius)
        self.covered_cells += int(self.uncovered[row, col].sum())
        self.uncovered[row, col] = False
        if len(row):  # one leg's cells come row by row, so its rows are distinct where they change
            rows = row[np.concatenate([[True], row[1:] != row[:-1]])]
            self._recount(rows, int(col.min()), int(col.max()))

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
                 flight_model: FlightModel | None = None) -> None:
        if candidates < 1:
            raise ValueError(f"candidates must be at least 1, got {candidates}")
        if not 0.0 < accept_share <= 1.0:
            raise ValueError(f"accept_share must be in (0, 1], got {accept_share}")
        self.margin = swath_m / 2.0
        self.raster = CoverageRaster(grid, swath_m / 2.0)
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
        self.warp = warp
        self.until = until_coverage
        self.last: Point = (math.nan, math.nan)
        self.previous: Point | None = None
        self._reach_cache: dict[Rect, np.ndarray] = {}
        self._lapped: set[Rect] = set()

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

    def place(self, states: np.ndarray, draw: Draw) -> np.ndarray:
        """Torus states (n, 2) as candidate waypoints of ``draw``: the arcsine warp (the
        waypoints crowd towards the edges, as in Li et al.), Eq. 3's affine map onto the
        rectangle shrunk by the draw's margin (a collapsed side has scale 0, so the
        candidates lie on its centre line) and, in the completion, the snap to the nearest
        uncovered cell centre."""
        if self.warp:
            states = np.pi * (1.0 - np.cos(states / 2.0))
        affine = AffineMap.onto(interior(draw.rect, draw.margin))
        points = np.column_stack(affine.from_domain(states[:, 0], states[:, 1]))
        return self._snap(draw.rect, points) if draw.snap else points

    def _snap(self, rect: Rect, points: np.ndarray) -> np.ndarray:
        """The uncovered cell centre of ``rect`` nearest to each point."""
        j, i = np.nonzero(self._cells(rect))
        if not len(i):
            return points
        r = self.raster.grid.resolution_m
        centres = np.column_stack([rect.u0 + (i + 0.5) * r, rect.v0 + (j + 0.5) * r])
        nearest = np.argmin(np.hypot(centres[None, :, 0] - points[:, None, 0],
                                     centres[None, :, 1] - points[:, None, 1]), axis=1)
        return centres[nearest]

    def _draw(self, draw: Draw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The next keyed candidates (``pooled`` steps of every orbit), their scores and
        their new cells per metre."""
        states = np.vstack([self.orbits.advance() for _ in range(draw.pooled)])
        points = self.place(states, draw)
        return points, *self.rates(self.last, points)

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
        anyone without the key): the greedy choice if ``away_from`` is None or the draw
        does not steer, else the acceptable candidate farthest from ``away_from``. Sets
        whose best fails the draw's bar are not flown, so they are dropped. This is what
        an observer can simulate."""
        away_from = away_from if draw.steer else None
        k = len(self.orbits.states) * draw.pooled
        chosen: list[np.ndarray] = []
        for _ in range(GUESS_ROUNDS):
            points = self.place(rng.uniform(0.0, TWO_PI, (sets * k, 2)), draw)
            score, per_metre = (r.reshape(sets, k) for r in self.rates(start, points))
            points = points.reshape(sets, k, 2)
            flown = per_metre.max(axis=1) >= draw.bar
            index = pick(points[flown], score[flown], away_from, self.accept_share)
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

    def _take(self, draw: Draw, points: np.ndarray, score: np.ndarray) -> Point:
        """Fly the candidate the choice rule picks and re-key the orbit it came from
        (draws are pooled in blocks of one point per orbit, so that is its index modulo
        the number of orbits)."""
        guess = None
        if draw.steer and acceptable(score, self.accept_share).sum() > 1:
            guess = self.guess(draw, self.last, self._guess_rng)
        best = int(pick(points[None], score[None], guess, self.accept_share)[0])
        self.orbits.rekey(best % len(self.orbits.states))
        return self._fly((float(points[best, 0]), float(points[best, 1])))

    def _lap_offsets(self, rect: Rect) -> tuple[float, float, float, float]:
        """Half a swath inside a side that borders blocked cells, 0 on a side between free
        cells: a lap on that side also sweeps the neighbour's edge strip.
        """
        i0, i1, j0, j1 = self._span(rect)
        free = np.pad(self.raster.grid.free, 1)  # outside the grid counts as blocked
        sides = (free[j0 + 1:j1 + 1, i0], free[j0, i0 + 1:i1 + 1],
                 free[j0 + 1:j1 + 1, i1 + 1], free[j1 + 1, i0 + 1:i1 + 1])
        return tuple(0.0 if side.mean() >= 0.5 else self.margin for side in sides)

    def perimeter(self, rect: Rect, point: Point) -> np.ndarray:
        """One lap of the rectangle (see ``_lap_offsets``) from its corner nearest ``point``,
        on its first visit in the pass."""
        if not self.lap or rect in self._lapped:
            return np.empty((0, 2))
        self._lapped.add(rect)
        t = interior(rect, self._lap_offsets(rect))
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
        while (len(points) < n and misses < PATIENCE and not self.done()
               and not self._finished(rect)):
            draw = Draw(rect, self.margin, bar=self.leave_below * self.fresh_rate)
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

    def _cells(self, rect: Rect) -> np.ndarray:
        """The uncovered-cell mask of a sub-region's rectangle (a live view)."""
        i0, i1, j0, j1 = self._span(rect)
        return self.raster.uncovered[j0:j1, i0:i1]

    def _reach(self, rect: Rect) -> np.ndarray:
        """Cells of ``rect`` whose centre is within half a swath of its lap rectangle, the
        most its waypoints can cover (cached: sub-regions do not change).
        """
        if rect not in self._reach_cache:
            g = self.raster.grid
            lap = interior(rect, self._lap_offsets(rect))
            shape = self._cells(rect).shape
            u = rect.u0 + (np.arange(shape[1]) + 0.5) * g.resolution_m
            v = rect.v0 + (np.arange(shape[0]) + 0.5) * g.resolution_m
            du = np.maximum(np.maximum(lap.u0 - u, u - lap.u1), 0.0)
            dv = np.maximum(np.maximum(lap.v0 - v, v - lap.v1), 0.0)
            self._reach_cache[rect] = np.hypot(dv[:, None], du[None, :]) <= self.margin
        return self._reach_cache[rect]

    def step(self, rect: Rect, point: Point) -> Point:
        """One transition step: the best of ``TRANSITION_DRAWS`` draws of the keyed
        candidates in ``rect``."""
        draw = Draw(rect, self.margin, pooled=TRANSITION_DRAWS, steer=False)
        return self._take(draw, *self._draw(draw)[:2])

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
        labels = decomposition.labels[self.raster.uncovered]
        return np.unique(labels[labels >= 0]).tolist()

    def complete(self, region: SubRegion, point: Point) -> np.ndarray:
        """Cover every uncovered free cell of ``region`` (or up to the goal). Each waypoint
        is chosen by the rule above among the uncovered cell centres nearest to
        ``COMPLETION_DRAWS`` draws of the keyed candidates: every leg covers at least one
        more cell, so this ends, and the order still depends on the secret.
        """
        draw = Draw(region.rect, 0.0, pooled=COMPLETION_DRAWS, snap=True)
        todo = self._cells(region.rect)
        points: list[Point] = []
        while todo.any() and not self.done():
            points.append(self._take(draw, *self._draw(draw)[:2]))
        return np.array(points).reshape(-1, 2)
