"""``chaosmission fly --sim``: the demo. Upload a sortie to the mock vehicle, fly it, measure it.

The figures printed at the end come from what the vehicle itself reported
(GLOBAL_POSITION_INT and its heartbeats, :mod:`chaosmission.vehicle.flight`), not from the plan, so
they show what a patrol really achieves once a vehicle flies it: the flown time from arming
to disarming against the flight model's estimate, the track's closest approach to the fence
and the no-fly zones against the margins, and the coverage flown against the planned one.
The flown track is also checked against the sortie's own geofence. Arming a real aircraft
from a demo command would be reckless, so ``fly`` only runs against the simulator.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from chaosmission.cli.options import (
    add_link_options,
    add_mission_options,
    add_plan_options,
    readiness_from,
)
from chaosmission.cli.printing import sayer, summary_line, upload_with_bar
from chaosmission.cli.target import Capacity, resolve_sortie, vehicle_link
from chaosmission.core.errors import FlightFailed, PlanningError, SafetyViolation
from chaosmission.field.projection import LocalFrame, project_field
from chaosmission.mission.exports import sortie_name
from chaosmission.mission.qgc_plan import read_plan
from chaosmission.mission.sortie_geojson import sortie_path
from chaosmission.planning.grid import Grid, rasterize, reachable
from chaosmission.planning.metrics import flown_cells
from chaosmission.planning.pipeline import Plan
from chaosmission.planning.reach import field_reach
from chaosmission.planning.safety import bundle_fence_shapes
from chaosmission.vehicle.link import LinkSettings
from chaosmission.vehicle.parameter_check import preflight
from chaosmission.vehicle.sortie import Sortie, check_safe, plan_report, sortie_files

if TYPE_CHECKING:  # mavsdk is loaded only when a flight starts
    from chaosmission.vehicle.flight import FlightRecord
    from chaosmission.vehicle.transfer import UploadReport

DEFAULT_TIME_FACTOR = 20.0
#: Fixed allowance for link set-up and a slow landing in the flight bound (simulated s).
FLIGHT_ALLOWANCE_S = 120.0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``fly`` sub-command."""
    parser = sub.add_parser(
        "fly",
        help="demo: upload a sortie to the mock vehicle, fly it and measure the coverage",
        description="Upload and verify a sortie on the built-in mock vehicle, arm it, fly "
        "the mission and compare the coverage actually flown with the planned coverage.",
    )
    add_link_options(parser)
    parser.add_argument(
        "--sim", action="store_true", required=True,
        help="fly the built-in mock vehicle (required: fly never arms a real aircraft)",
    )  # fmt: skip
    parser.add_argument(
        "--time-factor", type=float, default=DEFAULT_TIME_FACTOR, metavar="F",
        help=f"run the mock clock F times faster than real time (default {DEFAULT_TIME_FACTOR:g})",
    )  # fmt: skip
    add_plan_options(parser)
    add_mission_options(parser)
    parser.set_defaults(run=run, connection=None)


def run(args: argparse.Namespace) -> int:
    """Resolve, gate, upload, fly; print the verified upload and the coverage flown."""
    if not args.time_factor > 0:
        raise FlightFailed(f"--time-factor must be positive, not {args.time_factor}")
    say = sayer(args.quiet)
    readiness_from(args)  # refuse contradictory vehicle options before any planning
    sortie = resolve_sortie(args, say)
    check_safe(sortie)
    bar = not args.quiet and sys.stderr.isatty()
    with vehicle_link(args, sortie.bundle, say, time_factor=args.time_factor) as (settings, cap):
        sortie, report, track = asyncio.run(_upload_and_fly(sortie, settings, cap, args, bar))
    print(summary_line(sortie, report))
    breach = track.outside_fence(sortie.bundle)
    if breach is not None:
        raise SafetyViolation(
            f"{sortie.path}: the flown track left the geofence at lat {breach[0]:.7f}, "
            f"lon {breach[1]:.7f}"
        )
    print(flight_line(sortie, track))
    print(coverage_line(sortie, track))
    return 0


def flight_line(sortie: Sortie, track: FlightRecord) -> str:
    """The flown time against the estimate, and the closest approaches against the margins."""
    estimate = sortie.flight_time().total_s
    fence, nofly = track.clearances_m(sortie.bundle)
    margins = _margins(sortie)
    parts = [f"flew {track.flown_s / 60:.1f} min from arming to disarming (estimate "
             f"{estimate / 60:.1f} min, flown/estimate {track.flown_s / estimate:.2f})",
             f"closest to the fence {fence:.1f} m" + margins[0]]
    if math.isfinite(nofly):
        parts.append(f"to a no-fly zone {nofly:.1f} m" + margins[1])
    return "; ".join(parts)


