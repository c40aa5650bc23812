"""``chaosmission plan FIELD --out DIR``: plan a field and write the plan folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from chaosmission.cli.options import add_mission_options, add_plan_options
from chaosmission.cli.planning import plan_into
from chaosmission.cli.printing import field_line


def run(args: argparse.Namespace) -> int:
    """Plan, write, and print a short summary."""
    plan, out = plan_into(args, Path(args.out))
    m = plan.metrics
    print(f"planned {args.field}: {len(plan.decomposition.subregions)} sub-regions, "
          f"{m.waypoints} waypoints, {m.path_length_m / 1000:.1f} km, NT {m.nt}, "
          f"coverage {m.coverage_fraction:.1%} at swath {m.swath_m:g} m, seed {plan.seed}")
    print(field_line(plan.local.frame, plan.local.geofence))
    if plan.unreachable_pieces:
        print(f"left out {plan.unreachable_m2:.0f} m2 of free area in {plan.unreachable_pieces} "
              "pocket(s) that the margins cut off from the rest (no safe way in)")
    print(f"wrote {out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``plan`` sub-command."""
    parser = sub.add_parser("plan", help="plan a chaotic patrol for a field",
                            description="Plan a chaotic coverage patrol for a field (GeoJSON or "
                                        "QGroundControl .plan) and write the plan folder.")
    parser.add_argument("field", help="field file: GeoJSON FeatureCollection or .plan")
    parser.add_argument("--out", required=True, help="output folder (created or replaced)")
    add_plan_options(parser)
    add_mission_options(parser)
    parser.set_defaults(run=run)
