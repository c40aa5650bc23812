"""One field, from file to a safe chaotic path: the stages chained, each one timed.

load_field -> project_field -> rasterize -> decompose -> cover -> safety gate -> metrics.
Every stage takes and returns small typed values, so a reader can follow one field
through; this module only wires them together and records the seed, so that a patrol
nobody can guess is still one its operator can replay.
"""

from __future__ import annotations

import math
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TypeVar

import numpy as np

from chaosmission.core.errors import PlanningError
from chaosmission.core.forked import Child, run_forked
from chaosmission.field.projection import LocalField, project_field
from chaosmission.field.reader import Field, load_field
from chaosmission.planning.chaos import DEFAULT_K
from chaosmission.planning.coverage import CoveragePath, CoveragePolicy, PaperPolicy, cover
from chaosmission.planning.decomposition import Decomposition, decompose
from chaosmission.planning.flight_model import FlightModel
from chaosmission.planning.grid import Grid, rasterize, reachable
from chaosmission.planning.guided import (
    ACCEPT_SHARE,
    DEFAULT_CANDIDATES,
    EDGE_CANDIDATES,
    LAP_MIN_SWATHS,
    GuidedPolicy,
    key_from_seed,
)
from chaosmission.planning.metrics import DEFAULT_SWATH_M, Metrics, measure
from chaosmission.planning.predictability import (
    REPORT_SAMPLE,
    ObservedGuided,
    Predictability,
    Record,
    corridor_share,
    pooled_score,
)
from chaosmission.planning.reach import Reach, field_reach
from chaosmission.planning.safety import GateResult, check_path

T = TypeVar("T")

# Defaults, and why:
# - 5 m from the fence: GNSS error (~1-3 m without RTK) plus path-tracking error in wind.
# - 10 m from no-fly zones: the same errors plus room for a vehicle's own geofence action
#   to trigger before a breach; a no-fly zone is where harm is done, so its margin is wider.
# - 1 m cells: finer than any margin, coarse enough for a 3 km field (9 M cells).
DEFAULT_FENCE_MARGIN_M = 5.0
DEFAULT_NOFLY_MARGIN_M = 10.0
DEFAULT_RESOLUTION_M = 1.0
DEFAULT_N1 = 420
# The command's default guided plan is one complete pass: one loop of the guided iterations
# (N1), then the completion phase until this share of what the camera can reach (R,
# chaosmission.planning.reach) is seen, then home: half a point above the 99 % a complete
# pass promises, for what the vehicle's own track misses (SITL flights see 0.1-0.2 points
# less than the plan's figure, docs/benchmarks.md). The completion heads for what is
# left, so it reaches 90 and 99 % of R in less flight time than further guided loops
# (bench/reach.py, docs/benchmarks.md).
PASS_COVERAGE = 0.995
# The guided settings each --stealth level stands for, along the trade-off between coverage
# per metre and unpredictability that bench/predictability.py measures (docs/benchmarks.md):
# - low: a lap of every sub-region with room for one and of every long corridor: the edge
#   strips are swept once and cheaply, but on a field of many small sub-regions the laps'
#   corners, which an observer can foresee, are a quarter of the waypoints;
# - default: laps only where a sub-region is LAP_MIN_SWATHS swaths across, edge candidates
#   elsewhere;
# - high: no laps at all (about 10 % more path to 90 % on the square).
STEALTH = {
    "low": {"lap_min_swaths": 1.0, "edge_candidates": 0, "corridor_laps": True},
    "default": {},
    "high": {"perimeter": False},
}


