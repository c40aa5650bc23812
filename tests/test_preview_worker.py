"""The preview worker: the picture rendered in a forked process is the one the main process
would render, and a worker that fails, dies or is not needed never passes as success."""

from __future__ import annotations

import multiprocessing
import threading
from dataclasses import replace

import pytest

from chaosmission.cli import main
from chaosmission.outputs import OutputError
from chaosmission.pipeline import PlanSettings, plan_field
from chaosmission.preview import preview_png
from chaosmission.preview_worker import PreviewWorker
from chaosmission.sorties import plan_sorties
from tests.conftest import PAPER_FIELD


@pytest.fixture(scope="module")
def paper():
    plan = plan_field(PAPER_FIELD, PlanSettings(seed=1, fence_margin_m=0, nofly_margin_m=0))
    return plan, plan_sorties(plan)


def started() -> PreviewWorker:
    worker = PreviewWorker.start()
    if worker is None:
        pytest.skip("this process has more than one thread or cannot fork")
    return worker


def test_the_worker_renders_the_same_bytes(paper):
    plan, patrol = paper
    worker = started()
    worker.submit(plan, patrol)
    png, seconds = worker.result()
    assert png == preview_png(plan, patrol) and seconds > 0
    assert not worker._process.is_alive()


def test_a_render_failure_is_an_error_that_names_the_preview(paper):
    plan, patrol = paper
    worker = started()
    worker.submit(plan, replace(patrol, sorties=None))  # not iterable: the render fails
    with pytest.raises(OutputError, match=r"^preview\.png: cannot render the preview \("
                                          r"TypeError"):
        worker.result()


def test_a_dead_worker_is_an_error(paper):
    worker = started()
    worker._process.kill()
    worker._process.join()
    with pytest.raises(OutputError, match="died before it finished"):
        worker.submit(*paper)
        worker.result()


def test_no_fork_while_another_thread_runs():
    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        assert PreviewWorker.start() is None
    finally:
        release.set()
        other.join()


def test_a_failed_plan_stops_its_worker(tmp_path, capsys):
    """The worker is forked before planning; a plan that fails stops it (no process is left
    behind) and writes nothing."""
    before = {t.pid for t in multiprocessing.active_children()}
    code = main(["plan", str(PAPER_FIELD), "--out", str(tmp_path / "out"),
                 "--fence-margin-m", "60"])  # the margins leave no free space
    assert code != 0 and not (tmp_path / "out").exists()
    assert "Traceback" not in capsys.readouterr().err
    left = {p.pid for p in multiprocessing.active_children()} - before
    assert not left
