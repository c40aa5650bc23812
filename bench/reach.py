"""Coverage you can trust: what the camera sees of the field, and how long it takes, for a
plan's sorties against a survey's.

Per field (chaosmission.planning.reach): W, the free field (fence minus no-fly zones, no margins);
the flyable area (W shrunk by the margins plus the tracking allowance); R, the cells of W
within half a swath of the flyable area (the most any plan with these settings can see).
Coverage is the share of R within half a swath of the flown track, every sortie's legs
included (take-off and landing at home, the transits out and back); beside it the share
of W and of W inside the margins.

The yardstick is a survey, as QGroundControl plans one: parallel lines over the flyable
area one swath apart, at the angle (whole degrees) that needs the fewest line segments,
then one lap of each ring of the flyable area's boundary (so that it reaches R's edge),
joined by straight lines (not safety-checked), cut greedily into sorties of the plan's
endurance, each with take-off, a straight transit from and to the plan's home and a
landing, timed by the same flight model as the plan's sorties (chaosmission.flight_model).
Times are flight minutes from the first take-off until the level is first reached, every
earlier sortie counted whole (take-off to landing); the time between sorties (a battery
change) is not counted.

Fields: every example in missions/ and three random 300 m x 200 m fields with four
rotated rectangular no-fly zones each (bench/common.py random_case, seeds 0, 1, 2; home
at the free cell nearest (20, 20) m with PX4's margins), the CLI's defaults (PX4 and
ArduPilot flight models and tracking allowances, 5 m / 10 m margins, 10 m swath, 20 min
endurance).

    python bench/reach.py                      # farm, lshape, paper_case, random-0..2
    python bench/reach.py --case large         # one field (missions/large takes minutes)
    python bench/reach.py --seeds 3 --complete # medians over seeds; also --complete
    python bench/reach.py --firmware px4       # one firmware
    python bench/reach.py --variant greedy:accept_share=1   # a PlanSettings variant (a
                                               # complete pass unless it says otherwise)

Writes bench/out/reach.csv.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import shapely

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (  # noqa: E402
    REPO,
    Case,
    mission_cases,
    random_case,
    variant,
    write_csv,
)

from chaosmission.mission.build import MissionSettings  # noqa: E402
from chaosmission.mission.sorties import SortieLimits, plan_sorties  # noqa: E402
from chaosmission.planning.flight_model import FlightModel  # noqa: E402
from chaosmission.planning.grid import rasterize, reachable  # noqa: E402
from chaosmission.planning.metrics import first_cover_leg  # noqa: E402
from chaosmission.planning.pipeline import (  # noqa: E402
    Plan,
    PlanSettings,
    plan_field,
    tracking_allowance,
)
from chaosmission.planning.reach import Reach, _used_parts, field_reach  # noqa: E402

LEVELS = (0.90, 0.99)
ALTITUDE_M = 40.0
ENDURANCE_MIN = 20.0
# The lap of the flyable area's boundary follows its rings simplified to this tolerance
# (the margins' arcs are polygons of many short chords; a survey tool would not fly each).
LAP_SIMPLIFY_M = 0.5


def field_reach_of(plan: Plan) -> Reach:
    """The plan's W, R and W inside the margins."""
    s = plan.settings
    return field_reach(plan.local, plan.grid, s.swath_m, s.fence_margin_m, s.nofly_margin_m)


# -- the survey ------------------------------------------------------------------------


def _rotate(geometry, degrees: float):
    return shapely.affinity.rotate(geometry, degrees, origin=(0.0, 0.0))


def survey_lines(flyable, swath_m: float, angle_deg: float) -> list[list[tuple]]:
    """The survey's lines at ``angle_deg``: per line (one swath apart, the first half a
    swath in from the area's edge), its segments inside the area, in order along it."""
    turned = _rotate(flyable, -angle_deg)
    umin, vmin, umax, vmax = turned.bounds
    lines = []
    for v in np.arange(vmin + swath_m / 2.0, vmax, swath_m):
        cut = shapely.LineString([(umin - 1, v), (umax + 1, v)]).intersection(turned)
        pieces = [p for p in shapely.get_parts(cut) if p.geom_type == "LineString"
                  and p.length > 0]
        segs = sorted((min(p.coords[0][0], p.coords[-1][0]), max(p.coords[0][0],
                                                                   p.coords[-1][0]))
                       for p in pieces)
        lines.append([((a, v), (b, v)) for a, b in segs])
    return lines


