"""Work done in a forked child: the plan's score computed beside the rest of the command is
the score computed inline, and a child that fails, dies or is left over never passes as
success.

Children are only forked from a process with one thread, and the test session has others
(the mock vehicles' servers), so these tests run in a fresh interpreter each."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from chaosmission.core.forked import Child, run_forked
from tests.conftest import REPO
from tests.conftest import run_fresh as run_after

SETUP = """
import multiprocessing, os
import chaosmission.planning.pipeline as pipeline
from chaosmission.core.errors import PlanningError
from chaosmission.planning.pipeline import PlanSettings, plan_field
from tests.conftest import PAPER_FIELD
settings = PlanSettings(seed=1, fence_margin_m=0, nofly_margin_m=0)
"""


def run_fresh(code: str) -> str:
    """Run ``code`` after SETUP in a fresh interpreter; its stdout."""
    return run_after(SETUP + code)


def test_the_score_computed_aside_is_the_score_computed_inline():
    out = run_fresh("""
aside = plan_field(PAPER_FIELD, settings, parallel=True)
inline = plan_field(PAPER_FIELD, settings)
print(repr(aside.predictability) == repr(inline.predictability),  # nan != nan
      aside.predictability is not None,
      "predictability_wait" in aside.timings_s, "predictability_wait" in inline.timings_s,
      len(multiprocessing.active_children()))
""")
    assert out == "True True True False 0"


def test_on_path_runs_while_the_child_scores():
    """The command writes the sorties in ``on_path``: the child is working by then."""
    out = run_fresh("""
seen = []
plan_field(PAPER_FIELD, settings, parallel=True,
           on_path=lambda plan: seen.append(len(multiprocessing.active_children())))
print(seen)
""")
    assert out == "[1]"


@pytest.mark.parametrize(("raised", "caught", "expected"), [
    ('KeyError("observer lost")', "RuntimeError",
     "RuntimeError predictability score: cannot score the plan (KeyError: 'observer lost')"),
    ('SortieError("sub-region 3 is out of reach")', "SortieError",
     "SortieError sub-region 3 is out of reach"),
])
def test_what_the_child_raises_is_raised_in_the_command(raised, caught, expected):
    """A chaosmission error as itself (its class, message and exit code); any other as a
    bug naming what the child made, which the CLI reports as an internal error, as it
    would have had the score been computed in the command's own process."""
    out = run_fresh(f"""
from chaosmission.mission.sorties import SortieError
def broken(*args, **kwargs):
    raise {raised}
pipeline.pooled_score = broken
try:
    plan_field(PAPER_FIELD, settings, parallel=True)
except {caught} as exc:
    print(type(exc).__name__, exc, len(multiprocessing.active_children()))
""")
    assert out == f"{expected} 0"


def test_a_child_that_dies_is_an_error():
    out = run_fresh("""
pipeline.pooled_score = lambda *args, **kwargs: os._exit(9)  # as the OOM killer would
try:
    plan_field(PAPER_FIELD, settings, parallel=True)
except PlanningError as exc:
    print(exc)
""")
    assert out == ("predictability score: the worker process died before it finished "
                   "(out of memory?)")


def test_a_plan_that_fails_after_the_fork_stops_its_child():
    out = run_fresh("""
import time
pipeline.pooled_score = lambda *args, **kwargs: time.sleep(60)
def refuse(plan):
    raise PlanningError("refused")
try:
    plan_field(PAPER_FIELD, settings, parallel=True, on_path=refuse)
except PlanningError as exc:
    print(exc, len(multiprocessing.active_children()))
""")
    assert out == "refused 0"


def test_a_child_that_does_not_answer_in_time_is_an_error():
    out = run_fresh("""
import time
from chaosmission.core.forked import run_forked
child = run_forked(lambda: time.sleep(60), "chaosmission-test", "test.txt")
start = time.perf_counter()
try:
    child.answer(PlanningError, "cannot test", timeout_s=0.5)
except PlanningError as exc:
    print(exc, time.perf_counter() - start < 10, child.process.is_alive())
""")
    assert out == "test.txt: the worker process did not answer within 0.5 s True False"


