"""``chaosmission show DIR_OR_PLAN``: what a plan folder or a .plan file holds, in brief.

A plan folder is summarised from its report.json (field, path, patrol, one line per
sortie, the vehicle parameters the plan relies on); a single .plan file, which may come
from another tool, from its items: firmware, home, items, the flown length, the flight
time the firmware's flight model gives it and the parameters it relies on. ``--json``
prints the same figures as one JSON object, for scripts.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from chaosmission.cli.printing import duration_text, field_line
from chaosmission.core.errors import ChaosmissionError, FieldError
from chaosmission.field.fence import fence_shapes
from chaosmission.field.projection import LocalFrame
from chaosmission.mission.preflight import (
    bundle_needs,
    bundle_time,
    legs_clearance_m,
    mission_facts,
    parameters_report,
)
from chaosmission.mission.qgc_plan import read_plan
from chaosmission.mission.sorties import meagre_note
from chaosmission.planning.predictability import CORRIDOR_NOTE_SHARE
from chaosmission.planning.safety import bundle_fence_shapes
from chaosmission.vehicle.sortie import sortie_files


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``show`` sub-command."""
    parser = sub.add_parser("show", help="summarise a plan folder or a .plan file",
                            description="Print sorties, items, lengths, flight times and "
                                        "coverage of a `chaosmission plan` folder (from its "
                                        "report.json) or of a single QGroundControl .plan.")
    parser.add_argument("target", metavar="DIR_OR_PLAN",
                        help="a `chaosmission plan` output folder or a .plan file")
    parser.add_argument("--json", action="store_true",
                        help="print the summary as one JSON object instead of text")
    parser.add_argument("--show-seed", action="store_true",
                        help="include a plan folder's seed, which regenerates the whole patrol "
                             "(left out by default, so that a terminal log does not give it "
                             "away; report.json holds it)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Summarise ``args.target`` as text or JSON."""
    target = Path(args.target)
    if target.is_dir():
        summary = folder_summary(target)
        if not args.show_seed:
            summary["seed"] = None
        text = folder_text(summary)
    elif target.is_file():
        summary = plan_file_summary(target)
        text = plan_file_text(summary)
    else:
        raise FieldError(f"{target}: no such file or folder")
    print(json.dumps(summary, indent=2, allow_nan=False) if args.json else text)
    return 0


# -- plan folders ------------------------------------------------------------------------


def folder_summary(folder: Path) -> dict[str, Any]:
    """The figures of a plan folder, from its report.json."""
    report = _read_report(folder)
    return {
        "folder": str(folder),
        "source": report.get("source"),
        "seed": report.get("seed"),
        "subregions": len(report.get("subregions", [])),
        "path": {key: report.get(key) for key in (
            "waypoints", "path_length_m", "coverage_fraction", "swath_m", "free_area_m2")},
        "fence_fit": report.get("fence_fit"),
        "reach": report.get("reach"),
        "mission": report.get("mission"),
        "patrol": report.get("patrol"),
        "sorties": report.get("sorties", []),
        "method": report.get("method"),
        "surveillance": report.get("surveillance"),
        "predictability": report.get("predictability"),
        "tracking_allowance_m": report.get("tracking_allowance_m"),
        "vehicle_parameters": report.get("vehicle_parameters") or [],
        "field": _field(folder, report),
    }


def _field(folder: Path, report: dict[str, Any]) -> str | None:
    """Where the field is and its size, from the first sortie's geofence in the plan's frame
    (None when the folder does not say)."""
    try:
        frame = LocalFrame(float(report["frame"]["lon0"]), float(report["frame"]["lat0"]))
        fence = read_plan(min(sortie_files(folder).items())[1]).fence
        return field_line(frame, frame.geometry_to_local(bundle_fence_shapes(tuple(fence))[0]))
    except (KeyError, TypeError, ValueError, ChaosmissionError):
        return None


def _read_report(folder: Path) -> dict[str, Any]:
    path = folder / "report.json"
    try:
        content = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FieldError(f"{folder}: no report.json; is it a `chaosmission plan` folder?"
                         ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FieldError(f"{path}: cannot be read as JSON ({exc})") from None
    if not isinstance(content, dict):
        raise FieldError(f"{path}: expected a JSON object")
    return content


def predictability_text(score: dict[str, Any]) -> str:
    """The predictability block of a report in one line (see chaosmission.planning.predictability);
    a reading without a value (a phase, or a field, where the blind guess is exact) shows
    as a dash. Where a phase cannot hide by its nature (corridors, laps) it says why, so
    that a low figure is read as the field's, not as a fault."""
    def reading(value: float | None) -> str:
        return "-" if value is None else f"{value:.2f}"

    phases = ", ".join(f"{name} {reading(entry['score'])} ({entry['waypoint_share']:.0%})"
                       for name, entry in score["phases"].items()
                       if entry["waypoint_share"])
    corridors = score.get("corridor_area_share") or 0.0
    note = (f"; {corridors:.0%} of the free area lies in corridors under two swaths wide, "
            "which a path sweeps end to end with little room to hide"
            ) if corridors >= CORRIDOR_NOTE_SHARE else ""
    if score["phases"]["lap"]["waypoint_share"]:
        note += ("; laps sweep corridors and the edge strips of sub-regions for the least "
                 "path, and an observer who sees one start knows its corners "
                 "(--stealth high flies none, for more path per coverage)")
    return (f"unpredictability: {reading(score['all'])} of the blind guess's error over "
            f"waypoints, {reading(score['timed'])} over flight time (1 = the observer learns "
            f"nothing; {score['waypoints_guessed']} of {score['waypoints']} waypoints "
            f"guessed); by phase: {phases}{note}")


def folder_text(summary: dict[str, Any]) -> str:
    """The folder summary as a few lines and a table of sorties."""
    path, patrol = summary["path"], summary["patrol"]
    seed = "seed hidden (--show-seed)" if summary["seed"] is None else f"seed {summary['seed']}"
    lines = [f"plan folder {summary['folder']}: {summary['source'] or 'field'}, {seed}"]
    if summary.get("field"):
        lines.append(f"  {summary['field']}")
    if path.get("path_length_m") is not None:
        lines.append(f"  path: {summary['subregions']} sub-regions, {path['waypoints']} "
                     f"waypoints, {path['path_length_m'] / 1000:.1f} km, coverage "
                     f"{_percent(path['coverage_fraction'])} at a {path['swath_m']:g} m swath")
    reach = summary.get("reach")
    if reach:
        lines.append(f"  coverage counts what the camera can reach (R): "
                     f"{reach['reach_area_m2']:.0f} m2, {_percent(reach['reach_share_of_field'])}"
                     f" of the {reach['field_area_m2']:.0f} m2 free field")
    flown = (patrol or {}).get("coverage")
    if flown:
        lines.append(f"  the sorties' tracks see {_percent(flown['of_reach'])} of R, "
                     f"{_percent(flown['of_field'])} of the free field, "
                     f"{_percent(flown['of_field_inside_margins'])} of it inside the margins")
    score = summary.get("predictability")
    if score:
        lines.append("  " + predictability_text(score))
    watch = summary.get("surveillance")
    if watch and watch.get("revisit_mean_min") is not None:
        curve = " ".join(f"{c:.0%}" for c in watch["coverage_curve"])
        lines.append(f"  surveillance ({summary.get('method')} method, at "
                     f"{watch['speed_m_s']:g} m/s): revisit every {watch['revisit_mean_min']:.1f} "
                     f"min on average, at worst {watch['revisit_max_min']:.1f} min; largest "
                     f"never-covered patch {watch['largest_gap_m2']:.0f} m2")
        lines.append(f"  coverage after each tenth of the path: {curve}")
    fit = summary["fence_fit"]
    if fit:
        lines.append(f"  fence: {fit['vertices_before']} -> {fit['vertices_after']} vertices, "
                     f"{fit['free_area_lost_m2']:.0f} m2 of free area given up")
    if patrol:
        plural = "" if patrol["sorties"] == 1 else "s"
        lines.append(f"  patrol: {patrol['sorties']} sortie{plural}, {patrol['items']} items, "
                     f"{patrol['length_m'] / 1000:.1f} km, "
                     f"{duration_text(patrol['flight_time_s'])} in the air; "
                     f"home: {patrol['home']}; stopped by {patrol['stopped_by']}")
        assumed = (summary["mission"] or {}).get("flight_times_assume")
        if assumed:
            lines.append(f"  flight times assume {assumed}")
    if summary["sorties"]:
        lines.append(f"  {'sortie':>6} {'items':>6} {'km':>7} {'min':>6} {'end':>7} "
                     f"{'+cover':>7} {'covered':>8}")
        lines += [
            f"  {s['sortie']:>6} {s['items']:>6} {s['length_m'] / 1000:>7.2f} "
            f"{s['flight_time_s'] / 60:>6.1f} {s['end_used']:>7} "
            f"{_percent(s['coverage_added']):>7} {_percent(s['coverage_after']):>8}"
            for s in summary["sorties"]
        ]
        note = meagre_note([s["coverage_added"] for s in summary["sorties"]],
                           [s["flight_time_s"] for s in summary["sorties"]])
        if note:
            lines.append(f"  {note}")
    else:
        lines.append("  no sorties in this folder's report")
    lines += parameter_lines(summary["vehicle_parameters"], (summary["mission"] or {}).get(
        "firmware"))
    return "\n".join(lines)


def parameter_lines(parameters: list[dict], firmware: str | None) -> list[str]:
    """The vehicle parameters a plan relies on, one line each (``upload`` checks them)."""
    if not parameters:
        return []
    lines = [f"  vehicle parameters this plan relies on ({firmware}; upload checks them):"]
    lines += [f"    {p['name']} {p['needed']}: {p['why']}" for p in parameters]
    return lines


# -- single .plan files -------------------------------------------------------------------


def plan_file_summary(path: Path) -> dict[str, Any]:
    """The figures of one .plan file, from its items."""
    if path.suffix.lower() != ".plan":
        raise FieldError(f"{path}: expected a plan folder or a .plan file")
    bundle = read_plan(path)
    facts = mission_facts(bundle)
    time = bundle_time(facts)
    shapes = fence_shapes(bundle.fence)
    length = float(np.hypot(*np.diff(facts.points_xy, axis=0).T).sum())
    return {
        "plan": str(path),
        "firmware": bundle.firmware,
        "home": list(bundle.home),
        "items": len(bundle.mission),
        "positions": len(facts.points_xy),
        "length_m": round(length, 2),
        "altitude_m": facts.altitude_m,
        "speed_m_s": facts.speed_m_s,
        "flight_time_s": round(time.total_s, 1),
        "takeoff_s": round(time.takeoff_s, 1),
        "landing_s": round(time.landing_s, 1),
        "end": facts.end,
        "fence": {"inclusions": sum(s.inclusion for s in shapes),
                  "exclusions": sum(not s.inclusion for s in shapes),
                  "items": len(bundle.fence)},
        "rally": len(bundle.rally),
        "vehicle_parameters": parameters_report(bundle_needs(facts, legs_clearance_m(bundle))),
    }


def plan_file_text(summary: dict[str, Any]) -> str:
    """The .plan summary as a few lines."""
    lat, lon, alt = summary["home"]
    fence = summary["fence"]
    return "\n".join([
        f"plan file {summary['plan']} ({summary['firmware']})",
        f"  home: lat {lat:.7f}, lon {lon:.7f}, {alt:g} m AMSL",
        f"  mission: {summary['items']} items, {summary['positions']} positions, "
        f"{summary['length_m'] / 1000:.2f} km, ends with {summary['end']}",
        f"  estimated flight time: {duration_text(summary['flight_time_s'])} at "
        f"{summary['speed_m_s']:g} m/s and {summary['altitude_m']:g} m, arming to disarming, "
        f"as {summary['firmware']} flies it in calm air with default parameters (take-off "
        f"{summary['takeoff_s']:.0f} s, landing {summary['landing_s']:.0f} s)",
        f"  fence: {fence['inclusions']} inclusion and {fence['exclusions']} exclusion "
        f"shapes, {fence['items']} items; rally points: {summary['rally']}",
        *parameter_lines(summary["vehicle_parameters"], summary["firmware"]),
    ])


def _percent(fraction: float | None) -> str:
    return "-" if fraction is None else f"{fraction:.1%}"

