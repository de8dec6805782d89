"""An optional link backend for PX4 through MAVSDK 4 (``link.backend: mavsdk``).

MAVSDK 4 is a ctypes binding over the bundled C library; its asyncio plugins
(``mavsdk.asyncio.plugins.*``) hop through a thread pool. :class:`MavsdkLink` offers
the same calls as :class:`~companion.link.mavlink.MavlinkLink` (the :class:`Link`
protocol). Caveats, from the field notes: MAVSDK resends the last setpoint at 20 Hz by
itself, which hides a hung companion from PX4's offboard-loss failsafe, so the
companion's own loop must keep streaming and must stop (or hold) explicitly; MAVSDK
cannot sign MAVLink 2, so this backend refuses a signing key; it speaks PX4 only.
Setpoint senders stay synchronous: each schedules one MAVSDK call as a task and drops
(and counts) a setpoint while two are still in flight, so the loop never waits.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from companion.latest import Clock, Latest
from companion.link.base import (
    AutopilotKind,
    CommandRejectedError,
    CommandTimeoutError,
    FlightMode,
    LandedState,
    LinkConfig,
    LinkError,
    LinkStats,
    NoVehicleError,
    StatusText,
    Vec,
    VehicleStatus,
)
from companion.link.preflight import FailsafePolicy, PreflightReport, check_failsafes
from companion.link.senders import _quaternion, _vector

_MAX_IN_FLIGHT = 2
_POLL_PERIOD_S = 0.2


def mavsdk_url(config: LinkConfig) -> str:
    """MAVSDK's connection URL for a link config (``udpin://`` or ``udpout://``)."""
    if config.mode == "udpin":
        return f"udpin://{config.local_host}:{config.local_port}"
    return f"udpout://{config.remote_host}:{config.remote_port}"


def _euler_deg(q_wxyz: Sequence[float]) -> tuple[float, float, float]:
    w, x, y, z = q_wxyz
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


def _ned_to_body(q_wxyz: Sequence[float], v_ned: Sequence[float]) -> tuple[float, float, float]:
    w, x, y, z = q_wxyz
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    b = r.T @ np.asarray(v_ned, dtype=np.float64)
    return float(b[0]), float(b[1]), float(b[2])


_MODE_FROM_MAVSDK = {
    "OFFBOARD": FlightMode.OFFBOARD,
    "HOLD": FlightMode.HOLD,
    "LAND": FlightMode.LAND,
    "POSCTL": FlightMode.POSITION,
    "TAKEOFF": FlightMode.TAKEOFF,
    "RETURN_TO_LAUNCH": FlightMode.RETURN,
    "MANUAL": FlightMode.MANUAL,
    "ALTCTL": FlightMode.MANUAL,
    "ACRO": FlightMode.MANUAL,
    "STABILIZED": FlightMode.MANUAL,
    "RATTITUDE": FlightMode.MANUAL,
    "UNKNOWN": FlightMode.UNKNOWN,
}


