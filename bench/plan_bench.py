"""Time every planning stage and the peak memory, for the paper case and a 3 km x 3 km field
with 50 no-fly zones at 1 m resolution; and, with ``--command``, the whole ``chaosmission
plan`` command from process start to files written (export, fence fitting, sorties,
metrics and preview included) on the paper case, missions/farm, the 3 km field and square
fields of 0.25 to 16 km² with the 3 km field's density of no-fly zones.

Times are also given as a ratio to one vectorized point-in-polygon pass
(shapely.contains_xy of every cell centre against the free region, measured in the same
run): the floor that any rasterization of the same grid cannot beat, and a figure that
does not depend on the machine's speed. Each case runs in a fresh process so that its peak
RSS is its own.

    python bench/plan_bench.py                  # planning stages, both cases
    python bench/plan_bench.py --case paper
    python bench/plan_bench.py --command        # the whole command, every field (fields
                                                # under 1 M cells: the median of 3 runs)
    python bench/plan_bench.py --command --sizes 0.25,1,4   # fewer scaling fields
    python bench/plan_bench.py --imports        # what the CLI's imports cost
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import shapely

from chaosmission.field.projection import LocalField, LocalFrame
from chaosmission.planning.pipeline import PlanSettings, plan_field

FRAME = LocalFrame(8.55, 47.40)


def paper_case() -> tuple[LocalField, PlanSettings]:
    field = LocalField(FRAME, shapely.box(0, 0, 100, 100), (shapely.box(30, 30, 70, 70),), None)
    return field, PlanSettings(method="paper", seed=1, n1=420, fence_margin_m=0,
                               nofly_margin_m=0, start_xy=(30, 80))


def big_field(zones: int = 50, side_m: float = 3000.0) -> tuple[LocalField, PlanSettings]:
    """3 km x 3 km, 50 zones: rectangles, rotated rectangles and discs, 60 m apart at least
    (``side_m`` and ``zones`` scale it)."""
    rng = np.random.default_rng(2026)
    placed: list[shapely.Polygon] = []
    while len(placed) < zones:
        cx, cy = rng.uniform(150, side_m - 150, 2)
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
    field = LocalField(FRAME, shapely.box(0, 0, side_m, side_m), tuple(placed), (50.0, 50.0))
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


REPO = Path(__file__).resolve().parents[1]
# Zones per km² of the 3 km field, for the scaling fields.
ZONE_DENSITY = 50 / 9.0
# Peak RSS of the command's process and of the largest child it waited for (the preview
# worker or the one computing the score, chaosmission.core.forked), printed at exit. The
# process's own is its VmHWM: Linux carries the parent's resident size at the fork over
# into ru_maxrss across exec, so after the bench's own pass over a large grid every later
# command reported at least that.
LAUNCHER = ("import atexit, re, resource, sys; from pathlib import Path; "
            "atexit.register(lambda: sys.stderr.write('PEAK_RSS_KB %s %d\\n' % (re.search("
            "r'VmHWM:\\s+(\\d+)', Path('/proc/self/status').read_text()).group(1), "
            "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss))); "
            "from chaosmission.cli.main import main; sys.argv[0] = 'chaosmission'; "
            "sys.exit(main())")


def field_file(field: LocalField, path: Path) -> Path:
    """Write a local field as a GeoJSON file the CLI reads (lon/lat, roles)."""
    frame = field.frame
    lon, lat = frame.to_geo(np.array([field.home[0]]), np.array([field.home[1]]))
    features = [{"type": "Feature", "properties": {"role": "geofence"},
                 "geometry": shapely.geometry.mapping(frame.geometry_to_geo(field.geofence))},
                *({"type": "Feature", "properties": {"role": "nofly"},
                   "geometry": shapely.geometry.mapping(frame.geometry_to_geo(zone))}
                  for zone in field.nofly),
                {"type": "Feature", "properties": {"role": "home"},
                 "geometry": {"type": "Point", "coordinates": [float(lon[0]), float(lat[0])]}}]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


def command_cases(sizes: list[float], folder: Path) -> list[tuple[str, Path]]:
    """The fields the whole command runs on, as files."""
    cases = [("paper_case", REPO / "missions" / "paper_case.geojson"),
             ("farm", REPO / "missions" / "farm.geojson")]
    big, _ = big_field()
    cases.append(("3 km x 3 km, 50 zones", field_file(big, folder / "big.geojson")))
    for km2 in sizes:
        side = 1000.0 * km2**0.5
        field, _ = big_field(max(1, round(ZONE_DENSITY * km2)), side)
        cases.append((f"{km2:g} km²", field_file(field, folder / f"square-{km2:g}.geojson")))
    return cases


def pip_pass_s(path: Path) -> tuple[float, int]:
    """One point-in-polygon pass over the grid the CLI plans this field on (its margins
    and PX4's tracking allowance), and the number of cells."""
    from chaosmission.field.projection import project_field
    from chaosmission.field.reader import load_field
    from chaosmission.planning.grid import rasterize
    from chaosmission.planning.pipeline import (
        DEFAULT_FENCE_MARGIN_M,
        DEFAULT_NOFLY_MARGIN_M,
        tracking_allowance,
    )

    field = load_field(str(path))
    local = project_field(field.geofence, field.nofly, field.home)
    allowance = tracking_allowance("px4")
    grid = rasterize(local, 1.0, DEFAULT_FENCE_MARGIN_M + allowance,
                     DEFAULT_NOFLY_MARGIN_M + allowance)
    cu, cv = grid.cell_centres()
    region = grid.free_region
    shapely.prepare(region)
    start = time.perf_counter()
    shapely.contains_xy(region, cu.ravel(), cv.ravel())
    return time.perf_counter() - start, int(grid.free.size)


def _pss_kb(pid: int) -> int:
    """Proportional resident memory of a process and its children now (0 if it has gone):
    a page the children share with the process since the fork counts once in all, not once
    per process as their resident sizes would count it."""
    total = 0
    try:
        rollup = Path(f"/proc/{pid}/smaps_rollup").read_text()
        total += next(int(line.split()[1]) for line in rollup.splitlines()
                      if line.startswith("Pss:"))
        children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except (OSError, StopIteration):
        return total
    return total + sum(_pss_kb(int(child)) for child in children)


def run_command(path: Path, out: Path) -> tuple[float, float, float, float, dict]:
    """Run ``chaosmission plan`` in a fresh process: wall seconds, peak RSS (MB) of the
    process and of its largest child (the preview worker or the score's), the peak of all
    their proportional memory at once (sampled every 10 ms), timings."""
    argv = [sys.executable, "-c", LAUNCHER, "plan", str(path), "--seed", "4",
            "--endurance-min", "60", "--out", str(out)]
    start = time.perf_counter()
    process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    together = 0
    while process.poll() is None:
        together = max(together, _pss_kb(process.pid))
        time.sleep(0.01)
    wall = time.perf_counter() - start
    _, stderr = process.communicate()
    if process.returncode:
        raise RuntimeError(f"chaosmission plan {path} failed: {stderr.strip()}")
    main_kb, child_kb = next(map(int, line.split()[1:]) for line in stderr.splitlines()
                             if line.startswith("PEAK_RSS_KB"))
    timings = json.loads((out / "report.json").read_text())["timings_s"]
    return wall, main_kb / 1024, child_kb / 1024, together / 1024, timings


# Fields under this many cells run the command this many times (a second or two each, where
# the machine's speed moves the most): the median and the range are printed.
SMALL_CELLS = 1_000_000
SMALL_RUNS = 3


def command_main(sizes: list[float]) -> None:
    """The whole command on every field, with the pass measured in the same run."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for name, path in command_cases(sizes, folder):
            pip, cells = pip_pass_s(path)
            runs = sorted((run_command(path, folder / "out")
                           for _ in range(SMALL_RUNS if cells < SMALL_CELLS else 1)),
                          key=lambda run: run[0])
            wall, rss, worker_rss, together, timings = runs[len(runs) // 2]
            spread = (f" (median of {len(runs)}: {runs[0][0]:.2f}-{runs[-1][0]:.2f} s)"
                      if len(runs) > 1 else "")
            stages = "  ".join(f"{k} {v:.2f}" for k, v in sorted(timings.items(),
                                                                    key=lambda kv: -kv[1]))
            print(f"{name}: {cells:,} cells; command {wall:.2f} s{spread} = {wall / pip:.1f} "
                  f"passes of {pip:.3f} s; peak RSS {rss:.0f} MB, largest child "
                  f"{worker_rss:.0f} MB, all at once (PSS) {together:.0f} MB; stages (s): "
                  f"{stages}",
                  flush=True)


def imports_main() -> None:
    """What each heavy import costs, alone, in a fresh interpreter."""
    for what in ("chaosmission.cli.main; chaosmission.cli.main.build_parser()", "numpy", "shapely",
                 "pyproj", "matplotlib.figure",
                 "mavsdk.asyncio", "pymavlink.dialects.v20.common"):
        code = f"import time; t = time.perf_counter(); import {what}; " \
               "print(time.perf_counter() - t)"
        runs = [float(subprocess.run([sys.executable, "-c", code], capture_output=True,
                                     text=True, check=True).stdout) for _ in range(3)]
        print(f"import {what}: {min(runs):.3f} s (best of 3)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=sorted(CASES), action="append")
    parser.add_argument("--json", action="store_true", help="print JSON rows")
    parser.add_argument("--command", action="store_true", help="time the whole command")
    parser.add_argument("--sizes", default="0.25,1,4,9,16",
                        help="km² of the scaling fields for --command")
    parser.add_argument("--imports", action="store_true", help="time the heavy imports")
    args = parser.parse_args()
    if args.command:
        command_main([float(v) for v in args.sizes.split(",") if v])
        return
    if args.imports:
        imports_main()
        return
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
