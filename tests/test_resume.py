"""Resuming a sortie cut short: the rest from item K, a routed leg to it, the same end.

A sortie is uploaded to the mock vehicle, flown, stopped halfway by an RTL (whose way home is
the vehicle's own), and resumed with ``upload --resume`` (PX4 keeps its current item) or
``--resume-from K`` (ArduPilot resets it on disarm); the two flights together cover what the
whole sortie covers.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from chaosmission.cli.fly import coverage_basis
from chaosmission.cli.main import main
from chaosmission.core.items import MAV
from chaosmission.mission.qgc_plan import read_plan
from chaosmission.mission.sortie_geojson import sortie_path
from chaosmission.planning.metrics import covered_cells
from chaosmission.vehicle.sortie import load_sortie, sortie_files
from tests.conftest import MISSIONS

pytest.importorskip("sitl_mock")
from sitl_mock import GroundStation, MockVehicle, VehicleConfig, free_udp_port  # noqa: E402

TIME_FACTOR = 300.0


@contextlib.contextmanager
def ground_station(port: int) -> Iterator[GroundStation]:
    gcs = GroundStation(f"udpin:127.0.0.1:{port}")
    try:
        assert gcs.wait_heartbeat(3.0) is not None
        yield gcs
    finally:
        gcs.close()


def fly(port: int, vehicle: MockVehicle, flavour: str, stop_after: int | None = None) -> None:
    """Arm and start the mission; with ``stop_after``, RTL once that item is reached."""
    with ground_station(port) as gcs:
        if flavour == "ardupilot":
            assert gcs.command(MAV.MAV_CMD_DO_SET_MODE, 1, 4) == MAV.MAV_RESULT_ACCEPTED
        assert gcs.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
        assert gcs.command(MAV.MAV_CMD_MISSION_START) == MAV.MAV_RESULT_ACCEPTED
        if stop_after is not None:
            reached = gcs.recv("MISSION_ITEM_REACHED", 30.0, lambda m: m.seq == stop_after)
            assert reached is not None
            assert gcs.command(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH) == MAV.MAV_RESULT_ACCEPTED
        assert vehicle.wait_for(lambda s: not s.armed and not s.in_air, 30.0)


def covered(folder: Path, number: int, lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """The cells of the plan a track (or a planned polyline) covers."""
    basis = coverage_basis(load_sortie(folder, number, lambda _text: None))
    assert not isinstance(basis, str), basis
    x, y = basis.frame.to_local(lon, lat)
    u, v = basis.grid.to_grid_frame(x, y)
    return covered_cells(basis.grid, np.column_stack([u, v]), basis.swath_m)


def share(folder: Path, number: int, cells: np.ndarray) -> float:
    basis = coverage_basis(load_sortie(folder, number, lambda _text: None))
    assert not isinstance(basis, str)
    return float(cells.sum() / basis.grid.free.sum())


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_a_sortie_stopped_by_rtl_and_resumed_covers_what_the_whole_sortie_covers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flavour: str
) -> None:
    folder = tmp_path / "farm"
    # A third of a pass: resuming needs a sortie, not a complete pass.
    argv = ["plan", str(MISSIONS / "farm.geojson"), "--seed", "5", "--firmware", flavour,
            "--until-coverage", "0.3", "--out", str(folder)]
    assert main(argv) == 0
    number = max(sortie_files(folder))  # the last, shortest sortie
    bundle = read_plan(folder / f"sortie-{number:02d}.plan")
    waypoints = [i.seq for i in bundle.mission if i.command == MAV.MAV_CMD_NAV_WAYPOINT
                 and i.seq > (0 if flavour == "px4" else 1)]
    stop_after = waypoints[len(waypoints) // 2]
    port = free_udp_port()
    config = VehicleConfig(url=f"udpout:127.0.0.1:{port}", flavour=flavour,
                           home=bundle.home, time_factor=TIME_FACTOR)
    upload = ["upload", str(folder), "--sortie", str(number), "--connection",
              f"udpin://127.0.0.1:{port}", "--set-params"]
    with MockVehicle(config) as vehicle:
        assert main(upload) == 0
        fly(port, vehicle, flavour, stop_after)
        first = len(vehicle.track)
        capsys.readouterr()
        # An operator resumes on a fresh battery; the mock keeps the one the first half drained.
        upload.append("--no-battery-check")
        if flavour == "px4":
            assert main([*upload, "--resume"]) == 0
            out = capsys.readouterr().out
            assert f"resuming at item {stop_after + 1}, the vehicle's current item" in out
        else:
            assert main([*upload, "--resume", "--quiet"]) == 19
            assert "ArduPilot resets its mission to the start when it disarms" in (
                capsys.readouterr().err)
            assert main([*upload, "--resume-from", str(stop_after + 1)]) == 0
            out = capsys.readouterr().out
        assert f"re-planned the rest of the sortie from item {stop_after + 1}" in out
        assert "read back identical" in out
        resumed = vehicle.items(MAV.MAV_MISSION_TYPE_MISSION)
        end = bundle.mission[-1]
        assert (resumed[-1].command, resumed[-1].x, resumed[-1].y) == (end.command, end.x, end.y)
        kept = [(i.command, i.x, i.y) for i in bundle.mission[stop_after + 1:]]
        assert [(i.command, i.x, i.y) for i in resumed[-len(kept):]] == kept
        fly(port, vehicle, flavour)
        track = vehicle.track
    before, after = track[:first], track[first:]
    flown = np.zeros(0, bool)
    for part in (before, after):
        lat, lon = np.array([p.lat for p in part]), np.array([p.lon for p in part])
        cells = covered(folder, number, lat, lon)
        flown = cells if not flown.size else flown | cells
    planned = np.array(sortie_path(bundle))
    whole = covered(folder, number, planned[:, 0], planned[:, 1])
    assert share(folder, number, flown) >= share(folder, number, whole) - 0.005