@dataclass(frozen=True)
class PlanSettings:
    """Every planning choice; ``seed`` None draws 128 bits from the OS's secure source.

    ``method`` "guided" (default, see :mod:`chaosmission.planning.guided`) or "paper" (the paper's
    covering procedure as written). ``complete`` adds the completion phase; None adds it
    when ``until_coverage`` is set, so that the goal is always reached. ``firmware`` and
    ``speed_m_s`` choose the flight model (:mod:`chaosmission.planning.flight_model`) the guided
    choice and the flight-time figures use; ``choose_by`` "seconds" (default) scores the
    guided candidates by new coverage per modelled second, "metres" per metre of path (the
    earlier rule, kept for comparison in bench/coverage.py). ``score_predictability``: let
    the observer of :mod:`chaosmission.planning.predictability` watch a sample of the waypoints
    while the guided method plans them, for the report. ``perimeter``,
    ``lap_min_swaths``, ``corridor_laps`` and ``edge_candidates``: which sub-regions the
    guided method laps and how many of its candidates lie on the edges of the others
    (:data:`STEALTH` names three settings of them). ``tracking_allowance_m`` is
    added to both margins while planning, for the vehicle's own excursion from the planned
    line (corner cutting and overshoot); the CLI sets it per firmware
    (``tracking_allowance``), the library leaves it at 0, so that a path is planned on the
    margins as given.
    """

    method: str = "guided"
    candidates: int = DEFAULT_CANDIDATES
    accept_share: float = ACCEPT_SHARE
    perimeter: bool = True
    lap_min_swaths: float = LAP_MIN_SWATHS
    edge_candidates: int = EDGE_CANDIDATES
    corridor_laps: bool = False
    until_coverage: float | None = None
    complete: bool | None = None
    k: float = DEFAULT_K
    n1: int = DEFAULT_N1
    loops: int = 1
    order: str = "cw"
    resolution_m: float = DEFAULT_RESOLUTION_M
    fence_margin_m: float = DEFAULT_FENCE_MARGIN_M
    nofly_margin_m: float = DEFAULT_NOFLY_MARGIN_M
    swath_m: float = DEFAULT_SWATH_M
    grid_angle: float | str = "auto"
    decomposition: str = "best"
    seed: int | None = None
    start_xy: tuple[float, float] | None = None
    speed_m_s: float = 8.0
    firmware: str = "px4"
    tracking_allowance_m: float = 0.0
    choose_by: str = "seconds"
    score_predictability: bool = True

    @property
    def fence_clearance_m(self) -> float:
        """How far the planned line keeps from the geofence: margin plus allowance."""
        return self.fence_margin_m + self.tracking_allowance_m

    @property
    def nofly_clearance_m(self) -> float:
        """How far the planned line keeps from every no-fly zone: margin plus allowance."""
        return self.nofly_margin_m + self.tracking_allowance_m

    @property
    def flight_model(self) -> FlightModel:
        """The firmware's flight model at the planned speed, with default parameters."""
        return FlightModel(self.firmware, self.speed_m_s)


def tracking_allowance(firmware: str, wind_m_s: float = 0.0) -> float:
    """The default allowance for the vehicle's excursion from the planned line, in metres,
    in a wind of ``wind_m_s`` at the flight altitude.

    Measured in SITL at the default 8 m/s (bench/sitl_flights.py): PX4 v1.15 strays up to
    2.5 m from the line (it switches waypoints NAV_ACC_RAD = 2 m before a corner and
    overshoots a little), ArduPilot up to 1.6 m (it blends corners within WPNAV_RADIUS =
    2 m). The allowance is the acceptance radius plus 1 m on PX4, the radius on ArduPilot;
    ``upload`` refuses a vehicle whose acceptance radius exceeds it. In wind the excursion
    grows (gusts push the vehicle off the line, and it is carried out of its corners):
    :data:`WIND_TRACKING_M_PER_M_S` more per m/s, measured on ArduCopter SITL and applied to
    both firmwares, since PX4's simulator has no wind to measure it in.
    """
    model = FlightModel(firmware, 1.0)
    calm = model.acceptance_radius_m + (1.0 if firmware == "px4" else 0.0)
    return round(calm + WIND_TRACKING_M_PER_M_S * max(wind_m_s, 0.0), 1)


#: The tracking allowance's growth with the wind at the flight altitude, m per m/s: the
#: ArduCopter SITL excursion in a turbulent 6.5 m/s west wind (2.0 m) over the calm one
#: (1.6-1.7 m), 0.07 m per m/s, rounded up.
WIND_TRACKING_M_PER_M_S = 0.1


@dataclass(frozen=True)
class Plan:
    """A planned patrol: every stage's output, the safe path in local metres and lon/lat."""

    settings: PlanSettings
    seed: int
    field: Field | None
    local: LocalField
    grid: Grid
    decomposition: Decomposition
    path: CoveragePath
    xy: np.ndarray
    lonlat: np.ndarray
    metrics: Metrics
    gate: GateResult
    timings_s: dict[str, float] = field(default_factory=dict)
    original: LocalField | None = None
    #: Free area in pockets the margins cut off from the rest, left out (grid.reachable).
    unreachable_m2: float = 0.0
    unreachable_pieces: int = 0
    #: The plan's own score against the observer of :mod:`chaosmission.planning.predictability`
    #: (guided plans, unless ``settings.score_predictability`` is off).
    predictability: Predictability | None = None
    #: The free field, what the camera can reach (R) and the field inside the margins
    #: (:mod:`chaosmission.planning.reach`): coverage figures count R.
    reach: Reach | None = None

    @property
    def coverage_grid(self) -> Grid:
        """The grid whose free cells coverage counts: R, or the flyable cells."""
        return self.grid if self.reach is None else self.reach.grid

    def check(self, points_xy: np.ndarray, describe=None) -> GateResult:
        """The safety gate for any polyline of this plan (local metres): see :func:`gate`."""
        return gate(points_xy, self.settings, self.local, self.original, describe)


