"""Real MAVSDK against the sitl_mock vehicle on loopback: upload, read-back, faults.

Every test is bounded by ``asyncio.wait_for``; the mock's thread is joined on exit.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Iterator
from dataclasses import astuple, fields, replace

import numpy as np
import pytest
import shapely

from chaosmission.core.errors import (
    LinkLost,
    LinkTimeout,
    MissionRejected,
    VehicleLinkError,
    VehicleMismatch,
)
from chaosmission.core.items import MissionBundle, MissionItem
from chaosmission.field.fence import fence_items, rally_items
from chaosmission.mission.build import ardupilot_home_item
from chaosmission.vehicle.link import LinkSettings
from chaosmission.vehicle.session import MAVSDK_RETRIES, upload_bundle_async
from chaosmission.vehicle.transfer import Hooks, UploadReport, bundle_stages
from chaosmission.vehicle.watch import HEARTBEAT_LOST_AFTER_S

sitl_mock = pytest.importorskip("sitl_mock")
MAV = sitl_mock.MAV

HOME = (47.397742, 8.545594, 488.0)
CAPACITY = 150
TEST_LIMIT_S = 60.0
FAST_TIMEOUT_S = 0.2
# Above the mock's 0.25 s re-request interval, so that a lost round trip costs MAVSDK one try.
LOSSY_TIMEOUT_S = 0.3
LOSSY_ITEMS = 20


def waypoints(n: int) -> tuple[MissionItem, ...]:
    """``n`` distinct waypoints on a small spiral around home (inside the fence)."""
    return tuple(
        MissionItem(
            seq=i, frame=MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT, command=MAV.MAV_CMD_NAV_WAYPOINT,
            current=int(i == 0), autocontinue=1, param1=0.0, param2=0.5, param3=0.0,
            param4=float("nan"), x=473977420 + 37 * i, y=85455940 - 23 * i, z=40.0 + 0.01 * i,
        )  # fmt: skip
        for i in range(n)
    )


def mission_of(n: int, firmware: str) -> tuple[MissionItem, ...]:
    """A mission of exactly ``n`` items; ArduPilot's starts with its home item."""
    if firmware == "px4":
        return waypoints(n)
    rest = waypoints(n - 1)
    return (ardupilot_home_item(HOME), *(replace(item, seq=item.seq + 1) for item in rest))


def bundle_of(n: int, firmware: str) -> MissionBundle:
    lat, lon, _ = HOME
    fence = shapely.box(lon - 0.01, lat - 0.01, lon + 0.01, lat + 0.01)
    nofly = shapely.box(lon + 0.004, lat + 0.004, lon + 0.006, lat + 0.006)
    rally = rally_items([(lat + 0.001, lon + 0.001, 30.0), (lat - 0.002, lon, 25.0)])
    return MissionBundle(mission_of(n, firmware), fence_items(fence, [nofly]), rally, firmware,
                         HOME)


@contextlib.contextmanager
def mock_vehicle(firmware: str, **config: object) -> Iterator[tuple[object, LinkSettings]]:
    port = sitl_mock.free_udp_port()
    vehicle_config = sitl_mock.VehicleConfig(
        url=f"udpout:127.0.0.1:{port}", flavour=firmware, home=HOME, capacity=CAPACITY,
        **config,
    )  # fmt: skip
    with sitl_mock.MockVehicle(vehicle_config) as vehicle:
        yield vehicle, LinkSettings(f"udpin://127.0.0.1:{port}", timeout_s=FAST_TIMEOUT_S,
                                    connect_timeout_s=5.0)


def upload(bundle: MissionBundle, settings: LinkSettings, **kwargs: object) -> UploadReport:
    coroutine = upload_bundle_async(bundle, settings, source="test.plan", **kwargs)
    return asyncio.run(asyncio.wait_for(coroutine, TEST_LIMIT_S))


def key(item: MissionItem) -> tuple[object, ...]:
    """Everything but ``current`` (the vehicle keeps its own); floats as float32, NaN-safe."""
    return tuple(
        ("nan" if math.isnan(value) else float(np.float32(value)))
        if isinstance(value, float) else value
        for f, value in zip(fields(item), astuple(item), strict=True)
        if f.name != "current"
    )  # fmt: skip


def assert_vehicle_holds(vehicle: object, bundle: MissionBundle, firmware: str) -> None:
    for stage in bundle_stages(bundle):
        held = vehicle.items(stage.mission_type)
        sent = list(stage.items)
        if firmware == "ardupilot" and stage.mission_type == MAV.MAV_MISSION_TYPE_MISSION:
            held, sent = held[1:], sent[1:]
        assert [key(i) for i in held] == [key(i) for i in sent], stage.noun


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
@pytest.mark.parametrize("n_items", [1, 100, CAPACITY])
def test_upload_reads_back_identical(firmware: str, n_items: int) -> None:
    bundle = bundle_of(n_items, firmware)
    with mock_vehicle(firmware) as (vehicle, settings):
        report = upload(bundle, settings, capacity={MAV.MAV_MISSION_TYPE_MISSION: CAPACITY})
        assert_vehicle_holds(vehicle, bundle, firmware)
    assert report.firmware == firmware
    assert report.item_counts == {"mission": n_items, "geofence": 8, "rally points": 2}


def test_an_empty_rally_list_clears_the_vehicles_old_rally_points() -> None:
    bundle = replace(bundle_of(5, "px4"), rally=())
    with mock_vehicle("px4") as (vehicle, settings):
        vehicle.set_items(MAV.MAV_MISSION_TYPE_RALLY, list(bundle_of(5, "px4").rally))
        report = upload(bundle, settings)
        assert vehicle.items(MAV.MAV_MISSION_TYPE_RALLY) == []
    assert report.item_counts["rally points"] == 0


