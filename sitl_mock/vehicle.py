"""The mock vehicle: physics, controller, autopilot, MAVLink, mocap and clock composed.

:class:`MockVehicle` is the one object a test, the ``sitl-mock`` process or a
campaign runner starts. One simulation loop advances the vehicle one mocap frame
at a time: scheduled faults, delayed datagrams, the autopilot's rules and
demand, the cascaded controller, the physics step, the NatNet frame, the
telemetry streams, then the clock (real time, lockstep with the companion, or
stepped by the caller; see :mod:`sitl_mock.clock`). With a positive mocap
latency the NatNet frame goes out first, before the autopilot: it shows only
poses of earlier frames, so the bytes are the same, and in lockstep the
companion computes its answer while the step runs. Everything random draws
from generators spawned from one seed, so a lockstep run repeats exactly::

    options = VehicleOptions.ephemeral(ClockConfig(mode=ClockMode.LOCKSTEP), seed=7)
    async with MockVehicle.start(options) as v:
        mavlink_host_port = v.mavlink_address        # the companion talks MAVLink here
        natnet_host_port = v.natnet_command_address  # ... and sends NAT_CONNECT here
        ...
        v.faults.link_down()                         # run-time faults
        assert v.events.first(EventKind.FAILSAFE, "offboard") is not None
        load_pos_ned_m = v.ground_truth.load_pos_ned_m
"""

from __future__ import annotations

import asyncio
import contextlib
import random
from collections.abc import AsyncIterator, Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from sitl_mock import telemetry
from sitl_mock.autopilot import Autopilot
from sitl_mock.clock import ClockConfig, ClockMode, ClockStats, Pacer
from sitl_mock.control import CascadedController, Setpoint
from sitl_mock.events import EventKind, EventLog
from sitl_mock.faults import FaultControl, FaultSchedule, LinkFaultInjector, LinkFaults
from sitl_mock.mavlink_io import Address, MavlinkConfig, MavlinkEndpoint
from sitl_mock.mavlink_server import MavlinkServer
from sitl_mock.mocap_link import MocapLinkConfig, MocapOutput
from sitl_mock.modes import Mode
from sitl_mock.params import ParamStore
from sitl_mock.physics import AttitudeCommand, PhysicsState, SlungLoadPhysics
from sitl_mock.vehicle_config import VehicleConfig, px4_params

_SETPOINT_TYPES = ("SET_POSITION_TARGET_LOCAL_NED", "SET_ATTITUDE_TARGET")


@dataclass(frozen=True, slots=True)
class VehicleOptions:
    """How to start a mock vehicle.

    ``params`` override the vehicle file's PX4 parameters; ``link_faults``, when
    given, replace the vehicle file's steady link faults; ``telemetry_rates_hz``
    (message id -> Hz) replaces the default stream rates.
    """

    vehicle: VehicleConfig = field(default_factory=VehicleConfig.default)
    mavlink: MavlinkConfig = field(default_factory=MavlinkConfig)
    clock: ClockConfig = field(default_factory=ClockConfig)
    mocap: MocapLinkConfig = field(default_factory=MocapLinkConfig)
    seed: int = 0
    params: Mapping[str, float] = field(default_factory=dict)
    link_faults: LinkFaults | None = None
    telemetry_rates_hz: Mapping[int, float] | None = None

    @staticmethod
    def ephemeral(clock: ClockConfig | None = None, **fields: Any) -> VehicleOptions:
        """Options for a test or a campaign: every socket on an ephemeral loopback port.

        The vehicle sends MAVLink only to whoever sends to it, and NatNet frames
        to the client that sent NAT_CONNECT; ``fields`` set any other option.
        """
        return VehicleOptions(
            mavlink=MavlinkConfig(bind_port=0, target_port=None),
            mocap=MocapLinkConfig(command_port=0, data_port_target=None),
            clock=clock or ClockConfig(),
            **fields,
        )


