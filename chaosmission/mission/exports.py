"""From a plan to the files a vehicle and its operator use: one set per sortie.

``chaosmission plan`` calls :func:`fit_field_for_vehicle` before planning, so the path is
planned against the very fence the vehicle will enforce, then passes the writers of its
:class:`Exporter` (built from the options by :func:`chaosmission.cli.options.exporter_from`)
to the plan folder. The writers share it, which splits the plan into sorties once (every
sortie through the safety gate, legs home included) and writes, for every sortie N (also
when there is only one):

* ``sortie-NN.plan`` (QGroundControl, MAVSDK), ``sortie-NN.waypoints`` (QGC WPL 110,
  Mission Planner), ``sortie-NN.geojson`` (the flown track, for GIS tools);
* ``preview.png`` for the whole patrol;
* report.json: the plan's report (:func:`chaosmission.mission.outputs.report`) with the
  ``sorties``, ``patrol``, ``mission_items``, ``mission`` and ``fence_fit`` sections added.

A sortie's bundle is its mission items, the (fitted) geofence with every no-fly zone as
fence items, and home as the one rally point. All files go to the plan folder's staging
directory, so a failure anywhere leaves no partial folder behind.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry

from chaosmission.core.atomic import atomic_write_bytes
from chaosmission.core.errors import PlanningError, SafetyViolation
from chaosmission.core.items import MissionBundle, MissionItem
from chaosmission.field.fence import (
    fence_item_count,
    fence_items,
    fit_fence,
    free_area,
    local_area,
    rally_items,
)
from chaosmission.field.projection import LocalFrame, frame_centred_on
from chaosmission.field.reader import Field, load_field
from chaosmission.mission.build import MissionSettings, build_mission
from chaosmission.mission.outputs import finite_or_none, report, write_json
from chaosmission.mission.preflight import SortieNeeds, parameters_report, sortie_needs
from chaosmission.mission.preview_worker import PreviewWorker
from chaosmission.mission.qgc_plan import write_plan
from chaosmission.mission.sortie_geojson import write_sortie_geojson
from chaosmission.mission.sorties import (
    Patrol,
    Sortie,
    SortieLimits,
    flight_model,
    plan_sorties,
)
from chaosmission.mission.waypoints_file import write_waypoints
from chaosmission.planning.coverage import CoveragePath
from chaosmission.planning.pipeline import Plan, PlanSettings
from chaosmission.planning.safety import check_bundle

Writer = Callable[[Plan, Path], None]

FORMATS = ("plan", "waypoints", "geojson", "png")
DEFAULT_MAX_FENCE_ITEMS = 64  # PX4's default fence vertex storage (see fence.fit_fence)


class ExportError(PlanningError):
    """A mission option that parses but cannot be exported."""


@dataclass(frozen=True)
class FieldFit:
    """The field fitted to the vehicle's fence storage, and what fitting it cost.

    ``vertices_*`` count fence items; ``nofly_zones_*`` the separate no-fly zones inside the
    fence (before: after overlapping ones are joined; after: after close ones are merged to
    fit); ``free_area_lost_m2`` is the flyable area given up, in the field's local frame.
    """

    field: Field
    vertices_before: int
    vertices_after: int
    nofly_zones_before: int
    nofly_zones_after: int
    free_area_lost_m2: float


# How far the free area lost to merging alone must exceed the best fit's loss before the
# merges stop (m²): far above the areas' rounding, far below a cell.
MERGE_LOSS_TOLERANCE_M2 = 1e-3


def fit_field_for_vehicle(field: Field, max_fence_items: int | None,
                          settings: PlanSettings | None = None) -> tuple[Field, FieldFit]:
    """The field with its fence simplified (only made stricter) to fit the vehicle's storage.

    Call it before planning, so that the path respects the fence the vehicle enforces.
    Every polygon takes at least 3 items, so many no-fly zones leave few items for their
    outlines, and :func:`~chaosmission.field.fence.fit_fence` must then cut them down to
    triangles that give up much of the field. So zones are also merged, pair by pair (the
    pair whose joint convex hull adds the least area first, never over home, never closing
    the last passage between parts of the free area with the margins of ``settings``),
    and of every number of zones that can fit, the one losing the least free area in total
    (merging plus simplifying) is kept: the merges stop once merging alone loses more than
    the best so far, since simplifying only loses more and every further merge adds to the
    loss. A field that already fits is returned unchanged.
    """
    limit = DEFAULT_MAX_FENCE_ITEMS if max_fence_items is None else max_fence_items
    if limit < 6:
        raise ExportError(f"--max-fence-items {limit}: the geofence and one no-fly zone "
                          "need at least 6")
    before = fence_item_count(field)
    zones = separate_zones(field)
    if before <= limit:
        return field, FieldFit(field, before, before, len(zones), len(zones), 0.0)
    frame = frame_centred_on(field.geofence)
    margins = _Margins(field, frame, settings or PlanSettings())
    free_m2 = _free_area_m2(field, frame)
    best: FieldFit | None = None
    for merged in merge_sequence(field, zones, frame, margins.pieces):
        if 3 * (len(merged) + 1) > limit:
            continue
        # Holes are among the zones (separate_zones), so the fence keeps only its outline.
        candidate = replace(field, geofence=Polygon(field.geofence.exterior), nofly=tuple(merged))
        if best is not None and (free_m2 - _free_area_m2(candidate, frame)
                                 > best.free_area_lost_m2 + MERGE_LOSS_TOLERANCE_M2):
            # Simplifying only loses more, and each further merge loses more again.
            break
        fitted = fit_fence(candidate, limit)
        lost = max(free_m2 - _free_area_m2(fitted.field, frame), 0.0)
        if margins.pieces_of(fitted.field) > margins.allowed or (
                best and lost >= best.free_area_lost_m2):
            continue
        best = FieldFit(fitted.field, before, fitted.vertices_after, len(zones), len(merged),
                        lost)
    if best is None:
        raise ExportError(f"{field.source}: the fence ({before} items, {len(zones)} separate "
                          f"no-fly zones) cannot be fitted into {limit} items without covering "
                          "home or closing a passage; raise --max-fence-items")
    return best.field, best


def load_fitted_field(path: str | os.PathLike[str], max_fence_items: int | None,
                      settings: PlanSettings, check: Callable[[Field], None] | None = None
                      ) -> tuple[Field, Field, FieldFit, dict[str, float]]:
    """Load a field file and fit it to the vehicle: (the field as given, the fitted field,
    the fit, how long each step took in s). ``check(field)`` runs between the two, so that
    a field that cannot be planned is refused before the fit's work."""
    start = time.perf_counter()
    field = load_field(path)
    if check is not None:
        check(field)
    loaded = time.perf_counter()
    fitted, fit = fit_field_for_vehicle(field, max_fence_items, settings)
    return field, fitted, fit, {"load": loaded - start, "fit_fence": time.perf_counter() - loaded}


