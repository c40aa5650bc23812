"""The errors chaosmission reports to a user, each with its own CLI exit code.

Every error carries a one-line message that names what is wrong and where (file, feature,
vertex, sub-region, item). The CLI prints ``chaosmission: <message>`` on stderr and exits
with ``exit_code``; it never shows a traceback for these.
"""

from __future__ import annotations


class ChaosmissionError(Exception):
    """Base of all user-facing errors."""

    exit_code = 1


class FieldError(ChaosmissionError, ValueError):
    """Bad field input (file, feature index, problem)."""

    exit_code = 2


class PlanningError(ChaosmissionError):
    """The field is valid but cannot be planned as asked (e.g. free space disconnected)."""

    exit_code = 2


class SafetyViolation(ChaosmissionError):
    """A path segment leaves the geofence or enters a no-fly zone (with margins)."""

    exit_code = 3
