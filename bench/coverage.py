"""Coverage per metre and per flight second: the path length and the flight time needed for
90/95/99 % coverage, for the lawnmower, random straight lines (Koopman's formula), the
paper's method, uniform random waypoints and the default (guided) method, side by side.

Lengths are multiples of the lawnmower ideal A / w; times are multiples of A / (w V), that
ideal flown at the cruise speed V without a single corner. Times come from the default
firmware's flight model (PX4, 8 m/s; chaosmission.planning.flight_model), which counts every
corner. Both count everything a drone flies: transitions, perimeter laps, the completion
phase and the safe leg home from where the level is reached. ``guided`` is the default
method, whose candidates are scored by new coverage per modelled second; ``guided/m`` the
same method scoring them per metre, as it did before. Medians over seeds.

    python bench/coverage.py                 # square (20 seeds), missions/ and random fields
    python bench/coverage.py --quick         # fewer seeds
    python bench/coverage.py --case square   # one case

Writes bench/out/coverage.csv.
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
    LEVELS,
    REPO,
    Case,
    koopman,
    lawnmower_path,
    lengths_to_levels,
    mission_cases,
    plan,
    random_case,
    square_case,
    times_to_levels,
    uniform_path,
    write_csv,
)

from chaosmission.planning.coverage import COMPLETION  # noqa: E402
from chaosmission.planning.metrics import cumulative_length, leg_lengths  # noqa: E402

# The paper's and the uniform baseline's paths are cut at this many lawnmower lengths (fewer
# on fields over LARGE_M2, where a long baseline path costs minutes to measure); a level
# they do not reach by then is printed as not reached.
BASELINE_IDEALS = 32
LARGE_BASELINE_IDEALS = 12
LARGE_M2 = 500_000
MAX_WAYPOINTS = 30_000


def baseline_n1(case: Case, seed: int) -> tuple[int, float]:
    """N1 and the cut length (m) giving the paper's method its baseline path length."""
    probe = plan(case, method="paper", decomposition="paper", n1=200, seed=seed)
    ideals = LARGE_BASELINE_IDEALS if probe.metrics.free_area_m2 > LARGE_M2 else BASELINE_IDEALS
    cut = ideals * probe.metrics.free_area_m2 / case.swath_m
    per_waypoint = probe.metrics.path_length_m / probe.metrics.waypoints
    wanted = cut / per_waypoint
    return int(min(max(wanted, 2 * len(probe.decomposition.subregions)), MAX_WAYPOINTS)), cut


def cut_at(uv: np.ndarray, length: float) -> np.ndarray:
    """The path's waypoints up to the one where its length first exceeds ``length``."""
    ends = cumulative_length(uv)
    return uv[: int(np.searchsorted(ends, length)) + 1]


METHODS = ("lawnmower", "paper", "uniform", "guided", "guided/m")


def measure_case(case: Case, seeds: int) -> list[dict]:
    """Median lengths and times to each level for every method on one case."""
    lengths: dict[str, list[list[float]]] = {m: [] for m in METHODS}
    times: dict[str, list[list[float]]] = {m: [] for m in METHODS}
    completion: list[float] = []

    def add(method: str, planned, uv: np.ndarray, routed: bool = True) -> None:
        lengths[method].append(lengths_to_levels(planned, uv, routed=routed))
        times[method].append(times_to_levels(planned, uv, routed=routed))

    for seed in range(seeds):
        n1, cut = baseline_n1(case, seed)
        paper = plan(case, method="paper", decomposition="paper", n1=n1, seed=seed)
        add("paper", paper, cut_at(paper.path.uv, cut))
        add("uniform", paper, cut_at(uniform_path(paper, n1, seed), cut))
        if seed == 0:
            add("lawnmower", paper, lawnmower_path(paper), routed=False)
        for method, choose_by in (("guided", "seconds"), ("guided/m", "metres")):
            guided = plan(case, seed=seed, until_coverage=0.995, choose_by=choose_by)
            add(method, guided, guided.path.uv)
            if method == "guided":
                legs = leg_lengths(guided.path.uv)
                completion.append(float(legs[guided.path.kind[1:] == COMPLETION].sum()
                                        / legs.sum()))
    koopman_row = {f"L{round(lv * 100)}": koopman(lv) for lv in LEVELS}
    rows = [{"case": case.name, "method": "koopman", "seeds": 0, **koopman_row,
             **{f"T{round(lv * 100)}": math.nan for lv in LEVELS}, "completion_share": ""}]
    for method in METHODS:
        row = {"case": case.name, "method": method, "seeds": len(lengths[method])}
        for prefix, values in (("L", lengths[method]), ("T", times[method])):
            median = np.nanmedian(np.array(values), axis=0) if values else [math.nan] * 3
            row.update({f"{prefix}{round(lv * 100)}": float(m)
                        for lv, m in zip(LEVELS, median, strict=True)})
        row["completion_share"] = float(np.median(completion)) if method == "guided" else ""
        rows.append(row)
    return rows


def cases(names: list[str] | None, quick: bool) -> list[tuple[Case, int]]:
    """The cases to run with their seed counts."""
    chosen = [(square_case(), 5 if quick else 20)]
    chosen += [(c, 2 if quick else 5) for c in mission_cases()]
    chosen += [(random_case(s), 2 if quick else 5) for s in range(3)]
    return [(c, n) for c, n in chosen if not names or c.name in names]


def fmt(value) -> str:
    """A table cell: lengths as multiples, nan as 'not reached'."""
    if value == "":
        return ""
    return "-" if math.isnan(value) else f"{value:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", action="append", help="case name (square, farm, random-0..)")
    parser.add_argument("--quick", action="store_true", help="fewer seeds")
    parser.add_argument("--csv", default=str(REPO / "bench" / "out" / "coverage.csv"))
    args = parser.parse_args()
    rows: list[dict] = []
    for case, seeds in cases(args.case, args.quick):
        start = time.perf_counter()
        case_rows = measure_case(case, seeds)
        rows += case_rows
        print(f"\n{case.name} (swath {case.swath_m:g} m, {seeds} seeds, "
              f"{time.perf_counter() - start:.0f} s): length / (A/w) and flight time / "
              "(A/(w V)) to reach")
        print(f"  {'method':10} {'L90':>8} {'L95':>8} {'L99':>8}   {'T90':>8} {'T95':>8} "
              f"{'T99':>8}  completion share")
        for r in case_rows:
            print(f"  {r['method']:10} {fmt(r['L90']):>8} {fmt(r['L95']):>8} "
                  f"{fmt(r['L99']):>8}   {fmt(r['T90']):>8} {fmt(r['T95']):>8} "
                  f"{fmt(r['T99']):>8}  {fmt(r['completion_share'])}")
    write_csv(args.csv, rows)


if __name__ == "__main__":
    main()
