"""Start PX4 (SIH) and ArduCopter SITL for tests and benchmarks, on loopback, bounded in time.

The simulators are built outside the repository (docs/vehicles.md) and found
through the environment: ``CHAOSMISSION_PX4_SITL`` (the PX4 build folder) and
``CHAOSMISSION_ARDUPILOT_SITL`` plus ``CHAOSMISSION_ARDUPILOT_DEFAULTS`` (the arducopter
binary and its defaults file). Tests that need one are skipped, with the reason, where the
variables are unset.

Each simulator runs from its own temporary folder with an instance number whose ports are
free, so that parallel runs do not collide, and is stopped (its whole process group) on
exit. PX4 is started as ``start-px4-sitl.sh`` does it (airframe 10040, SIH, home from
``SIH_LOC_*`` in a per-instance ``px4-rc.params``); ArduCopter as
``arducopter --model + --speedup S --home LAT,LON,ALT,HDG --defaults FILES -I<n> -w``. MAVLink:
PX4 sends its API link to UDP 14540+i (mavsdk ``udpin://127.0.0.1:14540+i``); ArduCopter
waits for a client on TCP 5760+10n before it boots, so a pymavlink client boots it there
and waits until it has a position, and mavsdk then uses SERIAL1 on 5762+10n.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest
from pymavlink import mavutil

PX4_BUILD = os.environ.get("CHAOSMISSION_PX4_SITL")
AP_BIN = os.environ.get("CHAOSMISSION_ARDUPILOT_SITL")
AP_DEFAULTS = os.environ.get("CHAOSMISSION_ARDUPILOT_DEFAULTS")
HAVE_PX4 = bool(PX4_BUILD and os.access(f"{PX4_BUILD}/bin/px4", os.X_OK))
HAVE_ARDUPILOT = bool(AP_BIN and os.access(AP_BIN, os.X_OK) and AP_DEFAULTS)
needs_px4 = pytest.mark.skipif(not HAVE_PX4, reason="CHAOSMISSION_PX4_SITL not set "
                               "(see docs/vehicles.md)")
needs_ardupilot = pytest.mark.skipif(
    not HAVE_ARDUPILOT, reason="CHAOSMISSION_ARDUPILOT_SITL/_DEFAULTS not set "
    "(see docs/vehicles.md)")
BOOT_TIMEOUT_S = 90.0
MAV = mavutil.mavlink


@dataclass(frozen=True)
class Simulator:
    """A running SITL: the mavsdk URL to reach it, its firmware and its folder."""

    firmware: str
    url: str
    folder: Path


def _free(port: int, kind: int = socket.SOCK_DGRAM) -> bool:
    """Whether a loopback UDP (or, with SOCK_STREAM, TCP) port can be bound."""
    with socket.socket(socket.AF_INET, kind) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def _px4_instance() -> int:
    """An instance 1..9 whose UDP ports and PX4 lock are free (0 is the default one)."""
    for i in range(1, 10):
        if (not Path(f"/tmp/px4_lock-{i}").exists()
                and all(_free(p) for p in (14540 + i, 14580 + i, 18570 + i))):
            return i
    raise RuntimeError("no free PX4 SITL instance among 1..9")


def _ardupilot_instance() -> int:
    for n in range(1, 10):
        if all(_free(5760 + 10 * n + k, socket.SOCK_STREAM) for k in (0, 2, 3)):
            return n
    raise RuntimeError("no free ArduPilot SITL instance among 1..9")


@contextlib.contextmanager
def simulator(firmware: str, home: tuple[float, float, float], speedup: float = 10.0,
              params: Mapping[str, float] | None = None) -> Iterator[Simulator]:
    """Run ``firmware``'s SITL at ``home`` (lat, lon, alt AMSL); yields once it has booted."""
    folder = Path(tempfile.mkdtemp(prefix=f"chaosmission-sitl-{firmware}-"))
    log = (folder / "sitl.log").open("w")
    process = None
    try:
        if firmware == "px4":
            process, url = _start_px4(folder, log, home, speedup, params or {})
            yield Simulator(firmware, url, folder)
        else:
            process, number = _start_ardupilot(folder, log, home, speedup, params or {})
            _boot_ardupilot(number)
            yield Simulator(firmware, f"tcpout://127.0.0.1:{5762 + 10 * number}", folder)
    finally:
        if process is not None:
            _stop(process)
        log.close()
        shutil.rmtree(folder, ignore_errors=True)