def best_angle(flyable, swath_m: float) -> float:
    """The angle (whole degrees in [0, 180)) whose lines need the fewest segments (ties:
    the fewest lines, then the smallest angle)."""
    best = None
    for angle in range(180):
        lines = survey_lines(flyable, swath_m, angle)
        key = (sum(len(segs) for segs in lines), len(lines), angle)
        best = key if best is None or key < best else best
    return float(best[2])


def survey_path(flyable, swath_m: float, home: tuple[float, float]) -> np.ndarray:
    """The survey's waypoints (grid frame): boustrophedon lines at the best angle, then a
    lap of every ring of the flyable area's boundary, nearest ring first."""
    angle = best_angle(flyable, swath_m)
    points: list[tuple[float, float]] = []
    for k, segs in enumerate(survey_lines(flyable, swath_m, angle)):
        order = segs if k % 2 == 0 else [(b, a) for a, b in reversed(segs)]
        for a, b in order:
            points.extend([a, b])
    lines = np.array(points).reshape(-1, 2)
    if len(lines):
        c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
        lines = np.column_stack([lines[:, 0] * c - lines[:, 1] * s,
                                 lines[:, 0] * s + lines[:, 1] * c])
    rings = []
    for part in shapely.get_parts(flyable.simplify(LAP_SIMPLIFY_M)):
        rings.append(np.asarray(part.exterior.coords)[:-1])
        rings.extend(np.asarray(hole.coords)[:-1] for hole in part.interiors)
    path = [lines] if len(lines) else []
    here = lines[-1] if len(lines) else np.asarray(home, float)
    while rings:
        gaps = [np.hypot(*(r - here).T).min() for r in rings]
        ring = rings.pop(int(np.argmin(gaps)))
        start = int(np.argmin(np.hypot(*(ring - here).T)))
        lap = np.roll(ring, -start, axis=0)
        lap = np.vstack([lap, lap[:1]])
        path.append(lap)
        here = lap[-1]
    return np.vstack(path)


def survey_sorties(path: np.ndarray, home: tuple[float, float], model: FlightModel,
                   endurance_min: float = ENDURANCE_MIN) -> list[np.ndarray]:
    """The survey cut into sorties (home, straight transit, a run of the path, straight
    transit, home), each the longest run from where the last one stopped that fits the
    endurance with take-off and landing; the next sortie starts again at the last point
    of the one before (the leg after it is flown by the next)."""
    home_pt = np.asarray(home, float)[None]
    limit = endurance_min * 60.0

    def fits(a: int, b: int) -> bool:
        poly = np.vstack([home_pt, path[a:b + 1], home_pt])
        return model.sortie_time(poly, ALTITUDE_M, "land").total_s <= limit

    sorties, start = [], 0
    while start < len(path) - 1 or not sorties:
        lo, hi = start, len(path) - 1
        if not fits(start, min(start + 1, hi)):
            raise ValueError("a survey leg does not fit one sortie")
        while lo < hi:  # the largest end that fits
            mid = (lo + hi + 1) // 2
            if fits(start, mid):
                lo = mid
            else:
                hi = mid - 1
        sorties.append(np.vstack([home_pt, path[start:lo + 1], home_pt]))
        if lo >= len(path) - 1:
            break
        start = lo
    return sorties


# -- coverage over time ----------------------------------------------------------------


def timeline(sorties: list[np.ndarray], model: FlightModel, ends: list[str] | None = None
             ) -> tuple[np.ndarray, np.ndarray, float]:
    """The sorties' polylines joined into one (a zero-length leg at home between two),
    the flight time (s) at the end of each of its legs, and the total flight time."""
    uv, times, clock = [], [], 0.0
    for k, poly in enumerate(sorties):
        end = ends[k] if ends else "land"
        t = model.sortie_time(poly, ALTITUDE_M, end)
        legs = model.sortie_legs(poly, end)
        if end == "rtl":  # the last leg is the RTL's: climb, return, landing
            legs = np.append(legs, t.landing_s)
        leg_end = clock + t.takeoff_s + np.cumsum(legs)
        if uv:
            times.append([clock])  # the zero-length join at home
        uv.append(poly)
        times.append(leg_end)
        clock += t.total_s
    return np.vstack(uv), np.concatenate(times), clock


