"""The ``chaosmission`` command line.

Each sub-command lives in ``chaosmission/cli/<name>.py`` with a ``register(subparsers)``
that adds its parser and sets ``run=function(args) -> int``. This module only dispatches and
turns every :class:`~chaosmission.core.errors.ChaosmissionError` into one line on stderr (one per
problem, where an error lists several) and its exit code, so that no user ever sees a
traceback for bad input.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

from chaosmission import __version__
from chaosmission.core.errors import ChaosmissionError

COMMANDS = ("plan", "show", "upload", "fly", "sim")
INTERNAL_ERROR = 70  # EX_SOFTWARE
CLOSED_PIPE = 128 + signal.SIGPIPE if hasattr(signal, "SIGPIPE") else 1  # as a shell reports it
TERMINATING = ("SIGTERM", "SIGHUP")


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="chaosmission",
        description="Plan chaotic (Standard-map) drone patrol missions, export them and "
        "upload them to a vehicle.",
    )
    parser.add_argument("--version", action="version", version=f"chaosmission {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"chaosmission.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"chaosmission.cli.{name}":
                raise
            continue
        module.register(sub)
    return parser


class Terminated(BaseException):
    """SIGTERM or SIGHUP (the terminal closed): the command stops as it does for Ctrl-C,
    its staging folder removed and its child processes stopped, instead of dying at once
    and leaving them behind."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _terminate(signum: int, frame: object) -> None:
    raise Terminated(signum)


@contextmanager
def _stopping_on_termination() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise :class:`Terminated` where they would end
    the process (one the user's shell ignores, as under nohup, stays ignored); the handlers
    are put back after. Signal handlers belong to the main thread: elsewhere, nothing."""
    installed = {}
    if threading.current_thread() is threading.main_thread():
        for name in TERMINATING:
            signum = getattr(signal, name, None)
            if signum is not None and signal.getsignal(signum) is signal.SIG_DFL:
                installed[signum] = signal.signal(signum, _terminate)
    try:
        yield
    finally:
        for signum, previous in installed.items():
            signal.signal(signum, previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    args = build_parser().parse_args(argv)
    try:
        with _stopping_on_termination():
            return int(args.run(args) or 0)
    except ChaosmissionError as exc:
        for line in str(exc).splitlines():  # several problems: one line each
            print(f"chaosmission: {line}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("chaosmission: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return _closed_pipe()
    except Terminated as exc:
        print(f"chaosmission: stopped by {signal.Signals(exc.signum).name}", file=sys.stderr)
        return 128 + exc.signum
    except Exception as exc:  # a bug: still one line, and nothing was written (see outputs)
        print(f"chaosmission: internal error ({type(exc).__name__}: {exc}); please report "
              "it with the command line", file=sys.stderr)
        return INTERNAL_ERROR


def _closed_pipe() -> int:
    """The reader of stdout went away (``show --json | head``): stop quietly, as a shell
    tool does. Whatever is still buffered for it goes to /dev/null, so that the
    interpreter's own flush at exit raises no second error."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is no file descriptor (a test's capture)
        pass
    return CLOSED_PIPE


if __name__ == "__main__":
    sys.exit(main())
