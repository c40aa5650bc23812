"""``chaosmission fly --sim``: the demo. Upload a sortie to the mock vehicle, fly it, measure it.

The coverage printed at the end comes from the positions the vehicle itself reported
(GLOBAL_POSITION_INT through MAVSDK telemetry), not from the plan, so it shows what a
patrol really achieves once a vehicle flies it; the planned coverage is printed beside it.
The flown track is also checked against the sortie's own geofence. Arming a real aircraft
from a demo command would be reckless, so ``fly`` only runs against the simulator.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import sys
from dataclasses import dataclass

import numpy as np
import shapely
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.mission_raw import MissionRawError
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from tqdm import tqdm

from chaosmission.commands.plan import add_plan_options
from chaosmission.commands.upload import (
    Capacity,
    Sortie,
    add_link_options,
    check_safe,
    resolve_sortie,
    sayer,
    summary_line,
    upload_with_bar,
    vehicle_link,
)
from chaosmission.errors import FlightFailed, LinkLost, PlanningError, SafetyViolation
from chaosmission.exports import add_mission_options
from chaosmission.fence import fence_polygons
from chaosmission.grid import Grid, rasterize
from chaosmission.items import MissionBundle
from chaosmission.metrics import flown_coverage
from chaosmission.mission import mission_positions
from chaosmission.pipeline import Plan
from chaosmission.projection import LocalFrame, project_field
from chaosmission.safety import bundle_fence_shapes
from chaosmission.upload import (
    LinkSettings,
    UploadReport,
    VehicleSession,
    open_vehicle,
)

DEFAULT_TIME_FACTOR = 20.0
#: Slowest ground speed assumed when bounding how long a flight may take (m/s).
SLOWEST_SPEED_M_S = 2.0
#: Fixed allowance for take-off, landing and link set-up in the flight bound (simulated s).
FLIGHT_ALLOWANCE_S = 120.0
POSITION_RATE_HZ = 10.0


@dataclass(frozen=True)
class FlownTrack:
    """The positions the vehicle reported during the flight, in order."""

    lat: np.ndarray
    lon: np.ndarray

    def outside_fence(self, bundle: MissionBundle) -> tuple[float, float] | None:
        """Return the first (lat, lon) outside the inclusion fence or inside a no-fly zone."""
        inclusions, exclusions = fence_polygons(bundle.fence)
        if not inclusions and not exclusions:
            return None
        points = shapely.points(self.lon, self.lat)
        allowed = shapely.union_all(inclusions) if inclusions else None
        bad = np.zeros(len(points), dtype=bool)
        if allowed is not None:
            bad |= ~shapely.covers(allowed, points)
        for zone in exclusions:
            bad |= shapely.within(points, zone)
        if not bad.any():
            return None
        first = int(np.flatnonzero(bad)[0])
        return float(self.lat[first]), float(self.lon[first])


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
    sortie = resolve_sortie(args, say)
    check_safe(sortie)
    bar = not args.quiet and sys.stderr.isatty()
    with vehicle_link(args, sortie.bundle, say, time_factor=args.time_factor) as (settings, cap):
        report, track = asyncio.run(_upload_and_fly(sortie, settings, cap, args, bar))
    print(summary_line(sortie, report))
    breach = track.outside_fence(sortie.bundle)
    if breach is not None:
        raise SafetyViolation(
            f"{sortie.path}: the flown track left the geofence at lat {breach[0]:.7f}, "
            f"lon {breach[1]:.7f}"
        )
    print(coverage_line(sortie, track))
    return 0


async def _upload_and_fly(
    sortie: Sortie,
    settings: LinkSettings,
    capacity: Capacity,
    args: argparse.Namespace,
    bar: bool,
) -> tuple[UploadReport, FlownTrack]:
    async with open_vehicle(settings) as vehicle:
        report = await upload_with_bar(vehicle, sortie, capacity, args.quiet)
        sayer(args.quiet)("arming and starting the mission")
        limit_s = flight_limit_s(sortie.bundle, args.time_factor)
        track = await fly_mission(vehicle, limit_s, bar)
    return report, track


def flight_limit_s(bundle: MissionBundle, time_factor: float) -> float:
    """Bound the flight's wall-clock time generously from the mission's length."""
    positions = np.array((bundle.home[:2], *mission_positions(bundle.mission), bundle.home[:2]))
    lat = np.radians(positions[:, 0])
    dlat = np.diff(lat)
    dlon = np.diff(np.radians(positions[:, 1])) * np.cos(lat[:-1])
    length_m = float(np.sum(np.hypot(dlat, dlon))) * 6_371_000.0
    return (FLIGHT_ALLOWANCE_S + length_m / SLOWEST_SPEED_M_S) / time_factor + 10.0


async def fly_mission(vehicle: VehicleSession, limit_s: float, bar: bool) -> FlownTrack:
    """Arm, start the mission and record positions until its last item is reached."""
    telemetry = TelemetryAsync(vehicle.system)
    action = ActionAsync(vehicle.system)
    lat: list[float] = []
    lon: list[float] = []
    recorder = asyncio.create_task(_record(telemetry, lat, lon))
    try:
        with contextlib.suppress(Exception):
            await telemetry.set_rate_position(POSITION_RATE_HZ)
        await _start(vehicle, action)
        await _follow(vehicle, limit_s, bar)
    finally:
        recorder.cancel()
        await asyncio.gather(recorder, return_exceptions=True)
        telemetry.destroy()
        action.destroy()
    if not lat:
        raise FlightFailed(f"the vehicle at {vehicle.settings.url} reported no positions")
    return FlownTrack(np.array(lat), np.array(lon))


async def _record(telemetry: TelemetryAsync, lat: list[float], lon: list[float]) -> None:
    async for position in telemetry.subscribe_position():
        if math.isfinite(position.latitude_deg) and math.isfinite(position.longitude_deg):
            lat.append(position.latitude_deg)
            lon.append(position.longitude_deg)


async def _start(vehicle: VehicleSession, action: ActionAsync) -> None:
    url = vehicle.settings.url
    try:
        await action.arm()
    except ActionError as exc:
        raise FlightFailed(f"the vehicle at {url} refused to arm: {exc.result.name}") from None
    try:
        await vehicle.mission_raw.start_mission()
    except MissionRawError as exc:
        raise FlightFailed(
            f"the vehicle at {url} did not start the mission: {exc.result.name}"
        ) from None


async def _follow(vehicle: VehicleSession, limit_s: float, bar: bool) -> None:
    """Wait for the last mission item, failing on a lost link or after ``limit_s``."""
    progress = asyncio.create_task(_mission_done(vehicle, bar))
    link = asyncio.create_task(_link_lost(vehicle))
    try:
        done, _pending = await asyncio.wait({progress, link}, timeout=limit_s,
                                            return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in (progress, link):
            task.cancel()
        await asyncio.gather(progress, link, return_exceptions=True)
    if not done:
        raise FlightFailed(
            f"the mission on {vehicle.settings.url} did not finish within {limit_s:.0f} s"
        )
    next(iter(done)).result()


async def _mission_done(vehicle: VehicleSession, bar: bool) -> None:
    with tqdm(desc="flying mission", unit="item", file=sys.stderr, disable=not bar) as shown:
        async for progress in vehicle.mission_raw.subscribe_mission_progress():
            if progress.total > 0:
                shown.total = progress.total
                shown.update(max(0, progress.current - shown.n))
                if progress.current >= progress.total:
                    return


async def _link_lost(vehicle: VehicleSession) -> None:
    assert vehicle.watch is not None
    while True:
        silence = await vehicle.watch.heartbeat_silence()
        if silence is not None:
            raise LinkLost(
                f"lost the link to the vehicle at {vehicle.settings.url} during the flight "
                f"(no heartbeat for {silence:.1f} s)"
            )


@dataclass(frozen=True)
class CoverageBasis:
    """What the coverage flown is measured on: the plan's free cells and local frame, its
    swath, the coverage the sortie was planned to add (and which sortie of how many it
    is), and how the cells were obtained."""

    grid: Grid
    frame: LocalFrame
    swath_m: float
    planned: float
    of_sortie: str = ""
    source: str = ""


def coverage_line(sortie: Sortie, track: FlownTrack) -> str:
    """Compare the coverage flown with the planned one, when the plan is known."""
    basis = coverage_basis(sortie)
    if isinstance(basis, str):
        return f"flew {len(track.lat)} reported positions; {basis}"
    flown = flown_coverage(basis.grid, basis.frame, basis.swath_m, track.lon, track.lat)
    return (
        f"coverage flown {flown:.1%} (from {len(track.lat)} reported positions) vs planned "
        f"{basis.planned:.1%}{basis.of_sortie} at swath {basis.swath_m:g} m{basis.source}"
    )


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
    planned, of_sortie = planned_coverage(sortie, report)
    if sortie.plan is not None:
        return _plan_basis(sortie.plan, planned, of_sortie)
    frame = report["frame"]
    lon0, lat0 = _number(frame["lon0"]), _number(frame["lat0"])
    if not (-180.0 <= lon0 <= 180.0 and -90.0 <= lat0 <= 90.0):
        raise ValueError(f"frame centre ({lon0}, {lat0}) is not a lon/lat position")
    # The gate has checked this fence before the flight, so its shapes are cached.
    local = project_field(*bundle_fence_shapes(tuple(sortie.bundle.fence)), None,
                          LocalFrame(lon0, lat0))
    grid = rasterize(local, _number(report["resolution_m"], positive=True),
                     _number(report["fence_margin_m"]), _number(report["nofly_margin_m"]),
                     _number(report["grid_angle_deg"]))
    lost = _number(report["free_area_m2"], positive=True) - grid.free_area_m2
    source = "" if lost == 0 else (
        f" (measured on cells rebuilt from the sortie's fence, which hold {abs(lost):.0f} m2 "
        f"{'less' if lost > 0 else 'more'} free area than the plan's)")
    return CoverageBasis(grid, local.frame, _number(report["swath_m"], positive=True),
                         planned, of_sortie, source)


def _plan_basis(plan: Plan, planned: float, of_sortie: str = "") -> CoverageBasis:
    """The cells of a plan this run made itself."""
    return CoverageBasis(plan.grid, plan.local.frame, plan.settings.swath_m, planned,
                         of_sortie)


def _number(value: object, positive: bool = False) -> float:
    """A finite float from report.json (positive if asked), else ValueError."""
    number = float(value)  # type: ignore[arg-type]
    if not math.isfinite(number) or (positive and number <= 0):
        raise ValueError(f"{value!r} is not a {'positive ' if positive else ''}finite number")
    return number


def planned_coverage(sortie: Sortie, report: dict) -> tuple[float, str]:
    """The coverage the sortie was planned to add, and which sortie of how many it is.

    With several sorties, report.json says what each one adds (found by file name, so a
    sortie file given on its own counts too); the flown figure of a later sortie can
    exceed it, as it also counts ground covered before. With one, it is the plan's.
    """
    sorties = report.get("sorties") or []
    if len(sorties) <= 1:
        return _number(report["coverage_fraction"]), ""
    for number, entry in enumerate(sorties, start=1):
        if not isinstance(entry, dict):
            raise ValueError(f"its sortie {number} is not a JSON object")
        if entry.get("file") == sortie.path.stem:
            return _number(entry["coverage_added"]), f" for sortie {number} of {len(sorties)}"
    raise ValueError(f"none of its {len(sorties)} sorties is {sortie.path.stem}")
