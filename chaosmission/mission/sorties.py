"""Split a chaotic patrol into sorties that one battery and one vehicle's storage can fly.

A chaotic path over a real field is tens or hundreds of kilometres long. Each sortie is

    home -> safe leg -> a contiguous run of the chaotic path -> safe leg (or RTL) -> home

and fits both the vehicle's mission storage (``count_items`` of its waypoints: take-off,
speed, end items included) and its endurance, as the firmware's flight model
(:mod:`chaosmission.planning.flight_model`) times it: take-off, every leg with its corners, the
legs home and the landing. Sortie k+1 resumes the chaotic path at sortie k's last
waypoint, so the patrol as a whole is still the planned chaotic sequence, never a restart
of it, and the leg between two sorties is flown too: the tracks see all the path sees (but
for a leg that does not fit a sortie of its own, with the legs there and back, within the
battery or the item storage: then the next sortie starts after it).

Each sortie takes the longest run that fits, greedily. A cheap bound (the run's own
modelled time, and the straight line home at cruise speed instead of the safe leg) rules
out most run ends at once; the remaining ends are tried from the longest down with their
real safe legs (routing.py) and the whole sortie timed, and the first that fits is taken.
Every finished sortie passes the independent safety gate, legs home included.

End actions: ``land`` flies the safe leg home and lands there; ``loiter`` flies it and holds
above home for the operator (its landing is counted too: the battery must bring the
vehicle down); ``rtl`` lets the autopilot fly home in a straight line, which can cross a
no-fly zone, so it is used only when that straight line passes the gate, and otherwise the
sortie flies the safe leg and lands (``end_used`` records which).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from chaosmission.core.errors import PlanningError, SafetyViolation
from chaosmission.mission.build import MissionSettings, count_items
from chaosmission.planning.flight_model import FlightModel, SortieTime
from chaosmission.planning.metrics import (
    cumulative_length,
    cumulative_time,
    mark_covered,
    path_length,
)
from chaosmission.planning.pipeline import Plan
from chaosmission.planning.routing import Point, Router
from chaosmission.planning.safety import GateResult

# Defaults, and why:
# - 500 items: PX4's default mission storage (ArduPilot on a 16 KiB board holds ~650).
# - 20 min: a survey quadcopter hovers 25-30 min on one battery; operators land with
#   20-30 % left for wind, a go-around and battery ageing.
DEFAULT_MAX_ITEMS = 500
DEFAULT_ENDURANCE_MIN = 20.0
# Evening out the sorties: the last few share what is left over (the ones before are full
# already) under a battery time cap this many times their mean, the first that fits them in
# as many sorties (a cap below the mean never does but for the legs home).
BALANCE_TAIL = 6
BALANCE_STEPS = (1.005, 1.01, 1.02, 1.04, 1.08)
# A sortie that adds less than this share of the patrol's mean coverage per sortie adds
# almost nothing, and the summary names it.
MEAGRE_SHARE = 0.25


class SortieError(PlanningError):
    """The patrol cannot be split into sorties within the vehicle's limits."""


@dataclass(frozen=True)
class SortieLimits:
    """What one sortie may use: stored items, battery time, and the patrol's distance budget."""

    max_items: int = DEFAULT_MAX_ITEMS
    endurance_min: float = DEFAULT_ENDURANCE_MIN
    budget_km: float | None = None

    def __post_init__(self) -> None:
        if self.max_items < 5:
            raise SortieError(f"max items {self.max_items}: a sortie needs at least 5 "
                              "(take-off, speed, a waypoint, the end, ArduPilot's home)")
        if not (math.isfinite(self.endurance_min) and self.endurance_min > 0):
            raise SortieError(f"endurance {self.endurance_min} min: must be a positive number")
        if self.budget_km is not None and not (math.isfinite(self.budget_km)
                                               and self.budget_km > 0):
            raise SortieError(f"budget {self.budget_km} km: must be a positive number")


