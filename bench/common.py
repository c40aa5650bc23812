"""Shared pieces of the coverage and predictability benchmarks: fields and baselines.

Every method is measured on the same grid with the same yardstick: the path length at
which a coverage level is first reached, plus the safe leg back home from that point
(the return is part of what a drone flies), as a multiple of the lawnmower ideal A / w.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from chaosmission.field.projection import LocalField, LocalFrame
from chaosmission.planning.coverage import cover
from chaosmission.planning.decomposition import Rect
from chaosmission.planning.metrics import (
    cumulative_length,
    cumulative_time,
    legs_reaching,
    path_length,
)
from chaosmission.planning.pipeline import (
    PASS_COVERAGE,
    STEALTH,
    Plan,
    PlanSettings,
    plan_field,
)
from chaosmission.planning.routing import route

REPO = Path(__file__).resolve().parents[1]
LEVELS = (0.90, 0.95, 0.99)
FRAME = LocalFrame(8.55, 47.40)


@dataclass(frozen=True)
class Case:
    """A field to measure on, with the swath and margins it is measured with."""

    name: str
    field: str | LocalField
    swath_m: float
    margins: tuple[float, float]


def square_case() -> Case:
    """The issue's square: 100 m x 100 m, 5 m swath, 1 m cells, no margins."""
    return Case("square", LocalField(FRAME, shapely.box(0, 0, 100, 100), (), None), 5.0,
                (0.0, 0.0))


def random_case(seed: int) -> Case:
    """A 300 m x 200 m field with four random no-fly zones, 10 m swath, default margins."""
    rng = np.random.default_rng(seed)
    zones: list[shapely.Polygon] = []
    while len(zones) < 4:
        cx, cy = rng.uniform([40, 40], [260, 160])
        w, h = rng.uniform(10, 40, 2)
        zone = shapely.affinity.rotate(shapely.box(cx - w, cy - h / 2, cx + w, cy + h / 2),
                                       rng.uniform(0, 90))
        if all(zone.distance(z) > 30 for z in zones):
            zones.append(zone)
    field = LocalField(FRAME, shapely.box(0, 0, 300, 200), tuple(zones), (20.0, 20.0))
    return Case(f"random-{seed}", field, 10.0, (5.0, 10.0))


def mission_cases() -> list[Case]:
    """Every example field in missions/, 10 m swath, default margins."""
    return [Case(p.stem, str(p), 10.0, (5.0, 10.0))
            for p in sorted((REPO / "missions").glob("*.geojson"))]


def settings(case: Case, **kwargs) -> PlanSettings:
    """PlanSettings for a case (seed and method options from ``kwargs``)."""
    return PlanSettings(swath_m=case.swath_m, fence_margin_m=case.margins[0],
                        nofly_margin_m=case.margins[1], **kwargs)


def lengths_to_levels(plan: Plan, uv: np.ndarray, levels=LEVELS, routed: bool = True
                      ) -> list[float]:
    """Per level, the length flown until it is reached plus the safe leg home from there
    (the straight line when not ``routed``: the lawnmower's points may lie on the free
    region's edge, outside every sub-region), as a multiple of A / w (nan where the path
    never reaches the level)."""
    ideal = plan.grid.free_area_m2 / plan.settings.swath_m
    return _to_levels(plan, uv, levels, routed, cumulative_length(uv), path_length, ideal)


def times_to_levels(plan: Plan, uv: np.ndarray, levels=LEVELS, routed: bool = True
                    ) -> list[float]:
    """Per level, the modelled flight time until it is reached plus the safe leg home from
    there (see :func:`lengths_to_levels`), as a multiple of A / (w V): the lawnmower ideal
    flown at the cruise speed without a corner (nan where the path never reaches it)."""
    model = plan.settings.flight_model
    ideal = plan.grid.free_area_m2 / plan.settings.swath_m / model.cruise_m_s
    return _to_levels(plan, uv, levels, routed, cumulative_time(uv, model),
                      lambda leg: float(model.leg_times(leg).sum()), ideal)


def _to_levels(plan: Plan, uv: np.ndarray, levels, routed: bool, along: np.ndarray,
               home_cost, ideal: float) -> list[float]:
    """Per level, ``along`` at the leg that reaches it plus ``home_cost`` of the way home."""
    out = []
    for leg in legs_reaching(plan.grid, uv, plan.settings.swath_m, levels):
        if leg is None:
            out.append(math.nan)
            continue
        home = route(plan.decomposition, tuple(uv[leg + 1]), tuple(uv[0])) if routed else [
            uv[0]]
        out.append((float(along[1:][leg]) + home_cost(np.vstack([uv[leg + 1], home]))) / ideal)
    return out


