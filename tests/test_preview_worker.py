"""The preview worker: the picture rendered in a forked process is the one the main process
would render, and a worker that fails, dies or is not needed never passes as success.

The worker is only forked from a process with one thread, and the test session has others
(the mock vehicles' servers), so the worker's tests run in a fresh interpreter each."""

from __future__ import annotations

import threading

from chaosmission.mission.preview_worker import PreviewWorker
from tests.conftest import run_fresh as run_after

PLAN = """
from dataclasses import replace
from chaosmission.mission.outputs import OutputError
from chaosmission.planning.pipeline import PlanSettings, plan_field
from chaosmission.mission.preview import preview_png
from chaosmission.mission.preview_worker import PreviewWorker
from chaosmission.mission.sorties import plan_sorties
from tests.conftest import PAPER_FIELD
plan = plan_field(PAPER_FIELD, PlanSettings(seed=1, fence_margin_m=0, nofly_margin_m=0,
                                             until_coverage=0.5))
patrol = plan_sorties(plan)
worker = PreviewWorker.start()
assert worker is not None, "no worker in a fresh single-threaded process"
"""


def run_fresh(code: str) -> str:
    """Run ``code`` after PLAN in a fresh interpreter; its stdout."""
    return run_after(PLAN + code)


def test_the_worker_renders_the_same_bytes():
    assert run_fresh("""
worker.submit(plan, patrol)
png, seconds = worker.result()
print(png == preview_png(plan, patrol), seconds > 0, worker._child.process.is_alive())
""") == "True True False"


def test_a_render_failure_is_an_error_that_names_the_preview():
    out = run_fresh("""
worker.submit(plan, replace(patrol, sorties=None))  # not iterable: the render fails
try:
    worker.result()
except OutputError as exc:
    print(exc)
""")
    assert out.startswith("preview.png: cannot render the preview (TypeError")


def test_a_dead_worker_is_an_error():
    out = run_fresh("""
worker._child.process.kill()
worker._child.process.join()
worker.submit(plan, patrol)
try:
    worker.result()
except OutputError as exc:
    print(exc)
""")
    assert "died before it finished" in out


def test_handing_over_never_waits_for_the_worker():
    """A worker that does not read (stopped here) neither blocks the hand-over nor
    survives close(), and its hand-over file is removed."""
    out = run_fresh("""
import os, signal, time
os.kill(worker._child.process.pid, signal.SIGSTOP)
start = time.perf_counter()
worker.submit(plan, patrol)
waited = time.perf_counter() - start
handover = worker._handover
worker.close()
print(waited < 3.0, worker._child.process.is_alive(), handover.exists())
""")
    assert out == "True False False"


def test_a_failed_plan_stops_its_worker(tmp_path):
    """The worker is forked before planning; a plan that fails stops it (no process is left
    behind) and writes nothing."""
    out = run_fresh(f"""
import multiprocessing
from chaosmission.cli.main import main
worker.close()
code = main(["plan", str(PAPER_FIELD), "--out", {str(tmp_path / "out")!r},
             "--fence-margin-m", "60"])  # the margins leave no free space
print(code, len(multiprocessing.active_children()))
""")
    assert out.split()[-2:] == ["2", "0"] and not (tmp_path / "out").exists()


def test_a_plan_command_renders_its_preview_in_the_worker(tmp_path):
    out = run_fresh(f"""
import json
from chaosmission.cli.main import main
worker.close()
main(["plan", "missions/farm.geojson", "--seed", "3", "--until-coverage", "0.3",
      "--out", {str(tmp_path / "out")!r}])
print(sorted(json.load(open({str(tmp_path / "out" / "report.json")!r}))["timings_s"]))
""")
    assert "'preview_wait'" in out


def test_no_fork_while_another_thread_runs():
    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        assert PreviewWorker.start() is None
    finally:
        release.set()
        other.join()
