"""Unpredictability against an observer who knows the algorithm, and the trade-off against
coverage per metre.

The observer knows the method, K, the number of candidates, the field, the coverage so far
and every past waypoint (each seen with 1 m Gaussian error per axis), but not the secret
seed. Before every waypoint it predicts the next one as well as it can:

* paper: it inverts the affine map of the (noisy) current waypoint and steps the map;
* uniform random waypoints: the centre of the rectangle (the geometric median of a
  uniform point);
* guided: the orbits it has not seen are uniform on the torus to it (their states come
  from a keyed PRF and the one revealed by each waypoint is re-keyed), so it runs the
  policy's own choice rule from its noisy view of the current point with the true
  coverage (more than it can know) on many candidate sets of its own: first the greedy
  choices, whose geometric median stands in for the planner's estimate of the observer's
  guess, then the rule's choices away from that, and predicts their geometric median
  (approximately: its own 64-set estimate stands in for the planner's 16-set one, and
  pooled draws of an orbit count as independent states).
  A perimeter lap's corners it knows, except the lap's secret direction.

The figure is the median of its errors over every waypoint of every seed, divided by the
median error of guessing a uniform random point in the same rectangle: 1 means the
observer learns nothing usable, 0 that it knows the next waypoint. No waypoint
distribution scores much above 0.85 against a centre guess (uniform points score 0.78;
points crowded towards the corners, up to about 0.89). Printed per phase too. The
trade-off: more candidates cover faster but are easier to guess.

    python bench/predictability.py            # square, 12 seeds
    python bench/predictability.py --quick    # 3 seeds
    python bench/predictability.py --fields   # paper_case, farm, random-0

Writes bench/out/predictability.csv (bench/out/predictability_fields.csv with --fields).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (  # noqa: E402
    REPO,
    UniformPolicy,
    lengths_to_levels,
    mission_cases,
    plan,
    random_case,
    square_case,
    write_csv,
)

from chaosmission.chaos import iterate  # noqa: E402
from chaosmission.coverage import PaperPolicy, cover  # noqa: E402
from chaosmission.guided import (  # noqa: E402
    ACCEPT_SHARE,
    DEFAULT_CANDIDATES,
    GuidedPolicy,
    key_from_seed,
)

NOISE_M = 1.0
SAMPLES = 64


class Record:
    """Observer errors and uniform-guess errors, one per waypoint, with its phase."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.observer: list[float] = []
        self.uniform: list[float] = []
        self.centre: list[float] = []
        self.phase: list[str] = []

    def add(self, predicted, actual, rect, phase: str) -> None:
        guess = (self.rng.uniform(rect.u0, rect.u1), self.rng.uniform(rect.v0, rect.v1))
        self.observer.append(float(np.hypot(*(np.asarray(predicted) - actual))))
        self.uniform.append(float(np.hypot(*(np.asarray(guess) - actual))))
        self.centre.append(float(np.hypot(*(np.asarray(rect.centre) - actual))))
        self.phase.append(phase)

    def noisy(self, point) -> np.ndarray:
        return np.asarray(point) + self.rng.normal(0.0, NOISE_M, 2)


def ratios(records: list[Record]) -> dict[str, float]:
    """Median observer error / median uniform-guess error, pooled over the records: over
    every waypoint ("all") and per phase; and over every waypoint against the error of
    always guessing the rectangle's centre ("vs_centre", the best guess of an observer who
    knows only the sub-region: 1 for uniform random waypoints)."""
    observer = np.concatenate([r.observer for r in records])
    uniform = np.concatenate([r.uniform for r in records])
    centre = np.concatenate([r.centre for r in records])
    phase = np.concatenate([r.phase for r in records])
    out = {"all": float(np.median(observer) / np.median(uniform)),
           "vs_centre": float(np.median(observer) / np.median(centre))}
    for name in ("coverage", "transition", "lap", "completion"):
        mine = phase == name
        out[name] = float(np.median(observer[mine]) / np.median(uniform[mine])) if (
            mine.any()) else math.nan
        out[f"{name}_share"] = float(mine.mean())
    return out


class ObservedPaper(PaperPolicy):
    """The paper's policy, with the observer stepping the map from the noisy waypoint."""

    def __init__(self, record: Record, k: float = 8.0) -> None:
        super().__init__(k)
        self.record = record

    def _observed(self, rect, point, phase):
        actual = iterate(rect, point, self.k)
        self.record.add(iterate(rect, tuple(self.record.noisy(point)), self.k), actual, rect,
                        phase)
        return actual

    def step(self, rect, point):
        return self._observed(rect, point, "transition")

    def cover(self, rect, point, n):
        points = []
        for _ in range(n):
            point = self._observed(rect, point, "coverage")
            points.append(point)
        return np.array(points).reshape(-1, 2)