def separate_zones(field: Field) -> list[Polygon]:
    """The no-fly zones (and fence holes) that reach into the fence, overlapping ones joined."""
    zones = [Polygon(z.exterior) for z in (*field.nofly,
                                            *(Polygon(h) for h in field.geofence.interiors))]
    inside = [z for z in zones if z.intersection(field.geofence).area > 0]
    if not inside:
        return []
    return [Polygon(p.exterior) for p in shapely.get_parts(shapely.union_all(inside))]


def merge_sequence(field: Field, zones: list[Polygon], frame: LocalFrame,
                   pieces: Callable[[list[Polygon]], int]) -> Iterator[list[Polygon]]:
    """``zones``, then the zones after each further merge of the cheapest allowed pair.

    The cost of a merge is the area the convex hull adds (local metres). A hull that covers
    home, or after which ``pieces(zones)`` (parts of the free area) grows, is never taken;
    the sequence ends when no allowed merge is left.
    """
    home = Point(field.home) if field.home is not None else None
    allowed = pieces(zones)
    known: dict[tuple[Polygon, Polygon], tuple[float, Polygon]] = {}
    yield zones
    while len(zones) > 1:
        for _, a, b, hull in sorted(_merge_candidates(zones, frame, known),
                                    key=lambda c: c[:3]):
            if home is not None and hull.intersects(home):
                continue
            merged = _with_hull(zones, a, b, hull)
            if pieces(merged) <= allowed:
                zones = merged
                yield zones
                break
        else:
            return


