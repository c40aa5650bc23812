"""The mock vehicle, driven by a plain pymavlink ground station (no mavsdk).

Each test runs a vehicle on a free loopback port and bounds every wait; none takes more
than a few seconds.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace

import pytest

from chaosmission.cli.main import main as chaosmission_main
from chaosmission.core.items import MissionItem, degrees_to_e7
from sitl_mock import (
    MAV,
    FaultConfig,
    MockVehicle,
    SimulatorError,
    VehicleConfig,
    free_tcp_port,
    free_udp_port,
)
from sitl_mock.cli import main as sitl_main
from sitl_mock.ground import GroundStation

MISSION = MAV.MAV_MISSION_TYPE_MISSION
FENCE = MAV.MAV_MISSION_TYPE_FENCE
RALLY = MAV.MAV_MISSION_TYPE_RALLY
HOME = (47.397742, 8.545594, 488.0)
REL = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def item(seq: int, lat: float, lon: float, command: int = MAV.MAV_CMD_NAV_WAYPOINT,
         mission_type: int = MISSION, z: float = 20.0, param1: float = 0.0,
         frame: int = REL) -> MissionItem:
    return MissionItem(seq, frame, command, 0, 1, param1, 0.0, 0.0, 0.0,
                       degrees_to_e7(lat), degrees_to_e7(lon), z, mission_type)


def waypoints(n: int, start: int = 0) -> list[MissionItem]:
    return [item(start + i, HOME[0] + 0.0003 * (i + 1), HOME[1] + 0.0001 * i) for i in range(n)]


def square_fence(half_deg: float = 0.003) -> list[MissionItem]:
    lat, lon = HOME[0], HOME[1]
    corners = [(-1, -1), (-1, 1), (1, 1), (1, -1)]
    command = MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    return [item(i, lat + dy * half_deg, lon + dx * half_deg, command, FENCE, 0.0, 4.0)
            for i, (dy, dx) in enumerate(corners)]


def rally_points() -> list[MissionItem]:
    return [item(0, HOME[0] + 0.001, HOME[1], MAV.MAV_CMD_NAV_RALLY_POINT, RALLY, 30.0),
            item(1, HOME[0], HOME[1] + 0.001, MAV.MAV_CMD_NAV_RALLY_POINT, RALLY, 30.0)]


ITEMS_BY_TYPE = {MISSION: lambda: waypoints(4), FENCE: square_fence, RALLY: rally_points}


@contextmanager
def vehicle_and_gcs(**options: object) -> Iterator[tuple[MockVehicle, GroundStation]]:
    """A vehicle sending to a ground station's udpin port, as PX4 SITL does."""
    port = free_udp_port()
    gcs = GroundStation(f"udpin:127.0.0.1:{port}")
    config = VehicleConfig(url=f"udpout:127.0.0.1:{port}", home=HOME, **options)
    try:
        with MockVehicle(config) as vehicle:
            assert gcs.wait_heartbeat(3.0) is not None
            yield vehicle, gcs
    finally:
        gcs.close()


def same_content(a: MissionItem, b: MissionItem) -> bool:
    return replace(a, current=0) == replace(b, current=0)


# -- mission protocol ----------------------------------------------------------------------


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
@pytest.mark.parametrize("mission_type", [MISSION, FENCE, RALLY])
def test_upload_download_clear_round_trip(flavour: str, mission_type: int) -> None:
    items = ITEMS_BY_TYPE[mission_type]()
    with vehicle_and_gcs(flavour=flavour) as (vehicle, gcs):
        assert gcs.upload(mission_type, items).result == MAV.MAV_MISSION_ACCEPTED
        downloaded = gcs.download(mission_type)
        assert downloaded is not None and len(downloaded) == len(items)
        keeps_home = flavour == "ardupilot" and mission_type == MISSION
        for sent, got in list(zip(items, downloaded, strict=True))[1 if keeps_home else 0 :]:
            assert same_content(sent, got)
        stored = vehicle.items(mission_type)
        assert all(same_content(a, b) for a, b in zip(stored, downloaded, strict=True))
        assert gcs.clear(mission_type) == MAV.MAV_MISSION_ACCEPTED
        assert len(vehicle.items(mission_type)) == (1 if keeps_home else 0)


