"""How well an observer who knows the method, but not the key, predicts the next waypoint.

The observer knows the method, every setting, the field, the true coverage so far and
every past waypoint (each seen with ``NOISE_M`` Gaussian error per axis), but not the
secret key. Before a waypoint it predicts it as well as it can: the keyed orbits it has
not seen are uniform on the torus to it, so it runs the policy's own choice rule from its
view of the current point on ``SAMPLES`` candidate sets of its own, first greedily (whose
geometric median stands in for the planner's estimate of its guess), then steered away
from that, and predicts the geometric median of those choices. A lap's corners it knows,
except the lap's secret direction.

The score divides the median of its errors by the median error of the best
blind guess: the centre of the sub-region the waypoint falls in (the geometric median of
a uniform point in a rectangle), the guess of someone who knows the field and that
sub-region but not the algorithm. 1: the observer learns nothing usable; 0: it knows the
next waypoint. Two readings: over waypoints ("all"), and with each waypoint weighted by
the modelled flight time of the leg reaching it ("timed", what an intruder who watches
the clock sees); and per phase (coverage, transition including entries, lap, completion).

The observer watches the planner while it plans (its guesses use their own random
generator and never feed back, so the plan is the one planned without it). It notes, per
waypoint, what it would need to guess it (the candidate draw, the point before, the
coverage flown so far as a count of the raster's updates) and guesses once the plan is
done, replaying the coverage up to each waypoint it guesses: a plan's own score guesses only
a sample of the waypoints, spread evenly along the path (every ``every``-th, ``every`` the
least power of two that keeps at most twice ``sample``), and only those cost a guess. In
path order, so with every waypoint guessed its random draws are those of guessing while
planning.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from itertools import groupby
from operator import itemgetter

import numpy as np

from chaosmission.planning.decomposition import Decomposition
from chaosmission.planning.guided import CORRIDOR_SWATHS, CoverageRaster, Draw, GuidedPolicy, Point

NOISE_M = 1.0
SAMPLES = 64
PHASES = ("coverage", "transition", "lap", "completion")
# A field with at least this share of its free area in corridors is said to be one (by
# `chaosmission show` and bench/predictability.py), as what bounds its score.
CORRIDOR_NOTE_SHARE = 0.25
# A plan's own score guesses between this many and twice as many waypoints.
REPORT_SAMPLE = 32

Guess = Callable[[], np.ndarray] | tuple[float, float] | np.ndarray


class Record:
    """Per waypoint flown after the start, in order: the observer's error (nan where it
    did not guess), the blind guess's error and the phase."""

    def __init__(self, decomposition: Decomposition, seed: int = 0,
                 sample: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        self.decomposition = decomposition
        self.sample = sample
        self.every = 1
        self._guesses: list[Guess | None] = []
        self._actual: list[np.ndarray] = []
        self._observer: list[float] | None = None
        self.centre: list[float] = []
        self.phase: list[str] = []

    def add(self, predicted: Guess | None, actual, phase: str) -> None:
        """One waypoint: ``predicted`` the observer's guess, or how to make it once the
        plan is done (a callable), or None where it does not guess."""
        actual = np.asarray(actual, float)
        rect = self.decomposition.subregions[self.decomposition.region_of(*actual)].rect
        self._guesses.append(predicted)
        self._actual.append(actual)
        self._observer = None
        self.centre.append(float(np.hypot(*(np.asarray(rect.centre) - actual))))
        self.phase.append(phase)

    @property
    def observer(self) -> list[float]:
        """The observer's error per waypoint, nan where it does not guess (the sample of
        the module docstring): the guesses are made on first use, in path order."""
        if self._observer is None:
            guessable = np.array([g is not None for g in self._guesses], dtype=bool)
            index = np.arange(len(guessable))
            while (self.sample is not None
                   and (guessable & (index % self.every == 0)).sum() > 2 * self.sample):
                self.every *= 2
            self._observer = [
                float(np.hypot(*(np.asarray(guess() if callable(guess) else guess) - actual)))
                if guess is not None and k % self.every == 0 else math.nan
                for k, (guess, actual) in enumerate(zip(self._guesses, self._actual,
                                                        strict=True))]
        return self._observer

    def noisy(self, point) -> np.ndarray:
        """``point`` as the observer sees it."""
        return np.asarray(point) + self.rng.normal(0.0, NOISE_M, 2)


@dataclass(frozen=True)
class Predictability:
    """A score (see the module docstring): both readings, per phase the reading and the
    share of waypoints (nan for a phase with none), how many waypoints were guessed, and
    the share of the free area in corridors (see ``corridor_share``), which bounds what
    any method can hide on that field."""

    all: float
    timed: float
    phases: dict[str, float]
    shares: dict[str, float]
    guessed: int
    waypoints: int
    corridor_share: float = math.nan

    def as_dict(self) -> dict:
        """For report.json (nan as None)."""
        def clean(x: float) -> float | None:
            return None if math.isnan(x) else round(x, 3)

        return {"all": clean(self.all), "timed": clean(self.timed),
                "phases": {p: {"score": clean(self.phases[p]),
                               "waypoint_share": clean(self.shares[p])} for p in PHASES},
                "waypoints_guessed": self.guessed, "waypoints": self.waypoints,
                "corridor_area_share": clean(self.corridor_share),
                "observer_noise_m": NOISE_M, "observer_candidate_sets": SAMPLES}


def corridor_share(decomposition: Decomposition, swath_m: float) -> float:
    """The share of the free area in sub-regions less than ``CORRIDOR_SWATHS`` swaths
    across (the issue's "corridor one swath wide has nothing to hide in")."""
    areas = np.array([r.rect.area for r in decomposition.subregions])
    narrow = np.array([min(r.rect.width, r.rect.height) < CORRIDOR_SWATHS * swath_m
                       for r in decomposition.subregions])
    return float(areas[narrow].sum() / areas.sum())


def weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    """The value below which half of the total weight lies."""
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order])
    return float(values[order][np.searchsorted(cumulative, cumulative[-1] / 2.0)])


