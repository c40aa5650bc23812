"""``chaosmission plan FIELD --out DIR``: plan a field and write the plan folder."""

from __future__ import annotations

import argparse
import math
from contextlib import ExitStack
from pathlib import Path

from chaosmission.coverage import ORDERS
from chaosmission.errors import ChaosmissionError
from chaosmission.exports import add_mission_options, exporter_from, load_fitted_field
from chaosmission.guided import ACCEPT_SHARE, DEFAULT_CANDIDATES, LAP_MIN_SWATHS
from chaosmission.metrics import DEFAULT_SWATH_M
from chaosmission.outputs import check_output_folder, staged_folder, write_path
from chaosmission.pipeline import (
    DEFAULT_FENCE_MARGIN_M,
    DEFAULT_N1,
    DEFAULT_NOFLY_MARGIN_M,
    DEFAULT_RESOLUTION_M,
    PASS_COVERAGE,
    STEALTH,
    Plan,
    PlanSettings,
    plan_field,
    tracking_allowance,
)


class UsageError(ChaosmissionError):
    """A command-line value that parses but makes no sense."""

    exit_code = 2


def _grid_angle(text: str) -> float | str:
    if text == "auto":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'auto' or degrees, got {text!r}") from None


def add_plan_options(parser: argparse.ArgumentParser) -> None:
    """Every planning option, shared by ``plan``, ``upload`` and ``fly``."""
    g = parser.add_argument_group("planning")
    g.add_argument("--seed", type=int, default=None,
                   help="integer seed to replay a patrol; default: 128 secure random bits, "
                        "recorded in report.json")
    g.add_argument("--k", type=float, default=8.0,
                   help="Standard map parameter K (default 8: full mapping, largest Lyapunov "
                        "exponent in the paper)")
    g.add_argument("--n1", type=int, default=DEFAULT_N1,
                   help=f"chaotic iterations per loop, split by sub-region area "
                        f"(default {DEFAULT_N1})")
    g.add_argument("--loops", type=int, default=1,
                   help="loops of the coverage connected-path (default 1); guided: each "
                        "loop is a new pass over the whole field, lap included")
    g.add_argument("--order", choices=ORDERS, default="cw",
                   help="order of sub-regions: clockwise, counter-clockwise, or random per loop")
    g.add_argument("--resolution-m", type=float, default=DEFAULT_RESOLUTION_M,
                   help=f"grid cell size in metres (default {DEFAULT_RESOLUTION_M:g})")
    g.add_argument("--fence-margin-m", type=float, default=DEFAULT_FENCE_MARGIN_M,
                   help=f"keep this far inside the geofence (default {DEFAULT_FENCE_MARGIN_M:g})")
    g.add_argument("--nofly-margin-m", type=float, default=DEFAULT_NOFLY_MARGIN_M,
                   help=f"keep this far from no-fly zones (default {DEFAULT_NOFLY_MARGIN_M:g})")
    g.add_argument("--swath-m", type=float, default=DEFAULT_SWATH_M,
                   help=f"sensor swath width for the coverage figures "
                        f"(default {DEFAULT_SWATH_M:g})")
    g.add_argument("--grid-angle", type=_grid_angle, default="auto",
                   help="grid rotation in degrees, or 'auto' to align it with the field")
    g.add_argument("--decomposition", default="best",
                   choices=["best", "paper", "top_bottom", "bottom_top", "left_right",
                            "right_left", "greedy_rows", "greedy_columns", "largest_first"],
                   help="sub-region decomposition: fewest sub-regions over all methods (best), "
                        "over the paper's four merge directions (paper), or one by name")
    g.add_argument("--method", choices=["guided", "paper"], default="guided",
                   help="guided (default): secret-keyed Standard-map candidates chosen by "
                        "coverage; paper: the paper's covering procedure as written")
    g.add_argument("--candidates", type=int, default=DEFAULT_CANDIDATES,
                   help=f"guided: keyed orbits to choose each waypoint from (default "
                        f"{DEFAULT_CANDIDATES}); more cover faster but are easier to predict")
    g.add_argument("--accept-share", type=float, default=ACCEPT_SHARE, metavar="S",
                   help=f"guided: candidates within this share (0-1] of the best coverage per "
                        f"metre may be flown, the one farthest from an observer's likely guess "
                        f"is (default {ACCEPT_SHARE:g}); 1 is pure greed; lower gives up more "
                        f"coverage per metre for room to steer (bench/predictability.py "
                        f"prints the trade-off)")
    g.add_argument("--until-coverage", type=float, default=None, metavar="F",
                   help="guided: fly until this share (0-1] of what the camera can reach is "
                        "seen, then go home; replaces --loops (default with one loop: "
                        f"{PASS_COVERAGE:g}, one complete pass)")
    g.add_argument("--complete", action="store_true",
                   help="guided: finish with a completion phase that sees every cell the "
                        "camera can reach (in the last pass, with --loops)")
    g.add_argument("--stealth", choices=list(STEALTH), default="default",
                   help="guided: low laps every sub-region with room for it and every long "
                        "corridor (least path for coverage, but the laps' corners can be "
                        "foreseen); default laps only "
                        f"sub-regions {LAP_MIN_SWATHS:g} swaths across; "
                        "high flies no laps "
                        "(about 10 %% more path to 90 %% coverage; README, bench/"
                        "predictability.py)")
    g.add_argument("--no-predictability", action="store_true",
                   help="guided: skip the plan's own unpredictability score in report.json "
                        "(an observer who knows the method guesses a sample of the waypoints "
                        "while they are planned, which costs planning time)")
    g.add_argument("--no-perimeter", action="store_true",
                   help="guided: no lap of any sub-region's edges, edge candidates in every "
                        "sub-region instead (as --stealth high does)")