def test_types_are_stored_independently() -> None:
    with vehicle_and_gcs() as (vehicle, gcs):
        for mission_type, make in ITEMS_BY_TYPE.items():
            assert gcs.upload(mission_type, make()).result == MAV.MAV_MISSION_ACCEPTED
        assert gcs.clear(FENCE) == MAV.MAV_MISSION_ACCEPTED
        assert len(vehicle.items(MISSION)) == 4 and len(vehicle.items(RALLY)) == 2
        assert vehicle.items(FENCE) == []


def test_requests_are_addressed_to_the_uploader() -> None:
    with vehicle_and_gcs() as (_vehicle, gcs):
        system, component = gcs.endpoint.source_system, gcs.endpoint.source_component
        gcs.send(MAV.MAVLink_mission_count_message(1, 1, 1, MISSION))
        request = gcs.recv("MISSION_REQUEST_INT", 2.0)
        assert (request.target_system, request.target_component) == (system, component)


def test_lost_item_is_requested_again() -> None:
    with vehicle_and_gcs() as (vehicle, gcs):
        outcome = gcs.upload(MISSION, waypoints(5), skip_first={2})
        assert outcome.result == MAV.MAV_MISSION_ACCEPTED
        assert outcome.requests[2] >= 2 and outcome.requests[3] == 1
        assert any("re-requesting mission item 2" in e.text for e in vehicle.events)
        assert len(vehicle.items(MISSION)) == 5


def test_repeated_last_item_is_acknowledged_again() -> None:
    items = waypoints(3)
    with vehicle_and_gcs() as (_vehicle, gcs):
        assert gcs.upload(MISSION, items).result == MAV.MAV_MISSION_ACCEPTED
        gcs.send(gcs.item_message(items[-1], MISSION))  # as if our ACK had been lost
        ack = gcs.recv("MISSION_ACK", 2.0)
        assert ack is not None and ack.type == MAV.MAV_MISSION_ACCEPTED


def test_no_space_is_refused_at_count_and_keeps_the_mission() -> None:
    with vehicle_and_gcs(capacity=4) as (vehicle, gcs):
        assert gcs.upload(MISSION, waypoints(3)).result == MAV.MAV_MISSION_ACCEPTED
        outcome = gcs.upload(MISSION, waypoints(5))
        assert outcome.result == MAV.MAV_MISSION_NO_SPACE
        assert not outcome.requests
        assert len(vehicle.items(MISSION)) == 3


@pytest.mark.parametrize(
    ("bad", "expected"),
    [
        (item(1, 47.4, 8.5, command=MAV.MAV_CMD_DO_SET_SERVO), MAV.MAV_MISSION_UNSUPPORTED),
        (item(1, 47.4, 8.5, frame=MAV.MAV_FRAME_LOCAL_NED), MAV.MAV_MISSION_UNSUPPORTED_FRAME),
        (replace(item(1, 0, 8.5), x=910_000_000), MAV.MAV_MISSION_INVALID_PARAM5_X),
        (replace(item(1, 47.4, 0), y=-1_810_000_000), MAV.MAV_MISSION_INVALID_PARAM6_Y),
    ],
    ids=["command", "frame", "latitude", "longitude"],
)
def test_invalid_item_aborts_upload_with_matching_result(bad: MissionItem, expected: int) -> None:
    items = waypoints(3)
    items[1] = bad
    with vehicle_and_gcs() as (vehicle, gcs):
        outcome = gcs.upload(MISSION, items)
        assert outcome.result == expected
        assert 2 not in outcome.requests
        assert vehicle.items(MISSION) == []


