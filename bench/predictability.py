"""Unpredictability against an observer who knows the algorithm, and the trade-off against
coverage per metre.

The observer knows the method, K, the number of candidates, the field, the coverage so far
and every past waypoint (each seen with 1 m Gaussian error per axis), but not the secret
seed. Before every waypoint it predicts the next one as well as it can:

* paper: it inverts the affine map of the (noisy) current waypoint and steps the map;
* uniform random waypoints: the centre of the rectangle (the geometric median of a
  uniform point);
* guided: chaosmission.planning.predictability's observer, the one a plan's report.json scores
  itself with, here on every waypoint.

The baseline is the best guess of an observer who knows the field and the
sub-region the next waypoint falls in, but not the algorithm: that sub-region's centre
(the geometric median of a uniform point in a rectangle). The figure is the median of the
observer's errors over every waypoint of every seed (transitions, laps and completion
included), divided by the median error of that centre guess: 1 for uniform random
waypoints, 0 when the observer knows the next waypoint. "timed" weighs each waypoint by
the modelled flight time (PX4, 8 m/s) of the leg that reaches it: what an intruder who
watches the clock sees. Printed per phase too, with the phase's share of the waypoints;
entries (the guided method's straight legs into the next sub-region) count as
transitions. The trade-off: more candidates or laps cover faster but are easier to guess.

    python bench/predictability.py            # the square's trade-off curve, 12 seeds
    python bench/predictability.py --quick    # 3 seeds
    python bench/predictability.py --fields   # the issue's fields: square, paper_case,
                                              # farm, lshape, large (3 seeds, sampled),
                                              # random-0..2
    python bench/predictability.py --fields --stealth   # and --stealth low and high there
    python bench/predictability.py --fields --quick --case farm \
        --variant default --variant greedy:accept_share=1   # bench/reach.py's variants

Writes bench/out/predictability.csv (bench/out/predictability_fields.csv with --fields,
bench/out/predictability_variants.csv with --variant).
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
    mission_cases,
    plan,
    random_case,
    square_case,
    variant,
    write_csv,
)

from chaosmission.planning.chaos import iterate  # noqa: E402
from chaosmission.planning.coverage import PaperPolicy, cover  # noqa: E402
from chaosmission.planning.guided import (  # noqa: E402
    ACCEPT_SHARE,
    CORRIDOR_SWATHS,  # noqa: E402
    DEFAULT_CANDIDATES,
    key_from_seed,
)
from chaosmission.planning.pipeline import (  # noqa: E402
    DEFAULT_N1,
    PASS_COVERAGE,
    STEALTH,
)
from chaosmission.planning.predictability import (  # noqa: E402
    CORRIDOR_NOTE_SHARE,
    NOISE_M,
    PHASES,
    ObservedGuided,
    Record,
    corridor_share,
    pooled_score,
)

# missions/large plans about 7 000 waypoints, each guess costs 128 candidate sets: it runs
# this many seeds, and its observer guesses an evenly spread sample of this many to twice
# as many waypoints per seed (chaosmission.planning.predictability.Record).
LARGE_SEEDS = 3
LARGE_SAMPLE = 300
# The PlanSettings fields a variant (bench/common.py variant) may set that observe() hands
# to the guided policy; the others it takes itself, or cannot observe.
GUIDED_OPTIONS = {"k", "perimeter", "accept_share", "lap_min_swaths", "edge_candidates",
                  "corridor_laps"}


class ObservedPaper(PaperPolicy):
    """The paper's policy, with the observer stepping the map from the noisy waypoint."""

    def __init__(self, record: Record, k: float = 8.0) -> None:
        super().__init__(k)
        self.record = record

    def _observed(self, rect, point, phase):
        actual = iterate(rect, point, self.k)
        self.record.add(iterate(rect, tuple(self.record.noisy(point)), self.k), actual, phase)
        return actual

    def step(self, rect, point):
        return self._observed(rect, point, "transition")

    def cover(self, rect, point, n):
        points = []
        for _ in range(n):
            point = self._observed(rect, point, "coverage")
            points.append(point)
        return np.array(points).reshape(-1, 2)