def _start_px4(folder: Path, log, home: tuple[float, float, float], speedup: float,
               params: Mapping[str, float]) -> tuple[subprocess.Popen, str]:
    instance = _px4_instance()
    lat, lon, alt = home
    lines = ["#!/bin/sh", f"param set SIH_LOC_LAT0 {round(lat * 1e7)}",
             f"param set SIH_LOC_LON0 {round(lon * 1e7)}", f"param set SIH_LOC_H0 {alt}",
             *(f"param set {name} {value}" for name, value in params.items())]
    (folder / "px4-rc.params").write_text("\n".join(lines) + "\n")
    env = {**os.environ, "PATH": f"{folder}:{os.environ['PATH']}",
           "PX4_SYS_AUTOSTART": "10040", "PX4_SIM_MODEL": "sihsim_quadx",
           "PX4_SIMULATOR": "sihsim", "PX4_HOME_LAT": str(round(lat * 1e7)),
           "PX4_HOME_LON": str(round(lon * 1e7)), "PX4_HOME_ALT": str(alt)}
    if speedup != 1:
        env["PX4_SIM_SPEED_FACTOR"] = f"{speedup:g}"
    process = subprocess.Popen(
        [f"{PX4_BUILD}/bin/px4", "-d", "-i", str(instance), f"{PX4_BUILD}/etc"], cwd=folder,
        env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
        start_new_session=True)
    return process, f"udpin://127.0.0.1:{14540 + instance}"


def _start_ardupilot(folder: Path, log, home: tuple[float, float, float], speedup: float,
                     params: Mapping[str, float]) -> tuple[subprocess.Popen, int]:
    number = _ardupilot_instance()
    defaults = str(AP_DEFAULTS)
    if params:
        extra = folder / "extra.parm"
        extra.write_text("".join(f"{name} {value}\n" for name, value in params.items()))
        defaults = f"{defaults},{extra}"
    lat, lon, alt = home
    process = subprocess.Popen(
        [str(AP_BIN), "--model", "+", "--speedup", f"{speedup:g}", "--home",
         f"{lat},{lon},{alt},0", "--defaults", defaults, f"-I{number}", "-w"], cwd=folder,
        stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    return process, number


def _boot_ardupilot(number: int) -> None:
    """Connect on SERIAL0 (ArduCopter boots only then) and wait until it knows where it is
    (an upload before its storage is up is refused with MAV_MISSION_NO_SPACE); the client
    then leaves SERIAL0, whose unread output would otherwise fill up."""
    deadline = time.monotonic() + BOOT_TIMEOUT_S
    link = None
    while link is None:
        try:
            link = mavutil.mavlink_connection(f"tcp:127.0.0.1:{5760 + 10 * number}",
                                              source_system=254, autoreconnect=False)
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    try:
        while time.monotonic() < deadline:
            link.mav.request_data_stream_send(1, 1, MAV.MAV_DATA_STREAM_ALL, 2, 1)
            message = link.recv_match(type=["GLOBAL_POSITION_INT"], blocking=True, timeout=1)
            if message is not None and message.lat != 0:
                return
        raise RuntimeError(f"ArduCopter SITL instance {number} had no position within "
                           f"{BOOT_TIMEOUT_S:g} s")
    finally:
        link.close()


def _stop(process: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGTERM)
    try:
        process.wait(10)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait(10)