def test_fence_polygon_must_be_whole() -> None:
    broken = square_fence()[:3]  # param1 says 4 vertices, only 3 sent
    with vehicle_and_gcs() as (vehicle, gcs):
        assert gcs.upload(FENCE, broken).result == MAV.MAV_MISSION_INVALID_PARAM1
        assert vehicle.items(FENCE) == []


def test_out_of_sequence_item_is_dropped_and_expected_one_requested() -> None:
    items = waypoints(3)
    with vehicle_and_gcs() as (vehicle, gcs):
        gcs.send(MAV.MAVLink_mission_count_message(1, 1, 3, MISSION))
        assert gcs.recv("MISSION_REQUEST_INT", 2.0).seq == 0
        gcs.send(gcs.item_message(items[2], MISSION))
        again = gcs.recv("MISSION_REQUEST_INT", 2.0)
        assert again is not None and again.seq == 0
        assert vehicle.state.upload_in_progress


def test_rejected_item_k_fails_the_upload() -> None:
    with vehicle_and_gcs(faults=FaultConfig(reject_item=2)) as (_vehicle, gcs):
        outcome = gcs.upload(MISSION, waypoints(5))
        assert outcome.result == MAV.MAV_MISSION_ERROR
        assert sorted(outcome.requests) == [0, 1, 2]


def test_px4_keeps_previous_mission_when_an_upload_fails() -> None:
    with vehicle_and_gcs(faults=FaultConfig(reject_item=3)) as (vehicle, gcs):
        previous = waypoints(2)
        vehicle.set_items(MISSION, previous)
        assert gcs.upload(MISSION, waypoints(5)).result == MAV.MAV_MISSION_ERROR
        assert vehicle.items(MISSION) == previous


def test_ardupilot_truncates_on_count_and_keeps_the_partial_mission() -> None:
    options = {"flavour": "ardupilot", "faults": FaultConfig(reject_item=3)}
    with vehicle_and_gcs(**options) as (vehicle, gcs):
        vehicle.set_items(MISSION, waypoints(6))
        new = waypoints(5)
        assert gcs.upload(MISSION, new).result == MAV.MAV_MISSION_ERROR
        stored = vehicle.items(MISSION)
        assert len(stored) == 3  # home + items 1 and 2 of the failed upload
        assert stored[1:] == new[1:3]


def test_ardupilot_overwrites_item_zero_with_home() -> None:
    with vehicle_and_gcs(flavour="ardupilot") as (vehicle, gcs):
        uploaded = waypoints(3)
        assert gcs.upload(MISSION, uploaded).result == MAV.MAV_MISSION_ACCEPTED
        home = gcs.download(MISSION)[0]
        assert (home.x, home.y, home.z) == (degrees_to_e7(HOME[0]), degrees_to_e7(HOME[1]), HOME[2])
        assert home.frame == MAV.MAV_FRAME_GLOBAL
        assert vehicle.items(MISSION)[1:] == uploaded[1:]


def test_legacy_mission_item_and_request_are_answered_with_int() -> None:
    items = waypoints(2)
    with vehicle_and_gcs() as (vehicle, gcs):
        assert gcs.upload(MISSION, items, legacy=True).result == MAV.MAV_MISSION_ACCEPTED
        for stored, sent in zip(vehicle.items(MISSION), items, strict=True):
            # MISSION_ITEM carries float32 degrees: about 4e-6 deg resolution at 47 deg
            assert abs(stored.x - sent.x) < 50 and abs(stored.y - sent.y) < 50
        gcs.send(MAV.MAVLink_mission_request_message(1, 1, 1, MISSION))
        answer = gcs.recv(("MISSION_ITEM_INT", "MISSION_ITEM"), 2.0)
        assert answer.get_type() == "MISSION_ITEM_INT" and answer.x == vehicle.items(MISSION)[1].x


def test_duplicated_messages_do_not_break_an_upload() -> None:
    with vehicle_and_gcs(faults=FaultConfig(duplicate=1.0)) as (vehicle, gcs):
        assert gcs.upload(MISSION, waypoints(6)).result == MAV.MAV_MISSION_ACCEPTED
        assert len(vehicle.items(MISSION)) == 6