def observe(case, method: str, seed: int, candidates: int = DEFAULT_CANDIDATES,
            stealth: str = "default", until_coverage: float | None = PASS_COVERAGE,
            complete: bool | None = None, loops: int = 1, n1: int = DEFAULT_N1,
            choose_by: str = "seconds", **options) -> tuple[Record, np.ndarray, list[float]]:
    """(the observer's record, the modelled seconds of the leg reaching each of its
    waypoints, lengths to 90/95/99 %) for one method and seed; ``stealth`` one of the
    CLI's levels; ``until_coverage``, ``complete``, ``loops``, ``n1`` and ``choose_by`` as
    in PlanSettings (the default: one complete pass, as the command plans it), so that a
    bench/reach.py variant is observed as it is planned there; ``options`` further
    GuidedPolicy settings (the other PlanSettings fields a variant may set)."""
    unknown = set(options) - GUIDED_OPTIONS
    if unknown:
        raise ValueError(f"the observer cannot vary {', '.join(sorted(unknown))}")
    options = {**STEALTH[stealth], **options}
    base = plan(case, seed=seed, method="paper", n1=10)
    grid, parts = base.grid, base.decomposition
    record = Record(parts, seed + 1000, LARGE_SAMPLE if case.name == "large" else None)
    start = tuple(base.path.uv[0])
    rng = np.random.default_rng(seed)
    if method == "paper":
        path = cover(parts, start, 3000, 1, "cw", rng, ObservedPaper(record))
    elif method == "uniform":
        class ObservedUniform(UniformPolicy):
            def _point(self, rect):
                actual = super()._point(rect)
                record.add(rect.centre, actual, "coverage")
                return actual

        path = cover(parts, start, 3000, 1, "cw", rng, ObservedUniform(rng))
    else:
        # As the pipeline does: guided iterations go to sub-regions with room for a pattern,
        # candidates are scored per modelled second.
        roomy = [r.id for r in parts.subregions
                 if min(r.rect.width, r.rect.height) >= case.swath_m]
        policy = ObservedGuided(record, grid, case.swath_m, key_from_seed(seed + 2**64),
                                candidates, until_coverage=until_coverage,
                                flight_model=base.settings.flight_model
                                if choose_by == "seconds" else None,
                                target=base.reach.grid, **options)
        path = cover(parts, start, n1, loops, "cw", rng, policy,
                     complete=until_coverage is not None if complete is None else complete,
                     targets=roomy or None)
    seconds = base.settings.flight_model.leg_times(path.uv)
    if len(seconds) != len(record.observer):
        raise AssertionError(f"{len(record.observer)} guesses for {len(seconds)} waypoints")
    return record, seconds, lengths_to_levels(base, path.uv)


def label(method: str, options: dict) -> str:
    """A run's name in the table: the method, candidates, acceptance share and stealth."""
    if method != "guided":
        return method
    share = options.get("accept_share", ACCEPT_SHARE)
    rule = "greedy" if share == 1.0 else f"share {share:g}"
    stealth = f", stealth {options['stealth']}" if "stealth" in options else ""
    return f"guided {options['candidates']}, {rule}{stealth}"


# A run: its name in the table, the method and observe()'s options.
Run = tuple[str, str, dict]


def run(method: str, **options) -> Run:
    """A run named by :func:`label`."""
    return label(method, options), method, options


FIELD_RUNS = [run("paper"), run("uniform"), run("guided", candidates=DEFAULT_CANDIDATES)]
STEALTH_RUNS = [run("guided", candidates=DEFAULT_CANDIDATES, stealth=level)
                for level in STEALTH if level != "default"]
RUNS = [run("paper"), run("uniform")] + [
    run("guided", candidates=DEFAULT_CANDIDATES, stealth=level) for level in STEALTH] + [
    run("guided", candidates=m) for m in (1, 2, 3, 6, 8)] + [
    run("guided", candidates=DEFAULT_CANDIDATES, accept_share=a) for a in (0.6, 0.7, 1.0)]


