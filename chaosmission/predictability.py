"""How well an observer who knows the method, but not the key, predicts the next waypoint.

The observer knows the method, every setting, the field, the true coverage so far and
every past waypoint (each seen with ``NOISE_M`` Gaussian error per axis), but not the
secret key. Before a waypoint it predicts it as well as it can: the keyed orbits it has
not seen are uniform on the torus to it, so it runs the policy's own choice rule from its
view of the current point on ``SAMPLES`` candidate sets of its own, first greedily (whose
geometric median stands in for the planner's estimate of its guess), then steered away
from that, and predicts the geometric median of those choices. A lap's corners it knows,
except the lap's secret direction.

The score (issue 11) divides the median of its errors by the median error of the best
blind guess: the centre of the sub-region the waypoint falls in (the geometric median of
a uniform point in a rectangle), the guess of someone who knows the field and that
sub-region but not the algorithm. 1: the observer learns nothing usable; 0: it knows the
next waypoint. Two readings: over waypoints ("all"), and with each waypoint weighted by
the modelled flight time of the leg reaching it ("timed", what an intruder who watches
the clock sees); and per phase (coverage, transition including entries, lap, completion).

The observer watches the planner while it plans (its guesses use their own random
generator and never feed back, so the plan is the one planned without it). A plan's own
score may guess only a sample of the waypoints, spread evenly along the path: ``every``
doubles whenever more than twice ``sample`` guesses are kept, and the kept ones are the
multiples of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from chaosmission.decomposition import Decomposition
from chaosmission.guided import CORRIDOR_SWATHS, Draw, GuidedPolicy

NOISE_M = 1.0
SAMPLES = 64
PHASES = ("coverage", "transition", "lap", "completion")
# A plan's own score guesses between this many and twice as many waypoints.
REPORT_SAMPLE = 32


class Record:
    """Per waypoint flown after the start, in order: the observer's error (nan where it
    did not guess), the blind guess's error and the phase."""

    def __init__(self, decomposition: Decomposition, seed: int = 0,
                 sample: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        self.decomposition = decomposition
        self.sample = sample
        self.every = 1
        self._guessed = 0
        self.observer: list[float] = []
        self.centre: list[float] = []
        self.phase: list[str] = []

    def wanted(self) -> bool:
        """Whether the observer guesses the next waypoint (see the module docstring)."""
        return len(self.observer) % self.every == 0

    def add(self, predicted, actual, phase: str) -> None:
        """One waypoint: ``predicted`` None where the observer did not guess."""
        actual = np.asarray(actual, float)
        rect = self.decomposition.subregions[self.decomposition.region_of(*actual)].rect
        self.observer.append(math.nan if predicted is None else
                             float(np.hypot(*(np.asarray(predicted) - actual))))
        self.centre.append(float(np.hypot(*(np.asarray(rect.centre) - actual))))
        self.phase.append(phase)
        self._guessed += predicted is not None
        if self.sample is not None and self._guessed > 2 * self.sample:
            self.every *= 2
            index = np.arange(len(self.observer))
            self.observer = np.where(index % self.every == 0, self.observer, math.nan).tolist()
            self._guessed = int(np.isfinite(self.observer).sum())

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
    """The guided policy, with the observer guessing before each waypoint it samples."""

    def __init__(self, record: Record, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.record = record
        self._phase = "coverage"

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
        predicted = None
        if self.record.wanted():
            rng = self.record.rng
            last = tuple(self.record.noisy(self.last))
            predicted = self.guess(draw, last, rng, SAMPLES,
                                   away_from=self.guess(draw, last, rng, SAMPLES))
        actual = super()._take(draw, points, score)
        self.record.add(predicted, np.asarray(actual), self._phase)
        return actual

    def perimeter(self, rect, point):
        """As the policy; the observer knows the corners but the lap's direction."""
        lap = super().perimeter(rect, point)
        for k, corner in enumerate(lap):
            guess = corner if self.record.wanted() else None
            if guess is not None and k == 1 and len(lap) == 5:  # the secret direction
                guess = lap[1] if self.record.rng.random() < 0.5 else lap[3]
            self.record.add(guess, corner, "lap")
        return lap
