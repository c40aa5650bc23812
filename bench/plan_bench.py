"""Time every planning stage and the peak memory, for the paper case and a 3 km x 3 km field
with 50 no-fly zones at 1 m resolution.

Planning time is also given as a ratio to one vectorized point-in-polygon pass
(shapely.contains_xy of every cell centre against the free region): the floor that any
rasterization of the same grid cannot beat, and a figure that does not depend on the
machine's speed. Each case runs in a fresh process so that its peak RSS is its own.

    python bench/plan_bench.py            # both cases
    python bench/plan_bench.py --case paper
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import resource
import time

import numpy as np
import shapely

from chaosmission.pipeline import PlanSettings, plan_field
from chaosmission.projection import LocalField, LocalFrame

FRAME = LocalFrame(8.55, 47.40)


def paper_case() -> tuple[LocalField, PlanSettings]:
    field = LocalField(FRAME, shapely.box(0, 0, 100, 100), (shapely.box(30, 30, 70, 70),), None)
    return field, PlanSettings(method="paper", seed=1, n1=420, fence_margin_m=0,
                               nofly_margin_m=0, start_xy=(30, 80))


def big_field(zones: int = 50) -> tuple[LocalField, PlanSettings]:
    """3 km x 3 km, 50 zones: rectangles, rotated rectangles and discs, 60 m apart at least."""
    rng = np.random.default_rng(2026)
    placed: list[shapely.Polygon] = []
    while len(placed) < zones:
        cx, cy = rng.uniform(150, 2850, 2)
        size = rng.uniform(15, 60)
        kind = len(placed) % 3
        if kind == 0:
            zone = shapely.box(cx - size, cy - size / 2, cx + size, cy + size / 2)
        elif kind == 1:
            zone = shapely.affinity.rotate(shapely.box(cx - size, cy - size / 3, cx + size,
                                                       cy + size / 3), rng.uniform(0, 180))
        else:
            zone = shapely.Point(cx, cy).buffer(size / 2)
        if all(zone.distance(other) > 60 for other in placed):
            placed.append(zone)
    field = LocalField(FRAME, shapely.box(0, 0, 3000, 3000), tuple(placed), (50.0, 50.0))
    return field, PlanSettings(seed=1, n1=4200, resolution_m=1.0)


CASES = {"paper": paper_case, "big": big_field}


def point_in_polygon_pass(plan) -> float:
    """Seconds for one shapely.contains_xy over every cell centre of the plan's grid."""
    cu, cv = plan.grid.cell_centres()
    region = plan.grid.free_region
    shapely.prepare(region)
    start = time.perf_counter()
    shapely.contains_xy(region, cu.ravel(), cv.ravel())
    return time.perf_counter() - start


def run_case(name: str, queue) -> None:
    field, settings = CASES[name]()
    base_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    plan = plan_field(field, settings)
    total = time.perf_counter() - start
    pip = point_in_polygon_pass(plan)
    queue.put({
        "case": name,
        "cells": int(plan.grid.free.size),
        "subregions": len(plan.decomposition.subregions),
        "waypoints": plan.metrics.waypoints,
        "stages_s": plan.timings_s,
        "total_s": total,
        "pip_pass_s": pip,
        "plan_over_pip": total / pip,
        "rasterize_over_pip": plan.timings_s["rasterize"] / pip,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "rss_growth_mb": (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base_rss) / 1024,
        "coverage_fraction": plan.metrics.coverage_fraction,
    })


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=sorted(CASES), action="append")
    parser.add_argument("--json", action="store_true", help="print JSON rows")
    args = parser.parse_args()
    ctx = multiprocessing.get_context("spawn")
    for name in args.case or ["paper", "big"]:
        queue = ctx.Queue()
        proc = ctx.Process(target=run_case, args=(name, queue))
        proc.start()
        row = queue.get()
        proc.join()
        if args.json:
            print(json.dumps(row))
            continue
        stages = "  ".join(f"{k} {v:.3f}" for k, v in row["stages_s"].items())
        print(f"{name}: {row['cells']} cells, {row['subregions']} sub-regions, "
              f"{row['waypoints']} waypoints, coverage {row['coverage_fraction']:.3f}")
        print(f"  stages (s): {stages}")
        print(f"  total {row['total_s']:.2f} s; one point-in-polygon pass "
              f"{row['pip_pass_s']:.3f} s; plan / pass = {row['plan_over_pip']:.1f}, "
              f"rasterize / pass = {row['rasterize_over_pip']:.1f}; peak RSS "
              f"{row['peak_rss_mb']:.0f} MB (+{row['rss_growth_mb']:.0f} MB while planning)")


if __name__ == "__main__":
    main()