def test_cut_link_goes_silent() -> None:
    with vehicle_and_gcs(faults=FaultConfig(cut_after=3)) as (vehicle, gcs):
        assert vehicle.wait_for(lambda s: s.link_cut, 3.0)
        gcs.endpoint.poll(0.05)
        assert gcs.recv("HEARTBEAT", 1.2) is None


def test_set_current_is_broadcast_in_mission_current() -> None:
    with vehicle_and_gcs() as (vehicle, gcs):
        vehicle.set_items(MISSION, waypoints(4))
        gcs.send(MAV.MAVLink_mission_set_current_message(1, 1, 2))
        current = gcs.recv("MISSION_CURRENT", 2.0, lambda m: m.seq == 2)
        assert current is not None and current.total == 4


def test_tcp_server_mode() -> None:
    port = free_tcp_port()
    config = VehicleConfig(url=f"tcpin:127.0.0.1:{port}", home=HOME)
    with MockVehicle(config) as vehicle, GroundStation(f"tcp:127.0.0.1:{port}") as gcs:
        assert gcs.wait_heartbeat(3.0) is not None
        assert gcs.upload(RALLY, rally_points()).result == MAV.MAV_MISSION_ACCEPTED
        assert len(vehicle.items(RALLY)) == 2


# -- commands ------------------------------------------------------------------------------


def test_unknown_command_is_unsupported_and_state_denials() -> None:
    with vehicle_and_gcs() as (_vehicle, gcs):
        assert gcs.command(MAV.MAV_CMD_DO_SET_SERVO, 1, 1500) == MAV.MAV_RESULT_UNSUPPORTED
        assert gcs.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10) == MAV.MAV_RESULT_DENIED
        assert gcs.command(MAV.MAV_CMD_MISSION_START) == MAV.MAV_RESULT_DENIED  # no mission


def test_autopilot_version_on_request() -> None:
    with vehicle_and_gcs(flavour="ardupilot") as (_vehicle, gcs):
        msg_id = MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        assert gcs.command(MAV.MAV_CMD_REQUEST_MESSAGE, msg_id) == MAV.MAV_RESULT_ACCEPTED
        version = gcs.recv("AUTOPILOT_VERSION", 2.0)
        for flag in (MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT, MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                     MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
                     MAV.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY):
            assert version.capabilities & flag
        capabilities = MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
        assert gcs.command(capabilities, 1) == MAV.MAV_RESULT_ACCEPTED
        assert gcs.recv("AUTOPILOT_VERSION", 2.0).capabilities == version.capabilities
        heartbeat_id = MAV.MAVLINK_MSG_ID_HEARTBEAT
        assert gcs.command(MAV.MAV_CMD_REQUEST_MESSAGE, heartbeat_id) == MAV.MAV_RESULT_ACCEPTED
        heartbeat = gcs.wait_heartbeat(0.5)
        assert heartbeat.autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert heartbeat.type == MAV.MAV_TYPE_QUADROTOR


# -- flight --------------------------------------------------------------------------------


def fly(gcs: GroundStation, vehicle: MockVehicle, timeout: float = 8.0) -> None:
    assert gcs.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
    assert gcs.command(MAV.MAV_CMD_MISSION_START) == MAV.MAV_RESULT_ACCEPTED
    assert vehicle.wait_for(lambda s: s.mission_complete and not s.armed, timeout)


