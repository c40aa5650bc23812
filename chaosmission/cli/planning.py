"""Plan a field with the parsed options into a plan folder: what ``plan`` does, and what
``upload`` and ``fly`` do first when their target is a field."""

from __future__ import annotations

import argparse
from contextlib import ExitStack
from pathlib import Path

from chaosmission.cli.options import exporter_from, settings_from
from chaosmission.mission.exports import load_fitted_field
from chaosmission.mission.outputs import check_output_folder, staged_folder, write_path
from chaosmission.planning.pipeline import Plan, plan_field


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