@dataclass(frozen=True)
class Sortie:
    """One flight from home to home.

    ``uv``/``xy``/``lonlat`` are the whole flown polyline (home first and last, safe legs
    included); ``chaotic`` is the slice of it taken from the chaotic path, which is
    ``plan.path`` points ``path_first`` to ``path_last``. ``waypoints`` are the (lat, lon)
    the mission items fly to, between take-off and the end item.
    """

    index: int
    uv: np.ndarray
    xy: np.ndarray
    lonlat: np.ndarray
    chaotic: slice
    path_first: int
    path_last: int
    waypoints: tuple[tuple[float, float], ...]
    items: int
    length_m: float
    time: SortieTime
    end_action: str
    end_used: str
    coverage_added: float
    coverage_after: float
    gate: GateResult

    @property
    def flight_time_s(self) -> float:
        """Modelled seconds from arming to disarming."""
        return self.time.total_s


@dataclass(frozen=True)
class Patrol:
    """Every sortie of a patrol, with where home is and why the patrol stops."""

    sorties: tuple[Sortie, ...]
    home_xy: tuple[float, float]
    home_source: str
    stopped_by: str
    path_waypoints: int
    #: Shares of R, of the free field W and of W inside the margins that the sorties'
    #: tracks cover (:meth:`chaosmission.planning.reach.Reach.shares`), when the plan has a reach.
    coverage_shares: tuple[float, float, float] | None = None

    @property
    def total_length_m(self) -> float:
        """Distance flown over all sorties."""
        return sum(s.length_m for s in self.sorties)

    @property
    def total_flight_time_s(self) -> float:
        """Estimated time in the air over all sorties."""
        return sum(s.flight_time_s for s in self.sorties)

    @property
    def total_items(self) -> int:
        """Mission items over all sorties."""
        return sum(s.items for s in self.sorties)

    @property
    def coverage_after(self) -> list[float]:
        """Fraction of free cells covered after each sortie."""
        return [s.coverage_after for s in self.sorties]

    @property
    def path_waypoints_flown(self) -> int:
        """Points of the chaotic path the sorties fly, each once (a sortie starts where the
        one before it ended)."""
        shared = sum(after.path_first == before.path_last
                     for before, after in zip(self.sorties, self.sorties[1:], strict=False))
        return sum(s.path_last - s.path_first + 1 for s in self.sorties) - shared


def meagre(added: list[float], share: float = MEAGRE_SHARE) -> list[int]:
    """The 1-based numbers of the sorties that add less than ``share`` of the mean coverage
    a sortie adds: those that spend a battery for almost nothing."""
    if len(added) < 2:
        return []
    mean = sum(added) / len(added)
    return [k for k, value in enumerate(added, start=1) if value < share * mean]


def meagre_note(added: list[float], seconds: list[float]) -> str | None:
    """The line that names the sorties adding almost nothing (see :func:`meagre`), if any."""
    numbers = meagre(added)
    if not numbers:
        return None
    each = ", ".join(f"sortie {k} adds {added[k - 1]:.1%} in {seconds[k - 1] / 60:.1f} min"
                     for k in numbers)
    return (f"{each}: less than a quarter of the {sum(added) / len(added):.1%} a sortie adds "
            "on average (it flies over ground the others have seen)")


def plan_sorties(plan: Plan, limits: SortieLimits | None = None,
                 settings: MissionSettings | None = None) -> Patrol:
    """Split ``plan.path`` into sorties within ``limits``, flown as ``settings`` say."""
    return _Splitter(plan, limits or SortieLimits(), settings or MissionSettings()).run()


def flight_model(settings: MissionSettings, frame_deg: float = 0.0) -> FlightModel:
    """The flight model a sortie flown as ``settings`` say is timed with, for points in a
    frame turned ``frame_deg`` from east (the grid's), in the settings' wind."""
    wind = (0.0, 0.0) if settings.wind is None else settings.wind.velocity_at(
        settings.altitude_m, frame_deg)
    return FlightModel(settings.firmware, settings.speed_m_s, wind_m_s=wind)