def test_flight_runs_the_mission_and_lands_at_home(tmp_path) -> None:
    track_file = tmp_path / "track.geojson"
    mission = [item(0, 0, 0, MAV.MAV_CMD_NAV_TAKEOFF, z=15.0), *waypoints(3, start=1),
               item(4, 0, 0, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, z=0.0)]
    with vehicle_and_gcs(time_factor=60.0, track_path=str(track_file)) as (vehicle, gcs):
        assert gcs.upload(MISSION, mission).result == MAV.MAV_MISSION_ACCEPTED
        fly(gcs, vehicle)
        reached = set()
        while (msg := gcs.recv("MISSION_ITEM_REACHED", 0.2)) is not None:
            reached.add(msg.seq)
        assert reached == {0, 1, 2, 3, 4}
        state = vehicle.state
        assert not state.in_air
        assert abs(state.lat - HOME[0]) < 1e-6 and abs(state.lon - HOME[1]) < 1e-6
        for wp in mission[1:4]:
            assert any(abs(p.lat - wp.lat_deg) < 1e-7 and abs(p.lon - wp.lon_deg) < 1e-7
                       for p in vehicle.track)
    track = json.loads(track_file.read_text())
    assert track["geometry"]["type"] == "LineString"
    times = track["properties"]["times_s"]
    assert len(times) == len(track["geometry"]["coordinates"]) and times == sorted(times)


def test_fence_breach_between_samples_is_detected_and_rtl_follows() -> None:
    # A U-shaped inclusion fence, home in its base: every waypoint is inside, but the leg
    # from the top of the left arm to the top of the right arm crosses the notch.
    lat, lon, d = HOME[0], HOME[1], 0.001
    u_shape = [(-2, -3), (-2, 3), (3, 3), (3, 1), (0, 1), (0, -1), (3, -1), (3, -3)]
    fence = [item(i, lat + dy * d, lon + dx * d, MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                  FENCE, 0.0, float(len(u_shape))) for i, (dy, dx) in enumerate(u_shape)]
    corners = [(-1, -2), (2, -2), (2, 2)]
    mission = [item(i, lat + dy * d, lon + dx * d) for i, (dy, dx) in enumerate(corners)]
    with vehicle_and_gcs(time_factor=100.0, fence_action="rtl") as (vehicle, gcs):
        assert gcs.upload(FENCE, fence).result == MAV.MAV_MISSION_ACCEPTED
        assert gcs.upload(MISSION, mission).result == MAV.MAV_MISSION_ACCEPTED
        assert gcs.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
        assert gcs.command(MAV.MAV_CMD_MISSION_START) == MAV.MAV_RESULT_ACCEPTED
        assert vehicle.wait_for(lambda s: s.mode == "RTL", 6.0)
        breach = vehicle.fence_breaches[0]
        assert breach.kind == "outside inclusion"
        assert abs(breach.lon - (lon - d)) < 2e-6  # where the leg leaves the left arm
        assert vehicle.wait_for(lambda s: not s.armed, 6.0)


# -- safety of the link and the command line -----------------------------------------------


@pytest.mark.parametrize("url", ["udpout:192.168.1.20:14540", "tcpin:0.0.0.0:5760"])
def test_non_loopback_addresses_are_refused(url: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SimulatorError, match="loopback"):
        MockVehicle(VehicleConfig(url=url))
    assert chaosmission_main(["sim", "--url", url]) == 2
    assert sitl_main(["--url", url]) == 2
    err_lines = capsys.readouterr().err.strip().splitlines()
    assert len(err_lines) == 2 and all("refusing MAVLink address" in line for line in err_lines)


def test_slow_link_is_not_flooded_with_re_requests() -> None:
    # A 0.5 s round trip is twice the base timeout: with fixed timeouts every item would be
    # asked for twice or more. Once the round trip is measured (items 0-1), each item is
    # asked for once; one spare request allows for a scheduling stall of the test machine.
    count = 8
    with vehicle_and_gcs(faults=FaultConfig(delay_s=0.25)) as (vehicle, gcs):
        outcome = gcs.upload(MISSION, waypoints(count), timeout=12.0)
        assert outcome.result == MAV.MAV_MISSION_ACCEPTED
        measured = [outcome.requests[seq] for seq in range(2, count)]
        assert min(measured) == 1 and sum(measured) <= len(measured) + 1
        assert len(vehicle.items(MISSION)) == count


