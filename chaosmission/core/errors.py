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


class ParameterProblem(ChaosmissionError):
    """The vehicle's parameters would abort the sortie or fly it otherwise than planned."""

    exit_code = 2


class VehicleLinkError(ChaosmissionError):
    """Base of the errors raised while talking to a vehicle (upload, read-back, flight)."""

    exit_code = 10


class ConnectionFailed(VehicleLinkError):
    """The connection URL could not be opened (bad URL, port in use, no serial device)."""

    exit_code = 11


class NoVehicle(VehicleLinkError):
    """No autopilot was heard on the connection within the connect timeout."""

    exit_code = 12


class VehicleMismatch(VehicleLinkError):
    """The vehicle cannot take this bundle as it is (other firmware, too many items)."""

    exit_code = 13


class MissionRejected(VehicleLinkError):
    """The vehicle refused a transfer; the message names its MAV_MISSION_RESULT."""

    exit_code = 14


class LinkTimeout(VehicleLinkError):
    """The vehicle still sends heartbeats but stopped answering the mission protocol."""

    exit_code = 15


class LinkLost(VehicleLinkError):
    """The vehicle's heartbeats stopped during a transfer or flight."""

    exit_code = 16


class ReadbackMismatch(VehicleLinkError):
    """What the vehicle reports holding differs from what was uploaded."""

    exit_code = 17


class FlightFailed(VehicleLinkError):
    """The demo flight could not be armed, started or followed to its end."""

    exit_code = 18


class VehicleElsewhere(VehicleLinkError):
    """The vehicle is not where the sortie starts, or cannot say where it is (no GPS fix)."""

    exit_code = 19


class BatteryTooLow(VehicleLinkError):
    """The vehicle's battery holds less charge than the sortie needs, or reports none."""

    exit_code = 20
