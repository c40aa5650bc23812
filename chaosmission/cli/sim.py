"""``chaosmission sim``: run the mock MAVLink vehicle (the same as ``python -m sitl_mock``).

Upload and flight can then be rehearsed against it without hardware or PX4/ArduPilot SITL.
The options and their meaning live in :mod:`sitl_mock.cli`, shared by both entry points.
"""

from __future__ import annotations

import argparse

from sitl_mock.cli import add_arguments, run_from_args


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sim`` sub-command."""
    parser = subparsers.add_parser(
        "sim",
        help="run a mock PX4/ArduPilot vehicle on a loopback MAVLink link",
        description="A mock PX4/ArduPilot copter speaking MAVLink 2 (missions, fence, rally, "
        "flight) on a loopback link, for rehearsing uploads and flights.",
    )
    add_arguments(parser)
    parser.set_defaults(run=run_from_args)