def test_exclusion_zone_crossed_by_a_leg_is_reported(tmp_path) -> None:
    lat, lon, d = HOME[0], HOME[1], 0.0005
    zone = [(1, -1), (1, 1), (3, 1), (3, -1)]  # a no-fly square between home and the waypoint
    fence = [item(i, lat + dy * d, lon + dx * d, MAV.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                  FENCE, 0.0, 4.0) for i, (dy, dx) in enumerate(zone)]
    mission = [item(0, lat + 4 * d, lon, z=20.0),
               item(1, 0, 0, MAV.MAV_CMD_DO_CHANGE_SPEED, frame=MAV.MAV_FRAME_MISSION, z=0.0),
               item(2, 0, 0, MAV.MAV_CMD_NAV_LAND, z=0.0)]
    mission[1] = replace(mission[1], param2=4.0)
    log_file = tmp_path / "vehicle.log"
    with vehicle_and_gcs(time_factor=50.0, log_path=str(log_file)) as (vehicle, gcs):
        assert gcs.upload(FENCE, fence).result == MAV.MAV_MISSION_ACCEPTED
        assert gcs.upload(MISSION, mission).result == MAV.MAV_MISSION_ACCEPTED
        fly(gcs, vehicle)
        assert [b.kind for b in vehicle.fence_breaches] == ["inside exclusion"]
        assert abs(vehicle.fence_breaches[0].lat - (lat + d)) < 2e-6  # entry edge of the zone
        assert vehicle.state.speed == 4.0
    log = log_file.read_text()
    for expected in ("IN      MISSION_COUNT", "OUT     MISSION_ACK", "FENCE   breach",
                     "STATE   armed", "MISSION item 2 reached", "disarmed after landing"):
        assert expected in log


def test_stop_joins_quickly() -> None:
    import time

    vehicle = MockVehicle(VehicleConfig(url=f"udpout:127.0.0.1:{free_udp_port()}")).start()
    started = time.monotonic()
    vehicle.stop()
    assert time.monotonic() - started < 2.0 and not vehicle.running


def test_loiter_unlim_holds_and_ardupilot_refuses_to_clear_the_mission_it_flies() -> None:
    loiter = item(2, HOME[0] + 0.0005, HOME[1], MAV.MAV_CMD_NAV_LOITER_UNLIM)
    mission = [item(0, 0, 0), item(1, HOME[0] + 0.0003, HOME[1]), loiter]
    with vehicle_and_gcs(flavour="ardupilot", time_factor=50.0) as (vehicle, gcs):
        assert gcs.upload(MISSION, mission).result == MAV.MAV_MISSION_ACCEPTED
        assert gcs.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
        assert gcs.command(MAV.MAV_CMD_MISSION_START) == MAV.MAV_RESULT_ACCEPTED
        assert gcs.recv("MISSION_ITEM_REACHED", 4.0, lambda m: m.seq == 2) is not None
        state = vehicle.state
        assert state.current_seq == 2 and state.in_air and not state.mission_complete
        assert abs(state.lat - loiter.lat_deg) < 1e-6
        assert gcs.clear(MISSION) == MAV.MAV_MISSION_DENIED
        gcs.send(MAV.MAVLink_command_int_message(  # RTL by COMMAND_INT this time
            1, 1, MAV.MAV_FRAME_GLOBAL, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0, 0
        ))
        ack = gcs.recv("COMMAND_ACK", 2.0)
        assert ack.command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH
        assert ack.result == MAV.MAV_RESULT_ACCEPTED
        assert vehicle.wait_for(lambda s: not s.armed and s.mode == "RTL", 5.0)


