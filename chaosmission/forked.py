"""Work done by a forked child process on the machine's other core while the command goes on.

Two parts of a ``plan`` command need nothing more from it once they have started, and each
takes a tenth to a third of it: the preview picture (importing matplotlib and rendering,
:mod:`chaosmission.preview_worker`) and the plan's own predictability score (the observer
replaying the planning, :func:`chaosmission.pipeline.plan_field`). Each runs in a child
forked from the command's process, which gets a copy of everything the parent had at that
moment without pickling any of it, and answers once through a pipe: ``("ok", value,
seconds)`` or ``("error", "Type: message", 0.0)``.

A fork is only safe in a process with one thread: a lock another thread holds at the fork
stays held in the child for ever. Where there is more than one thread, or no fork (Windows,
macOS's default), :meth:`Child.fork` returns None and the caller does the work itself.
"""

from __future__ import annotations

import multiprocessing
import signal
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from chaosmission.errors import ChaosmissionError

# How long the command waits for a child's answer: far above the seconds a 16 km² field
# takes, so that only a hung child reaches it.
ANSWER_TIMEOUT_S = 600.0


class Child:
    """A forked child process and the pipe to it (see the module docstring)."""

    def __init__(self, process: multiprocessing.process.BaseProcess, conn: Connection,
                 what: str) -> None:
        self.process, self.conn, self.what = process, conn, what

    @classmethod
    def fork(cls, serve: Callable[[Connection], None], name: str, what: str) -> Child | None:
        """Fork a child process ``name`` that runs ``serve(conn)``, or None where forking
        is not safe, not available or fails. ``what`` names what it makes, in errors."""
        if threading.active_count() > 1 or "fork" not in multiprocessing.get_all_start_methods():
            return None
        context = multiprocessing.get_context("fork")
        try:
            ours, theirs = context.Pipe()
            process = context.Process(target=_serve_quietly, args=(serve, theirs), daemon=True,
                                      name=name)
            process.start()
        except OSError:  # out of processes or memory
            return None
        theirs.close()
        return cls(process, ours, what)

    def answer(self, error: type[ChaosmissionError], failed: str,
               timeout_s: float = ANSWER_TIMEOUT_S) -> tuple[Any, float]:
        """The child's value and the seconds it worked for; the child is stopped after.

        Raises ``error`` naming ``what`` if the child died or did not answer in time, and
        saying ``failed`` (what it could not do) with its reason if its work raised."""
        try:
            if not self.conn.poll(timeout_s):
                raise error(f"{self.what}: the worker process did not answer within "
                            f"{timeout_s:g} s")
            status, payload, seconds = self.conn.recv()
        except (EOFError, OSError):
            raise error(f"{self.what}: the worker process died before it finished "
                        "(out of memory?)") from None
        finally:
            self.close()
        if status != "ok":
            raise error(f"{self.what}: {failed} ({payload})")
        return payload, seconds

    def close(self) -> None:
        """Stop the child if it still runs (also when the command failed before)."""
        self.conn.close()
        if self.process.is_alive():
            self.process.terminate()
        self.process.join(timeout=5.0)
        if self.process.is_alive():  # stopped, not dead: SIGTERM waits
            self.process.kill()
            self.process.join()


def _serve_quietly(serve: Callable[[Connection], None], conn: Connection) -> None:
    """The child: Ctrl-C is the command's to report, not each child's."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    serve(conn)


def reply(conn: Connection, work: Callable[[], Any]) -> None:
    """In the child: do ``work`` and send its value and seconds, or the one-line reason it
    failed (raised in the command by :meth:`Child.answer`)."""
    start = time.perf_counter()
    try:
        value = work()
    except Exception as exc:  # noqa: BLE001 - sent back and raised there as one line
        conn.send(("error", f"{type(exc).__name__}: {exc}", 0.0))
        return
    conn.send(("ok", value, time.perf_counter() - start))


def run_forked(work: Callable[[], Any], name: str, what: str) -> Child | None:
    """A child doing ``work`` at once (see :func:`reply`), or None where none can fork."""
    return Child.fork(lambda conn: reply(conn, work), name, what)
