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
        vehicle.items(MAV.MAV_MISSION_TYPE_MISSION)  # -> list[chaosmission.items.MissionItem]

The same vehicle runs from the command line as ``python -m sitl_mock`` or
``chaosmission sim``. :class:`sitl_mock.ground.GroundStation` is a plain pymavlink client.
"""

from sitl_mock.config import (
    DEFAULT_URL,
    FaultConfig,
    FenceAction,
    Flavour,
    MissionEnd,
    SimulatorError,
    VehicleConfig,
)
from sitl_mock.flight import FenceBreach, Mode, TrackPoint
from sitl_mock.ground import GroundStation, UploadResult
from sitl_mock.link import MAV, Endpoint, free_tcp_port, free_udp_port, open_endpoint
from sitl_mock.vehicle import MockVehicle, VehicleState

__all__ = [
    "DEFAULT_URL",
    "MAV",
    "Endpoint",
    "FaultConfig",
    "FenceAction",
    "FenceBreach",
    "Flavour",
    "GroundStation",
    "MissionEnd",
    "MockVehicle",
    "Mode",
    "SimulatorError",
    "TrackPoint",
    "UploadResult",
    "VehicleConfig",
    "VehicleState",
    "free_tcp_port",
    "free_udp_port",
    "open_endpoint",
]