def test_command_line_runs_a_vehicle_and_writes_its_track(tmp_path) -> None:
    port = free_udp_port()
    track, log = tmp_path / "track.geojson", tmp_path / "sim.log"
    with GroundStation(f"udpin:127.0.0.1:{port}") as gcs:
        argv = ["sim", "--url", f"udpout:127.0.0.1:{port}", "--autopilot", "ardupilot",
                "--home=-35.363261,149.165230,584", "--duration", "0.6",
                "--track", str(track), "--log", str(log)]
        assert chaosmission_main(argv) == 0
        heartbeat = gcs.recv("HEARTBEAT", 0.5)
        assert heartbeat is not None and heartbeat.autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
    feature = json.loads(track.read_text())
    lon, lat, alt = feature["geometry"]["coordinates"][0]
    assert (lat, lon, alt) == (-35.363261, 149.16523, 584.0)
    assert "OUT     HEARTBEAT" in log.read_text()


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_link_cut_at_item_k_leaves_what_the_flavour_leaves(flavour: str) -> None:
    options = {"flavour": flavour, "faults": FaultConfig(cut_at_item=2), "item_timeout_s": 0.1}
    with vehicle_and_gcs(**options) as (vehicle, gcs):
        previous = waypoints(4)
        vehicle.set_items(MISSION, previous)
        outcome = gcs.upload(MISSION, waypoints(5), timeout=1.0)
        assert outcome.result is None and vehicle.state.link_cut
        stored = vehicle.items(MISSION)
        if flavour == "px4":
            assert stored == previous
        else:
            assert len(stored) == 2  # home and item 1, received before the cut
            assert vehicle.wait_for(lambda s: not s.upload_in_progress, 4.0)  # gives up
            assert len(vehicle.items(MISSION)) == 2


def test_cut_link_on_demand() -> None:
    with vehicle_and_gcs() as (vehicle, gcs):
        vehicle.cut_link()
        gcs.endpoint.poll(0.05)
        assert gcs.clear(MISSION, timeout=0.5) is None


def test_mission_without_landing_item_ends_as_configured() -> None:
    with vehicle_and_gcs(time_factor=60.0, mission_end="land") as (vehicle, gcs):
        assert gcs.upload(MISSION, waypoints(2)).result == MAV.MAV_MISSION_ACCEPTED
        fly(gcs, vehicle)
        last = waypoints(2)[-1]
        state = vehicle.state
        assert state.mode == "LAND" and abs(state.lat - last.lat_deg) < 1e-6


class _StubEndpoint:
    """Stands in for a socket: records frames sent, hands out queued messages."""

    def __init__(self) -> None:
        self.frames: list[bytes] = []
        self.inbox: list[object] = []

    def pack(self, msg: object) -> bytes:
        return repr(msg).encode()

    def send_frame(self, frame: bytes) -> None:
        self.frames.append(frame)

    def poll(self, timeout: float) -> list[object]:
        arrived, self.inbox = self.inbox, []
        return arrived


def test_fault_layer_is_seeded_and_applies_each_fault() -> None:
    from sitl_mock.faults import FaultyLink

    now = [0.0]
    heartbeat = MAV.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)

    def run(faults: FaultConfig, sends: int) -> tuple[_StubEndpoint, FaultyLink, list[str]]:
        stub, notes = _StubEndpoint(), []
        link = FaultyLink(stub, faults, notes.append, clock=lambda: now[0])  # type: ignore[arg-type]
        for _ in range(sends):
            link.send(heartbeat)
        return stub, link, notes

    stub, _link, notes = run(FaultConfig(drop_out=0.5, seed=3), 200)
    assert 60 < len(stub.frames) < 140 and len(notes) == 200 - len(stub.frames)
    assert run(FaultConfig(drop_out=0.5, seed=3), 200)[0].frames == stub.frames  # replayable
    assert len(run(FaultConfig(duplicate=1.0), 5)[0].frames) == 10
    cut, cut_link, _notes = run(FaultConfig(cut_after=4), 10)
    assert len(cut.frames) == 4 and cut_link.cut
    delayed, delayed_link, _notes = run(FaultConfig(delay_s=1.0), 3)
    assert delayed.frames == []  # held back until the clock passes the delay
    now[0] = 1.5
    delayed_link.poll(0.0)
    assert len(delayed.frames) == 3