class MockVehicle:
    """A running mock vehicle; build with :meth:`start` (an async context manager)."""

    def __init__(self, options: VehicleOptions) -> None:
        self.options = options
        cfg = options.vehicle
        seeds = np.random.SeedSequence(options.seed).spawn(3)
        self.events = EventLog()
        overrides = dict(px4_params(cfg))
        overrides.update(options.params)
        self.params = ParamStore(overrides)
        self._physics = SlungLoadPhysics(cfg, np.random.default_rng(seeds[0]))
        self._controller = CascadedController(cfg)
        self.dt_s = 1.0 / cfg.mocap.rate_hz
        self._stale_answer_ms = 1000.0 * (cfg.mocap.latency_s + 2.0 * self.dt_s) + 1.0
        self._frame = 0
        self._state: PhysicsState = self._physics.state
        self.autopilot = Autopilot(self.params, self.events, home_ned_m=np.array(self._state.drone_pos_ned_m))
        self._schedule = FaultSchedule(cfg.faults)
        # with no timed fault in the file the schedule is inactive at every instant: skip it per frame
        self._schedule_idle = all(
            getattr(cfg.faults, f.name) is None for f in fields(cfg.faults) if f.name.endswith("_at_s")
        )
        steady = options.link_faults if options.link_faults is not None else self._schedule.link_faults()
        steady.validate()
        self._link_faults = LinkFaultInjector(np.random.default_rng(seeds[1]), steady)
        self._mocap = MocapOutput(cfg, options.mocap, np.random.default_rng(seeds[2]))
        self._pacer: Pacer | None = None
        self._is_lockstep = options.clock.mode == ClockMode.LOCKSTEP
        uid = random.Random(options.seed).getrandbits(63)
        self.server = MavlinkServer(
            self.autopilot, self.params, self.events, lambda: self.sim_time_s,
            lambda: self._state, self._snapshot, uid,
        )
        if options.telemetry_rates_hz is not None:
            self.server.scheduler = telemetry.TelemetryScheduler(dict(options.telemetry_rates_hz))
        self.params.add_listener(self._on_param)
        self.faults = FaultControl(self._link_faults, self._mocap, self._physics, self._log_fault)
        self._endpoint: MavlinkEndpoint | None = None
        self._task: asyncio.Task[None] | None = None
        self._was_armed = False
        self._frame_was_sent = False
        self._cable_fault_applied = False
        self._stop = asyncio.Event()
        self._step_budget = 0
        self._step_done = asyncio.Event()
        self._step_request = asyncio.Event()
        self._frame_listeners: list[Callable[[int, PhysicsState], None]] = []
        self.error: Exception | None = None

    # ------------------------------------------------------------------ lifecycle

    @classmethod
    @contextlib.asynccontextmanager
    async def start(cls, options: VehicleOptions | None = None) -> AsyncIterator[MockVehicle]:
        """Start a vehicle (sockets bound, loop running); stop it on exit."""
        vehicle = await cls.launch(options)
        try:
            yield vehicle
        finally:
            await vehicle.close()

    @classmethod
    async def launch(cls, options: VehicleOptions | None = None) -> MockVehicle:
        """Start a vehicle; the caller must ``await vehicle.close()``."""
        vehicle = cls(options or VehicleOptions())
        await vehicle._open()
        return vehicle

    async def _open(self) -> None:
        loop = asyncio.get_running_loop()
        self._endpoint = await MavlinkEndpoint.open(
            self.options.mavlink, self.server.handle, self.events, self._link_faults, lambda: self.sim_time_s
        )
        self._pacer = Pacer(self.options.clock, loop.time, self._endpoint.receive_pending)
        self._endpoint.on_arrival = self._on_arrival
        self.server.endpoint = self._endpoint
        try:
            await self._mocap.open()
        except BaseException:
            self._endpoint.close()
            raise
        self._task = asyncio.create_task(self._run(), name="sitl_mock.simulation")

    async def close(self) -> None:
        """Stop the loop and close the sockets (bounded)."""
        self._stop.set()
        self._step_done.set()
        self._step_request.set()
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, TimeoutError):
                async with asyncio.timeout(2.0):
                    await task
        if self._endpoint is not None:
            self._endpoint.close()
        self._mocap.close()
        if self.error is not None:
            raise RuntimeError(f"the simulation loop failed at t = {self.sim_time_s:.3f} s") from self.error

    def _check_alive(self) -> None:
        if self.error is not None:
            raise RuntimeError(f"the simulation loop failed at t = {self.sim_time_s:.3f} s") from self.error

    # ------------------------------------------------------------------ public state

    @property
    def sim_time_s(self) -> float:
        """Simulation time [s]: the number of frames times the frame period."""
        return self._frame * self.dt_s

    @property
    def frame(self) -> int:
        """The number of the last mocap frame emitted."""
        return self._frame

    @property
    def mavlink_address(self) -> Address:
        """The bound MAVLink UDP address (host, port)."""
        assert self._endpoint is not None and self._endpoint.local_address is not None
        return self._endpoint.local_address

    @property
    def natnet_command_address(self) -> Address:
        """The NatNet command port's address (clients send NAT_CONNECT here)."""
        return self._mocap.command_address

    @property
    def natnet_data_address(self) -> Address | None:
        """Where the frames go: the configured data target or the connected client's data port."""
        return self._mocap.data_address

    @property
    def ground_truth(self) -> PhysicsState:
        """The true physics state (drone and load) at :attr:`sim_time_s`."""
        return self._state

    @property
    def mode(self) -> Mode:
        """The autopilot's flight mode."""
        return self.autopilot.mode

    @property
    def is_armed(self) -> bool:
        """True when armed."""
        return self.autopilot.is_armed

    @property
    def clock_stats(self) -> ClockStats:
        """Lockstep/real-time pacing counters."""
        assert self._pacer is not None
        return self._pacer.stats()

    def add_frame_listener(self, listener: Callable[[int, PhysicsState], None]) -> None:
        """Call ``listener(frame, state)`` after every simulated frame (in the loop)."""
        self._frame_listeners.append(listener)

    # ------------------------------------------------------------------ stepping API

    async def step(self, n_frames: int = 1, timeout_s: float = 30.0) -> None:
        """STEPPED clock: advance exactly ``n_frames`` frames (bounded in wall time)."""
        if self.options.clock.mode != ClockMode.STEPPED:
            raise RuntimeError("step() needs ClockMode.STEPPED")
        self._check_alive()
        if n_frames <= 0:
            return
        await asyncio.sleep(0)
        self._step_done.clear()
        self._step_budget += n_frames
        self._step_request.set()
        async with asyncio.timeout(timeout_s):
            await self._step_done.wait()
        await asyncio.sleep(0)  # let readers of the last frame's datagrams run before the caller
        self._check_alive()

    async def run_for(self, sim_s: float, timeout_s: float = 30.0) -> None:
        """STEPPED clock: advance ``sim_s`` seconds of simulation time."""
        await self.step(round(sim_s / self.dt_s), timeout_s)

    async def wait_until(self, predicate: Callable[[MockVehicle], bool], timeout_s: float) -> bool:
        """Wait (wall time, bounded) until ``predicate(vehicle)`` holds; False on timeout."""
        try:
            async with asyncio.timeout(timeout_s):
                while not predicate(self):
                    self._check_alive()
                    await asyncio.sleep(0.002)
        except TimeoutError:
            return False
        return True

    # ------------------------------------------------------------------ internals

    def _log_fault(self, tag: str, text: str) -> None:
        self.events.add(self.sim_time_s, EventKind.FAULT, tag, text)

    def _on_arrival(self, msg: Any) -> None:
        pacer = self._pacer
        if pacer is not None and msg.get_type() in _SETPOINT_TYPES:
            pacer.setpoint_arrived()
            # The lockstep contract stamps an answer with its frame's time: count answers
            # older than the mocap latency plus two frames (a companion running behind).
            if self._is_lockstep:
                age_ms = self._frame * self.dt_s * 1000.0 - float(msg.time_boot_ms)
                if age_ms > self._stale_answer_ms:
                    self.events.count("setpoint.stale")

    def _on_param(self, name: str, value: float) -> None:
        if self._controller.apply_px4_param(name, value):
            return
        if name == "SIM_SLUP_LINELEN":
            self._physics.set_cable_length(value)
        elif name == "SIM_SLUP_WEIGHT":
            self._physics.set_load_mass(value)

    def _snapshot(self) -> telemetry.Snapshot:
        s, ap = self._state, self.autopilot
        now = self.sim_time_s
        return telemetry.Snapshot(
            t_s=now,
            pos_ned_m=telemetry.as_tuple3(s.drone_pos_ned_m),
            vel_ned_m_s=telemetry.as_tuple3(s.drone_vel_ned_m_s),
            q_wxyz=tuple(s.drone_q_wxyz.tolist()),
            rates_frd_rad_s=telemetry.as_tuple3(s.drone_rates_rad_s),
            mode=ap.mode,
            is_armed=ap.is_armed,
            system_status=ap.system_status(),
            landed_state=ap.landed_state(s),
            has_gps=self.params.get_int("SYS_HAS_GPS") == 1,
            has_vision=ap.vision_ok(now),
            is_armable=ap.preflight_problem(now) is None,
            home_ned_m=telemetry.as_tuple3(ap.home_ned_m),
        )

    def _apply_schedule(self, t_s: float) -> None:
        if self._schedule_idle:
            return
        active = self._schedule.at(t_s)
        self._link_faults.schedule_down = active.is_link_down
        self._mocap.schedule_frozen = active.is_mocap_frozen
        self._mocap.schedule_dropped = active.is_mocap_dropped
        if active.cable_length_m is not None and not self._cable_fault_applied:
            self._cable_fault_applied = True
            self._physics.set_cable_length(active.cable_length_m)
            self.events.add(t_s, EventKind.FAULT, "cable", f"scheduled: {active.cable_length_m:g} m")

    def _simulate_frame(self) -> PhysicsState:
        """Advance the simulation by one frame (no I/O pacing); returns the new state."""
        t = self.sim_time_s
        self._apply_schedule(t)
        assert self._endpoint is not None
        self._endpoint.release_delayed()
        # With a positive mocap latency the frame about to be emitted shows the poses of earlier
        # frames only: it goes out first, and in lockstep the companion computes its answer while
        # the step below runs (the same bytes, draws and faults as emitting after the step).
        ahead = self._mocap.can_emit_ahead
        if ahead:
            self._frame_was_sent = self._mocap.emit_ahead(self._frame + 1, (self._frame + 1) * self.dt_s)
        demand: Setpoint | AttitudeCommand = self.autopilot.update(self._state, t, self.dt_s)
        if self.autopilot.is_armed and not self._was_armed:
            self._controller.reset()
        self._was_armed = self.autopilot.is_armed
        cmd = self._controller.update(self._state, demand, self.dt_s)
        self._state = self._physics.step(self.dt_s, cmd)
        self._frame += 1
        if ahead:
            self._mocap.record(self.sim_time_s, self._state)
        else:
            self._frame_was_sent = self._mocap.emit(self._frame, self.sim_time_s, self._state)
        self.server.send_telemetry(self.sim_time_s)
        for listener in self._frame_listeners:
            listener(self._frame, self._state)
        return self._state

    async def _run(self) -> None:
        try:
            await self._loop()
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # a bug in the simulation: keep it for the caller, log it, stop
            self.error = exc
            self.events.add(self.sim_time_s, EventKind.FAULT, "simulation_error", repr(exc))
            self._step_done.set()

    async def _loop(self) -> None:
        assert self._pacer is not None
        pacer = self._pacer
        stepped = self.options.clock.mode == ClockMode.STEPPED
        self.server.send_telemetry(0.0)
        await pacer.wait_first_peer((lambda: self._mocap.has_client) if self._mocap.is_enabled else None)
        while not self._stop.is_set():
            if stepped:
                if self._step_budget <= 0:
                    self._step_done.set()
                    await self._step_request.wait()
                    self._step_request.clear()
                    continue
                self._step_budget -= 1
            self._simulate_frame()
            pacer.frame_sent()
            # A mocap frame that never went out (lost, dropped, no client yet) has no answer to wait for.
            expects_answer = self._frame_was_sent or not self._mocap.is_enabled
            await pacer.after_frame(self.sim_time_s, expects_answer)
            if stepped and self._step_budget <= 0:
                self._step_done.set()