def gate(points_xy: np.ndarray, settings: PlanSettings, local: LocalField,
         original: LocalField | None = None, describe=None) -> GateResult:
    """Check a polyline with the plan's margins plus its tracking allowance against the
    planned shapes and, when the field was simplified to fit a vehicle's fence storage,
    against the user's original shapes too: the simplification itself is then checked, not
    trusted. The line keeping margin + allowance is what lets the flown track keep the
    margin."""
    margins = settings.fence_clearance_m, settings.nofly_clearance_m
    result = check_path(points_xy, local, *margins, describe)
    if original is not None:
        check_path(points_xy, original, *margins, describe)
    return result


def _timed(timings: dict[str, float], name: str, stage: Callable[[], T],
           on_stage: Callable[[str], None] | None = None) -> T:
    """Run ``stage`` and record its seconds as ``name``; ``on_stage(name)`` is told first
    (the command's progress bar shows the stage that runs)."""
    if on_stage is not None:
        on_stage(name)
    start = time.perf_counter()
    result = stage()
    timings[name] = time.perf_counter() - start
    return result


def plan_field(source: str | Field | LocalField, settings: PlanSettings | None = None,
               original: Field | None = None,
               on_path: Callable[[Plan], None] | None = None, parallel: bool = False,
               on_stage: Callable[[str], None] | None = None) -> Plan:
    """Plan a field given as a file path, a lon/lat :class:`Field` or a :class:`LocalField`.

    ``original`` is the user's field when ``source`` is its simplified (fence-fitted)
    version: every leg is then checked against both. ``on_path`` is called with the plan
    once its path is gated and measured, before the predictability score is awaited (that
    plan has none; the plan returned is the same with the score): the command starts the
    preview and writes the sorties then. With ``parallel``, work that needs nothing more is
    done by child processes forked for it (:mod:`chaosmission.core.forked`; where none can be
    forked, in this process): on a large grid the largest-first partition beside the
    others, and the score as soon as the path exists, so that the gate, the metrics and
    ``on_path`` run beside it (it is the observer replaying the whole planning, a tenth of a
    large field's command). ``on_stage(name)`` is called as each stage starts.
    """
    settings = settings or PlanSettings()
    timings: dict[str, float] = {}
    field_in = _timed(timings, "load", lambda: load_field(source), on_stage) if isinstance(
        source, str) else source
    if isinstance(field_in, Field):
        local = _timed(timings, "project", lambda: project_field(
            field_in.geofence, field_in.nofly, field_in.home), on_stage)
        user_field: Field | None = field_in
    else:
        local, user_field = field_in, None
    if not (math.isfinite(settings.tracking_allowance_m) and settings.tracking_allowance_m >= 0):
        raise PlanningError(f"tracking allowance {settings.tracking_allowance_m} m: must be a "
                            "finite distance >= 0")
    kept = _timed(timings, "rasterize", lambda: reachable(rasterize(
        local, settings.resolution_m, settings.fence_clearance_m, settings.nofly_clearance_m,
        settings.grid_angle)), on_stage)
    grid = kept.grid
    seen = _timed(timings, "reach", lambda: field_reach(
        local, grid, settings.swath_m, settings.fence_margin_m, settings.nofly_margin_m),
        on_stage)
    parts = _timed(timings, "decompose", lambda: decompose(
        grid, min_side_m=settings.swath_m, method=settings.decomposition, parallel=parallel),
        on_stage)
    seed = settings.seed if settings.seed is not None else secrets.randbits(128)
    rng = np.random.default_rng(seed)
    start = _start_point(parts, local, settings, rng)
    record = Record(parts, sample=REPORT_SAMPLE) if (
        settings.method == "guided" and settings.score_predictability) else None
    policy = _policy(settings, grid, seed, record, seen.grid)
    until = settings.until_coverage
    path = _timed(timings, "cover", lambda: cover(
        parts, start, settings.n1, settings.loops,
        settings.order, rng, policy,
        complete=until is not None if settings.complete is None else settings.complete,
        targets=_targets(settings, parts)), on_stage)
    score = None if record is None else (lambda: replace(
        pooled_score([record], [settings.flight_model.leg_times(path.uv)]),
        corridor_share=corridor_share(parts, settings.swath_m)))
    scoring = run_forked(score, "chaosmission-score", "predictability score") if (
        score is not None and parallel) else None
    if scoring is not None:
        # The child scores from its own copy: the observer's record and the planner it
        # watched (its coverage raster's tables) go before the metrics, whose per-cell
        # tables make the command's peak (``score`` is not called here any more).
        record = policy = None
    try:
        xy = np.column_stack(grid.to_local(path.uv[:, 0], path.uv[:, 1]))
        original_local = None if original is None else project_field(
            original.geofence, original.nofly, original.home, local.frame)
        checked = _timed(timings, "safety_gate", lambda: gate(xy, settings, local,
                                                              original_local), on_stage)
        metrics = _timed(timings, "metrics", lambda: measure(grid, path, settings.swath_m,
                                                             settings.flight_model, seen.grid),
                           on_stage)
        lonlat = np.column_stack(local.frame.to_geo(xy[:, 0], xy[:, 1]))
        plan = Plan(settings, seed, user_field, local, grid, parts, path, xy, lonlat, metrics,
                    checked, timings, original_local, kept.dropped_m2, kept.dropped_pieces,
                    None, seen)
        if on_path is not None:
            on_path(plan)
        if score is None:
            return plan
        if on_stage is not None:
            on_stage("predictability")
        return replace(plan, predictability=_scored(timings, score, scoring))
    finally:
        if scoring is not None:
            scoring.close()