def pooled_score(records: list[Record], seconds: list[np.ndarray]) -> Predictability:
    """The score pooled over ``records`` (one per plan), ``seconds`` the modelled flight
    time of the leg reaching each of their waypoints."""
    observer = np.concatenate([r.observer for r in records])
    centre = np.concatenate([r.centre for r in records])
    phase = np.concatenate([r.phase for r in records])
    weight = np.concatenate(seconds)
    guessed = np.isfinite(observer)

    def ratio(mine: np.ndarray, w: np.ndarray | None = None) -> float:
        """Nan without waypoints, or where the blind guess is exact (sub-regions too
        narrow for a waypoint to be anywhere but their centre): nothing to hide there."""
        mine = mine & guessed
        if not mine.any():
            return math.nan
        if w is None:
            blind, seen = np.median(centre[mine]), np.median(observer[mine])
        else:
            blind = weighted_median(centre[mine], w[mine])
            seen = weighted_median(observer[mine], w[mine])
        return float(seen / blind) if blind > 0 else math.nan

    everything = np.ones(len(observer), dtype=bool)
    return Predictability(
        all=ratio(everything), timed=ratio(everything, weight),
        phases={p: ratio(phase == p) for p in PHASES},
        shares={p: float((phase == p).mean()) if len(phase) else math.nan for p in PHASES},
        guessed=int(guessed.sum()), waypoints=len(observer))


class ObservedGuided(GuidedPolicy):
    """The guided policy, with the observer noting before each waypoint how to guess it
    (see the module docstring)."""

    def __init__(self, record: Record, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.record = record
        self._phase = "coverage"
        # Every update of the coverage raster, in order: ("fly", start, end) or a reset.
        self._updates: list[tuple[str, Point, Point]] = []
        self._replay: CoverageRaster | None = None
        self._replayed = 0

    def _fly(self, point: Point) -> Point:
        self._updates.append(("fly", self.last, point))
        return super()._fly(point)

    def new_pass(self) -> None:
        """As the policy; the raster's reset and the flight on from the current point are
        noted for the replay."""
        self._updates += [("reset", self.last, self.last), ("fly", self.last, self.last)]
        super().new_pass()

    def cover(self, rect, point, n):
        """As the policy; its waypoints are the coverage phase."""
        self._phase = "coverage"
        return super().cover(rect, point, n)

    def step(self, rect, point):
        """As the policy; a transition step."""
        self._phase = "transition"
        return super().step(rect, point)

    def enter(self, rects, point, completing):
        """As the policy; an entry counts as a transition, or as completion."""
        self._phase = "completion" if completing else "transition"
        return super().enter(rects, point, completing)

    def _take(self, draw: Draw, points, score):
        seen = (self.last, self.previous, len(self._updates))
        actual = super()._take(draw, points, score)
        self.record.add(lambda: self._guess_after(draw, *seen), np.asarray(actual),
                        self._phase)
        return actual

    def _guess_after(self, draw: Draw, last: Point, previous: Point | None,
                     updates: int) -> np.ndarray:
        """The observer's guess of the waypoint drawn from ``draw`` after ``last`` (and
        ``previous``), with the coverage replayed to its first ``updates`` updates; the
        planner's own state is put back after."""
        if self._replay is None or updates < self._replayed:
            self._replay, self._replayed = CoverageRaster(self.raster.grid,
                                                          self.raster.radius), 0
        self._replay_to(updates)
        planner = (self.raster, self.last, self.previous)
        self.raster, self.last, self.previous = self._replay, last, previous
        try:
            rng = self.record.rng
            seen = tuple(self.record.noisy(last))
            return self.guess(draw, seen, rng, SAMPLES, away_from=self.guess(draw, seen, rng,
                                                                             SAMPLES))
        finally:
            self.raster, self.last, self.previous = planner

    def _replay_to(self, updates: int) -> None:
        """Bring the replayed raster to the planner's after its first ``updates`` updates:
        the legs between two resets in one batch."""
        for kind, run in groupby(self._updates[self._replayed:updates], key=itemgetter(0)):
            if kind == "reset":
                self._replay.reset()  # resets in a row leave what one leaves
            else:
                legs = np.array([(start, end) for _, start, end in run], float)
                self._replay.fly_legs(legs[:, 0], legs[:, 1])
        self._replayed = updates

    def perimeter(self, rect, point):
        """As the policy; the observer knows the corners but the lap's direction."""
        lap = super().perimeter(rect, point)
        rng = self.record.rng
        for k, corner in enumerate(lap):
            if k == 1 and len(lap) == 5:  # the secret direction
                self.record.add(lambda lap=lap: lap[1] if rng.random() < 0.5 else lap[3],
                                corner, "lap")
            else:
                self.record.add(corner, corner, "lap")
        return lap
