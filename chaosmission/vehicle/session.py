"""Send a :class:`~chaosmission.core.items.MissionBundle` to a vehicle and prove it arrived.

A :class:`VehicleSession` is one open link: it reads and sets parameters, and uploads a bundle
with read-back (:mod:`chaosmission.vehicle.transfer` says what must come back). Every way a
transfer can go wrong gets its own error class (and exit code), and each message says what the
vehicle holds now, because that differs by firmware: PX4 keeps its previous mission until a new
one is complete, while ArduPilot overwrites items as they arrive once it has accepted
MISSION_COUNT, so an interrupted upload leaves it holding a partial mission.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Mapping, Sequence
from typing import TypeVar

from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk, MavsdkConnectionError
from mavsdk.asyncio.plugins.mavlink_direct import (
    MavlinkDirectAsync,
    MavlinkDirectError,
)
from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem
from mavsdk.asyncio.plugins.mission_raw import (
    MissionPlan,
    MissionRaw,
    MissionRawAsync,
    MissionRawError,
    MissionRawResult,
)
from mavsdk.asyncio.plugins.param import ParamAsync, ParamError, ParamResult
from mavsdk.asyncio.system import System

from chaosmission.core.errors import (
    ConnectionFailed,
    LinkLost,
    LinkTimeout,
    MissionRejected,
    NoVehicle,
    VehicleLinkError,
    VehicleMismatch,
)
from chaosmission.core.items import MAV, MissionBundle, MissionItem
from chaosmission.vehicle.link import LinkSettings
from chaosmission.vehicle.mavsdk_timeout import set_link_timeout
from chaosmission.vehicle.transfer import (
    Hooks,
    ProgressCallback,
    Stage,
    UploadReport,
    autopilot_message,
    bundle_stages,
    check_numbering,
    compare_readback,
    describe_mission_result,
    from_raw_item,
    to_raw_item,
)
from chaosmission.vehicle.watch import LinkWatch, route_mavsdk_logs

#: MAVSDK sends each mission message this many times before giving up.
MAVSDK_RETRIES = 5
#: How long a refusal waits for the vehicle's MISSION_ACK, which can trail mavsdk's result.
ACK_GRACE_S = 0.3

_FIRMWARE_OF_AUTOPILOT = {Autopilot.PX4: "px4", Autopilot.ARDUPILOT: "ardupilot"}

T = TypeVar("T")


class VehicleSession:
    """An open MAVSDK link to one autopilot, with the mission plugin and a :class:`LinkWatch`.

    MAVSDK calls go through their callback forms (:meth:`call`), never the asyncio
    wrapper's executor threads: a thread blocked in MAVSDK when the link is torn down never
    returns, and ``asyncio.run`` would then wait for it forever at shutdown. Calls still in
    flight are given MAVSDK's own retry time to finish before anything is destroyed.
    """

    def __init__(self, settings: LinkSettings, system: System, firmware: str | None) -> None:
        self.settings = settings
        self.system = system
        #: "px4" or "ardupilot" as the vehicle's heartbeat says; None if it is neither.
        self.firmware = firmware
        self.mission_raw = MissionRawAsync(system)
        self._direct = MavlinkDirectAsync(system)
        self.watch: LinkWatch | None = None
        self._in_flight: set[asyncio.Future[tuple[object, ...]]] = set()

    async def read_parameters(self, names: Sequence[str]) -> dict[str, float]:
        """The vehicle's values of ``names`` (those it has), through mavsdk's Param plugin.

        ArduPilot and PX4 type their parameters (float or integer), and mavsdk refuses the
        wrong type, so a float read that comes back WRONG_TYPE is read again as an integer.
        A parameter the vehicle does not have is left out; one it does not answer is a
        :class:`LinkTimeout`, since the check cannot be made then.
        """
        plugin = ParamAsync(self.system)
        try:
            values: dict[str, float] = {}
            for name in names:
                try:
                    values[name] = await self._get_parameter(plugin, name)
                except ParamError as exc:
                    if exc.result != ParamResult.DOES_NOT_EXIST:
                        raise self._parameter_error(name, "reading", exc) from None
            return values
        finally:
            plugin.destroy()

    async def set_parameter(self, name: str, value: float) -> float:
        """Set ``name`` to ``value`` in the vehicle's own type, and return what it reads back."""
        plugin = ParamAsync(self.system)
        try:
            try:
                if await self._is_integer(plugin, name):
                    await plugin.set_param_int(name, int(round(value)))
                else:
                    await plugin.set_param_float(name, float(value))
                return await self._get_parameter(plugin, name)
            except ParamError as exc:
                raise self._parameter_error(name, "setting", exc) from None
        finally:
            plugin.destroy()

    @staticmethod
    async def _get_parameter(plugin: ParamAsync, name: str) -> float:
        try:
            return float(await plugin.get_param_float(name))
        except ParamError as exc:
            if exc.result != ParamResult.WRONG_TYPE:
                raise
        return float(await plugin.get_param_int(name))

    @staticmethod
    async def _is_integer(plugin: ParamAsync, name: str) -> bool:
        try:
            await plugin.get_param_float(name)
        except ParamError as exc:
            if exc.result == ParamResult.WRONG_TYPE:
                return True
            raise
        return False

    def _parameter_error(self, name: str, doing: str, exc: ParamError) -> VehicleLinkError:
        return LinkTimeout(
            f"the vehicle at {self.settings.url} did not answer {doing} parameter {name} "
            f"({exc.result.name}); check the link, or upload with --no-param-check to skip "
            "the parameter check"
        )

    async def start_watch(self) -> None:
        """Start listening to the vehicle's own mission messages and heartbeats."""
        self.watch = LinkWatch(self._direct, await self.system.get_system_id())
        self.watch.start()

    async def close(self) -> None:
        """Let calls in flight end, stop listening, release the plugins."""
        if self._in_flight:
            drain_s = self.settings.effective_timeout_s * (MAVSDK_RETRIES + 1) + 1.0
            await asyncio.wait(set(self._in_flight), timeout=drain_s)
        if self.watch is not None:
            await self.watch.stop()
        self.mission_raw.destroy()
        self._direct.destroy()

    async def call(
        self,
        start: Callable[[Callable[..., None]], None],
        on_update: Callable[[object], None] | None = None,
    ) -> tuple[object, ...]:
        """Start a MAVSDK ``*_async`` call and await its final callback's arguments.

        ``start(callback)`` makes the call. A callback whose result is
        ``MissionRawResult.NEXT`` is a progress update, passed to ``on_update``. Cancelling
        the awaiting task leaves the call running, tracked until :meth:`close`.
        """
        loop = asyncio.get_running_loop()
        done: asyncio.Future[tuple[object, ...]] = loop.create_future()

        def settle(args: tuple[object, ...]) -> None:
            if done.done():
                return
            if args and isinstance(args[0], MissionRawResult) and args[0] == MissionRawResult.NEXT:
                if on_update is not None:
                    on_update(args[1])
                return
            done.set_result(args)

        def callback(*args: object) -> None:
            with contextlib.suppress(RuntimeError):  # the loop closed: nobody waits any more
                loop.call_soon_threadsafe(settle, args)

        start(callback)
        self._in_flight.add(done)
        done.add_done_callback(self._in_flight.discard)
        return await asyncio.shield(done)

    async def _raw_call(
        self, start: Callable[[Callable[..., None]], None], origin: str,
        on_update: Callable[[object], None] | None = None,
    ) -> tuple[object, ...]:
        """Run a MissionRaw ``*_async`` call; raise MissionRawError unless it succeeds."""
        result, *rest = await self.call(start, on_update)
        if result != MissionRawResult.SUCCESS:
            raise MissionRawError(result, origin)
        return tuple(rest)

    async def upload_verified(
        self,
        bundle: MissionBundle,
        *,
        source: str,
        capacity: Mapping[int, int] | None = None,
        hooks: Hooks | None = None,
    ) -> UploadReport:
        """Upload mission, geofence and rally points, then read all three back and compare.

        ``source`` names the bundle (its .plan file) in messages; ``capacity`` maps a
        mission type to the most items of it the vehicle stores, where that is known.
        """
        hooks = hooks or Hooks()
        started = time.monotonic()
        firmware = self._firmware_for(bundle, source)
        stages = bundle_stages(bundle)
        for stage in stages:
            check_numbering(stage, source)
        self._check_capacity(stages, capacity or {}, source)
        mission_upload_s = 0.0
        for done, stage in enumerate(stages):
            stage_started = time.monotonic()
            await self._send(stage, firmware, stages[:done], hooks)
            if stage.mission_type == MAV.MAV_MISSION_TYPE_MISSION:
                mission_upload_s = time.monotonic() - stage_started
        for stage in stages:
            received = await self._read_back(stage, hooks)
            compare_readback(stage, received, firmware, self.settings.url)
        return UploadReport(
            url=self.settings.url,
            firmware=firmware,
            item_counts={stage.noun: len(stage.items) for stage in stages},
            mission_upload_s=mission_upload_s,
            total_s=time.monotonic() - started,
        )

    def _firmware_for(self, bundle: MissionBundle, source: str) -> str:
        """Return the firmware whose rules apply; refuse a bundle planned for another one."""
        if self.firmware is not None and self.firmware != bundle.firmware:
            raise VehicleMismatch(
                f"{source} was planned for {bundle.firmware} but the vehicle at "
                f"{self.settings.url} runs {self.firmware}; plan it again for {self.firmware}"
            )
        return bundle.firmware

    def _check_capacity(
        self, stages: Sequence[Stage], capacity: Mapping[int, int], source: str
    ) -> None:
        """Refuse an empty mission, or a list longer than the vehicle is known to store."""
        if not stages[0].items:
            raise VehicleMismatch(f"{source}: the mission has no items; nothing to upload")
        for stage in stages:
            limit = capacity.get(stage.mission_type)
            if limit is not None and len(stage.items) > limit:
                raise VehicleMismatch(
                    f"{source}: the {stage.noun} has {len(stage.items)} items but the vehicle "
                    f"at {self.settings.url} stores at most {limit}; plan it within that limit"
                )

    def _stage_limit_s(self, stage: Stage) -> float:
        """Bound one transfer far beyond MAVSDK's own retries, so that nothing can hang."""
        per_message = self.settings.effective_timeout_s * (MAVSDK_RETRIES + 1)
        return 10.0 + per_message * (len(stage.items) + 2)

    async def _send(
        self,
        stage: Stage,
        firmware: str,
        already_sent: Sequence[Stage],
        hooks: Hooks,
    ) -> None:
        def consequence() -> str:
            return self._upload_consequence(stage, firmware, already_sent)

        def cancel() -> None:
            self._plugin.cancel_mission_upload()

        await self._attempts(
            stage, "uploading", consequence, lambda: self._transfer(stage, hooks), cancel, hooks
        )

    async def _attempts(
        self,
        stage: Stage,
        doing: str,
        consequence: Callable[[], str],
        transfer: Callable[[], Awaitable[T]],
        cancel: Callable[[], object],
        hooks: Hooks,
    ) -> T:
        """Run ``transfer`` up to ``settings.attempts`` times while the vehicle is heard.

        MAVSDK gives up on an item after five tries; at 20 % loss each way a 100-item list
        hits that about every other time, while the vehicle is still there. A timed-out
        transfer is therefore started again from scratch (the protocol cannot resume), but
        only while heartbeats still arrive; a refusal or a lost link ends it at once.
        """
        assert self.watch is not None
        attempts = self.settings.attempts
        for attempt in range(1, attempts + 1):
            self.watch.begin(stage.mission_type, first_attempt=attempt == 1)
            try:
                return await asyncio.wait_for(transfer(), self._stage_limit_s(stage))
            except MissionRawError as exc:
                if exc.result != MissionRawResult.TIMEOUT:
                    raise await self._explain(stage, exc.result, doing, consequence()) from None
            except asyncio.TimeoutError:
                with contextlib.suppress(MissionRawError):
                    cancel()
            error = await self._timed_out(stage, doing, consequence())
            if isinstance(error, LinkLost) or attempt == attempts:
                raise error from None
            if hooks.on_retry is not None:
                hooks.on_retry(
                    f"{doing} the {stage.noun} timed out on a lossy link; trying again "
                    f"(attempt {attempt + 1} of {attempts})"
                )
        raise AssertionError("unreachable: the last attempt returns or raises")

    @property
    def _plugin(self) -> MissionRaw:
        """The synchronous plugin under the asyncio wrapper, for its callback forms."""
        return self.mission_raw._plugin

    async def _transfer(self, stage: Stage, hooks: Hooks) -> None:
        items = [to_raw_item(item) for item in stage.items]
        assert self.watch is not None
        if stage.mission_type == MAV.MAV_MISSION_TYPE_MISSION:
            await self._upload_mission(items, hooks.on_progress)
        elif not items:
            await self._clear(stage)
        elif stage.mission_type == MAV.MAV_MISSION_TYPE_FENCE:
            async with self.watch.requests():
                await self._raw_call(
                    lambda cb: self._plugin.upload_geofence_async(items, cb), "upload_geofence"
                )
        else:
            async with self.watch.requests():
                await self._raw_call(
                    lambda cb: self._plugin.upload_rally_points_async(items, cb),
                    "upload_rally_points",
                )

    async def _upload_mission(
        self, items: list[RawItem], on_progress: ProgressCallback | None
    ) -> None:
        assert self.watch is not None
        watch = self.watch
        total = len(items)

        def update(data: object) -> None:
            progress = getattr(data, "progress", math.nan)
            if not math.isfinite(progress):
                return
            # MAVSDK reports (seq + 1) / (n + 1) as item seq is requested; 0 before that.
            requested = min(total, round(progress * (total + 1)))
            if requested > 0:
                watch.note_request(MAV.MAV_MISSION_TYPE_MISSION, requested - 1)
            if on_progress is not None:
                on_progress("mission", requested, total)

        plan = MissionPlan(items)
        await self._raw_call(
            lambda cb: self._plugin.upload_mission_with_progress_async(plan, cb),
            "upload_mission_with_progress",
            update,
        )
        if on_progress is not None:
            on_progress("mission", total, total)

    async def _clear(self, stage: Stage) -> None:
        """Empty the vehicle's list of this type: MAVSDK cannot upload zero items.

        MissionRaw has no clear for fence or rally, so MISSION_CLEAR_ALL goes out directly;
        the vehicle's MISSION_ACK (or the read-back, if the ack is lost) confirms it.
        """
        assert self.watch is not None
        message = autopilot_message("MISSION_CLEAR_ALL", await self.system.get_system_id(),
                                    {"mission_type": stage.mission_type})
        for _ in range(MAVSDK_RETRIES):
            with contextlib.suppress(MavlinkDirectError):
                await self._direct.send_message(message)
            ack = await self.watch.ack(stage.mission_type, self.settings.effective_timeout_s)
            if ack is None:
                continue
            if ack != MAV.MAV_MISSION_ACCEPTED:
                raise MissionRawError(MissionRawResult.ERROR, "MISSION_CLEAR_ALL")
            return
        raise MissionRawError(MissionRawResult.TIMEOUT, "MISSION_CLEAR_ALL")

    def _upload_consequence(
        self, stage: Stage, firmware: str, already_sent: Sequence[Stage]
    ) -> str:
        """Say what the vehicle holds after a failed upload of ``stage``."""
        assert self.watch is not None
        if firmware == "ardupilot" and self.watch.count_accepted(stage.mission_type):
            return f"the vehicle now holds a partial {stage.noun}; do not fly it"
        consequence = f"the vehicle's previous {stage.noun} {stage.is_are} unchanged"
        if already_sent:
            nouns = " and ".join(s.noun for s in already_sent)
            new = "are already the new ones" if len(already_sent) > 1 else "is already new"
            consequence += f", but its {nouns} {new}; do not fly it"
        return consequence

    async def _read_back(self, stage: Stage, hooks: Hooks) -> list[MissionItem]:
        download = {
            MAV.MAV_MISSION_TYPE_MISSION: self._plugin.download_mission_async,
            MAV.MAV_MISSION_TYPE_FENCE: self._plugin.download_geofence_async,
            MAV.MAV_MISSION_TYPE_RALLY: self._plugin.download_rallypoints_async,
        }[stage.mission_type]

        async def transfer() -> list[MissionItem]:
            try:
                raw, _user_data = await self._raw_call(download, "download")
            except MissionRawError as exc:
                if exc.result == MissionRawResult.NO_MISSION_AVAILABLE:
                    return []
                raise
            return [from_raw_item(item) for item in raw]

        def cancel() -> None:
            self._plugin.cancel_mission_download()

        def unverified() -> str:
            return "the upload is unverified; do not fly it"

        return await self._attempts(stage, "reading back", unverified, transfer, cancel, hooks)

    async def _explain(
        self, stage: Stage, result: MissionRawResult, doing: str, consequence: str
    ) -> VehicleLinkError:
        """Turn a MissionRaw failure into the one-line error the user sees."""
        if result == MissionRawResult.TIMEOUT:
            return await self._timed_out(stage, doing, consequence)
        assert self.watch is not None
        ack = await self.watch.ack(stage.mission_type, ACK_GRACE_S)
        if ack is not None and ack != MAV.MAV_MISSION_ACCEPTED:
            reason = describe_mission_result(ack)
        else:
            reason = f"mavsdk reports {result.name}"
        seq = self.watch.last_request_seq(stage.mission_type)
        uploading_item = seq is not None and doing == "uploading"
        what = f"{stage.noun} item {seq}" if uploading_item else f"the {stage.noun}"
        return MissionRejected(
            f"the vehicle at {self.settings.url} rejected {what} while {doing}: {reason}; "
            f"{consequence}"
        )

    async def _timed_out(self, stage: Stage, doing: str, consequence: str) -> VehicleLinkError:
        assert self.watch is not None
        silence = await self.watch.heartbeat_silence()
        if silence is not None:
            return LinkLost(
                f"lost the link to the vehicle at {self.settings.url} while {doing} the "
                f"{stage.noun} (no heartbeat for {silence:.1f} s); {consequence}"
            )
        timeout = self.settings.effective_timeout_s
        return LinkTimeout(
            f"the vehicle at {self.settings.url} stopped answering while {doing} the "
            f"{stage.noun} ({MAVSDK_RETRIES} tries of {timeout:g} s each; raise --timeout-s "
            f"for a slow radio); {consequence}"
        )


