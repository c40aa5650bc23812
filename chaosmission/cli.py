"""The ``chaosmission`` command line.

Each sub-command lives in ``chaosmission/commands/<name>.py`` with a ``register(subparsers)``
that adds its parser and sets ``run=function(args) -> int``. This module only dispatches and
turns every :class:`~chaosmission.errors.ChaosmissionError` into one line on stderr (one per
problem, where an error lists several) and its exit code, so that no user ever sees a
traceback for bad input.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from chaosmission.errors import ChaosmissionError

COMMANDS = ("plan", "show", "upload", "fly", "sim")
INTERNAL_ERROR = 70  # EX_SOFTWARE


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="chaosmission",
        description="Plan chaotic (Standard-map) drone patrol missions, export them and "
        "upload them to a vehicle.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"chaosmission.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"chaosmission.commands.{name}":
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except ChaosmissionError as exc:
        for line in str(exc).splitlines():  # several problems: one line each
            print(f"chaosmission: {line}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("chaosmission: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: still one line, and nothing was written (see outputs)
        print(f"chaosmission: internal error ({type(exc).__name__}: {exc}); please report "
              "it with the command line", file=sys.stderr)
        return INTERNAL_ERROR


if __name__ == "__main__":
    sys.exit(main())