def _merge_candidates(zones: list[Polygon], frame: LocalFrame,
                      known: dict[tuple[Polygon, Polygon], tuple[float, Polygon]]):
    """(area added in m2, a, b, convex hull) for every pair of zones.

    A pair's hull and cost stay the same while both zones do, so ``known`` keeps them from
    one merge to the next, and only the pairs with a new zone are computed: all at once,
    one union and hull per pair in shapely's array functions and one projection of all
    their vertices (the pairs times the merges were the fence fit's cost)."""
    a, b = np.triu_indices(len(zones), k=1)
    pairs = [(zones[i], zones[j]) for i, j in zip(a, b, strict=True)]
    new = [k for k, pair in enumerate(pairs) if pair not in known]
    if new:
        geoms = np.asarray(zones, dtype=object)
        ia, ib = a[new], b[new]
        hulls = shapely.convex_hull(shapely.union_all(np.column_stack([geoms[ia], geoms[ib]]),
                                                      axis=1))
        areas = shapely.area(frame.geometry_to_local(geoms))
        added = shapely.area(frame.geometry_to_local(hulls)) - areas[ia] - areas[ib]
        for k, cost, hull in zip(new, added, hulls, strict=True):
            known[pairs[k]] = (float(cost), hull)
    return [(known[pair][0], int(i), int(j), known[pair][1])
            for pair, i, j in zip(pairs, a, b, strict=True)]


def _with_hull(zones: list[Polygon], a: int, b: int, hull: Polygon) -> list[Polygon]:
    """The zones with ``a`` and ``b`` replaced by ``hull``, joined with any zone it overlaps."""
    rest = [z for k, z in enumerate(zones) if k not in (a, b)]
    touched = [z for z in rest if z.intersects(hull)]
    joined = shapely.get_parts(shapely.union_all([*touched, hull]))
    return [Polygon(p.exterior) for p in joined] + [z for z in rest if not z.intersects(hull)]


class _Margins:
    """Counts the parts of a field's free area with the planning margins applied."""

    def __init__(self, field: Field, frame: LocalFrame, settings: PlanSettings) -> None:
        self.frame = frame
        self.fence_margin_m = settings.fence_clearance_m
        self.nofly_margin_m = settings.nofly_clearance_m
        self.fence = self._shrunk(field.geofence)
        self.allowed = self.pieces(list(field.nofly))

    def _shrunk(self, geofence: Polygon) -> BaseGeometry:
        return self.frame.geometry_to_local(geofence).buffer(-self.fence_margin_m)

    def pieces(self, zones: list[Polygon], fence: BaseGeometry | None = None) -> int:
        """Parts of the free area of at least 1 m2 if ``zones`` were the no-fly zones."""
        fence = self.fence if fence is None else fence
        grown = [self.frame.geometry_to_local(z).buffer(self.nofly_margin_m) for z in zones]
        free = fence.difference(shapely.union_all(grown)) if grown else fence
        return int(sum(part.area >= 1.0 for part in shapely.get_parts(free)))

    def pieces_of(self, field: Field) -> int:
        """Parts of a (fitted) field's free area."""
        return self.pieces(list(field.nofly), self._shrunk(field.geofence))


def _free_area_m2(field: Field, frame: LocalFrame) -> float:
    """Fence minus every no-fly zone, in square metres."""
    return local_area(free_area(field.geofence, field.nofly), frame)


@dataclass(frozen=True)
class FenceAndRally:
    """What every sortie of a plan sends besides its mission: home (lat, lon, alt AMSL m),
    the geofence items and the rally items."""

    home: tuple[float, float, float]
    fence: tuple[MissionItem, ...]
    rally: tuple[MissionItem, ...]