def _margins(sortie: Sortie) -> tuple[str, str]:
    """" (margin 5 m)" texts from the plan folder's report, or nothing."""
    report = plan_report(sortie) or {}
    try:
        return (f" (margin {float(report['fence_margin_m']):g} m)",
                f" (margin {float(report['nofly_margin_m']):g} m)")
    except (ValueError, KeyError, TypeError):
        return "", ""


async def _upload_and_fly(
    sortie: Sortie,
    settings: LinkSettings,
    capacity: Capacity,
    args: argparse.Namespace,
    bar: bool,
) -> tuple[Sortie, UploadReport, FlightRecord]:
    from chaosmission.vehicle.flight import fly_sortie
    from chaosmission.vehicle.readiness import ready_sortie
    from chaosmission.vehicle.session import open_vehicle

    say = sayer(args.quiet)
    async with open_vehicle(settings) as vehicle:
        sortie = await ready_sortie(vehicle, sortie, readiness_from(args), say)
        await preflight(vehicle, sortie, say, skip=args.no_param_check,
                        set_params=args.set_params, endurance_min=args.endurance_min)
        report = await upload_with_bar(vehicle, sortie, capacity, args.quiet)
        say("arming and starting the mission")
        limit_s = flight_limit_s(sortie, args.time_factor)
        track = await fly_sortie(vehicle, sortie.bundle.firmware, limit_s, bar)
    return sortie, report, track


def flight_limit_s(sortie: Sortie, time_factor: float) -> float:
    """Bound the flight's wall-clock time generously: twice the flight model's estimate."""
    estimate = sortie.flight_time().total_s
    return (FLIGHT_ALLOWANCE_S + 2.0 * estimate) / time_factor + 10.0


@dataclass(frozen=True)
class CoverageBasis:
    """What the coverage flown is measured on: the plan's cells of what the camera can reach
    (R) and its local frame, its swath, what the sortie was planned to add and the coverage
    after it, the planned tracks of the sorties before it (lon, lat arrays each), which
    sortie of how many it is, and how the cells were obtained."""

    grid: Grid
    frame: LocalFrame
    swath_m: float
    planned: float
    planned_after: float
    earlier: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    of_sortie: str = ""
    source: str = ""


def coverage_line(sortie: Sortie, track: FlightRecord) -> str:
    """What the flight saw of R, what it added to the sorties before it (as planned), and
    the coverage after it, each against the plan's figure, when the plan is known."""
    basis = coverage_basis(sortie)
    if isinstance(basis, str):
        return f"flew {len(track.lat)} reported positions; {basis}"
    seen = flown_cells(basis.grid, basis.frame, basis.swath_m, track.lon, track.lat)
    before = np.zeros_like(seen)
    for lon, lat in basis.earlier:
        before |= flown_cells(basis.grid, basis.frame, basis.swath_m, lon, lat)
    reach = basis.grid.free.sum()
    line = (f"coverage flown{basis.of_sortie}: saw {seen.sum() / reach:.1%} of what the camera "
            "can reach")
    if basis.earlier:
        line += (f", added {(seen & ~before).sum() / reach:.1%} (planned {basis.planned:.1%}), "
                 f"{(seen | before).sum() / reach:.1%} seen after it with the sorties before it "
                 f"as planned (planned {basis.planned_after:.1%})")
    else:
        line += f" (planned {basis.planned:.1%})"
    line += f"; from {len(track.lat)} reported positions at swath {basis.swath_m:g} m"
    return line + basis.source


def coverage_basis(sortie: Sortie) -> CoverageBasis | str:
    """The plan's cells when this run planned the field; for a plan folder, the cells
    rebuilt from the sortie's own fence with report.json's frame, grid and margins (the
    fence is what the plan was made for, after any fit to the vehicle's storage); else
    why the coverage cannot be measured. The flight has happened by then, so a report.json
    that cannot be used is named in the line, never raised."""
    report_path = sortie.path.parent / "report.json"
    if not report_path.is_file():
        if sortie.plan is not None:
            return _plan_basis(sortie.plan, sortie.plan.metrics.coverage_fraction)
        return ("the planned coverage is known only for a plan folder (with its report.json) "
                "or a field file")
    try:
        report = json.loads(report_path.read_text())
    except (OSError, ValueError):
        return f"{report_path} cannot be read, so the planned coverage is not known"
    try:
        if not isinstance(report, dict):
            raise ValueError("it is not a JSON object")
        return _basis(sortie, report)
    except (KeyError, TypeError, ValueError, PlanningError) as exc:
        reason = f"no {exc.args[0]!r}" if isinstance(exc, KeyError) else str(exc)
        return (f"{report_path} does not describe the plan ({reason}), so the planned "
                "coverage is not known")


