"""The mock vehicle's clocks: real time, lockstep with the companion, and caller-stepped.

The simulation advances in whole mocap frames (``1 / mocap.rate_hz``, 250 Hz by
default); simulation time is ``frame * dt`` exactly, so runs repeat bit for bit
with a seed. What differs is what paces the frames:

* ``REALTIME``: frame ``k`` is due at ``wall_start + k dt / speed_factor`` on the
  injected monotonic wall clock; a loop that falls behind by more than
  ``max_lag_s`` re-anchors and counts an overrun.
* ``LOCKSTEP``: after emitting frame ``k`` the vehicle waits (at most
  ``lockstep_timeout_s`` of wall time) for the companion's answer: the next
  setpoint (SET_POSITION_TARGET_LOCAL_NED or SET_ATTITUDE_TARGET) arriving
  after frame ``k`` went out; the contract is one setpoint per frame with
  ``time_boot_ms`` equal to the frame's timestamp. If the peer stays silent past
  the bound the vehicle *free-runs* (advances without waiting) until setpoints
  come back, so offboard-loss failsafes still fire quickly in simulation time.
  ``free_run_max_rtf`` optionally caps the free-running speed. The peer usually
  answers while the vehicle computes, so the vehicle first reads what is already
  waiting on its socket, up to the answer; an answered frame goes on without a
  pass of the event loop (at least one pass per :data:`MAX_FRAMES_UNYIELDED`
  frames). A frame that never reached the peer (lost by the emitter, mocap
  dropped, no client yet) is not waited for. Before frame 1 the vehicle waits
  (at most ``lockstep_first_timeout_s``; None: not at all) for its peer: a
  NatNet client connecting (or, with mocap off, a first setpoint), so a run
  repeats exactly from its first frame.
* ``STEPPED``: the caller advances the simulation (``MockVehicle.step``); used by
  tests and the physics-only benchmark.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

_WATCHDOG_EARLY_S = 1e-6
"""The event loop may run a timer up to its clock resolution early: that close counts as due."""


MAX_FRAMES_UNYIELDED = 8
"""LOCKSTEP frames answered in a row without a pass of the event loop (see :meth:`Pacer.after_frame`)."""


class ClockMode(Enum):
    """What paces the simulation's frames."""

    REALTIME = "realtime"
    LOCKSTEP = "lockstep"
    STEPPED = "stepped"


@dataclass(frozen=True, slots=True)
class ClockConfig:
    """Pacing of the simulation (see the module docstring)."""

    mode: ClockMode = ClockMode.REALTIME
    speed_factor: float = 1.0
    lockstep_timeout_s: float = 0.5
    lockstep_first_timeout_s: float | None = 10.0
    free_run_max_rtf: float | None = None
    max_lag_s: float = 0.25

    def __post_init__(self) -> None:
        if not (math.isfinite(self.speed_factor) and self.speed_factor > 0.0):
            raise ValueError(f"speed_factor must be > 0, got {self.speed_factor!r}")
        if not (math.isfinite(self.lockstep_timeout_s) and 0.0 < self.lockstep_timeout_s <= 60.0):
            raise ValueError(f"lockstep_timeout_s must be in (0, 60], got {self.lockstep_timeout_s!r}")
        if self.free_run_max_rtf is not None and not self.free_run_max_rtf > 0.0:
            raise ValueError(f"free_run_max_rtf must be > 0, got {self.free_run_max_rtf!r}")


@dataclass(frozen=True, slots=True)
class ClockStats:
    """Counters of the pacing: frames answered, timeouts, free-run frames, overruns."""

    frames: int
    answered: int
    timeouts: int
    free_run_frames: int
    overruns: int
    is_free_running: bool
    unanswerable: int = 0
    """LOCKSTEP frames that never reached the peer (lost, dropped, no client): not waited for."""
    prompt_answers: int = 0
    """LOCKSTEP answers already waiting when their frame was done (read at once, no event-loop pass)."""