FINITE_OPTIONS = ("k", "resolution_m", "fence_margin_m", "nofly_margin_m", "swath_m")
MAX_N1 = 10_000_000


def _check_numbers(args: argparse.Namespace) -> None:
    """Refuse values that parse but cannot be planned with: not finite, negative, huge."""
    for name in FINITE_OPTIONS:
        if not math.isfinite(getattr(args, name)):
            raise UsageError(f"--{name.replace('_', '-')} must be a finite number")
    if isinstance(args.grid_angle, float) and not math.isfinite(args.grid_angle):
        raise UsageError("--grid-angle must be 'auto' or a finite number of degrees")
    for name in ("fence_margin_m", "nofly_margin_m"):
        if getattr(args, name) < 0:
            raise UsageError(f"--{name.replace('_', '-')} must not be negative")
    if args.seed is not None and args.seed < 0:
        raise UsageError("--seed must be a non-negative integer")
    if args.n1 > MAX_N1:
        raise UsageError(f"--n1 must be at most {MAX_N1}")


def settings_from(args: argparse.Namespace) -> PlanSettings:
    """The PlanSettings the parsed options ask for."""
    _check_numbers(args)
    for name in ("n1", "loops"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name} must be at least 1, got {getattr(args, name)}")
    for name in ("resolution_m", "swath_m"):
        if not getattr(args, name) > 0:
            raise UsageError(f"--{name.replace('_', '-')} must be positive")
    until = getattr(args, "until_coverage", None)
    if until is not None and not 0 < until <= 1:
        raise UsageError(f"--until-coverage must be in (0, 1], got {until}")
    if (until is None and not getattr(args, "complete", False) and args.loops == 1
            and getattr(args, "method", "guided") == "guided"):
        until = PASS_COVERAGE
    if getattr(args, "candidates", DEFAULT_CANDIDATES) < 1:
        raise UsageError("--candidates must be at least 1")
    share = getattr(args, "accept_share", ACCEPT_SHARE)
    if not 0 < share <= 1:  # also refuses nan
        raise UsageError(f"--accept-share must be in (0, 1], got {share}")
    firmware = getattr(args, "firmware", None) or PlanSettings.firmware
    allowance = getattr(args, "tracking_allowance_m", None)
    if allowance is None:
        allowance = tracking_allowance(firmware)
    elif not (math.isfinite(allowance) and allowance >= 0):
        raise UsageError("--tracking-allowance-m must be a finite distance >= 0")
    speed = getattr(args, "speed_m_s", None) or PlanSettings.speed_m_s
    if not (math.isfinite(speed) and speed > 0):
        raise UsageError("--speed-m-s must be a positive number")
    return PlanSettings(
        method=getattr(args, "method", "guided"),
        candidates=getattr(args, "candidates", DEFAULT_CANDIDATES),
        accept_share=share,
        **_stealth(args),
        score_predictability=not getattr(args, "no_predictability", False),
        until_coverage=until,
        complete=True if getattr(args, "complete", False) else None,
        k=args.k, n1=args.n1, loops=args.loops, order=args.order,
        resolution_m=args.resolution_m, fence_margin_m=args.fence_margin_m,
        nofly_margin_m=args.nofly_margin_m, swath_m=args.swath_m, grid_angle=args.grid_angle,
        decomposition=args.decomposition, seed=args.seed,
        speed_m_s=speed, firmware=firmware, tracking_allowance_m=allowance,
    )


def _stealth(args: argparse.Namespace) -> dict:
    """The lap and edge-candidate settings of ``--stealth``, ``--no-perimeter`` on top."""
    preset = {"perimeter": True, **STEALTH[getattr(args, "stealth", "default")]}
    if getattr(args, "no_perimeter", False):
        preset["perimeter"] = False
    return preset


def plan_into(args: argparse.Namespace, out_dir: Path) -> tuple[Plan, Path]:
    """Plan ``args.field`` with the parsed options and write the plan folder ``out_dir``."""
    settings = settings_from(args)
    check_output_folder(out_dir)  # before the planning work, not after it
    given, fitted, fit, timings = load_fitted_field(
        args.field, getattr(args, "max_fence_items", None), settings)
    exporter = exporter_from(args, fit)  # refuses bad mission options first
    with exporter.preview_in_background(), ExitStack() as folder:
        staging: list[Path] = []  # created once there is a path to write, not before

        def on_path(plan: Plan) -> None:
            """What needs the path but not its score, done while a child computes that."""
            exporter.send_preview(plan)
            staging.append(folder.enter_context(staged_folder(out_dir)))
            for write in (write_path, *exporter.path_writers()):
                write(plan, staging[0])

        plan = plan_field(fitted, settings, original=None if fitted is given else given,
                          on_path=on_path, parallel=True)
        plan.timings_s.update(timings)
        for write in exporter.report_writers():
            write(plan, staging[0])
    return plan, out_dir


def run(args: argparse.Namespace) -> int:
    """Plan, write, and print a short summary."""
    plan, out = plan_into(args, Path(args.out))
    m = plan.metrics
    print(f"planned {args.field}: {len(plan.decomposition.subregions)} sub-regions, "
          f"{m.waypoints} waypoints, {m.path_length_m / 1000:.1f} km, NT {m.nt}, "
          f"coverage {m.coverage_fraction:.1%} at swath {m.swath_m:g} m, seed {plan.seed}")
    if plan.reach is not None:
        print(f"coverage counts what the camera can reach from the flyable area: "
              f"{plan.reach.reach_area_m2:.0f} m2, {plan.reach.reach_share:.1%} of the "
              f"{plan.reach.field_area_m2:.0f} m2 free field (fence minus no-fly zones)")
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