class ObservedGuided(GuidedPolicy):
    """The guided policy, with the observer running its choice rule before each waypoint."""

    def __init__(self, record: Record, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.record = record
        self._phase = "coverage"

    def cover(self, rect, point, n):
        self._phase = "coverage"
        return super().cover(rect, point, n)

    def step(self, rect, point):
        self._phase = "transition"
        return super().step(rect, point)

    def complete(self, region, point):
        self._phase = "completion"
        return super().complete(region, point)

    def _take(self, draw, points, score):
        rng = self.record.rng
        last = tuple(self.record.noisy(self.last))
        predicted = self.guess(draw, last, rng, SAMPLES,
                               away_from=self.guess(draw, last, rng, SAMPLES))
        actual = super()._take(draw, points, score)
        self.record.add(predicted, np.asarray(actual), draw.rect, self._phase)
        return actual

    def perimeter(self, rect, point):
        lap = super().perimeter(rect, point)
        for k, corner in enumerate(lap):
            guess = corner
            if k == 1 and len(lap) == 5:  # the secret direction: the observer guesses one
                guess = lap[1] if self.record.rng.random() < 0.5 else lap[3]
            self.record.add(guess, corner, rect, "lap")
        return lap


def observe(case, method: str, seed: int, candidates: int = DEFAULT_CANDIDATES, **options
            ) -> tuple[Record, list[float]]:
    """(the observer's record, lengths to 90/95/99 %) for one method and seed."""
    record = Record(seed + 1000)
    base = plan(case, seed=seed, method="paper", n1=10)
    grid, parts = base.grid, base.decomposition
    start = tuple(base.path.uv[0])
    # As the pipeline does: guided iterations go to sub-regions with room for a pattern.
    roomy = [r.id for r in parts.subregions if min(r.rect.width, r.rect.height) >= case.swath_m]
    rng = np.random.default_rng(seed)
    if method == "paper":
        path = cover(parts, start, 3000, 1, "cw", rng, ObservedPaper(record))
    elif method == "uniform":
        class ObservedUniform(UniformPolicy):
            def _point(self, rect):
                actual = super()._point(rect)
                record.add(rect.centre, actual, rect, "coverage")
                return actual

        path = cover(parts, start, 3000, 1, "cw", rng, ObservedUniform(rng))
    else:
        policy = ObservedGuided(record, grid, case.swath_m, key_from_seed(seed + 2**64),
                                candidates, until_coverage=0.995, **options)
        path = cover(parts, start, 420, 100_000, "cw", rng, policy, complete=True,
                     targets=roomy or None)
    return record, lengths_to_levels(base, path.uv)


FIELD_RUNS = [("paper", {}), ("uniform", {}),
              ("guided", {"candidates": DEFAULT_CANDIDATES, "accept_share": 1.0}),
              ("guided", {"candidates": DEFAULT_CANDIDATES})]
RUNS = [("paper", {}), ("uniform", {})] + [
    ("guided", {"candidates": m, "accept_share": 1.0}) for m in (1, 4, 8)] + [
    ("guided", {"candidates": m}) for m in (1, 2, 3, 4, 6, 8, 16)] + [
    ("guided", {"candidates": DEFAULT_CANDIDATES, "accept_share": a}) for a in (0.6, 0.7, 0.9)]


def label(method: str, options: dict) -> str:
    """A run's name in the table: the method, candidates and acceptance share."""
    if method != "guided":
        return method
    share = options.get("accept_share", ACCEPT_SHARE)
    rule = "greedy" if share == 1.0 else f"share {share:g}"
    return f"guided {options['candidates']}, {rule}"


def measure(case, seeds: int, runs) -> list[dict]:
    """Print and return one table row per run on ``case``."""
    rows = []
    print(f"\n{case.name}, swath {case.swath_m:g} m, {seeds} seeds, observer noise "
          f"{NOISE_M:g} m; observer error / uniform-guess error, pooled medians")
    print(f"  {'method':22} {'all':>5} {'centre':>6} {'cover':>6} {'trans':>6} {'lap':>5} "
          f"{'compl':>6} {'compl%':>7} {'L90':>6} {'L95':>6} {'L99':>6}")
    for method, options in runs:
        start = time.perf_counter()
        records, lengths = [], []
        for seed in range(seeds):
            record, lens = observe(case, method, seed, **options)
            records.append(record)
            lengths.append(lens)
        med = np.nanmedian(np.array(lengths), axis=0)
        r = ratios(records)
        name = label(method, options)
        rows.append({"case": case.name, "method": name, "observer_ratio": r["all"],
                     "observer_vs_centre": r["vs_centre"], "coverage": r["coverage"],
                     "transition": r["transition"], "lap": r["lap"],
                     "completion": r["completion"],
                     "completion_waypoint_share": r["completion_share"],
                     "L90": med[0], "L95": med[1], "L99": med[2]})
        print(f"  {name:22} {r['all']:5.2f} {r['vs_centre']:6.2f} {r['coverage']:6.2f} "
              f"{r['transition']:6.2f} {r['lap']:5.2f} {r['completion']:6.2f} "
              f"{100 * r['completion_share']:6.0f}% {med[0]:6.2f} {med[1]:6.2f} {med[2]:6.2f}"
              f"   ({time.perf_counter() - start:.0f} s)", flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 seeds instead of 12")
    parser.add_argument("--fields", action="store_true",
                        help="missions/paper_case, missions/farm and random-0 (3 seeds, the "
                             "baselines, greed and the default) instead of the square")
    parser.add_argument("--csv", default=None, help="where to write the table")
    args = parser.parse_args()
    name = "predictability_fields.csv" if args.fields else "predictability.csv"
    csv_path = args.csv or str(REPO / "bench" / "out" / name)
    if args.fields:
        cases = [c for c in mission_cases() if c.name in ("paper_case", "farm")]
        jobs = [(c, 3, FIELD_RUNS) for c in cases + [random_case(0)]]
    else:
        jobs = [(square_case(), 3 if args.quick else 12, RUNS)]
    rows = []
    for case, seeds, runs in jobs:
        rows += measure(case, seeds, runs)
    write_csv(csv_path, rows)


if __name__ == "__main__":
    main()
