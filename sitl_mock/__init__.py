"""A mock MAVLink 2 autopilot (PX4 or ArduPilot flavour) for tests and dry runs.

It answers the mission protocol for MISSION, FENCE and RALLY (with the receiver's retries
and each flavour's storage rules), the commands a ground station needs to arm, take off,
fly a mission, hold, land and return, and the telemetry mavsdk 4.1 needs to call it
connected and healthy. It flies straight legs with a kinematic model, checks its own
geofence along them, and records the flown track. Faults (loss, duplication, delay,
cuts, a rejected item) are injected between the socket and the vehicle.

Typical use in a test::

    port = free_udp_port()
    config = VehicleConfig(url=f"udpout:127.0.0.1:{port}", flavour="px4", time_factor=20)
    with MockVehicle(config) as vehicle:
        ...  # a ground station on udpin:127.0.0.1:<port> (mavsdk: udpin://...) talks to it
        vehicle.items(MAV.MAV_MISSION_TYPE_MISSION)  # -> list[chaosmission.core.items.MissionItem]

The same vehicle runs from the command line as ``python -m sitl_mock`` or
``chaosmission sim``. :class:`sitl_mock.ground.GroundStation` is a plain pymavlink client.
"""

from __future__ import annotations

import importlib
from typing import Any

# Each public name and the module it lives in; a module is imported on first use of one of
# its names (PEP 562), so that ``chaosmission sim --help`` and the CLI's start-up do not
# load the vehicle, its flight and pymavlink's ArduPilot dialect.
_HOME = {
    "sitl_mock.config": ("DEFAULT_URL", "FaultConfig", "FenceAction", "Flavour", "MissionEnd",
                         "SimulatorError", "VehicleConfig"),
    "sitl_mock.flight": ("FenceBreach", "Mode", "TrackPoint"),
    "sitl_mock.ground": ("GroundStation", "UploadResult"),
    "sitl_mock.link": ("MAV", "Endpoint", "free_tcp_port", "free_udp_port", "open_endpoint"),
    "sitl_mock.vehicle": ("MockVehicle", "VehicleState"),
}
_MODULE_OF = {name: module for module, names in _HOME.items() for name in names}
__all__ = sorted(_MODULE_OF)


def __getattr__(name: str) -> Any:
    if name not in _MODULE_OF:
        raise AttributeError(f"module 'sitl_mock' has no attribute {name!r}")
    return getattr(importlib.import_module(_MODULE_OF[name]), name)
