"""Plan a field with the parsed options into a plan folder: what ``plan`` does, and what
``upload`` and ``fly`` do first when their target is a field."""

from __future__ import annotations

import argparse
import sys
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from chaosmission.cli.options import exporter_from, option_notes, seed_warning, settings_from
from chaosmission.field.reader import Field
from chaosmission.mission.exports import load_fitted_field
from chaosmission.mission.outputs import check_output_folder, staged_folder, write_path
from chaosmission.mission.reach import check_field_fits
from chaosmission.mission.sorties import Patrol
from chaosmission.planning.pipeline import Plan, plan_field

#: The stages of planning a field into a folder, in order, as the progress bar names them.
STAGES = {
    "load": "reading the field",
    "fit_fence": "fitting the fence",
    "project": "projecting",
    "rasterize": "rasterizing",
    "reach": "finding what the camera can reach",
    "decompose": "decomposing",
    "cover": "planning the path",
    "safety_gate": "safety gate",
    "metrics": "measuring coverage",
    "sorties": "splitting into sorties",
    "predictability": "scoring unpredictability",
    "preview": "drawing preview.png",
    "report": "writing report.json",
}


@dataclass(frozen=True)
class PlannedFolder:
    """A plan written into its folder, and the sorties it was split into."""

    plan: Plan
    folder: Path
    patrol: Patrol


def plan_into(args: argparse.Namespace, out_dir: Path) -> tuple[Plan, Path]:
    """Plan ``args.field`` with the parsed options and write the plan folder ``out_dir``."""
    planned = plan_folder(args, out_dir)
    return planned.plan, planned.folder


def plan_folder(args: argparse.Namespace, out_dir: Path) -> PlannedFolder:
    """Plan ``args.field`` into ``out_dir``; a progress bar on stderr names each stage as
    it runs (on a terminal, unless ``--quiet``). The checks that can refuse the field
    cheaply (options, output folder, grid size, reach on one battery) come first; a
    guessable ``--seed`` is called so."""
    settings = settings_from(args)
    check_output_folder(out_dir)  # before the planning work, not after it
    warning = seed_warning(args)
    if warning:
        print(warning)
    if not getattr(args, "quiet", False):
        for note in option_notes(args):
            print(note)
    exporter = exporter_from(args)  # refuses bad mission options first
    with StageBar(enabled=not getattr(args, "quiet", False) and sys.stderr.isatty()) as bar:
        bar.stage("load")

        def check(field: Field) -> None:
            check_field_fits(field, settings, exporter.settings, exporter.limits)
            bar.stage("fit_fence")

        given, fitted, fit, timings = load_fitted_field(
            args.field, getattr(args, "max_fence_items", None), settings, check)
        if not getattr(args, "quiet", False):
            for note in given.notes:  # what the reader chose or left out
                tqdm.write(f"{args.field}: {note}", file=sys.stdout)
        exporter.fence_fit = fit
        with exporter.preview_in_background(), ExitStack() as folder:
            staging: list[Path] = []  # created once there is a path to write, not before

            def on_path(plan: Plan) -> None:
                """What needs the path but not its score, done while a child computes it."""
                bar.stage("sorties")
                exporter.send_preview(plan)
                staging.append(folder.enter_context(staged_folder(out_dir)))
                for write in (write_path, *exporter.path_writers()):
                    write(plan, staging[0])

            plan = plan_field(fitted, settings, original=None if fitted is given else given,
                              on_path=on_path, parallel=True, on_stage=bar.stage)
            plan.timings_s.update(timings)
            writers = exporter.report_writers()  # preview.png (if asked for), report.json
            for write, stage in zip(writers, ("preview", "report")[-len(writers):],
                                    strict=True):
                bar.stage(stage)
                write(plan, staging[0])
    return PlannedFolder(plan, out_dir, exporter.patrol(plan))


class _Bar(tqdm):
    """tqdm without its monitor thread: work is forked only from a process with one thread
    (:mod:`chaosmission.core.forked`), and the bar is refreshed at every stage anyway."""

    monitor_interval = 0


class StageBar:
    """The planning stages as a tqdm bar on stderr: which stage runs, how many are done,
    the time so far. Planning a large field takes tens of seconds, most of them in one
    stage, so the bar names the stage rather than pretending to a finer measure."""

    def __init__(self, enabled: bool) -> None:
        self._bar: _Bar | None = None
        if enabled:
            self._bar = _Bar(total=len(STAGES), file=sys.stderr, leave=False,
                             bar_format="planning: {desc} {bar} {n_fmt}/{total_fmt} [{elapsed}]")

    def stage(self, name: str) -> None:
        """Show that stage ``name`` (a key of :data:`STAGES`) has started."""
        if self._bar is None:
            return
        self._bar.n = list(STAGES).index(name)
        self._bar.set_description_str(STAGES[name], refresh=False)
        self._bar.refresh()

    def __enter__(self) -> StageBar:
        return self

    def __exit__(self, *_exc: object) -> None:
        if self._bar is not None:
            self._bar.close()