def coverage_in_time(reach: Reach, swath_m: float, uv: np.ndarray, leg_end_s: np.ndarray
                     ) -> dict:
    """Shares of R, W and W inside the margins the track covers, and the minutes at which
    it first covers each level of R."""
    on_field = replace(reach.grid, free=reach.field)
    first = first_cover_leg(on_field, uv, swath_m)
    covered = first >= 0
    r_share, w_share, in_share = reach.shares(covered)
    firsts = np.sort(first[reach.reach & covered])
    n = int(reach.reach.sum())
    out = {"cov_R": r_share, "cov_W": w_share, "cov_inside": in_share}
    for level in LEVELS:
        need = math.ceil(level * n)
        out[f"T{round(level * 100)}_min"] = (float(leg_end_s[firsts[need - 1]]) / 60.0
                                             if 0 < need <= len(firsts) else math.nan)
    return out


def plan_figures(plan: Plan, reach: Reach, firmware: str) -> dict:
    """A plan's sorties, as the CLI writes them: coverage and times."""
    patrol = plan_sorties(plan, SortieLimits(endurance_min=ENDURANCE_MIN),
                          MissionSettings(ALTITUDE_M, plan.settings.speed_m_s, "land", firmware))
    model = FlightModel(firmware, plan.settings.speed_m_s)
    uv, leg_end, total = timeline([s.uv for s in patrol.sorties], model,
                                  [s.end_used for s in patrol.sorties])
    figures = coverage_in_time(reach, plan.settings.swath_m, uv, leg_end)
    return {**figures, "sorties": len(patrol.sorties), "flight_min": total / 60.0,
            "km": patrol.total_length_m / 1000.0, "waypoints": plan.metrics.waypoints,
            "reported": plan.metrics.coverage_fraction}


def survey_figures(plan: Plan, reach: Reach, firmware: str) -> dict:
    """The survey yardstick over the plan's flyable area, from the plan's home."""
    home = _home(plan)
    model = FlightModel(firmware, plan.settings.speed_m_s)
    path = survey_path(_used_parts(plan.grid), plan.settings.swath_m, home)
    sorties = survey_sorties(path, home, model)
    uv, leg_end, total = timeline(sorties, model)
    figures = coverage_in_time(reach, plan.settings.swath_m, uv, leg_end)
    return {**figures, "sorties": len(sorties), "flight_min": total / 60.0,
            "km": float(sum(np.hypot(*np.diff(s, axis=0).T).sum() for s in sorties)) / 1000,
            "waypoints": len(path), "reported": math.nan, "plan_s": math.nan}


def _home(plan: Plan) -> tuple[float, float]:
    """The plan's home in the grid frame (the path's start when the field has none), as
    the sorties take it."""
    if plan.local.home is not None:
        u, v = plan.grid.to_grid_frame(*plan.local.home)
        return float(u), float(v)
    return float(plan.path.uv[0, 0]), float(plan.path.uv[0, 1])


# -- the bench -------------------------------------------------------------------------


def cases(names: list[str] | None) -> list[Case]:
    """The example missions and the three random fields (missions/large only when named)."""
    everything = [*mission_cases(), *(random_fields(k) for k in range(3))]
    if names:
        return [c for c in everything if c.name in names]
    return [c for c in everything if c.name != "large"]


def random_fields(seed: int) -> Case:
    """bench/common.py's random field ``seed`` with home at the centre of the free cell
    nearest its corner (20, 20) m once the largest margins (PX4's: 8 m from the fence, 13
    m from a no-fly zone) are kept, in the piece of free area the planner keeps: the
    corner itself can lie within them."""
    case = random_case(seed)
    local = case.field
    grid = reachable(rasterize(local, 1.0, case.margins[0] + 3.0, case.margins[1] + 3.0)).grid
    u, v = grid.cell_centres()
    x, y = grid.to_local(u[grid.free], v[grid.free])
    k = int(np.argmin(np.hypot(x - 20.0, y - 20.0)))
    return replace(case, field=replace(local, home=(float(x[k]), float(y[k]))))


