"""Work done by a forked child process on the machine's other core while the command goes on.

Three parts of a ``plan`` command need nothing more from it once they have started: the preview
picture (importing matplotlib and rendering, :mod:`chaosmission.mission.preview_worker`), the
plan's own predictability score (the observer replaying the planning) and, on a large grid, the
largest-first partition (:func:`chaosmission.planning.decomposition.candidate_partitions`).
Each runs in a child forked from the command's process, which gets a copy of everything the
parent had at that moment without pickling any of it, and answers once through a pipe: ``("ok",
value, seconds)``, ``("refused", error, 0.0)`` for a :class:`ChaosmissionError` (raised again
as itself in the command) or ``("bug", "Type: message", 0.0)`` for any other exception.

A fork is only safe in a process with one thread (a lock another thread holds at the fork
stays held in the child for ever), and on Linux: macOS offers fork, but its system libraries
are not safe across one (CPython stopped starting processes with it there). Elsewhere, or
with more than one thread, :meth:`Child.fork` returns None and the caller does the work
itself, with the same result.

Signals: Ctrl-C (SIGINT) is the command's to report, so a child ignores it; it is blocked
while the child is forked, so that one arriving then cannot interrupt the child before it
does. A child takes SIGTERM and SIGHUP as their default (it ends), whatever the command does
with them, and closes the command's end of its pipe, so that it sees the command gone (the
pipe closes) instead of waiting for it for ever.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import pickle
import signal
import sys
import threading
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from chaosmission.core.errors import ChaosmissionError

# How long the command waits for a child's answer: far above the seconds a 16 km² field
# takes, so that only a hung child reaches it.
ANSWER_TIMEOUT_S = 600.0
# Only ever blocked on Linux (where children are forked); Windows has no SIGHUP.
BLOCKED_AT_FORK = frozenset(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                            if hasattr(signal, name))


class Child:
    """A forked child process and the pipe to it (see the module docstring)."""

    def __init__(self, process: multiprocessing.process.BaseProcess, conn: Connection,
                 what: str) -> None:
        self.process, self.conn, self.what = process, conn, what

    @classmethod
    def fork(cls, serve: Callable[[Connection], None], name: str, what: str) -> Child | None:
        """Fork a child process ``name`` that runs ``serve(conn)``, or None where forking
        is not safe, not available or fails. ``what`` names what it makes, in errors."""
        if threading.active_count() > 1 or not sys.platform.startswith("linux"):
            return None
        context = multiprocessing.get_context("fork")
        try:
            ours, theirs = context.Pipe()
        except OSError:  # out of file descriptors
            return None
        process = context.Process(target=_serve_quietly, args=(serve, theirs, ours),
                                  daemon=True, name=name)
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, BLOCKED_AT_FORK)
        try:
            process.start()
        except OSError:  # out of processes or memory
            ours.close()
            return None
        finally:
            theirs.close()
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        return cls(process, ours, what)

    def answer(self, error: type[ChaosmissionError], failed: str,
               bug: type[Exception] = RuntimeError,
               timeout_s: float = ANSWER_TIMEOUT_S) -> tuple[Any, float]:
        """The child's value and the seconds it worked for; the child is stopped after.

        Raises ``error`` naming ``what`` if the child died or did not answer in time; the
        child's own :class:`ChaosmissionError` as it was; and ``bug`` saying ``failed``
        (what it could not do) with the child's reason for any other exception: a bug, which
        the CLI reports as an internal error, as it would have had the work been done here."""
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
        if status == "refused":
            raise payload
        if status != "ok":
            raise bug(f"{self.what}: {failed} ({payload})")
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


def _serve_quietly(serve: Callable[[Connection], None], conn: Connection,
                   parents: Connection) -> None:
    """The child: the signals of the module docstring, then ``serve``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, BLOCKED_AT_FORK)
    parents.close()
    with contextlib.suppress(OSError):  # the command is gone (the pipe broke): nobody to answer
        serve(conn)


def reply(conn: Connection, work: Callable[[], Any]) -> None:
    """In the child: do ``work`` and send its value and seconds, or why it failed (raised
    in the command by :meth:`Child.answer`)."""
    start = time.perf_counter()
    try:
        value = work()
    except ChaosmissionError as exc:
        _send(conn, ("refused", exc, 0.0), exc)
    except Exception as exc:  # noqa: BLE001 - sent back and raised there as one line
        _send(conn, ("bug", _reason(exc), 0.0), exc)
    else:
        _send(conn, ("ok", value, time.perf_counter() - start), None)


def _send(conn: Connection, answer: tuple, cause: Exception | None) -> None:
    """Send ``answer``; one that cannot be pickled goes as a bug, the reason its ``cause``
    (or the pickling's own error), instead of the child dying unheard."""
    try:
        conn.send(answer)
    except (pickle.PicklingError, TypeError, AttributeError) as exc:
        conn.send(("bug", _reason(cause or exc), 0.0))


def _reason(exc: Exception) -> str:
    """An exception as one line: its type and message."""
    return f"{type(exc).__name__}: {exc}"


def run_forked(work: Callable[[], Any], name: str, what: str) -> Child | None:
    """A child doing ``work`` at once (see :func:`reply`), or None where none can fork."""
    return Child.fork(lambda conn: reply(conn, work), name, what)