class MavsdkLink:
    """PX4 through MAVSDK 4; see the module docstring."""

    def __init__(self, config: LinkConfig, clock: Clock = time.monotonic) -> None:
        if config.signing_key_file is not None:
            raise LinkError(
                "MAVSDK cannot sign MAVLink 2: use link.backend 'pymavlink' with a signing key"
            )
        self.config = config
        self._clock = clock
        self._status: Latest[VehicleStatus] = Latest(clock)
        self._vehicle = VehicleStatus()
        self._tasks: list[asyncio.Task[Any]] = []
        self._in_flight = {"offboard": 0, "mocap": 0}
        self._sends: set[asyncio.Task[None]] = set()
        self._counts = {"tx": 0, "tx_dropped": 0, "tx_errors": 0, "command_timeouts": 0}
        self._mavsdk: Any = None
        self._system: Any = None
        self.action: Any = None
        self.offboard: Any = None
        self.telemetry: Any = None
        self.param: Any = None
        self.mocap: Any = None

    @classmethod
    async def open(
        cls, config: LinkConfig, clock: Clock = time.monotonic, timeout_s: float = 10.0
    ) -> MavsdkLink:
        """Start MAVSDK, add the connection and wait (bounded) for the first PX4 autopilot."""
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.mocap import MocapAsync
        from mavsdk.asyncio.plugins.offboard import OffboardAsync
        from mavsdk.asyncio.plugins.param import ParamAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        link = cls(config, clock)
        mavsdk_cfg = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        mavsdk_cfg.system_id = config.source_system
        mavsdk_cfg.component_id = config.source_component
        link._mavsdk = Mavsdk(mavsdk_cfg)
        try:
            await link._mavsdk.add_any_connection(mavsdk_url(config))
            system = await link._mavsdk.first_autopilot(timeout_s=timeout_s)
            if system is None:
                raise NoVehicleError(f"no autopilot on {mavsdk_url(config)} within {timeout_s:g} s")
        except BaseException:
            await link.close()
            raise
        link._system = system
        link.action, link.offboard, link.telemetry = (
            ActionAsync(system),
            OffboardAsync(system),
            TelemetryAsync(system),
        )
        link.param, link.mocap = ParamAsync(system), MocapAsync(system)
        kind = {1: AutopilotKind.PX4, 2: AutopilotKind.ARDUPILOT}.get(
            int(await system.autopilot_type()), AutopilotKind.GENERIC
        )
        link._publish(
            replace(
                link._vehicle,
                autopilot=kind,
                system_id=int(await system.get_system_id()),
                component_id=1,
            )
        )
        link._start_watchers()
        return link

    # ---------------------------------------------------------------- state
    @property
    def status(self) -> Latest[VehicleStatus]:
        return self._status

    @property
    def vehicle(self) -> VehicleStatus:
        return self._vehicle

    @property
    def stats(self) -> LinkStats:
        c = self._counts
        return LinkStats(
            tx=c["tx"],
            tx_errors=c["tx_errors"],
            tx_dropped=c["tx_dropped"],
            command_timeouts=c["command_timeouts"],
        )

    def is_link_alive(self) -> bool:
        last = self._vehicle.last_heartbeat_s
        return math.isfinite(last) and self._clock() - last <= self.config.heartbeat_timeout_s

    async def wait_vehicle(self, timeout_s: float) -> VehicleStatus:
        return await self.wait_status(lambda s: s.heartbeats > 0, timeout_s)

    async def wait_status(
        self, predicate: Callable[[VehicleStatus], bool], timeout_s: float
    ) -> VehicleStatus:
        """The first status satisfying ``predicate`` within ``timeout_s`` (TimeoutError)."""
        async with asyncio.timeout(timeout_s):
            while not predicate(self._vehicle):
                await self._status.wait_next(timeout_s)
        return self._vehicle

    async def check_preflight(self, policy: FailsafePolicy | None = None) -> PreflightReport:
        """The PX4 failsafe checks of :mod:`companion.link.preflight`, through MAVSDK's params."""
        pol = policy or FailsafePolicy(companion_system_id=self.config.source_system)
        return await check_failsafes(self._vehicle.autopilot, self.read_param, pol)

    def _publish(self, status: VehicleStatus) -> None:
        self._vehicle = status
        self._status.set(status)

    def _start_watchers(self) -> None:
        t = self.telemetry
        self._watch(t.subscribe_armed(), lambda v: {"is_armed": bool(v)})
        self._watch(
            t.subscribe_flight_mode(),
            lambda m: {"mode": _MODE_FROM_MAVSDK.get(m.name, FlightMode.OTHER)},
        )
        self._watch(t.subscribe_landed_state(), lambda s: {"landed_state": LandedState(int(s))})
        self._watch(
            t.subscribe_position_velocity_ned(),
            lambda pv: {
                "pos_ned_m": np.array(
                    (pv.position.north_m, pv.position.east_m, pv.position.down_m)
                ),
                "vel_ned_m_s": np.array(
                    (pv.velocity.north_m_s, pv.velocity.east_m_s, pv.velocity.down_m_s)
                ),
                "local_position_time_s": self._clock(),
            },
        )
        self._watch(
            t.subscribe_attitude_euler(),
            lambda e: {
                "attitude_rpy_rad": np.radians((e.roll_deg, e.pitch_deg, e.yaw_deg)),
                "attitude_time_s": self._clock(),
            },
        )
        self._watch(
            t.subscribe_status_text(),
            lambda s: {
                "statustexts": (
                    *self._vehicle.statustexts,
                    StatusText(self._clock(), int(s.type), str(s.text)),
                )[-self.config.statustext_history :],
            },
        )
        self._tasks.append(asyncio.create_task(self._connection_loop(), name="mavsdk-connection"))

    def _watch(self, stream: Any, fields: Callable[[Any], dict[str, Any]]) -> None:
        async def run() -> None:
            async for item in stream:
                self._publish(replace(self._vehicle, **fields(item)))

        self._tasks.append(asyncio.create_task(run(), name="mavsdk-telemetry"))

    async def _connection_loop(self) -> None:
        while True:
            if await self._system.is_connected():
                now = self._clock()
                self._publish(
                    replace(
                        self._vehicle,
                        last_heartbeat_s=now,
                        heartbeats=self._vehicle.heartbeats + 1,
                        is_link_alive=True,
                    )
                )
            elif self._vehicle.is_link_alive and not self.is_link_alive():
                self._publish(replace(self._vehicle, is_link_alive=False))
            await asyncio.sleep(_POLL_PERIOD_S)

    # ---------------------------------------------------------------- commands
    async def _call(self, what: str, call: Callable[[], Awaitable[Any]]) -> Any:
        if self._system is None:
            raise NoVehicleError("the MAVSDK link is not open")
        from mavsdk.asyncio import MavsdkError

        try:
            return await call()
        except MavsdkError as exc:
            result = getattr(exc, "result", None)
            name = getattr(result, "name", str(result))
            if name == "TIMEOUT":
                self._counts["command_timeouts"] += 1
                raise CommandTimeoutError(
                    f"{what}: MAVSDK timed out waiting for the vehicle"
                ) from exc
            raise CommandRejectedError(
                what, int(result) if result is not None else -1, name
            ) from exc

    async def arm(self) -> None:
        await self._call("arm", self.action.arm)

    async def disarm(self, force: bool = False) -> None:
        """``force`` uses MAVSDK's kill (COMPONENT_ARM_DISARM with the force magic)."""
        await self._call("disarm", self.action.kill if force else self.action.disarm)

    async def set_mode(self, mode: FlightMode) -> None:
        """OFFBOARD starts MAVSDK offboard (a setpoint must have been sent); HOLD, LAND, TAKEOFF, RETURN via actions."""
        calls: dict[FlightMode, Callable[[], Awaitable[Any]]] = {
            FlightMode.OFFBOARD: self.offboard.start,
            FlightMode.HOLD: self.action.hold,
            FlightMode.LAND: self.action.land,
            FlightMode.TAKEOFF: self.action.takeoff,
            FlightMode.RETURN: self.action.return_to_launch,
        }
        if mode not in calls:
            raise LinkError(f"the MAVSDK backend cannot command mode {mode.name}")
        await self._call(f"set_mode {mode.name}", calls[mode])

    async def takeoff(self, alt_m: float) -> None:
        if not (math.isfinite(alt_m) and 0.0 < alt_m <= 100.0):
            raise ValueError(f"takeoff altitude must be in (0, 100] m, got {alt_m!r}")
        await self._call("set_takeoff_altitude", lambda: self.action.set_takeoff_altitude(alt_m))
        await self._call("takeoff", self.action.takeoff)

    async def land(self) -> None:
        await self._call("land", self.action.land)

    async def read_param(self, name: str) -> float:
        """A float parameter, or an integer one when PX4 reports it as such."""
        try:
            return float(
                await self._call(f"parameter {name}", lambda: self.param.get_param_float(name))
            )
        except CommandRejectedError as exc:
            if exc.result_name != "WRONG_TYPE":
                raise
        return float(await self._call(f"parameter {name}", lambda: self.param.get_param_int(name)))

    # ---------------------------------------------------------------- senders
    def _fire(self, channel: str, call: Callable[[], Awaitable[Any]]) -> bool:
        """Schedule one MAVSDK call; drop it (counted) while ``channel`` has two in flight.

        Setpoints (``offboard``) and external vision (``mocap``) have separate budgets, so
        a slow vision call never costs a setpoint.
        """
        if self._system is None or self._in_flight[channel] >= _MAX_IN_FLIGHT:
            self._counts["tx_dropped"] += 1
            return False
        self._in_flight[channel] += 1

        async def run() -> None:
            try:
                await call()
                self._counts["tx"] += 1
            except Exception:
                self._counts["tx_errors"] += 1
            finally:
                self._in_flight[channel] -= 1

        task = asyncio.get_running_loop().create_task(run())
        self._sends.add(task)
        task.add_done_callback(self._sends.discard)
        return True

    def _yaw_deg(self, yaw_rad: float | None) -> float:
        if yaw_rad is not None:
            return math.degrees(float(yaw_rad))
        current = float(self._vehicle.attitude_rpy_rad[2])
        return math.degrees(current) if math.isfinite(current) else 0.0

    def send_position_target_local_ned(
        self,
        time_boot_ms: int,
        pos_ned_m: Vec | Sequence[float] | None = None,
        vel_ned_m_s: Vec | Sequence[float] | None = None,
        acc_ned_m_s2: Vec | Sequence[float] | None = None,
        yaw_rad: float | None = None,
    ) -> bool:
        """MAVSDK's set_position_ned / set_velocity_ned / set_acceleration_ned / combined calls
        (``time_boot_ms`` is MAVSDK's own; yaw None keeps the vehicle's current yaw)."""
        from mavsdk.asyncio.plugins.offboard import AccelerationNed, PositionNedYaw, VelocityNedYaw

        from companion.link.modes import position_target_type_mask

        position_target_type_mask(
            pos_ned_m is not None, vel_ned_m_s is not None, acc_ned_m_s2 is not None, True
        )
        yaw = self._yaw_deg(yaw_rad)
        pos = (
            PositionNedYaw(*_vector("pos_ned_m", pos_ned_m, 3), yaw)
            if pos_ned_m is not None
            else None
        )
        vel = (
            VelocityNedYaw(*_vector("vel_ned_m_s", vel_ned_m_s, 3), yaw)
            if vel_ned_m_s is not None
            else None
        )
        acc = (
            AccelerationNed(*_vector("acc_ned_m_s2", acc_ned_m_s2, 3))
            if acc_ned_m_s2 is not None
            else None
        )
        o = self.offboard
        if pos is not None and vel is not None and acc is not None:
            return self._fire(
                "offboard", lambda: o.set_position_velocity_acceleration_ned(pos, vel, acc)
            )
        if pos is not None and vel is not None:
            return self._fire("offboard", lambda: o.set_position_velocity_ned(pos, vel))
        if pos is not None:
            return self._fire("offboard", lambda: o.set_position_ned(pos))
        if vel is not None:
            return self._fire("offboard", lambda: o.set_velocity_ned(vel))
        return self._fire("offboard", lambda: o.set_acceleration_ned(acc))

    def send_attitude_target(
        self,
        time_boot_ms: int,
        q_wxyz: Vec | Sequence[float] | None,
        thrust_nd: float,
        body_rates: Vec | Sequence[float] | None = None,
    ) -> bool:
        """set_attitude (Euler degrees from the quaternion) or set_attitude_rate (body rates)."""
        from mavsdk.asyncio.plugins.offboard import Attitude, AttitudeRate

        thrust = float(thrust_nd)
        if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
            raise ValueError(f"thrust_nd must be in [0, 1], got {thrust_nd!r}")
        if q_wxyz is not None:
            attitude = Attitude(*_euler_deg(_quaternion(q_wxyz)), thrust)
            return self._fire("offboard", lambda: self.offboard.set_attitude(attitude))
        if body_rates is None:
            raise ValueError("an attitude setpoint needs a quaternion or body rates")
        rates = AttitudeRate(
            *(math.degrees(v) for v in _vector("body_rates", body_rates, 3)), thrust
        )
        return self._fire("offboard", lambda: self.offboard.set_attitude_rate(rates))

    def send_vision_position_estimate(
        self, usec: int, pos_ned_m: Vec | Sequence[float], rpy_rad: Vec | Sequence[float]
    ) -> bool:
        from mavsdk.asyncio.plugins.mocap import (
            AngleBody,
            Covariance,
            PositionBody,
            VisionPositionEstimate,
        )

        estimate = VisionPositionEstimate(
            int(usec),
            PositionBody(*_vector("pos_ned_m", pos_ned_m, 3)),
            AngleBody(*_vector("rpy_rad", rpy_rad, 3)),
            Covariance([math.nan]),
        )
        return self._fire("mocap", lambda: self.mocap.set_vision_position_estimate(estimate))

    def send_odometry(
        self,
        usec: int,
        pos_ned_m: Vec | Sequence[float],
        q_wxyz: Vec | Sequence[float],
        vel_ned_m_s: Vec | Sequence[float] | None = None,
        reset_counter: int = 0,
    ) -> bool:
        """MAVSDK Odometry in LOCAL_FRD; its speed is body-frame, so a NED velocity is rotated."""
        from mavsdk.asyncio.plugins.mocap import (
            AngularVelocityBody,
            Covariance,
            Odometry,
            PositionBody,
            Quaternion,
            SpeedBody,
        )

        q = _quaternion(q_wxyz)
        speed = (
            (math.nan,) * 3
            if vel_ned_m_s is None
            else _ned_to_body(q, _vector("vel_ned_m_s", vel_ned_m_s, 3))
        )
        odometry = Odometry(
            int(usec),
            Odometry.MavFrame.LOCAL_FRD,
            PositionBody(*_vector("pos_ned_m", pos_ned_m, 3)),
            Quaternion(*q),
            SpeedBody(*speed),
            AngularVelocityBody(math.nan, math.nan, math.nan),
            Covariance([math.nan]),
            Covariance([math.nan]),
            int(reset_counter) & 0xFF,
            Odometry.MavEstimatorType.VISION,
            0,
        )
        return self._fire("mocap", lambda: self.mocap.set_odometry(odometry))

    async def close(self, timeout_s: float = 2.0) -> None:
        for task in self._tasks:
            task.cancel()
        if self._tasks:
            await asyncio.wait(self._tasks, timeout=timeout_s)
        self._tasks.clear()
        # No new sends, and the ones in flight finish first: each runs a call into the C
        # library on a worker thread, and destroying the library under it crashes the process.
        self._system = None
        if self._sends:
            await asyncio.wait(set(self._sends), timeout=timeout_s)
        if self._mavsdk is not None:
            mavsdk, self._mavsdk = self._mavsdk, None
            await asyncio.wait_for(asyncio.to_thread(mavsdk.destroy), timeout_s)