def measure_case(case: Case, firmware: str, seeds: list[int], variants: list[tuple[str, dict]]
                 ) -> list[dict]:
    """Rows for the survey and each plan variant, medians over seeds."""
    rows = []
    per: dict[str, list[dict]] = {"survey": []}
    reach = None
    for name, options in variants:
        per[name] = []
        for seed in seeds:
            settings = PlanSettings(swath_m=case.swath_m, fence_margin_m=case.margins[0],
                                    nofly_margin_m=case.margins[1], firmware=firmware,
                                    tracking_allowance_m=tracking_allowance(firmware),
                                    seed=seed, score_predictability=False,
                                    **options)
            start = time.perf_counter()
            planned = plan_field(case.field, settings)
            plan_s = time.perf_counter() - start
            if reach is None:
                reach = field_reach_of(planned)
                per["survey"].append(survey_figures(planned, reach, firmware))
            per[name].append({**plan_figures(planned, reach, firmware), "plan_s": plan_s})
    survey = per["survey"][0]
    for name, runs in per.items():
        keys = [k for k in runs[0] if isinstance(runs[0][k], (int, float))]
        med = {k: _median([r[k] for r in runs]) for k in keys}
        row = {"case": case.name, "firmware": firmware, "method": name, "seeds": len(runs),
               "R_of_W": reach.reach_share, "W_m2": reach.field_area_m2, **med}
        for level in LEVELS:
            key = f"T{round(level * 100)}_min"
            row[f"{key[:-4]}_ratio"] = med[key] / survey[key]
        rows.append(row)
    return rows


def _median(values: list[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return float(np.median(finite)) if finite else math.nan


def fmt(x: float, spec: str) -> str:
    return "-" if isinstance(x, float) and math.isnan(x) else format(x, spec)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", action="append", help="field name (farm, large, random-0..)")
    parser.add_argument("--firmware", action="append", choices=["px4", "ardupilot"])
    parser.add_argument("--seeds", type=int, default=1, help="seeds 5, 6, ... (default 1)")
    parser.add_argument("--complete", action="store_true", help="also plan with --complete")
    parser.add_argument("--variant", action="append", type=variant,
                        help="default, complete, or NAME:key=value,... (PlanSettings fields)")
    parser.add_argument("--csv", default=str(REPO / "bench" / "out" / "reach.csv"))
    args = parser.parse_args()
    seeds = list(range(5, 5 + args.seeds))
    variants = args.variant or [variant("default")]
    if args.complete:
        variants.append(variant("complete"))
    rows = []
    print(f"{'field':11} {'fw':9} {'method':9} {'R/W':>6} {'cov R':>6} {'cov W':>6} "
          f"{'inside':>6} {'rep.':>6} {'T90':>6} {'T99':>6} {'x90':>5} {'x99':>5} "
          f"{'flight':>6} {'sorties':>7} {'plan s':>6}")
    for case in cases(args.case):
        for firmware in args.firmware or ["px4", "ardupilot"]:
            for r in measure_case(case, firmware, seeds, variants):
                rows.append(r)
                print(f"{r['case']:11} {firmware:9} {r['method']:9} {r['R_of_W']:6.1%} "
                      f"{r['cov_R']:6.1%} {r['cov_W']:6.1%} {r['cov_inside']:6.1%} "
                      f"{fmt(r['reported'], '6.1%'):>6} {fmt(r['T90_min'], '6.1f'):>6} "
                      f"{fmt(r['T99_min'], '6.1f'):>6} {fmt(r['T90_ratio'], '5.2f'):>5} "
                      f"{fmt(r['T99_ratio'], '5.2f'):>5} {r['flight_min']:6.1f} "
                      f"{r['sorties']:7.0f} {fmt(r.get('plan_s', math.nan), '6.1f'):>6}",
                      flush=True)
    write_csv(args.csv, rows)


if __name__ == "__main__":
    main()
