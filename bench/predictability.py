"""Unpredictability against an observer who knows the algorithm, and the trade-off against
coverage per metre.

The observer knows the method, K, the number of candidates, the field, the coverage so far
and every past waypoint (each seen with 1 m Gaussian error per axis), but not the secret
seed. Before every waypoint it predicts the next one as well as it can:

* paper: it inverts the affine map of the (noisy) current waypoint and steps the map;
* uniform random waypoints: the centre of the rectangle (the geometric median of a
  uniform point);
* guided: the orbits it has not seen are uniform on the torus to it (their states come
  from a keyed PRF and the one revealed by each waypoint is re-keyed), so it draws many
  candidate sets, applies the exact choice rule with the true coverage (more than it can
  know) and predicts the geometric median of the choices; a perimeter lap's corners it
  knows, except the lap's secret direction.

The figure is its median error divided by the median error of guessing a uniform random
point in the same rectangle: 1 means the observer learns nothing usable, 0 that it knows
the next waypoint. The trade-off: more candidates cover faster but are easier to guess.

    python bench/predictability.py            # square, 5 seeds
    python bench/predictability.py --quick    # 2 seeds

Writes bench/out/predictability.csv.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (  # noqa: E402
    REPO,
    UniformPolicy,
    lengths_to_levels,
    plan,
    square_case,
    write_csv,
)

from chaosmission.chaos import TWO_PI, AffineMap, iterate  # noqa: E402
from chaosmission.coverage import PaperPolicy, cover  # noqa: E402
from chaosmission.guided import (  # noqa: E402
    COMPLETION_DRAWS,
    GuidedPolicy,
    interior,
    key_from_seed,
)

NOISE_M = 1.0
SAMPLES = 64


def geometric_median(points: np.ndarray, iterations: int = 30) -> np.ndarray:
    """Weiszfeld's iteration: the point minimising the sum of distances."""
    guess = points.mean(axis=0)
    for _ in range(iterations):
        d = np.maximum(np.hypot(*(points - guess).T), 1e-9)
        guess = (points / d[:, None]).sum(axis=0) / (1.0 / d).sum()
    return guess


class Record:
    """Observer errors and uniform-guess errors, one per waypoint."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.observer: list[float] = []
        self.uniform: list[float] = []

    def add(self, predicted, actual, rect) -> None:
        guess = (self.rng.uniform(rect.u0, rect.u1), self.rng.uniform(rect.v0, rect.v1))
        self.observer.append(float(np.hypot(*(np.asarray(predicted) - actual))))
        self.uniform.append(float(np.hypot(*(np.asarray(guess) - actual))))

    def noisy(self, point) -> np.ndarray:
        return np.asarray(point) + self.rng.normal(0.0, NOISE_M, 2)

    @property
    def ratio(self) -> float:
        return float(np.median(self.observer) / np.median(self.uniform))


class ObservedPaper(PaperPolicy):
    """The paper's policy, with the observer stepping the map from the noisy waypoint."""

    def __init__(self, record: Record, k: float = 8.0) -> None:
        super().__init__(k)
        self.record = record

    def step(self, rect, point):
        actual = iterate(rect, point, self.k)
        self.record.add(iterate(rect, tuple(self.record.noisy(point)), self.k), actual, rect)
        return actual

    def cover(self, rect, point, n):
        points = []
        for _ in range(n):
            point = self.step(rect, point)
            points.append(point)
        return np.array(points).reshape(-1, 2)