def measure(case, seeds: int, runs: list[Run]) -> list[dict]:
    """Print and return one table row per run on ``case``."""
    rows = []
    corridors = corridor_share(plan(case, seed=0, method="paper", n1=10).decomposition,
                               case.swath_m)
    print(f"\n{case.name}, swath {case.swath_m:g} m, {corridors:.0%} of the free area in "
          f"corridors under {CORRIDOR_SWATHS:g} swaths wide, {seeds} seeds, observer noise "
          f"{NOISE_M:g} m; observer error / error of the sub-region's centre, pooled medians "
          "(phase: ratio/share of waypoints)")
    print(f"  {'method':18} {'all':>5} {'timed':>5} {'coverage':>9} {'transition':>10} "
          f"{'lap':>9} {'completion':>10} {'L90':>5} {'L95':>5} {'L99':>5}")
    for name, method, options in runs:
        start = time.perf_counter()
        records, seconds, lengths = [], [], []
        for seed in range(seeds):
            record, secs, lens = observe(case, method, seed, **options)
            records.append(record)
            seconds.append(secs)
            lengths.append(lens)
        med = np.nanmedian(np.array(lengths), axis=0)
        score = pooled_score(records, seconds)
        r = {"all": score.all, "timed": score.timed, **score.phases,
             **{f"{p}_share": share for p, share in score.shares.items()}}
        rows.append({"case": case.name, "method": name, "seeds": seeds,
                     "corridor_share": corridors, "all": r["all"],
                     "timed": r["timed"], **{k: r[k] for name_ in PHASES
                                             for k in (name_, f"{name_}_share")},
                     "L90": med[0], "L95": med[1], "L99": med[2]})
        phases = " ".join(f"{r[p]:4.2f}/{r[p + '_share']:4.2f}".rjust(w) for p, w in
                          zip(PHASES, (9, 10, 9, 10), strict=True))
        print(f"  {name:18} {r['all']:5.2f} {r['timed']:5.2f} {phases} {med[0]:5.2f} "
              f"{med[1]:5.2f} {med[2]:5.2f}   ({time.perf_counter() - start:.0f} s)",
              flush=True)
    for line in limits(corridors, rows):
        print(f"  {line}")
    return rows


def limits(corridors: float, rows: list[dict]) -> list[str]:
    """What a field's figures cannot reach and why (the bench says so for
    that field): the phases that no choice rule can hide, with their share and score."""
    notes = []
    if corridors >= CORRIDOR_NOTE_SHARE:
        notes.append(f"{corridors:.0%} of the free area is corridors under {CORRIDOR_SWATHS:g} "
                     "swaths wide, swept end to end with nothing to hide in")
    for row in rows:
        if row["method"] not in ("paper", "uniform") and row["lap_share"] > 0:
            notes.append(f"{row['method']}: laps are {row['lap_share']:.0%} of the waypoints "
                         f"and score {row['lap']:.2f} (their corners are known once a lap "
                         "starts); --stealth high flies none (its row, with --stealth, shows "
                         "what that costs in path)")
    return notes


def field_cases(quick: bool) -> list:
    """The issue's fields: the example missions with the default margins, three random
    fields and the square."""
    names = ("paper_case", "farm") if quick else ("paper_case", "farm", "lshape", "large")
    missions = [c for c in mission_cases() if c.name in names]
    return [square_case(), *missions, *(random_case(k) for k in range(1 if quick else 3))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="3 seeds instead of 12 (with --fields: fewer fields)")
    parser.add_argument("--fields", action="store_true",
                        help="the square, missions/paper_case, farm, lshape and large and three "
                             "random fields (the baselines and the default) instead of the "
                             "square's trade-off curve")
    parser.add_argument("--stealth", action="store_true",
                        help="with --fields: also --stealth low and high on every field (what "
                             "each preset costs in coverage per metre there)")
    parser.add_argument("--case", action="append",
                        help="with --fields: only this field (square, paper_case, farm, lshape, "
                             "large, random-0..2; with --quick too)")
    parser.add_argument("--variant", action="append", type=variant,
                        help="observe these guided plans instead of the baselines and presets: "
                             "default, complete, or NAME:key=value,... (PlanSettings fields, "
                             "as bench/reach.py takes them)")
    parser.add_argument("--seeds", type=int, default=None,
                        help=f"seeds per field (missions/large too; else it runs {LARGE_SEEDS})")
    parser.add_argument("--csv", default=None, help="where to write the table")
    args = parser.parse_args()
    name = ("predictability_variants.csv" if args.variant else
            "predictability_fields.csv" if args.fields else "predictability.csv")
    csv_path = args.csv or str(REPO / "bench" / "out" / name)
    seeds = args.seeds or (3 if args.quick else 12)
    if args.variant:
        runs: list[Run] = [(label_, "guided", options) for label_, options in args.variant]
    else:
        runs = FIELD_RUNS + (STEALTH_RUNS if args.stealth else []) if args.fields else RUNS
    if args.fields:
        fields = field_cases(args.quick and not args.case)
        if args.case:
            fields = [c for c in fields if c.name in args.case]
        jobs = [(c, min(seeds, LARGE_SEEDS) if c.name == "large" and not args.seeds else seeds,
                 runs) for c in fields]
    else:
        jobs = [(square_case(), seeds, runs)]
    rows = []
    for case, n, case_runs in jobs:
        rows += measure(case, n, case_runs)
    write_csv(csv_path, rows)


if __name__ == "__main__":
    main()