def test_no_fork_while_another_thread_runs():
    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        assert run_forked(lambda: 1, "chaosmission-test", "test") is None
        assert Child.fork(lambda conn: None, "chaosmission-test", "test") is None
    finally:
        release.set()
        other.join()


def test_a_plan_command_whose_score_fails_writes_nothing(tmp_path):
    """The sorties are written while the child scores: a score that fails after that still
    leaves no folder, and no staging folder beside it; a bug is reported as one."""
    out = run_fresh(f"""
import contextlib, io
from chaosmission.cli.main import main
pipeline.pooled_score = lambda *args, **kwargs: 1 / 0
stderr = io.StringIO()
with contextlib.redirect_stderr(stderr):
    code = main(["plan", "missions/farm.geojson", "--seed", str(2 ** 100 + 3),
                 "--until-coverage", "0.3", "--out", {str(tmp_path / "out")!r}])
print(code, stderr.getvalue().strip(), os.listdir({str(tmp_path)!r}))
""")
    assert out == ("70 chaosmission: internal error (RuntimeError: predictability score: "
                   "cannot score the plan (ZeroDivisionError: division by zero)); please "
                   "report it with the command line []")


def test_the_partitions_made_in_two_processes_are_the_partitions_made_in_one():
    out = run_fresh("""
import numpy as np
import chaosmission.planning.decomposition as decomposition
from chaosmission.core import forked
rng = np.random.default_rng(5)
free = np.ones((1000, 1000), dtype=bool)  # PARALLEL_CELLS
for i, j, h, w in rng.integers(0, 900, (40, 4)):
    free[i:i + h % 90, j:j + w % 90] = False
forks = []
fork = forked.Child.fork
forked.Child.fork = lambda *args: forks.append(args[1]) or fork(*args)
two = decomposition.candidate_partitions(free, 10, parallel=True)
one = decomposition.candidate_partitions(free, 10)
print(forks, two == one, list(two) == list(one))
""")
    assert out == "['chaosmission-decompose'] True True"


@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP"])
def test_a_plan_command_stopped_by_a_signal_leaves_nothing_behind(tmp_path, name):
    """Stopped while its child scores (the staging folder holds the sorties by then): one
    line, exit 128 + the signal, no folder, no staging folder, no process left."""
    driver = tmp_path / "driver.py"
    driver.write_text(f"""
import os, signal, sys, time
signal.signal(signal.{name}, signal.SIG_DFL)  # as in a terminal, not ignored as under nohup
import chaosmission.planning.pipeline as pipeline
def slow(*args, **kwargs):
    open({str(tmp_path / "child.pid")!r}, "w").write(str(os.getpid()))
    time.sleep(60)
pipeline.pooled_score = slow
from chaosmission.cli.main import main
sys.exit(main(["plan", "missions/farm.geojson", "--seed", "3", "--until-coverage", "0.3",
               "--out", {str(tmp_path / "out")!r}]))
""")
    command = subprocess.Popen([sys.executable, str(driver)], cwd=REPO, text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not (tmp_path / "child.pid").exists() or not any(
            p.name.startswith(".out.") and any(p.iterdir()) for p in tmp_path.iterdir()):
        assert time.monotonic() < deadline and command.poll() is None, command.stderr.read()
        time.sleep(0.05)
    command.send_signal(getattr(signal, name))
    _, stderr = command.communicate(timeout=30)
    assert command.returncode == 128 + getattr(signal, name)
    assert stderr.strip().splitlines()[-1] == f"chaosmission: stopped by {name}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["child.pid", "driver.py"]
    with pytest.raises(ProcessLookupError):
        os.kill(int((tmp_path / "child.pid").read_text()), 0)


def test_a_value_that_cannot_be_sent_back_is_a_bug_not_a_dead_child():
    out = run_fresh("""
from chaosmission.core.forked import run_forked
child = run_forked(lambda: (lambda: 1), "chaosmission-test", "test.txt")
try:
    child.answer(PlanningError, "cannot test")
except RuntimeError as exc:
    print(exc)
""")
    assert out.startswith("test.txt: cannot test (AttributeError: Can't pickle")