class ObservedGuided(GuidedPolicy):
    """The guided policy, with the observer simulating its choice before each waypoint."""

    def __init__(self, record: Record, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.record = record
        self._context = None

    def _keyed_points(self, rect, margin):
        self._context = (rect, margin)
        return super()._keyed_points(rect, margin)

    def cover(self, rect, point, n):
        self._bar = True
        try:
            return super().cover(rect, point, n)
        finally:
            self._bar = False

    def _take(self, points, score):
        rect, margin = self._context
        predicted = self._predict(rect, margin, getattr(self, "_bar", False))
        self.record.add(predicted, points[int(np.argmax(score))], rect)
        return super()._take(points, score)

    def _predict(self, rect, margin, bar: bool) -> np.ndarray:
        last = self.record.noisy(self.last)
        completion = margin == 0.0
        m = len(self.orbits.states) * (COMPLETION_DRAWS if completion else 1)
        chosen = []
        for _ in range(20):
            states = self.record.rng.uniform(0, TWO_PI, (SAMPLES * m, 2))
            if self.warp:
                states = np.pi * (1.0 - np.cos(states / 2.0))
            target = interior(rect, margin)
            points = np.column_stack(AffineMap.onto(target).from_domain(states[:, 0],
                                                                        states[:, 1]))
            if completion:  # the uncovered cell centre nearest each point
                points = self._nearest_uncovered(rect, points)
            lengths = np.maximum(np.hypot(*(points - last).T), self.min_leg)
            score = (self.raster.gains(tuple(last), points) / lengths).reshape(SAMPLES, m)
            points = points.reshape(SAMPLES, m, 2)
            keep = score.max(axis=1) >= (self.leave_below * self.fresh_rate if bar else -1)
            picks = points[np.arange(SAMPLES), score.argmax(axis=1)][keep]
            chosen.extend(picks)
            if len(chosen) >= SAMPLES:
                break
        return geometric_median(np.array(chosen)) if chosen else np.array(
            [(rect.u0 + rect.u1) / 2, (rect.v0 + rect.v1) / 2])

    def _nearest_uncovered(self, rect, points):
        todo = self._cells(rect)
        j, i = np.nonzero(todo)
        r = self.raster.grid.resolution_m
        centres = np.column_stack([rect.u0 + (i + 0.5) * r, rect.v0 + (j + 0.5) * r])
        if not len(centres):
            return points
        nearest = np.argmin(np.hypot(centres[None, :, 0] - points[:, None, 0],
                                     centres[None, :, 1] - points[:, None, 1]), axis=1)
        return centres[nearest]

    def perimeter(self, rect, point):
        lap = super().perimeter(rect, point)
        for k, corner in enumerate(lap):
            if k == 1 and len(lap) == 5:  # the secret direction: the observer guesses one
                guess = lap[1] if self.record.rng.random() < 0.5 else lap[3]
                self.record.add(guess, corner, rect)
            else:
                self.record.add(corner, corner, rect)
        return lap


def observe(case, method: str, seed: int, candidates: int = 8, **options
            ) -> tuple[float, list[float]]:
    """(observer error ratio, lengths to 90/95/99 %) for one method and seed."""
    record = Record(seed + 1000)
    base = plan(case, seed=seed, method="paper", n1=10)
    grid, parts = base.grid, base.decomposition
    start = tuple(base.path.uv[0])
    rng = np.random.default_rng(seed)
    if method == "paper":
        policy = ObservedPaper(record)
        path = cover(parts, start, 3000, 1, "cw", rng, policy)
    elif method == "uniform":
        class ObservedUniform(UniformPolicy):
            def _point(self, rect):
                actual = super()._point(rect)
                record.add(((rect.u0 + rect.u1) / 2, (rect.v0 + rect.v1) / 2), actual, rect)
                return actual

        path = cover(parts, start, 3000, 1, "cw", rng, ObservedUniform(rng))
    else:
        policy = ObservedGuided(record, grid, case.swath_m, key_from_seed(seed + 2**64),
                                candidates, until_coverage=0.995, **options)
        path = cover(parts, start, 420, 100_000, "cw", rng, policy, complete=True)
    lengths = lengths_to_levels(base, path.uv)
    return record.ratio, lengths


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 seeds instead of 5")
    parser.add_argument("--csv", default=str(REPO / "bench" / "out" / "predictability.csv"))
    args = parser.parse_args()
    case = square_case()
    seeds = 2 if args.quick else 5
    rows = []
    runs = [("paper", 0), ("uniform", 0)] + [("guided", m) for m in (1, 2, 3, 4, 6, 8, 16)]
    print(f"square 100 m x 100 m, swath {case.swath_m:g} m, {seeds} seeds, observer noise "
          f"{NOISE_M:g} m")
    print(f"  {'method':14} {'observer/uniform':>17} {'L90':>7} {'L95':>7} {'L99':>7}")
    for method, m in runs:
        start = time.perf_counter()
        ratios, lengths = [], []
        for seed in range(seeds):
            ratio, lens = observe(case, method, seed, m or 8)
            ratios.append(ratio)
            lengths.append(lens)
        med = np.nanmedian(np.array(lengths), axis=0)
        name = f"guided, {m} cand." if method == "guided" else method
        rows.append({"method": method, "candidates": m or "", "observer_ratio":
                     float(np.median(ratios)), "L90": med[0], "L95": med[1], "L99": med[2]})
        print(f"  {name:14} {np.median(ratios):17.2f} {med[0]:7.2f} {med[1]:7.2f} "
              f"{med[2]:7.2f}   ({time.perf_counter() - start:.0f} s)")
    write_csv(args.csv, rows)


if __name__ == "__main__":
    main()