def _basis(sortie: Sortie, report: dict) -> CoverageBasis:
    """The plan's cells (this run's, or rebuilt for a plan folder) and what report.json
    says the sortie adds."""
    planned, planned_after, number, count = planned_coverage(sortie, report)
    earlier = _earlier_tracks(sortie, number)
    of_sortie = "" if count <= 1 else f" by sortie {number} of {count}"
    if sortie.plan is not None:
        return _plan_basis(sortie.plan, planned, planned_after, earlier, of_sortie)
    frame = report["frame"]
    lon0, lat0 = _number(frame["lon0"]), _number(frame["lat0"])
    if not (-180.0 <= lon0 <= 180.0 and -90.0 <= lat0 <= 90.0):
        raise ValueError(f"frame centre ({lon0}, {lat0}) is not a lon/lat position")
    # The gate has checked this fence before the flight, so its shapes are cached.
    local = project_field(*bundle_fence_shapes(tuple(sortie.bundle.fence)), None,
                          LocalFrame(lon0, lat0))
    allowance = _number(report.get("tracking_allowance_m", 0.0))
    fence_margin, nofly_margin = _number(report["fence_margin_m"]), _number(
        report["nofly_margin_m"])
    swath = _number(report["swath_m"], positive=True)
    grid = reachable(rasterize(local, _number(report["resolution_m"], positive=True),
                               fence_margin + allowance, nofly_margin + allowance,
                               _number(report["grid_angle_deg"]))).grid
    lost = _number(report["free_area_m2"], positive=True) - grid.free_area_m2
    if report.get("reach") is not None:  # coverage counts what the camera can reach
        grid = field_reach(local, grid, swath, fence_margin, nofly_margin).grid
    source = "" if lost == 0 else (
        f" (measured on cells rebuilt from the sortie's fence, which hold {abs(lost):.0f} m2 "
        f"{'less' if lost > 0 else 'more'} free area than the plan's)")
    return CoverageBasis(grid, local.frame, swath, planned, planned_after, earlier, of_sortie,
                         source)


def _plan_basis(plan: Plan, planned: float, planned_after: float | None = None,
                earlier: tuple[tuple[np.ndarray, np.ndarray], ...] = (),
                of_sortie: str = "") -> CoverageBasis:
    """The cells of a plan this run made itself."""
    return CoverageBasis(plan.coverage_grid, plan.local.frame, plan.settings.swath_m, planned,
                         planned if planned_after is None else planned_after, earlier,
                         of_sortie)


def _earlier_tracks(sortie: Sortie, number: int) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """The planned tracks (lon, lat) of the plan folder's sorties before sortie ``number``."""
    if number <= 1:
        return ()
    files = sortie_files(sortie.path.parent)
    tracks = []
    for earlier in range(1, number):
        if earlier not in files:
            raise ValueError(f"its sortie {earlier} has no {sortie_name(earlier)}.plan")
        lat, lon = np.array(sortie_path(read_plan(files[earlier]))).T
        tracks.append((lon, lat))
    return tuple(tracks)


def _number(value: object, positive: bool = False) -> float:
    """A finite float from report.json (positive if asked), else ValueError."""
    number = float(value)  # type: ignore[arg-type]
    if not math.isfinite(number) or (positive and number <= 0):
        raise ValueError(f"{value!r} is not a {'positive ' if positive else ''}finite number")
    return number


def planned_coverage(sortie: Sortie, report: dict) -> tuple[float, float, int, int]:
    """What the sortie was planned to add, the coverage after it, its number in the plan
    (found by file name, so a sortie file given on its own counts too) and the plan's
    number of sorties. With one sortie, both figures are the plan's coverage."""
    sorties = report.get("sorties") or []
    if len(sorties) <= 1:
        whole = _number(report["coverage_fraction"])
        return whole, whole, 1, 1
    for number, entry in enumerate(sorties, start=1):
        if not isinstance(entry, dict):
            raise ValueError(f"its sortie {number} is not a JSON object")
        if entry.get("file") == sortie.path.stem:
            return (_number(entry["coverage_added"]), _number(entry["coverage_after"]), number,
                    len(sorties))
    raise ValueError(f"none of its {len(sorties)} sorties is {sortie.path.stem}")