class Exporter:
    """Splits a plan into sorties once and writes each export from that one patrol."""

    def __init__(self, settings: MissionSettings, limits: SortieLimits,
                 fence_fit: FieldFit | None = None, formats: tuple[str, ...] = FORMATS) -> None:
        self.settings, self.limits, self.fence_fit = settings, limits, fence_fit
        self.formats = formats
        self.timings_s: dict[str, float] = {}
        self._patrol: tuple[CoveragePath, Patrol] | None = None
        self._fence_and_rally: tuple[Plan, FenceAndRally] | None = None
        self._preview_worker: PreviewWorker | None = None

    def path_writers(self) -> list[Writer]:
        """The writers that need the path but not its predictability score: the command
        runs them while a child process computes the score (``plan_field``'s ``on_path``)."""
        return [self.write_sorties]

    def report_writers(self) -> list[Writer]:
        """The writers that come after: preview.png, if the formats ask for it, and
        report.json with every section."""
        if "png" not in self.formats:
            return [self.write_report]
        return [self.write_preview, self.write_report]

    @contextmanager
    def preview_in_background(self) -> Iterator[None]:
        """Within the block, preview.png is rendered by a worker process forked now (see
        :mod:`chaosmission.mission.preview_worker`), which is stopped when the block ends."""
        if "png" in self.formats:
            self._preview_worker = PreviewWorker.start()
        try:
            yield
        finally:
            if self._preview_worker is not None:
                self._preview_worker.close()
                self._preview_worker = None

    def patrol(self, plan: Plan) -> Patrol:
        """The plan's sorties, computed on first use (and gated, leg by leg); the plan with
        its predictability score added has the same path, and the same sorties."""
        if self._patrol is None or self._patrol[0] is not plan.path:
            start = time.perf_counter()
            self._patrol = (plan.path, plan_sorties(plan, self.limits, self.settings))
            self.timings_s["sorties"] = time.perf_counter() - start
        return self._patrol[1]

    def fence_and_rally(self, plan: Plan) -> FenceAndRally:
        """Home, fence and rally items: the same for every sortie, so built once."""
        if self._fence_and_rally is None or self._fence_and_rally[0] is not plan:
            home = home_position(plan, self.patrol(plan))
            fence = fence_items(*fence_polygons_lonlat(plan))
            rally = rally_items([(home[0], home[1], self.settings.altitude_m)])
            self._fence_and_rally = (plan, FenceAndRally(home, fence, rally))
        return self._fence_and_rally[1]

    def bundle(self, plan: Plan, sortie: Sortie) -> MissionBundle:
        """Mission, fence and rally items of one sortie."""
        shared = self.fence_and_rally(plan)
        mission = build_mission(sortie.waypoints, shared.home,
                                replace(self.settings, end=sortie.end_used))
        return MissionBundle(mission, shared.fence, shared.rally, self.settings.firmware,
                             shared.home)

    def write_sorties(self, plan: Plan, folder: Path) -> None:
        """sortie-NN.plan / .waypoints / .geojson for every sortie, as the formats ask."""
        for sortie in self.patrol(plan).sorties:
            bundle = self.bundle(plan, sortie)
            if len(bundle.mission) != sortie.items:
                raise ExportError(f"sortie {sortie.index}: {len(bundle.mission)} items built, "
                                  f"{sortie.items} planned")
            try:  # what a vehicle will be sent, rounded to 1e-7 degree, as upload checks it
                check_bundle(bundle)
            except SafetyViolation as exc:
                raise SafetyViolation(f"sortie {sortie.index}: {exc}; nothing was written"
                                      ) from None
            stem = folder / sortie_name(sortie.index)
            if "plan" in self.formats:
                write_plan(bundle, stem.with_suffix(".plan"), cruise_speed=self.settings.speed_m_s,
                           hover_speed=self.settings.speed_m_s)
            if "waypoints" in self.formats:
                write_waypoints(bundle, stem.with_suffix(".waypoints"))
            if "geojson" in self.formats:
                write_sortie_geojson(bundle, stem.with_suffix(".geojson"), sortie.index,
                                     sortie.length_m, sortie.flight_time_s,
                                     sortie.coverage_added, sortie.coverage_after)

    def send_preview(self, plan: Plan) -> None:
        """Hand the plan and its patrol to the preview worker, if there is one and it has
        none yet, so that it renders while the rest is computed and written (as soon as
        the path is measured: ``plan_field``'s ``on_path``)."""
        if self._preview_worker is not None and not self._preview_worker.submitted:
            self._preview_worker.submit(plan, self.patrol(plan))

    def write_preview(self, plan: Plan, folder: Path) -> None:
        """preview.png of the whole patrol: the worker's picture, or rendered here."""
        start = time.perf_counter()
        if self._preview_worker is not None:
            self.send_preview(plan)  # a no-op when on_path has handed it over already
            png, self.timings_s["preview"] = self._preview_worker.result()
            self.timings_s["preview_wait"] = time.perf_counter() - start
        else:
            # Imported here: matplotlib takes about half a second to import, which every
            # CLI command would pay at start-up otherwise.
            from chaosmission.mission.preview import preview_png

            png = preview_png(plan, self.patrol(plan))
            self.timings_s["preview"] = time.perf_counter() - start
        atomic_write_bytes(folder / "preview.png", png)

    def write_report(self, plan: Plan, folder: Path) -> None:
        """report.json: the plan's report with the sortie, patrol, item and fence-fit
        sections added, and the exports' timings."""
        content = report(plan)
        content.update(self.report_sections(plan))
        content["timings_s"] = {**content.get("timings_s", {}), **self.timings_s}
        write_json(folder / "report.json", content)

    def report_sections(self, plan: Plan) -> dict:
        """What the exports add to report.json."""
        patrol = self.patrol(plan)
        area_m2 = plan.coverage_grid.free_area_m2  # a sum over every cell: once, not per sortie
        sorties = [sortie_report(s, area_m2) for s in patrol.sorties]
        return {
            "sorties": sorties,
            "patrol": patrol_report(patrol, self.limits, self.settings),
            "mission_items": {
                "total": patrol.total_items,
                "max_per_sortie": max((s.items for s in patrol.sorties), default=0),
                "limit_per_sortie": self.limits.max_items,
                "fence": len(self.fence_and_rally(plan).fence),
                "rally": len(self.fence_and_rally(plan).rally),
            },
            "mission": {"altitude_m": self.settings.altitude_m,
                        "speed_m_s": self.settings.speed_m_s, "end": self.settings.end,
                        "firmware": self.settings.firmware, "formats": list(self.formats),
                        "video": self.settings.video,
                        "gimbal_pitch_deg": self.settings.gimbal_pitch_deg,
                        "heading": self.settings.heading,
                        "wind": wind_report(self.settings),
                        "flight_times_assume": times_assume(self.settings)},
            "fence_fit": fence_fit_report(self.fence_fit),
            "vehicle_parameters": parameters_report(patrol_needs(
                patrol, self.settings, plan.settings.tracking_allowance_m)),
        }


