"""The one sortie a vehicle command sends: where it comes from, its gate, its plan's report.

Whatever its origin, a sortie passes the independent safety gate again before anything goes
on the link: a .plan file may have been written by another tool or edited by hand.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from chaosmission.core.errors import FieldError, SafetyViolation
from chaosmission.core.items import MissionBundle
from chaosmission.mission.preflight import (
    MissionFacts,
    bundle_time,
    legs_clearance_m,
    mission_facts,
)
from chaosmission.mission.qgc_plan import read_plan
from chaosmission.mission.sorties import DEFAULT_ENDURANCE_MIN
from chaosmission.planning.flight_model import WIND_REFERENCE_M, SortieTime, Wind
from chaosmission.planning.pipeline import Plan
from chaosmission.planning.safety import check_bundle

_SORTIE_NAME = re.compile(r"sortie-(\d+)\.plan")

Say = Callable[[str], None]
"""``say(text)``: a step line for the operator (silent when the command is quiet)."""


@dataclass(frozen=True)
class Sortie:
    """The one sortie a run sends, where it came from, and its plan when planned here."""

    path: Path
    number: int
    count: int
    bundle: MissionBundle
    #: The plan, only when this run planned the field itself.
    plan: Plan | None = None
    #: The wind it is flown in: the one given to this command, else its plan's.
    wind: Wind | None = None

    def flight_time(self, values: dict[str, float] | None = None) -> SortieTime:
        """Its modelled flight time in its wind, with the vehicle's parameter ``values``
        where given."""
        return bundle_time(mission_facts(self.bundle), values, self.wind)


def load_sortie(target: Path, number: int | None, say: Say, plan: Plan | None = None,
                wind: Wind | None = None) -> Sortie:
    """Read sortie ``number`` (default: the first) of a plan folder, or a single .plan file.

    ``plan`` is the plan the folder was just written from, when the command planned it;
    ``wind`` the forecast given to this command (None: the plan's, else calm air).
    """
    sortie = _read_sortie(target, number, say, plan)
    return replace(sortie, wind=wind if wind is not None else planned_wind(sortie))


def _read_sortie(target: Path, number: int | None, say: Say, plan: Plan | None) -> Sortie:
    if target.is_file() and target.suffix.lower() == ".plan":
        if number not in (None, 1):
            raise FieldError(f"{target} is a single sortie; --sortie {number} does not apply")
        return Sortie(target, 1, 1, read_plan(target))
    if not target.is_dir():
        raise FieldError(
            f"{target}: expected a field (.geojson/.json), a plan folder or a .plan file"
        )
    sorties = sortie_files(target)
    chosen = 1 if number is None else number
    if chosen not in sorties:
        raise FieldError(
            f"{target} holds sorties {min(sorties)}..{max(sorties)}; there is no sortie {chosen}"
        )
    if len(sorties) > 1 and number is None:
        say(f"{target} holds {len(sorties)} sorties; sending sortie 1 (choose with --sortie N)")
    path = sorties[chosen]
    return Sortie(path, chosen, len(sorties), read_plan(path), plan)


def sortie_files(folder: Path) -> dict[int, Path]:
    """Map sortie numbers to the folder's ``sortie-NN.plan`` files; refuse a folder without."""
    found = {}
    for path in folder.iterdir():
        match = _SORTIE_NAME.fullmatch(path.name)
        if match and path.is_file():
            found[int(match.group(1))] = path
    if not found:
        raise FieldError(f"{folder}: no sortie-NN.plan files; is it a `chaosmission plan` folder?")
    return found


def check_safe(sortie: Sortie) -> None:
    """Re-run the independent safety gate on the sortie, naming its file on failure."""
    try:
        check_bundle(sortie.bundle)
    except SafetyViolation as exc:
        raise SafetyViolation(f"{sortie.path}: {exc}; not uploaded") from None


def plan_report(sortie: Sortie) -> dict | None:
    """The report.json of the sortie's plan folder, when there is a readable one."""
    try:
        content = json.loads((sortie.path.parent / "report.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return content if isinstance(content, dict) else None


def tracking_allowance(sortie: Sortie) -> float:
    """How far the vehicle may stray from the sortie's legs: the allowance it was planned
    with (its folder's report.json), else how far its legs keep from its own fence."""
    allowance = (plan_report(sortie) or {}).get("tracking_allowance_m")
    if isinstance(allowance, int | float) and math.isfinite(allowance) and allowance >= 0:
        return float(allowance)
    return legs_clearance_m(sortie.bundle)


def planned_wind(sortie: Sortie) -> Wind | None:
    """The wind the sortie's plan was timed in (its report.json), if any."""
    given = ((plan_report(sortie) or {}).get("mission") or {}).get("wind")
    try:
        return None if given is None else Wind(float(given["speed_m_s"]),
                                                float(given["from_deg"]),
                                                float(given.get("height_m", WIND_REFERENCE_M)))
    except (AttributeError, KeyError, TypeError, ValueError):
        return None


def endurance_problem(sortie: Sortie, facts: MissionFacts, values: dict[str, float],
                      endurance_min: float | None) -> list[str]:
    """A line if the sortie, timed with the vehicle's own flight parameters, outlasts the
    endurance it was planned for (its report's, else ``endurance_min``, else the default)."""
    endurance = planned_endurance_min(sortie, endurance_min)
    seconds = bundle_time(facts, values, sortie.wind).total_s
    if seconds <= endurance * 60.0:
        return []
    return [f"flight time: {sortie.path.name} takes {seconds / 60:.1f} min with this vehicle's "
            f"parameters, over the {endurance:g} min endurance it was planned for; plan it "
            "again for this vehicle or with a shorter --endurance-min"]


def planned_endurance_min(sortie: Sortie, endurance_min: float | None) -> float:
    """The endurance the sortie was planned for: its report's, else ``endurance_min``, else
    the default."""
    report = plan_report(sortie) or {}
    planned = (report.get("patrol") or {}).get("endurance_min")
    if isinstance(planned, int | float) and math.isfinite(planned) and planned > 0:
        return float(planned)
    return endurance_min or DEFAULT_ENDURANCE_MIN