class _Splitter:
    """The greedy split, with the safe legs to and from home computed once per waypoint."""

    def __init__(self, plan: Plan, limits: SortieLimits, settings: MissionSettings) -> None:
        self.plan, self.limits, self.settings = plan, limits, settings
        self.router = Router(plan.decomposition)
        uv = plan.path.uv
        self.uv = uv
        self.cumulative = cumulative_length(uv)
        if plan.local.home is not None:
            hu, hv = plan.grid.to_grid_frame(*plan.local.home)
            self.home: Point = (float(hu), float(hv))
            self.home_source = "field"
            self.home_region = plan.decomposition.region_of(*self.home)
        else:
            self.home = (float(uv[0, 0]), float(uv[0, 1]))
            self.home_source = "path start (the field has no home)"
            self.home_region = int(plan.path.region[0])
        self.home_gap = np.hypot(uv[:, 0] - self.home[0], uv[:, 1] - self.home[1])
        self.max_time_s = limits.endurance_min * 60.0
        self.model = flight_model(settings, plan.grid.angle_deg)
        self.path_time = cumulative_time(uv, self.model)
        self._legs: dict[int, list[Point]] = {}
        self.seen = plan.coverage_grid
        self.covered = np.zeros(self.seen.shape, dtype=bool)
        self.covered_cells = 0
        self.free_cells = int(self.seen.free.sum())

    def leg_home(self, index: int) -> list[Point]:
        """The safe leg from path point ``index`` to home, without the point, with home."""
        if index not in self._legs:
            start = (float(self.uv[index, 0]), float(self.uv[index, 1]))
            self._legs[index] = self.router.route(start, self.home,
                                                  int(self.plan.path.region[index]),
                                                  self.home_region)
        return self._legs[index]

    def run(self) -> Patrol:
        """The patrol: without a distance budget, the greedy split's ends evened out
        (:meth:`_balanced`) and built; with one, greedily as far as the budget goes."""
        if self.limits.budget_km is not None:
            return self._greedy()
        ends = self._balanced(self._ends(0, self.max_time_s))
        sorties = tuple(self._build(k + 1, start, last) for k, (start, last) in enumerate(ends))
        return Patrol(sorties, tuple(self.plan.grid.to_local(*self.home)), self.home_source,
                      "path end", len(self.uv), self._shares())

    def _ends(self, start: int, cap_s: float, most: int | None = None,
              ended_at: int | None = None) -> list[tuple[int, int]]:
        """The (first, last) path indices of each sortie from ``start`` to the path's end,
        each the longest run that fits ``cap_s`` seconds; it stops once there are more
        than ``most``. ``ended_at``: where the sortie before ``start`` ended, if any.
        Under a cap below the endurance (evening out), a leg that does not fit is refused
        instead of left out: the split without the cap flies it if a battery can."""
        ends: list[tuple[int, int]] = []
        while start < len(self.uv) and (most is None or len(ends) <= most):
            last = int(self._longest_run(start, math.inf, first=not ends, cap_s=cap_s))
            if last == start == ended_at:
                if cap_s < self.max_time_s:
                    raise SortieError(f"path waypoint {start}: the leg on from it does not "
                                      f"fit {cap_s / 60:.1f} min")
                start += 1  # not even the leg on from the last sortie's end fits
                continue
            ends.append((start, last))
            start, ended_at = self._resume(last), last
        return ends

    def _resume(self, last: int) -> int:
        """Where the sortie after one ending at path point ``last`` starts: at that point, so
        that the leg on from it is flown too (the tracks see all the path sees); past the
        path's end once it is flown."""
        return last if last < len(self.uv) - 1 else len(self.uv)

    def _balanced(self, ends: list[tuple[int, int]]) -> list[tuple[int, int]]:
        """The same number of sorties with the last ones (:data:`BALANCE_TAIL`) evened out,
        so that the last one is no stub after full ones: the greedy split of what they fly
        again, under battery time caps just above their mean (:data:`BALANCE_STEPS`), the
        first that takes no more sorties. The sorties before are full and stay as they are."""
        if len(ends) < 2:
            return ends
        tail = min(len(ends), BALANCE_TAIL)
        start = ends[-tail][0]
        ended_at = ends[-tail - 1][1] if len(ends) > tail else None
        times = [self._seconds(self._polyline(self._leg_out(first), first, last),
                               self._sized_end) for first, last in ends[-tail:]]
        mean = sum(times) / tail
        for step in BALANCE_STEPS:
            cap = mean * step
            if cap >= max(times):
                break
            try:
                split = self._ends(start, cap, most=tail, ended_at=ended_at)
            except SortieError:  # a waypoint or a leg out of reach at this cap
                continue
            if len(split) <= tail:
                return ends[:-tail] + split
        return ends

    def _greedy(self) -> Patrol:
        sorties: list[Sortie] = []
        start, flown_m, stopped_by = 0, 0.0, "path end"
        while start < len(self.uv):
            budget_left = self._budget_left(flown_m)
            last = self._longest_run(start, budget_left, first=not sorties)
            if last is None:
                stopped_by = "budget"
                break
            if sorties and last == start == sorties[-1].path_last:
                start += 1  # not even the leg on from the last sortie's end fits
                continue
            sortie = self._build(len(sorties) + 1, start, last)
            sorties.append(sortie)
            flown_m += sortie.length_m
            start = self._resume(last)
        return Patrol(tuple(sorties), tuple(self.plan.grid.to_local(*self.home)),
                      self.home_source, stopped_by, len(self.uv), self._shares())

    def _shares(self) -> tuple[float, float, float] | None:
        """What the sorties' tracks saw, as shares of R, of the free field and of the field
        inside the margins (none for a plan without R)."""
        return None if self.plan.reach is None else self.plan.reach.shares(self.covered)

    def _budget_left(self, flown_m: float) -> float:
        if self.limits.budget_km is None:
            return math.inf
        return self.limits.budget_km * 1000.0 - flown_m

    @property
    def _sized_end(self) -> str:
        """The end a run is sized with: loiter as itself, RTL as the safe leg and a landing
        (RTL is only used where it fits too, see ``_rtl_fits``)."""
        return "loiter" if self.settings.end == "loiter" else "land"

    def _seconds(self, polyline: list[Point], end_used: str) -> float:
        """Modelled arming-to-disarming time of a sortie over ``polyline`` (home first)."""
        return self.model.sortie_time(np.array(polyline, float), self.settings.altitude_m,
                                      end_used).total_s

    def _longest_run(self, start: int, budget_left: float, first: bool,
                     cap_s: float | None = None) -> int | None:
        """The last path index of the longest run from ``start`` that fits ``cap_s`` seconds
        (the endurance by default); None: budget."""
        cap_s = self.max_time_s if cap_s is None else cap_s
        out = self._leg_out(start)
        head = [self.home, *out, tuple(self.uv[start])]
        out_m = path_length(head)
        ends = np.arange(start, len(self.uv))
        run_m = self.cumulative[ends] - self.cumulative[start]
        bound_m = out_m + run_m + self.home_gap[ends]
        altitude = self.settings.altitude_m
        bound_s = (self.model.takeoff_s(altitude) + self.model.landing_s(altitude)
                   + self.path_time[ends] - self.path_time[start]
                   + (out_m + self.home_gap[ends]) / self.model.cruise_m_s)
        bound_items = count_items(self._waypoint_count(len(out) + 1 + ends - start),
                                  self.settings)
        fits = ((bound_m <= budget_left) & (bound_s <= cap_s)
                & (bound_items <= self.limits.max_items))
        for last in ends[fits][::-1]:
            polyline = self._polyline(out, start, int(last))
            if (path_length(polyline) <= budget_left
                    and self._seconds(polyline, self._sized_end) <= cap_s
                    and self._sortie_items(out, start, int(last)) <= self.limits.max_items):
                return int(last)
        return self._refuse(start, out, budget_left, first)

    def _refuse(self, start: int, out: list[Point], budget_left: float, first: bool) -> None:
        """Explain why not even one waypoint fits (or stop at the budget, not at the first)."""
        region = int(self.plan.path.region[start])
        round_trip = self._polyline(out, start, start)
        round_trip_m = path_length(round_trip)
        if round_trip_m > budget_left:
            if not first:
                return None
            raise SortieError(
                f"budget {self.limits.budget_km:g} km is less than the first sortie's "
                f"{round_trip_m / 1000:.2f} km round trip to sub-region {region}"
            )
        round_trip_s = self._seconds(round_trip, self._sized_end)
        if round_trip_s > self.max_time_s:
            raise SortieError(
                f"sub-region {region} (path waypoint {start}) is {round_trip_m / 1000:.2f} km "
                f"from home and back by the safe legs, {round_trip_s / 60:.1f} min with take-off "
                f"and landing at {self.settings.speed_m_s:g} m/s as {self.settings.firmware} "
                f"flies it; --endurance-min is {self.limits.endurance_min:g}"
            )
        raise SortieError(
            f"sub-region {region} (path waypoint {start}): the safe legs there and back need "
            f"{self._sortie_items(out, start, start)} mission items; --max-items is "
            f"{self.limits.max_items}"
        )

    def _leg_out(self, start: int) -> list[Point]:
        """Waypoints from home to path point ``start``, without home and without the point."""
        back = self.leg_home(start)
        return back[-2::-1] if len(back) > 1 else []

    def _polyline(self, out: list[Point], start: int, last: int) -> list[Point]:
        """Home, the safe leg out, the run ``start``..``last`` and the safe leg home."""
        run = [(float(u), float(v)) for u, v in self.uv[start:last + 1]]
        return [self.home, *out, *run, *self.leg_home(last)]

    def _waypoint_count(self, polyline_points: int | np.ndarray) -> np.ndarray:
        """Waypoint items of a polyline: take-off is at its first point (home), and land or
        RTL at its last (home); loiter holds over a final waypoint at home. At least one.
        """
        return np.maximum(1, polyline_points - (1 if self.settings.end == "loiter" else 2))

    def _sortie_items(self, out: list[Point], start: int, last: int) -> int:
        points = len(out) + 1 + (last - start + 1) + len(self.leg_home(last))
        return count_items(int(self._waypoint_count(points)), self.settings)

    def _build(self, index: int, start: int, last: int) -> Sortie:
        out = self._leg_out(start)
        run = [(float(u), float(v)) for u, v in self.uv[start:last + 1]]
        end_used = self.settings.end
        back = self.leg_home(last)
        head = [] if _same(run[0], self.home) and not out else [self.home, *out]
        if end_used == "rtl":
            end_used = "rtl" if self._rtl_fits(head, run) else "land"
            if end_used == "rtl":
                back = [self.home]
        polyline = [*head, *run, *back]
        uv = np.array(polyline, float)
        xy = np.column_stack(self.plan.grid.to_local(uv[:, 0], uv[:, 1]))
        lonlat = np.column_stack(self.plan.local.frame.to_geo(xy[:, 0], xy[:, 1]))
        gate = self._gate(index, xy, lonlat)
        inner = lonlat[1:] if end_used == "loiter" else lonlat[1:-1]
        if len(inner) == 0:
            inner = lonlat[-1:]
        waypoints = tuple((float(lat), float(lon)) for lon, lat in inner)
        length = path_length(polyline)
        added, after = self._cover(uv)
        time = self.model.sortie_time(uv, self.settings.altitude_m, end_used)
        return Sortie(index, uv, xy, lonlat, slice(len(head), len(head) + len(run)), start,
                      last, waypoints, count_items(len(waypoints), self.settings), length,
                      time, self.settings.end, end_used, added, after, gate)

    def _rtl_fits(self, head: list[Point], run: list[Point]) -> bool:
        """Whether RTL may end this sortie: its straight line home passes the gate, and the
        RTL (climb to the return altitude, flight home at the RTL speed, landing) still fits
        the battery (the run was chosen to fit with the safe leg and a landing).
        """
        return (self._seconds([*head, *run, self.home], "rtl") <= self.max_time_s
                and self._straight_home_safe(run[-1]))

    def _straight_home_safe(self, point: Point) -> bool:
        xy = np.column_stack(self.plan.grid.to_local(*np.array([point, self.home]).T))
        try:
            self.plan.check(xy)
        except SafetyViolation:
            return False
        return True

    def _gate(self, index: int, xy: np.ndarray, lonlat: np.ndarray) -> GateResult:
        def describe(leg: int) -> str:
            (lon0, lat0), (lon1, lat1) = lonlat[leg], lonlat[leg + 1]
            return (f"of sortie {index} (lat {lat0:.7f}, lon {lon0:.7f}) -> "
                    f"(lat {lat1:.7f}, lon {lon1:.7f})")

        return self.plan.check(xy, describe)

    def _cover(self, uv: np.ndarray) -> tuple[float, float]:
        """Fractions of the cells coverage counts (R, see :mod:`chaosmission.planning.reach`) this
        sortie newly covers, and covered after it."""
        before = self.covered_cells
        self.covered_cells += mark_covered(self.covered, self.seen, uv,
                                           self.plan.settings.swath_m)
        return ((self.covered_cells - before) / self.free_cells,
                self.covered_cells / self.free_cells)


def _same(a: Point, b: Point) -> bool:
    return a[0] == b[0] and a[1] == b[1]