def wind_report(settings: MissionSettings) -> dict | None:
    """The wind the sorties were timed in, as given and at the flight altitude, and whether
    the firmware's model uses it (None: timed in calm air)."""
    wind = settings.wind
    if wind is None:
        return None
    return {"speed_m_s": wind.speed_m_s, "from_deg": wind.from_deg, "height_m": wind.height_m,
            "speed_at_altitude_m_s": round(wind.speed_at(settings.altitude_m), 3),
            "modelled": flight_model(settings).windy}


def times_assume(settings: MissionSettings) -> str:
    """The air the flight times assume, in words for the operator."""
    wind = settings.wind
    if wind is None:
        return "calm air (no --wind forecast given)"
    if not flight_model(settings).windy and wind.speed_m_s > 0:
        return (f"calm air: the wind model is fitted on ArduPilot SITL only, PX4's simulator "
                f"has no wind, so the {wind.text()} forecast leaves {settings.firmware}'s "
                "times as in calm air; keep a larger reserve")
    return (f"a wind of {wind.speed_m_s:g} m/s from {wind.from_deg % 360:g} degrees at "
            f"{wind.height_m:g} m, {wind.speed_at(settings.altitude_m):.1f} m/s at the "
            f"{settings.altitude_m:g} m flight altitude")


def sortie_name(index: int) -> str:
    """File stem of sortie ``index`` (1-based): sortie-01, sortie-02, ..."""
    return f"sortie-{index:02d}"


def home_position(plan: Plan, patrol: Patrol) -> tuple[float, float, float]:
    """Home as (lat, lon, alt AMSL m); the altitude is 0 when the field gives none."""
    lon, lat = plan.local.frame.to_geo(np.array([patrol.home_xy[0]]),
                                       np.array([patrol.home_xy[1]]))
    alt = plan.field.home_alt_amsl_m if plan.field and plan.field.home_alt_amsl_m else 0.0
    return float(lat[0]), float(lon[0]), float(alt)


