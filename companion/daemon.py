"""The onboard daemon: one ``asyncio.TaskGroup``, one named task per concern.

Tasks: ``control`` (driven by mocap frames: every frame goes through
:class:`companion.pipeline.FlightPipeline` and is answered with exactly one
setpoint whose ``time_boot_ms`` is the frame's timestamp in ms, which the mock
vehicle's lockstep relies on; after the setpoint, the same callback forwards the
drone's pose to the autopilot as VISION_POSITION_ESTIMATE at ``link.vision_rate_hz``
of mocap time), ``supervisor``
(runs the slow commands the phase asks for: preflight checks, OFFBOARD + arm,
land, disarm), ``mocap`` (frame rate and staleness for the status) and
``status`` (JSON snapshots for the dashboard). Each frame's row goes to the columnar
log from the control callback once its setpoint has left; the log's own writer
thread (and the .tlog's) turn rows into blocks on the disk every
``logs.flush_interval_s`` / 2, off the event loop. The link's receive path is its
datagram protocol and its HEARTBEAT task lives in :class:`MavlinkLink`.

Time: the loop runs on mocap time. While no frame arrives the control task ticks
every ``tick_s`` of wall time with a synthetic frame stamped on the autopilot's
clock (its telemetry's ``time_boot_ms``, offset to mocap time at the last frame),
so the supervisor's stale-mocap failsafe and the setpoint stream go on.

Link loss: the companion keeps answering frames, but the autopilot no longer
hears them; its own offboard-loss failsafe (``COM_OF_LOSS_T`` then
``COM_OBL_RC_ACT``, checked in preflight) flies the vehicle. The supervisor holds
and, once the link returns, lands (or notices the vehicle already did).

Every wait is bounded; ``finally`` commands the safe action (a hold setpoint,
then LAND when airborne) before the sockets and logs close.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import signal
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from companion.adapters import frame_input, link_config_from, natnet_config_from, quat_to_rpy
from companion.config import CompanionConfig, LinkBackend
from companion.estimator import CableSource
from companion.homogenized import PolicyRunner
from companion.link.base import FlightMode, LandedState, LinkError
from companion.link.mavlink import MavlinkLink

if TYPE_CHECKING:
    from companion.link.mavsdk_backend import MavsdkLink
from companion.logs.framelog import FrameLogWriter
from companion.logs.tlog import TlogWriter
from companion.mocap.frames import MocapFrame
from companion.mocap.natnet import NatNetClient
from companion.pipeline import (
    FRAMELOG_COLUMNS,
    FlightPipeline,
    FrameInput,
    StepOutput,
    VehicleView,
    step_row,
)
from companion.setpoints import AttitudeTarget
from companion.status import StatusPublisher, build_status
from companion.supervisor import Phase

log = logging.getLogger(__name__)

LATENCY_WINDOW = 2048
HELLO_PERIOD_S = 0.5
"""Before the first frame, one setpoint per this period (the stream's start, the lockstep hello)."""


class _StopError(Exception):
    """Raised inside the TaskGroup to end every task."""


class AutopilotClockOffset:
    """The autopilot's clock minus mocap time [s], from the telemetry seen at frame arrivals.

    When a frame arrives, the last telemetry ``time_boot_ms`` is the autopilot's clock at
    some earlier instant (one telemetry period back, several when messages are lost), so
    ``telemetry - frame`` is a lower bound of the offset. The estimate is the largest
    bound over the last ``window_s`` of mocap time (two half-window blocks): one stale
    sample never makes the autopilot seem ahead of the frames, and a mocap clock that
    jumps back (a restarted server) starts afresh. ``-inf`` until the first sample.
    """

    def __init__(self, window_s: float = 1.0) -> None:
        if not (math.isfinite(window_s) and window_s > 0.0):
            raise ValueError(f"window_s must be > 0, got {window_s!r}")
        self.half_window_s = window_s / 2.0
        self._block_t0_s = -math.inf
        self._block_max_s = -math.inf
        self._previous_max_s = -math.inf

    def update(self, mocap_t_s: float, autopilot_t_s: float) -> None:
        """One frame at mocap time ``mocap_t_s`` with the autopilot's last stamp ``autopilot_t_s``."""
        t0, half = self._block_t0_s, self.half_window_s
        if not t0 <= mocap_t_s < t0 + half:  # a new block; the previous one kept if adjacent
            adjacent = t0 <= mocap_t_s < t0 + 2.0 * half
            self._previous_max_s = self._block_max_s if adjacent else -math.inf
            self._block_t0_s, self._block_max_s = mocap_t_s, -math.inf
        self._block_max_s = max(self._block_max_s, autopilot_t_s - mocap_t_s)

    @property
    def offset_s(self) -> float:
        """The estimate (``-inf`` before any sample)."""
        return max(self._block_max_s, self._previous_max_s)


class Daemon:
    """``await Daemon(cfg, runner, cable).run()`` flies one mission and returns an exit code."""

    def __init__(
        self,
        cfg: CompanionConfig,
        runner: PolicyRunner,
        cable: CableSource,
        *,
        clock: Callable[[], float] = time.monotonic,
        run_dir: Path | None = None,
        tick_s: float = 0.02,
        install_signal_handlers: bool = False,
        latency_window: int = LATENCY_WINDOW,
    ) -> None:
        self.cfg = cfg
        self.pipeline = FlightPipeline(cfg, runner, cable)
        self.clock = clock
        self.run_dir = run_dir
        self.tick_s = tick_s
        self.install_signal_handlers = install_signal_handlers
        self.link: MavlinkLink | MavsdkLink | None = None
        self.mocap: NatNetClient | None = None
        self._framelog: FrameLogWriter | None = None
        self._tlog: TlogWriter | None = None
        self._done = asyncio.Event()
        self._phase_changed = asyncio.Event()
        self.latencies_s: deque[float] = deque(maxlen=latency_window)
        """Arrival (after the NatNet parse) to the setpoint's ``sendto``, per real frame."""
        self.latency_phases: deque[Phase] = deque(maxlen=latency_window)
        self.counters = {
            "frames": 0,
            "synthetic_ticks": 0,
            "control_errors": 0,
            "send_errors": 0,
            "vision": 0,
            "policy_faults": 0,
            "log_errors": 0,
        }
        self._last_frame: MocapFrame | None = None
        self._autopilot_offset = AutopilotClockOffset()
        self._last_t_s = 0.0
        self._frame_t_s = 0.0
        self._synthetic_t_s = 0.0
        self._last_tick_wall_s = -math.inf
        self.phase_history: list[tuple[float, Phase]] = [(0.0, Phase.CONNECT)]
        self._last_output: StepOutput | None = None
        self._mocap_rate_hz = math.nan
        self._stop_deadline: float | None = None
        self.exit_reason = ""
        self._heartbeats_seen = 0
        self._heartbeat_mocap_t_s = -math.inf
        """Mocap time of the frame at which the latest vehicle HEARTBEAT was first seen."""
        self._vision_period_s = 1.0 / cfg.link.vision_rate_hz
        self._vision_next_t_s = -math.inf

    # ---------------------------------------------------------------- lifecycle

    def request_stop(self) -> None:
        """SIGINT/SIGTERM: hold, then land; the daemon exits once idle (bounded)."""
        if not self.pipeline.commands.stop_requested:
            log.warning("stop requested: holding, then landing")
            self.pipeline.commands.stop_requested = True
            self._stop_deadline = self.clock() + self.cfg.safety.shutdown_timeout_s

    def _open_logs(self) -> None:
        if self.run_dir is None:
            return
        if self.cfg.logs.tlog:
            self._tlog = TlogWriter(
                self.run_dir / "flight.tlog", min(0.05, self.cfg.logs.flush_interval_s / 2)
            ).start()
        if self.cfg.logs.framelog:
            meta = {"policy": self.pipeline.runner.manifest.name, "mode": self.cfg.policy.mode.value,
                    "phases": [p.value for p in Phase]}  # fmt: skip
            self._framelog = FrameLogWriter(
                self.run_dir / "frames.hlf", FRAMELOG_COLUMNS, meta=meta,
                block_period_s=min(0.05, self.cfg.logs.flush_interval_s / 2),
            ).start()  # fmt: skip

    async def _open_link(self) -> MavlinkLink | MavsdkLink:
        """The configured backend: pymavlink (signing, .tlog) or MAVSDK (PX4 only, no signing)."""
        link_cfg = link_config_from(self.cfg)
        if self.cfg.link.backend is LinkBackend.MAVSDK:
            from companion.link.mavsdk_backend import MavsdkLink

            return await MavsdkLink.open(
                link_cfg, self.clock, timeout_s=self.cfg.link.connect_timeout_s
            )
        return await MavlinkLink.open(link_cfg, self.clock, tlog=self._tlog)

    async def run(self) -> int:
        """Fly one mission: 0 without an abort, 1 after an abort, 2 when it could not start or failed."""
        loop = asyncio.get_running_loop()
        failed = False
        self._open_logs()
        status_pub = StatusPublisher(self.cfg.status.address) if self.cfg.status.enabled else None
        try:
            self.link = await self._open_link()
            self.mocap = NatNetClient(
                natnet_config_from(self.cfg), self.clock, on_frame=self._on_frame
            )
            await self.mocap.start()
            if self.install_signal_handlers:
                for sig in (signal.SIGINT, signal.SIGTERM):
                    loop.add_signal_handler(sig, self.request_stop)
            try:
                async with asyncio.TaskGroup() as tg:
                    tg.create_task(self._control_loop(), name="control")
                    tg.create_task(self._supervisor_loop(), name="supervisor")
                    tg.create_task(self._mocap_loop(), name="mocap")
                    if status_pub is not None:
                        tg.create_task(self._status_loop(status_pub), name="status")
                    while not self._done.is_set():  # bounded waits, the mission is not
                        with contextlib.suppress(TimeoutError):
                            async with asyncio.timeout(1.0):
                                await self._done.wait()
                    raise _StopError
            except* _StopError:
                pass
            except* Exception as group:  # a task failed: land (finally) and report, never hang
                failure = group.exceptions[0]
                log.error("task failed: %r", failure, exc_info=failure)
                self.exit_reason = f"internal error in a task: {failure!r}"
                failed = True
        except (OSError, LinkError, TimeoutError) as exc:
            self.exit_reason = f"could not start: {exc}"
            log.error("%s", self.exit_reason)
            return 2
        finally:
            if self.install_signal_handlers:
                for sig in (signal.SIGINT, signal.SIGTERM):
                    loop.remove_signal_handler(sig)
            await self._shutdown(status_pub)
        if failed or self.counters["control_errors"]:
            return 2
        abort = self.pipeline.supervisor.abort
        self.exit_reason = self.exit_reason or (
            "mission complete" if abort is None else abort.message
        )
        return 0 if abort is None and self.pipeline.phase is Phase.IDLE else 1

    async def _shutdown(self, status_pub: StatusPublisher | None) -> None:
        """Safe action first (bounded), then close mocap, link, logs."""
        link = self.link
        if link is not None and link.is_link_alive() and link.status.value is not None:
            v = link.status.value
            if v.is_armed and v.landed_state is not LandedState.ON_GROUND:
                est = self.pipeline.estimator.last
                if est is not None and est.drone_valid:
                    with contextlib.suppress(ValueError):
                        link.send_position_target_local_ned(
                            round(self._last_t_s * 1000) & 0xFFFFFFFF, est.drone_pos_ned_m
                        )
                with contextlib.suppress(LinkError, TimeoutError):
                    async with asyncio.timeout(3.0):
                        await link.land()
        if self.mocap is not None:
            await self.mocap.close()
        if link is not None:
            await link.close()
        if self._framelog is not None:
            await asyncio.to_thread(self._framelog.close)
        if self._tlog is not None:
            await asyncio.to_thread(self._tlog.close)
        if status_pub is not None:
            status_pub.close()

    # ---------------------------------------------------------------- control

    def _on_frame(self, frame: MocapFrame) -> None:
        """The NatNet client's synchronous callback: answer this frame now (lowest latency)."""
        if self._done.is_set() or self.link is None:
            return
        self._last_frame = frame
        self._frame_t_s = frame.timestamp_s
        v = self.link.status.value
        if v is not None and v.local_time_boot_ms > 0:  # stamped telemetry (not MAVSDK's)
            self._autopilot_offset.update(frame.timestamp_s, v.local_time_boot_ms / 1000.0)
        if v is not None and v.heartbeats != self._heartbeats_seen:
            self._heartbeats_seen = v.heartbeats
            self._heartbeat_mocap_t_s = frame.timestamp_s
        self._guarded(frame_input(frame), frame.recv_time_s, synthetic=False)
        self._forward_vision(frame)

    def _guarded(self, inp: FrameInput, arrival_s: float, synthetic: bool) -> None:
        try:
            self._process(inp, arrival_s, synthetic)
        except Exception:  # a bug in the core: stop, and let finally land the vehicle
            log.exception("control step failed: stopping the daemon")
            self.counters["control_errors"] += 1
            self.exit_reason = "internal error in the control step (see the log)"
            self._done.set()

    def _vehicle_view(self) -> VehicleView:
        assert self.link is not None
        v = self.link.status.value
        if v is None:
            return VehicleView(False, False, False, True)
        landed = v.landed_state is LandedState.ON_GROUND or (
            v.landed_state is LandedState.UNDEFINED and not v.is_armed
        )
        return VehicleView(self._link_alive(), v.is_armed, v.mode is FlightMode.OFFBOARD, landed)

    def _link_alive(self) -> bool:
        """A vehicle HEARTBEAT within ``link.link_lost_after_s``, on the link's clock and on
        mocap time (the last frame's stamp against the frame at which the last heartbeat
        was first seen). On a vehicle the two clocks run together; against a lockstep
        simulation only mocap time does, and a lost link must be noticed after the same
        simulated seconds however fast the simulation runs."""
        assert self.link is not None
        if not self.link.is_link_alive():
            return False
        if not math.isfinite(self._heartbeat_mocap_t_s):  # no frame since the first heartbeat
            return True
        return self._frame_t_s - self._heartbeat_mocap_t_s <= self.cfg.link.link_lost_after_s

    def _synthetic_input(self) -> FrameInput | None:
        """A tick without a frame, or None when no tick is due.

        A lockstep vehicle pairs setpoints with frames by arrival, so an extra setpoint
        while frames flow would shift every later answer by a frame: ticks are rare.
        Before the first frame, one every ``HELLO_PERIOD_S`` (the stream's start, and the
        lockstep hello). After it, only once no frame arrived for ``tick_s`` of local time,
        and then on the autopilot's clock (LOCAL_POSITION_NED ``time_boot_ms``, mapped to mocap
        time by :class:`AutopilotClockOffset`, so that telemetry older than the last frame does
        not count as time passed): the first once it ran ``stale_frames_hold`` periods (at
        least 0.1 s) past the last frame, then one per two periods it advances. Without
        stamped telemetry for ``link.link_lost_after_s`` (the link is down too, or a backend
        without stamps), the same on the local clock. Telemetry, not the HEARTBEAT, decides:
        a lockstep vehicle whose heartbeats are lost still tells its clock, and waits for
        lost answers without its clock advancing.
        """
        assert self.link is not None
        period = self.cfg.mocap.period_s
        now = self.clock()
        if self._last_frame is None:
            if now - self._last_tick_wall_s < HELLO_PERIOD_S:
                return None
            self._last_tick_wall_s = now
            self._synthetic_t_s += HELLO_PERIOD_S
            return FrameInput(self._synthetic_t_s, 0, None, None, None, is_synthetic=True)
        number = self._last_frame.frame_number
        if now - self._last_frame.recv_time_s < max(self.tick_s, 2.0 * period):
            return None  # frames are still arriving (a backlog is not an outage)
        first_after_s = max(0.1, self.cfg.safety.stale_frames_hold * period)
        v = self.link.status.value
        offset_s = self._autopilot_offset.offset_s
        fresh = v is not None and now - v.local_position_time_s <= self.cfg.link.link_lost_after_s
        if v is not None and fresh and math.isfinite(offset_s):
            since_s = v.local_time_boot_ms / 1000.0 - offset_s - self._frame_t_s
        else:
            since_s = now - self._last_frame.recv_time_s
        t = self._frame_t_s + since_s
        if since_s < first_after_s or t < self._last_t_s + 2.0 * period:
            return None
        return FrameInput(t, number, None, None, None, is_synthetic=True)

    async def _control_loop(self) -> None:
        """Frames are answered in :meth:`_on_frame`; this task ticks while they are missing."""
        while True:
            await asyncio.sleep(self.tick_s)
            tick = self._synthetic_input()
            if tick is not None:
                self.counters["synthetic_ticks"] += 1
                self._guarded(tick, self.clock(), synthetic=True)

    def _process(self, inp: FrameInput, arrival_s: float, synthetic: bool) -> None:
        """Estimate -> supervisor -> policy -> setpoint -> send; then the deferred work."""
        before = self.pipeline.phase
        out = self.pipeline.step(inp, self._vehicle_view())
        self._send(out)
        compute_s = self.clock() - arrival_s
        self.pipeline.finish(inp)
        self._last_t_s = max(self._last_t_s, inp.t_s)
        self._last_output = out
        if not synthetic:
            self.counters["frames"] += 1
            self.latencies_s.append(compute_s)
            self.latency_phases.append(out.decision.phase)
        if out.policy_fault:  # counted and logged by the pipeline; the supervisor aborts
            self.counters["policy_faults"] += 1
        if self._framelog is not None:  # after the setpoint left; the writer thread does the I/O
            try:
                self._framelog.write(step_row(out, inp.frame_number, synthetic, compute_s))
            except ValueError:  # a row the schema refuses: counted, and the flight goes on
                self.counters["log_errors"] += 1
                if self.counters["log_errors"] == 1:
                    log.exception("frame log row refused (counted in loop.log_errors)")
        if out.decision.phase is not before:
            self.phase_history.append((out.t_s, out.decision.phase))
            reason = out.decision.reason.message if out.decision.reason else ""
            log.info("phase %s -> %s %s", before.value, out.decision.phase.value, reason)
            self._phase_changed.set()
        if self._stop_deadline is not None and self.clock() > self._stop_deadline:
            self.exit_reason = "shutdown timeout: exiting with the vehicle in the autopilot's hands"
            self._done.set()

    def _send(self, out: StepOutput) -> None:
        assert self.link is not None
        sp = out.setpoint
        try:
            if isinstance(sp, AttitudeTarget):
                self.link.send_attitude_target(out.time_boot_ms, sp.q_wxyz, sp.thrust_nd)
            else:
                self.link.send_position_target_local_ned(
                    out.time_boot_ms, sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2, sp.yaw_rad
                )
        except ValueError as exc:  # a non-finite value: never sent, counted, hold instead
            self.counters["send_errors"] += 1
            log.error("setpoint refused by the encoder (%s): sending a zero-velocity hold", exc)
            self.link.send_position_target_local_ned(
                out.time_boot_ms, None, np.zeros(3), None, None
            )

    # ---------------------------------------------------------------- other tasks

    def _forward_vision(self, frame: MocapFrame) -> None:
        """The drone's pose to the autopilot as external vision, paced on mocap time (after
        the frame's setpoint left: this never adds to its latency, and costs no task wake-up
        per frame)."""
        assert self.link is not None
        d = frame.drone
        if d is None or not d.tracking_valid:
            return
        t, period = frame.timestamp_s, self._vision_period_s
        if t < self._vision_next_t_s - 1e-6:
            return
        # phase-locked to mocap time, so the mean rate is the configured one (not the next
        # frame rate divisor below it); after a gap it restarts from this frame
        next_t = self._vision_next_t_s + period
        self._vision_next_t_s = next_t if t < next_t else t + period
        try:
            usec = max(0, round(frame.timestamp_s * 1e6))
            self.link.send_vision_position_estimate(usec, d.pos_ned_m, quat_to_rpy(d.q_wxyz))
        except ValueError:  # a non-finite pose is never sent
            self.counters["send_errors"] += 1
            return
        self.counters["vision"] += 1

    async def _supervisor_loop(self) -> None:
        """Run the command each phase needs, once per entry, and report back."""
        assert self.link is not None
        link, cmds = self.link, self.pipeline.commands
        handled: Phase | None = None
        while True:
            phase = self.pipeline.phase
            if phase is not handled:
                handled = phase
                if phase is Phase.PREFLIGHT:
                    await self._preflight()
                elif phase is Phase.ARM:
                    try:
                        await link.set_mode(FlightMode.OFFBOARD)
                        await link.arm()
                    except (LinkError, TimeoutError) as exc:
                        log.error("arming failed: %s", exc)
                        cmds.arm_failed = True
                elif phase is Phase.LAND:
                    await self._land()
                elif phase is Phase.IDLE:
                    self._done.set()
                    return
            self._phase_changed.clear()
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(0.05):
                    await self._phase_changed.wait()

    async def _preflight(self) -> None:
        assert self.link is not None
        cmds = self.pipeline.commands
        if not self.cfg.link.check_failsafe_params:
            cmds.preflight_ok, cmds.preflight_message = True, "failsafe parameter checks disabled"
            return
        try:
            report = await self.link.check_preflight()
        except (LinkError, TimeoutError) as exc:
            cmds.preflight_ok, cmds.preflight_message = False, f"preflight checks failed: {exc}"
            return
        cmds.preflight_message = "; ".join(f.message for f in report.findings)
        cmds.preflight_ok = report.ok
        if not report.ok:
            log.error("preflight refused: %s", "; ".join(report.refusals))

    async def _land(self) -> None:
        """LAND, retried while the phase stays LAND (the link may be down)."""
        assert self.link is not None
        while self.pipeline.phase is Phase.LAND:
            try:
                await self.link.land()
                return
            except (LinkError, TimeoutError) as exc:
                log.warning("land command failed (%s): retrying", exc)
                await asyncio.sleep(0.5)

    async def _mocap_loop(self) -> None:
        """Frame rate (mocap time over frames) once a second, for the status."""
        last_n, last_t = 0, math.nan
        while True:
            await asyncio.sleep(1.0)
            f = self._last_frame
            n = self.counters["frames"]
            if f is not None and math.isfinite(last_t) and f.timestamp_s > last_t:
                self._mocap_rate_hz = (n - last_n) / (f.timestamp_s - last_t)
            last_n, last_t = n, (f.timestamp_s if f is not None else math.nan)

    def status_document(self) -> dict[str, Any]:
        """The status snapshot (see :mod:`companion.status`)."""
        assert self.link is not None and self.mocap is not None
        return build_status(
            self.pipeline, self.link, self.mocap, self._last_output, self.latencies_s,
            self.counters, self._mocap_rate_hz, self.clock(),
        )  # fmt: skip

    async def _status_loop(self, pub: StatusPublisher) -> None:
        period_s = 1.0 / self.cfg.status.rate_hz
        while True:
            await asyncio.sleep(period_s)
            pub.publish(self.status_document())
