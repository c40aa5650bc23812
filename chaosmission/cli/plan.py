"""``chaosmission plan FIELD --out DIR``: plan a field and write the plan folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from chaosmission.cli.options import add_mission_options, add_plan_options, mission_settings_from
from chaosmission.cli.planning import PlannedFolder, plan_folder
from chaosmission.cli.printing import duration_text, field_line
from chaosmission.mission.exports import times_assume
from chaosmission.mission.sorties import meagre_note


def run(args: argparse.Namespace) -> int:
    """Plan, write, and print a short summary (only its last line with --quiet)."""
    planned = plan_folder(args, Path(args.out))
    plan, out = planned.plan, planned.folder
    m = plan.metrics
    if not args.quiet:
        print(f"planned {args.field}: {len(plan.decomposition.subregions)} sub-regions, "
              f"{m.waypoints} waypoints, {m.path_length_m / 1000:.1f} km, NT {m.nt}, "
              f"coverage {m.coverage_fraction:.1%} at swath {m.swath_m:g} m"
              + (f", seed {plan.seed}" if args.show_seed else ""))
        if plan.reach is not None:
            print(f"coverage counts what the camera can reach from the flyable area: "
                  f"{plan.reach.reach_area_m2:.0f} m2, {plan.reach.reach_share:.1%} of the "
                  f"{plan.reach.field_area_m2:.0f} m2 free field (fence minus no-fly zones)")
        print(field_line(plan.local.frame, plan.local.geofence))
        if plan.unreachable_pieces:
            print(f"left out {plan.unreachable_m2:.0f} m2 of free area in "
                  f"{plan.unreachable_pieces} pocket(s) that the margins cut off from the rest "
                  "(no safe way in)")
        note = meagre_note([s.coverage_added for s in planned.patrol.sorties],
                           [s.flight_time_s for s in planned.patrol.sorties])
        if note:
            print(note)
        print(f"altitudes are above the take-off point (home), not above the ground under "
              f"the path: flight {args.altitude_m:g} m, ceiling {args.max_altitude_m:g} m")
        print(f"flight times assume {times_assume(mission_settings_from(args))}")
        print(f"wrote {out}")
    print(at_a_glance(planned))
    return 0


def at_a_glance(planned: PlannedFolder) -> str:
    """The plan in one line: sorties, time in the air, coverage, the largest patch the
    patrol never sees, and where the folder is."""
    patrol = planned.patrol
    count = len(patrol.sorties)
    covered = patrol.coverage_after[-1] if patrol.sorties else 0.0
    gap_m2 = planned.plan.metrics.surveillance.largest_gap_m2
    return (f"{count} sortie{'' if count == 1 else 's'}, "
            f"{duration_text(patrol.total_flight_time_s)} in the air, coverage {covered:.1%}, "
            f"largest unseen patch {gap_m2:.0f} m2, plan folder {planned.folder}")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``plan`` sub-command."""
    parser = sub.add_parser("plan", help="plan a chaotic patrol for a field",
                            description="Plan a chaotic coverage patrol for a field (GeoJSON, "
                                        "KML/KMZ or QGroundControl .plan) and write the plan "
                                        "folder.")
    parser.add_argument("field", help="field file: GeoJSON FeatureCollection, KML/KMZ or .plan")
    parser.add_argument("--out", required=True, help="output folder (created or replaced)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar; print only the last line (sorties, flight time, "
                             "coverage, largest unseen patch, folder) and warnings")
    add_plan_options(parser)
    add_mission_options(parser)
    parser.set_defaults(run=run)