def _scored(timings: dict[str, float], score: Callable[[], Predictability],
            scoring: Child | None) -> Predictability:
    """The score: the child's answer (its seconds as the stage's, and the wait for it), or
    computed here."""
    if scoring is None:
        return _timed(timings, "predictability", score)
    start = time.perf_counter()
    value, timings["predictability"] = scoring.answer(PlanningError, "cannot score the plan")
    timings["predictability_wait"] = time.perf_counter() - start
    return value


def _policy(settings: PlanSettings, grid: Grid, seed: int, record: Record | None,
            target: Grid | None = None) -> CoveragePolicy:
    """The settings' policy; with a ``record``, watched by the observer while it plans."""
    if settings.method == "paper":
        if settings.until_coverage is not None or settings.complete:
            raise PlanningError("--until-coverage and --complete need the guided method; the "
                                "paper's method does not track coverage while planning")
        return PaperPolicy(settings.k)
    if settings.method != "guided":
        raise PlanningError(f"method must be 'guided' or 'paper', got {settings.method!r}")
    if settings.choose_by not in ("seconds", "metres"):
        raise PlanningError(f"choose_by must be 'seconds' or 'metres', got {settings.choose_by!r}")
    arguments = (grid, settings.swath_m, key_from_seed(seed), settings.candidates, settings.k,
                 settings.perimeter, settings.until_coverage)
    options = {"accept_share": settings.accept_share,
               "lap_min_swaths": settings.lap_min_swaths,
               "edge_candidates": settings.edge_candidates,
               "corridor_laps": settings.corridor_laps,
               "flight_model": settings.flight_model if settings.choose_by == "seconds"
               else None, "target": target}
    if record is None:
        return GuidedPolicy(*arguments, **options)
    return ObservedGuided(record, *arguments, **options)


def _targets(settings: PlanSettings, parts: Decomposition) -> list[int] | None:
    """The guided method spends its iterations on sub-regions with room for a pattern
    (both sides at least a swath); the slivers between them are swept by the legs near them and,
    when asked for, the completion phase. The paper's method covers every sub-region."""
    if settings.method == "paper":
        return None
    roomy = [r.id for r in parts.subregions
             if min(r.rect.width, r.rect.height) >= settings.swath_m]
    return roomy or None


def _start_point(parts: Decomposition, local: LocalField, settings: PlanSettings,
                 rng: np.random.Generator) -> tuple[float, float]:
    """The paper's (x0, y0) in the grid frame: given, else home, else uniform in the free area."""
    if settings.start_xy and local.home is not None:
        _start_point(parts, local, replace(settings, start_xy=None), rng)  # home must be free
    given = settings.start_xy or local.home
    if given is not None:
        u, v = parts.grid.to_grid_frame(np.array(given[0]), np.array(given[1]))
        try:
            parts.region_of(float(u), float(v))
        except KeyError:
            what = "start point" if settings.start_xy else "home"
            raise PlanningError(
                f"{what} ({given[0]:.1f}, {given[1]:.1f}) m is not in the free area once the "
                f"fence margin ({settings.fence_margin_m:g} m) and no-fly margin "
                f"({settings.nofly_margin_m:g} m) are applied"
                + (f", each with the {settings.tracking_allowance_m:g} m tracking allowance"
                   if settings.tracking_allowance_m else "")
            ) from None
        return float(u), float(v)
    areas = np.array([r.rect.area for r in parts.subregions])
    region = parts.subregions[int(rng.choice(len(areas), p=areas / areas.sum()))].rect
    return (float(rng.uniform(region.u0, region.u1)), float(rng.uniform(region.v0, region.v1)))