async def _connect(mavsdk: Mavsdk, settings: LinkSettings) -> System:
    try:
        await mavsdk.add_any_connection(settings.url)
    except MavsdkConnectionError as exc:
        raise ConnectionFailed(f"cannot open connection {settings.url}: {exc}") from None
    system = await mavsdk.first_autopilot(timeout_s=settings.connect_timeout_s)
    if system is None:
        raise NoVehicle(
            f"no autopilot heard on {settings.url} within {settings.connect_timeout_s:g} s; "
            "check --connection and that the vehicle is powered"
        )
    return system


@contextlib.asynccontextmanager
async def open_vehicle(settings: LinkSettings) -> AsyncIterator[VehicleSession]:
    """Connect to the first autopilot on ``settings.url``; closes everything on exit."""
    route_mavsdk_logs()
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    session: VehicleSession | None = None
    try:
        if settings.timeout_s is not None:
            set_link_timeout(mavsdk, settings.timeout_s)
        system = await _connect(mavsdk, settings)
        firmware = _FIRMWARE_OF_AUTOPILOT.get(await system.autopilot_type())
        session = VehicleSession(settings, system, firmware)
        await session.start_watch()
        yield session
    finally:
        if session is not None:
            await session.close()
        mavsdk.destroy()


async def upload_bundle_async(
    bundle: MissionBundle,
    settings: LinkSettings,
    *,
    source: str,
    capacity: Mapping[int, int] | None = None,
    hooks: Hooks | None = None,
) -> UploadReport:
    """Connect, upload and verify one bundle, then disconnect."""
    async with open_vehicle(settings) as vehicle:
        return await vehicle.upload_verified(
            bundle, source=source, capacity=capacity, hooks=hooks
        )