def fence_polygons_lonlat(plan: Plan) -> tuple[Polygon, tuple[Polygon, ...]]:
    """The geofence and no-fly zones the plan was made against, in lon/lat."""
    if plan.field is not None:
        return plan.field.geofence, plan.field.nofly
    frame = plan.local.frame
    return (frame.geometry_to_geo(plan.local.geofence),
            tuple(frame.geometry_to_geo(z) for z in plan.local.nofly))


def sortie_report(sortie: Sortie, free_area_m2: float) -> dict:
    """One sortie's figures for report.json (coverage as fractions of R, the area the
    camera can reach, whose area is ``free_area_m2``)."""
    return {
        "sortie": sortie.index,
        "file": sortie_name(sortie.index),
        "items": sortie.items,
        "waypoints": len(sortie.waypoints),
        "path_first": sortie.path_first,
        "path_last": sortie.path_last,
        "chaotic_waypoints": sortie.path_last - sortie.path_first + 1,
        "length_m": round(sortie.length_m, 2),
        "flight_time_s": round(sortie.flight_time_s, 1),
        "takeoff_s": round(sortie.time.takeoff_s, 1),
        "legs_s": round(sortie.time.legs_s, 1),
        "landing_s": round(sortie.time.landing_s, 1),
        "end_action": sortie.end_action,
        "end_used": sortie.end_used,
        "coverage_added": sortie.coverage_added,
        "coverage_added_m2": round(sortie.coverage_added * free_area_m2, 1),
        "coverage_after": sortie.coverage_after,
        "min_fence_clearance_m": finite_or_none(sortie.gate.min_fence_clearance_m),
        "min_nofly_clearance_m": finite_or_none(sortie.gate.min_nofly_clearance_m),
    }


def patrol_report(patrol: Patrol, limits: SortieLimits, settings: MissionSettings) -> dict:
    """The whole patrol's totals and the limits it was split by."""
    return {
        "sorties": len(patrol.sorties),
        "length_m": round(patrol.total_length_m, 2),
        "flight_time_s": round(patrol.total_flight_time_s, 1),
        "items": patrol.total_items,
        "coverage_after": patrol.coverage_after,
        "coverage": None if patrol.coverage_shares is None else dict(zip(
            ("of_reach", "of_field", "of_field_inside_margins"), patrol.coverage_shares,
            strict=True)),
        "home": patrol.home_source,
        "stopped_by": patrol.stopped_by,
        "path_waypoints": patrol.path_waypoints,
        "path_waypoints_flown": patrol.path_waypoints_flown,
        "max_items": limits.max_items,
        "endurance_min": limits.endurance_min,
        "budget_km": limits.budget_km,
        "speed_m_s": settings.speed_m_s,
        "flight_model": f"{settings.firmware} "
        "(chaosmission.planning.flight_model, firmware defaults)",
    }


def patrol_needs(patrol: Patrol, settings: MissionSettings,
                 tracking_allowance_m: float) -> SortieNeeds:
    """What the patrol's most demanding sortie asks of the vehicle's parameters."""
    home = patrol.home_xy
    each = [sortie_needs(settings.firmware, settings.speed_m_s, settings.altitude_m, home,
                         s.xy, tracking_allowance_m)
            for s in patrol.sorties]
    return SortieNeeds(settings.firmware, settings.speed_m_s, settings.altitude_m,
                       max((n.farthest_m for n in each), default=0.0),
                       max((n.first_waypoint_m for n in each), default=0.0),
                       tracking_allowance_m)


def fence_fit_report(fit: FieldFit | None) -> dict | None:
    """Fence vertices before/after fitting and the free area that cost."""
    if fit is None:
        return None
    return {"vertices_before": fit.vertices_before, "vertices_after": fit.vertices_after,
            "nofly_zones_before": fit.nofly_zones_before,
            "nofly_zones_after": fit.nofly_zones_after,
            "free_area_lost_m2": round(fit.free_area_lost_m2, 2)}