def test_over_capacity_is_refused_before_anything_is_sent() -> None:
    previous = list(waypoints(5))
    with mock_vehicle("px4") as (vehicle, settings):
        vehicle.set_items(MAV.MAV_MISSION_TYPE_MISSION, previous)
        with pytest.raises(VehicleMismatch, match=f"stores at most {CAPACITY}"):
            upload(bundle_of(CAPACITY + 1, "px4"), settings,
                   capacity={MAV.MAV_MISSION_TYPE_MISSION: CAPACITY})
        assert len(vehicle.items(MAV.MAV_MISSION_TYPE_MISSION)) == 5
        assert "MISSION_COUNT" not in vehicle.received_counts


def test_vehicle_no_space_is_its_own_rejection_message() -> None:
    with (
        mock_vehicle("px4") as (_vehicle, settings),
        pytest.raises(MissionRejected, match="MAV_MISSION_NO_SPACE") as caught,
    ):
        upload(bundle_of(CAPACITY + 1, "px4"), settings)  # capacity not told: the vehicle says
    assert "previous mission is unchanged" in str(caught.value)


@pytest.mark.parametrize(
    ("firmware", "consequence"),
    [
        ("px4", "the vehicle's previous mission is unchanged"),
        ("ardupilot", "the vehicle now holds a partial mission; do not fly it"),
    ],
)
def test_rejected_item_names_item_result_and_what_the_vehicle_holds(
    firmware: str, consequence: str
) -> None:
    faults = sitl_mock.FaultConfig(reject_item=17)
    with (
        mock_vehicle(firmware, faults=faults) as (_vehicle, settings),
        pytest.raises(MissionRejected) as caught,
    ):
        upload(bundle_of(40, firmware), settings)
    message = str(caught.value)
    assert "mission item 17" in message
    assert "MAV_MISSION_ERROR" in message
    assert message.endswith(consequence)
    assert "\n" not in message


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_lossy_link_still_uploads_and_reads_back_identically(firmware: str) -> None:
    """20 % loss each way: MAVSDK's five tries per item, then whole-transfer retries."""
    faults = sitl_mock.FaultConfig(drop_in=0.2, drop_out=0.2, seed=7)
    bundle = bundle_of(LOSSY_ITEMS, firmware)
    retries: list[str] = []
    with mock_vehicle(firmware, faults=faults) as (vehicle, settings):
        lossy = replace(settings, timeout_s=LOSSY_TIMEOUT_S, attempts=5)
        upload(bundle, lossy, hooks=Hooks(on_retry=retries.append))
        assert_vehicle_holds(vehicle, bundle, firmware)
    assert all("timed out on a lossy link; trying again" in line for line in retries)


@pytest.mark.parametrize(
    ("firmware", "consequence"),
    [
        ("px4", "the vehicle's previous mission is unchanged"),
        ("ardupilot", "the vehicle now holds a partial mission; do not fly it"),
    ],
)
def test_link_cut_mid_upload_fails_clearly_within_its_timeout(
    firmware: str, consequence: str
) -> None:
    previous = list(mission_of(8, firmware))
    cut = sitl_mock.FaultConfig(cut_at_item=50)
    with mock_vehicle(firmware, faults=cut) as (vehicle, settings):
        vehicle.set_items(MAV.MAV_MISSION_TYPE_MISSION, previous)
        started = time.monotonic()
        with pytest.raises((LinkLost, LinkTimeout)) as caught:
            upload(bundle_of(100, firmware), settings)
        elapsed = time.monotonic() - started
        held = vehicle.items(MAV.MAV_MISSION_TYPE_MISSION)
    # MAVSDK's five tries of 0.2 s, then the seconds without heartbeat that make it "lost"
    # (about 5 s in all; the rest is room for a loaded machine, far short of a hang).
    assert elapsed < MAVSDK_RETRIES * FAST_TIMEOUT_S + HEARTBEAT_LOST_AFTER_S + 5.0
    message = str(caught.value)
    assert isinstance(caught.value, LinkLost), message
    assert "while uploading the mission" in message
    assert message.endswith(consequence)
    if firmware == "px4":
        assert [key(i) for i in held] == [key(i) for i in previous]
    else:
        assert 1 < len(held) < 100


def test_vehicle_heard_but_not_answering_is_a_timeout_not_a_lost_link() -> None:
    deaf = sitl_mock.FaultConfig(drop_in=1.0)  # its heartbeats still come through
    with (
        mock_vehicle("px4", faults=deaf) as (_vehicle, settings),
        pytest.raises(LinkTimeout, match="raise --timeout-s for a slow radio") as caught,
    ):
        upload(bundle_of(5, "px4"), replace(settings, attempts=1))
    assert str(caught.value).endswith("the vehicle's previous mission is unchanged")


def test_no_vehicle_on_the_url_is_reported_within_the_connect_timeout() -> None:
    port = sitl_mock.free_udp_port()
    settings = LinkSettings(f"udpin://127.0.0.1:{port}", connect_timeout_s=0.5)
    with pytest.raises(VehicleLinkError, match="no autopilot heard"):
        upload(bundle_of(3, "px4"), settings)


def test_plan_for_the_other_firmware_is_refused() -> None:
    with mock_vehicle("ardupilot") as (vehicle, settings):
        with pytest.raises(VehicleMismatch, match="planned for px4 but the vehicle"):
            upload(bundle_of(5, "px4"), settings)
        assert "MISSION_COUNT" not in vehicle.received_counts