class Pacer:
    """Paces frames per the :class:`ClockConfig`; ``wall()`` is a monotonic clock [s].

    ``receive_pending(until)``, if given, handles the datagrams already waiting
    without waiting for more, and stops once ``until()`` holds
    (:meth:`sitl_mock.mavlink_io.MavlinkEndpoint.receive_pending`); LOCKSTEP calls it
    after each frame with "the frame is answered", see :meth:`after_frame`.
    """

    def __init__(
        self,
        cfg: ClockConfig,
        wall: Callable[[], float],
        receive_pending: Callable[[Callable[[], bool]], object] | None = None,
    ) -> None:
        self.cfg = cfg
        self._wall = wall
        self._anchor_wall_s: float | None = None
        self._anchor_sim_s = 0.0
        self._anchor_rtf: float | None = None
        self._answered = False
        self._waiter: asyncio.Future[bool] | None = None
        self._deadline_s = 0.0
        self._watchdog: asyncio.TimerHandle | None = None
        self.frames = 0
        self.answered = 0
        self.timeouts = 0
        self.free_run_frames = 0
        self.overruns = 0
        self.unanswerable = 0
        self.prompt_answers = 0
        self.is_free_running = False
        self._receive_pending = receive_pending
        self._unyielded = 0

    def stats(self) -> ClockStats:
        """A snapshot of the counters."""
        return ClockStats(
            self.frames, self.answered, self.timeouts, self.free_run_frames, self.overruns, self.is_free_running,
            self.unanswerable, self.prompt_answers,
        )

    def frame_sent(self) -> None:
        """Frame ``k`` went out: from now on only a newer setpoint answers it."""
        self._answered = False

    def _is_answered(self) -> bool:
        return self._answered

    def setpoint_arrived(self) -> None:
        """A setpoint arrived (the lockstep answer; ends free-running).

        Called from the datagram callback: it resolves the waiting future, so
        the simulation loop resumes on the event loop's next pass (no polling).
        """
        self._answered = True
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(True)
        if self.is_free_running:
            self.is_free_running = False

    async def _wait_answer(self, timeout_s: float) -> bool:
        """Wait (wall time, at most ``timeout_s``) for :meth:`setpoint_arrived`; False on timeout.

        One watchdog timer serves many waits: it is armed when none is pending
        and, when it fires before the current wait's deadline, re-armed for it.
        Answered frames thus schedule and cancel no timer of their own.
        """
        if self._answered:
            return True
        loop = asyncio.get_running_loop()
        waiter: asyncio.Future[bool] = loop.create_future()
        self._waiter = waiter
        self._deadline_s = loop.time() + timeout_s
        if self._watchdog is None:
            self._watchdog = loop.call_at(self._deadline_s, self._on_watchdog, loop)
        try:
            return await waiter
        finally:
            self._waiter = None

    def _on_watchdog(self, loop: asyncio.AbstractEventLoop) -> None:
        self._watchdog = None
        waiter = self._waiter
        if waiter is None or waiter.done():
            return
        if loop.time() >= self._deadline_s - _WATCHDOG_EARLY_S:
            waiter.set_result(False)  # the lockstep bound elapsed: the wait ends unanswered
        else:
            self._watchdog = loop.call_at(self._deadline_s, self._on_watchdog, loop)

    def _reanchor(self, sim_s: float, rtf: float) -> None:
        self._anchor_wall_s = self._wall()
        self._anchor_sim_s = sim_s
        self._anchor_rtf = rtf

    async def _pace(self, sim_s: float, rtf: float) -> None:
        if self._anchor_wall_s is None or self._anchor_rtf != rtf:
            self._reanchor(sim_s, rtf)
        assert self._anchor_wall_s is not None
        due_s = self._anchor_wall_s + (sim_s - self._anchor_sim_s) / rtf
        lag_s = self._wall() - due_s
        if lag_s > self.cfg.max_lag_s:
            self.overruns += 1
            self._reanchor(sim_s, rtf)
            await asyncio.sleep(0)
        elif lag_s < 0.0:
            await asyncio.sleep(-lag_s)
        else:
            await asyncio.sleep(0)

    async def wait_first_peer(self, is_peer_ready: Callable[[], bool] | None = None) -> None:
        """LOCKSTEP: before frame 1, wait (at most ``lockstep_first_timeout_s``) for the peer.

        The peer is ready when ``is_peer_ready()`` holds (a NatNet client has
        connected) or, without a predicate, when its first setpoint arrives.
        """
        bound_s = self.cfg.lockstep_first_timeout_s
        if self.cfg.mode != ClockMode.LOCKSTEP or bound_s is None:
            return
        if is_peer_ready is None:
            ready = await self._wait_answer(bound_s)
        else:
            ready = True
            try:
                async with asyncio.timeout(bound_s):
                    while not is_peer_ready():
                        await asyncio.sleep(0.002)
            except TimeoutError:
                ready = False
        if not ready:
            self.timeouts += 1
            self.is_free_running = True
        self._answered = False

    async def after_frame(self, sim_s: float, expects_answer: bool = True) -> None:
        """Wait as the mode says before the frame after ``sim_s`` is computed.

        In LOCKSTEP, ``expects_answer`` False (the frame never reached the peer)
        advances at once, without counting a timeout or leaving lockstep. An
        answer already waiting on the socket is read at once (``receive_pending``):
        the frame then goes on without a pass of the event loop, except every
        :data:`MAX_FRAMES_UNYIELDED` frames, so the other sockets and tasks are
        served; otherwise the wait is the event loop's (bounded).
        """
        self.frames += 1
        mode = self.cfg.mode
        if mode == ClockMode.REALTIME:
            await self._pace(sim_s, self.cfg.speed_factor)
            return
        if mode == ClockMode.STEPPED:
            await asyncio.sleep(0)
            return
        if not expects_answer and not self.is_free_running:
            self.unanswerable += 1
            await asyncio.sleep(0)
            return
        if not self.is_free_running:
            if not self._answered and self._receive_pending is not None:
                self._receive_pending(self._is_answered)  # the answer is usually waiting already
                if self._answered:
                    self.prompt_answers += 1
            if self._answered:
                self.answered += 1
                self._unyielded += 1
                if self._unyielded >= MAX_FRAMES_UNYIELDED:
                    self._unyielded = 0
                    await asyncio.sleep(0)
                return
            self._unyielded = 0  # the wait below is a pass of the event loop
            if await self._wait_answer(self.cfg.lockstep_timeout_s):
                self.answered += 1
                return
            self.timeouts += 1
            self.is_free_running = True
            self._anchor_wall_s = None
        self.free_run_frames += 1
        if self.cfg.free_run_max_rtf is not None:
            await self._pace(sim_s, self.cfg.free_run_max_rtf)
        else:
            await asyncio.sleep(0)

