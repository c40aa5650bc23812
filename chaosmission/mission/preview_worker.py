"""preview.png rendered on the second core while the main process plans and writes.

Importing matplotlib (about 0.4 s) and rendering the picture (0.4-1 s) are a third to a half
of a small field's whole ``plan`` command, and neither needs anything from the planner until
the patrol exists. So the command forks a worker before it plans: the worker imports
matplotlib while the planner works, waits for the plan and its patrol (handed over in a
temporary file, so that the command never waits for the worker to read them), renders the PNG
into memory and sends the bytes back; the main process writes them into the plan folder's
staging directory with every other file, so the worker never touches the output and a
failure anywhere still leaves no partial folder. The picture is the same bytes either way.

The worker is a fork (:mod:`chaosmission.core.forked`), which is only safe on Linux, in a process
with one thread. Elsewhere, or with more than one thread, the preview is rendered in the main
process, as before.
"""

from __future__ import annotations

import os
import pickle
import tempfile
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING

from chaosmission.core.forked import Child, reply
from chaosmission.mission.outputs import OutputError

if TYPE_CHECKING:
    from chaosmission.mission.sorties import Patrol
    from chaosmission.planning.pipeline import Plan

WHAT = "preview.png"


class PreviewWorker:
    """A forked process that renders one preview.png (see the module docstring)."""

    def __init__(self, child: Child) -> None:
        self._child = child
        self._submitted = self._lost = False
        self._handover: Path | None = None

    @classmethod
    def start(cls) -> PreviewWorker | None:
        """Fork the worker, or None where forking is not safe, not available or fails (the
        preview is then rendered inline)."""
        child = Child.fork(_serve, "chaosmission-preview", WHAT)
        return None if child is None else cls(child)

    @property
    def submitted(self) -> bool:
        """Whether the plan has been handed over."""
        return self._submitted

    def submit(self, plan: Plan, patrol: Patrol) -> None:
        """Hand over the plan and its patrol; the worker starts rendering once it has
        imported matplotlib. They go through a temporary file and only its name through the
        pipe, so handing them over never waits for the worker (a pipe holds 64 KiB; a plan
        is megabytes). A worker that is gone is reported by :meth:`result`."""
        self._submitted = True
        try:
            fd, name = tempfile.mkstemp(prefix="chaosmission-preview-", suffix=".pickle")
            self._handover = Path(name)
            with os.fdopen(fd, "wb") as handover:
                pickle.dump((plan, patrol), handover, protocol=pickle.HIGHEST_PROTOCOL)
            self._child.conn.send(name)
        except OSError:
            self._lost = True

    def result(self) -> tuple[bytes, float]:
        """The PNG and the seconds the worker spent rendering it; the worker is done after.

        Raises OutputError if the worker failed, died or did not answer in time."""
        if not self._submitted:
            self.close()
            raise OutputError(f"{WHAT}: internal error (no plan was sent to the preview "
                              "worker)")
        if self._lost:
            self._child.close()  # its answer would never come: reported as a dead worker
        try:
            return self._child.answer(OutputError, "cannot render the preview", OutputError)
        finally:
            self.close()

    def close(self) -> None:
        """Stop the worker if it still runs (also when the command failed before), and
        remove the hand-over file if the worker did not."""
        self._child.close()
        if self._handover is not None:
            self._handover.unlink(missing_ok=True)


def _serve(conn: Connection) -> None:
    """The worker: import matplotlib now, render when the plan arrives, and send back the
    PNG or the one-line reason it could not."""
    try:
        from chaosmission.mission.preview import preview_png
    except Exception as exc:  # noqa: BLE001 - reported once the command asks
        preview_png, failure = None, exc
    try:
        name = conn.recv()
    except (EOFError, OSError):  # the command failed before it had a plan
        return

    def render() -> bytes:
        with open(name, "rb") as handover:
            plan, patrol = pickle.load(handover)
        os.unlink(name)
        if preview_png is None:
            raise failure
        return preview_png(plan, patrol)

    reply(conn, render)