class UniformPolicy:
    """Uniform random waypoints in each rectangle (a yardstick, not a patrol method)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def _point(self, rect: Rect) -> tuple[float, float]:
        return (float(self.rng.uniform(rect.u0, rect.u1)), float(self.rng.uniform(rect.v0,
                                                                               rect.v1)))

    def begin(self, start):  # noqa: D102
        pass

    def perimeter(self, rect, point):  # noqa: D102
        return np.empty((0, 2))

    def cover(self, rect, point, n):  # noqa: D102
        return np.array([self._point(rect) for _ in range(n)]).reshape(-1, 2)

    def step(self, rect, point):  # noqa: D102
        return self._point(rect)

    def done(self):  # noqa: D102
        return False

    def revisit(self, decomposition, targets):  # noqa: D102
        return None

    def unfinished(self, decomposition):  # noqa: D102
        return []

    def enter(self, rects, point, completing):  # noqa: D102
        return 0, np.empty((0, 2))

    def has_gaps(self, rect):  # noqa: D102
        return False


def uniform_path(plan: Plan, n1: int, seed: int) -> np.ndarray:
    """Uniform random waypoints through the paper's connected-path, from the plan's start."""
    rng = np.random.default_rng(seed)
    path = cover(plan.decomposition, tuple(plan.path.uv[0]), n1, 1, "cw", rng,
                 UniformPolicy(rng))
    return path.uv


def lawnmower_path(plan: Plan) -> np.ndarray:
    """Boustrophedon lines one swath apart over the free region (grid frame), each line
    clipped to the free region and joined to the next by a straight connection: the
    ideal's practical form (its connections are not checked for safety)."""
    region = plan.grid.free_region
    umin, vmin, umax, vmax = region.bounds
    w = plan.settings.swath_m
    points: list[tuple[float, float]] = []
    for k, v in enumerate(np.arange(vmin + w / 2, vmax, w)):
        line = shapely.LineString([(umin - 1, v), (umax + 1, v)]).intersection(region)
        pieces = sorted((tuple(p.coords) for p in getattr(line, "geoms", [line]) if
                         p.length > 0), key=lambda c: min(c[0][0], c[-1][0]))
        if k % 2:
            pieces = [tuple(reversed(c)) for c in reversed(pieces)]
        for c in pieces:
            a, b = (c[0], c[-1]) if (c[0][0] < c[-1][0]) != bool(k % 2) else (c[-1], c[0])
            points.extend([a, b])
    return np.array(points)


def koopman(level: float) -> float:
    """Random straight lines (Koopman): coverage 1 - exp(-L w / A), so L / (A / w)."""
    return -math.log(1.0 - level)


# The command's default guided plan (one complete pass, until PASS_COVERAGE of R) and
# --complete (one loop, then the completion phase until every cell of R is seen).
VARIANTS = {"default": {"until_coverage": PASS_COVERAGE},
            "complete": {"until_coverage": None, "complete": True}}


def variant(text: str) -> tuple[str, dict]:
    """A named variant of the command's plan, for bench/reach.py and bench/predictability.py:
    ``default``, ``complete``, or ``NAME:key=value,key=value`` with PlanSettings fields
    (numbers, true/false, none, or text; stealth=low|high too).

    The command's own rule fills in ``until_coverage``: one loop without ``complete`` is the
    default complete pass (PASS_COVERAGE of R), so that ``greedy:accept_share=1`` differs
    from ``default`` in its acceptance share alone, not also in where it stops.
    """
    if ":" not in text:
        return text, dict(VARIANTS[text])
    name, spec = text.split(":", 1)
    options: dict = {}
    for item in filter(None, spec.split(",")):
        key, value = item.split("=", 1)
        low = value.lower()
        if key == "stealth":
            options.update(STEALTH[value])
            continue
        options[key] = (True if low == "true" else False if low == "false" else None
                        if low == "none" else _number(value))
    if "until_coverage" not in options:
        one_pass = (not options.get("complete") and options.get("loops", 1) == 1
                    and options.get("method", "guided") == "guided")
        options["until_coverage"] = PASS_COVERAGE if one_pass else None
    return name, options


def _number(text: str) -> int | float | str:
    """``text`` as an int, else a float, else itself."""
    try:
        return int(text)
    except ValueError:
        try:
            return float(text)
        except ValueError:
            return text


def plan(case: Case, **kwargs) -> Plan:
    """Plan a case."""
    return plan_field(case.field, settings(case, **kwargs))


def write_csv(path: str, rows: list[dict]) -> None:
    """Write benchmark rows (dicts with the same keys) to a CSV file, creating its folder."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {out}")
