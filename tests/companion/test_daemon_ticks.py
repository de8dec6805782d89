"""The daemon's synthetic-tick rule (``Daemon._synthetic_input``) without sockets.

Frames go through the real :meth:`Daemon._on_frame` (pipeline, estimator,
supervisor) with a fake link (its telemetry set by hand) and a manual clock. The
packet-loss finding of the fault campaign: telemetry that is older than the last
frame when the frame arrives (its LOCAL_POSITION_NED lost) must not make the
autopilot's clock seem to run ahead of the frames, and a lockstep vehicle whose
HEARTBEATs are lost (the link counts as down) but whose telemetry still tells a
clock that stands still must not make the wall-clock gap count as a mocap gap.
Real outages still tick: the autopilot's clock passing 0.1 s beyond the last frame,
or no telemetry at all for ``link.link_lost_after_s`` (the local clock then).
And a refused policy sample shows in the daemon's counters and status document.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from companion.config import CompanionConfig
from companion.daemon import AutopilotClockOffset, Daemon
from companion.estimator import ConfiguredCable
from companion.link.base import VehicleStatus
from companion.mocap.frames import MocapFrame, RigidBodyPose, frozen
from companion.mocap.natnet import NatNetClient, NatNetClientConfig
from companion.pipeline import FrameInput, StepOutput, VehicleView
from tests.companion.test_daemon_sitl import make_runner

PERIOD_S = 0.004  # 250 Hz, the default mocap rate


class _Clock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


class _FakeLink:
    """What the control path reads and writes: telemetry, liveness, setpoints (recorded)."""

    def __init__(self) -> None:
        self.status = SimpleNamespace(value=VehicleStatus())
        self.stats = SimpleNamespace(rx=0, tx=0, bad_data=0, bad_signature=0)
        self.alive = True
        self.setpoints: list[int] = []
        self.vision: list[int] = []

    def is_link_alive(self) -> bool:
        return self.alive

    def send_position_target_local_ned(self, time_boot_ms: int, *args: Any, **kw: Any) -> None:
        self.setpoints.append(time_boot_ms)

    def send_attitude_target(self, time_boot_ms: int, *args: Any, **kw: Any) -> None:
        self.setpoints.append(time_boot_ms)

    def send_vision_position_estimate(self, usec: int, *args: Any, **kw: Any) -> None:
        self.vision.append(usec)

    def telemetry(self, time_boot_ms: int, now_s: float) -> None:
        """A LOCAL_POSITION_NED stamped ``time_boot_ms`` arrives at local time ``now_s``."""
        v = self.status.value
        self.status.value = replace(v, local_time_boot_ms=time_boot_ms, local_position_time_s=now_s)


def _frame(number: int, t_s: float, recv_s: float) -> MocapFrame:
    pose = RigidBodyPose(
        1, "drone", frozen(np.array([0.0, 0.0, -1.0])), frozen(np.array([1.0, 0, 0, 0])),
        True, 0.0,
    )  # fmt: skip
    return MocapFrame(number, t_s, recv_s, pose, None)


@pytest.fixture
def rig(tmp_path: Path) -> tuple[Daemon, _FakeLink, _Clock]:
    clock = _Clock()
    d = Daemon(CompanionConfig(), make_runner(tmp_path), ConfiguredCable(0.5), clock=clock)
    link = _FakeLink()
    d.link = link  # type: ignore[assignment]
    return d, link, clock


BOOT_MS = 50_000
"""The autopilot's clock at mocap time 0 (an arbitrary offset between the two clocks)."""


def _fly_frames(
    d: Daemon, link: _FakeLink, clock: _Clock, n: int, telemetry_every: int, lag_frames: int = 0
) -> float:
    """``n`` frames at 250 Hz (wall = mocap time); telemetry every ``telemetry_every`` frames,
    the last one ``lag_frames`` frames behind the frame when it arrives. Returns the last frame's t."""
    t = 0.0
    for k in range(1, n + 1):
        t = k * PERIOD_S
        clock.now_s = 100.0 + t
        if k % telemetry_every == 0:
            link.telemetry(BOOT_MS + round(1000 * (t - lag_frames * PERIOD_S)), clock.now_s)
        d._on_frame(_frame(k, t, clock.now_s))
    return t


def test_telemetry_older_than_the_last_frame_is_no_time_passed(
    rig: tuple[Daemon, _FakeLink, _Clock],
) -> None:
    d, link, clock = rig
    t_last = _fly_frames(d, link, clock, 500, telemetry_every=8)
    # the last telemetry before the last frame was lost: at that frame it was 25 frames old
    # (the campaign's case: LOCAL_POSITION_NED 2836 at frame 2936) ...
    link.telemetry(BOOT_MS + round(1000 * (t_last - 25 * PERIOD_S)), clock.now_s - 0.05)
    k = 501
    t_last = k * PERIOD_S
    d._on_frame(_frame(k, t_last, clock.now_s))
    # ... then 30 ms of wall time without a frame (a lockstep wait), and the telemetry of the
    # last frame's own instant arrives: the vehicle has not advanced past the frames
    clock.now_s += 0.03
    link.telemetry(BOOT_MS + round(1000 * t_last), clock.now_s)
    assert d._synthetic_input() is None
    # a genuine outage: the autopilot's clock runs 0.1 s past the last frame
    for dt_ms in (40, 80, 99):
        clock.now_s += 0.02
        link.telemetry(BOOT_MS + round(1000 * t_last) + dt_ms, clock.now_s)
        assert d._synthetic_input() is None
    link.telemetry(BOOT_MS + round(1000 * t_last) + 101, clock.now_s)
    tick = d._synthetic_input()
    assert tick is not None and tick.is_synthetic
    assert tick.t_s == pytest.approx(t_last + 0.101, abs=1e-9)
    assert tick.frame_number == k


def test_lost_heartbeats_with_a_standing_clock_do_not_tick(
    rig: tuple[Daemon, _FakeLink, _Clock],
) -> None:
    d, link, clock = rig
    t_last = _fly_frames(d, link, clock, 500, telemetry_every=8)
    link.telemetry(BOOT_MS + round(1000 * t_last), clock.now_s)
    link.alive = False  # no HEARTBEAT for link_lost_after_s (packet loss, a slow lockstep run)
    clock.now_s += 0.15  # the lockstep vehicle waits for lost answers: a wall-time gap only
    assert d._synthetic_input() is None


def test_without_telemetry_the_local_clock_ticks(rig: tuple[Daemon, _FakeLink, _Clock]) -> None:
    d, link, clock = rig
    t_last = _fly_frames(d, link, clock, 500, telemetry_every=8)
    last_frame_wall_s = clock.now_s
    link.alive = False
    clock.now_s = last_frame_wall_s + d.cfg.link.link_lost_after_s + 0.01  # telemetry silent too
    tick = d._synthetic_input()
    assert tick is not None
    assert tick.t_s == pytest.approx(t_last + clock.now_s - last_frame_wall_s, abs=1e-9)


def test_a_backend_without_stamps_ticks_on_the_local_clock(
    rig: tuple[Daemon, _FakeLink, _Clock],
) -> None:
    d, link, clock = rig
    t = 0.0
    for k in range(1, 101):  # MAVSDK: positions arrive, time_boot_ms stays 0
        t = k * PERIOD_S
        clock.now_s = 100.0 + t
        link.status.value = replace(link.status.value, local_position_time_s=clock.now_s)
        d._on_frame(_frame(k, t, clock.now_s))
    clock.now_s += 0.05
    assert d._synthetic_input() is None
    clock.now_s += 0.06
    tick = d._synthetic_input()
    assert tick is not None and tick.t_s == pytest.approx(t + 0.11, abs=1e-9)


def test_clock_offset_is_the_largest_lower_bound_of_the_window() -> None:
    off = AutopilotClockOffset(window_s=1.0)
    assert off.offset_s == -math.inf
    for k in range(250):  # telemetry 0..40 ms old at each frame; the true offset is 50 s
        t = k * PERIOD_S
        off.update(t, 50.0 + t - PERIOD_S * (k % 11))
    assert off.offset_s == pytest.approx(50.0, abs=1e-12)
    for k in range(250, 600):  # the offset drifts by 10 ms: the old bound ages out of the window
        t = k * PERIOD_S
        off.update(t, 49.99 + t - PERIOD_S * (k % 11))
    assert off.offset_s == pytest.approx(49.99, abs=1e-12)
    off.update(0.5, 10.0)  # the mocap clock jumped back (a restarted server): start afresh
    assert off.offset_s == pytest.approx(9.5)
    with pytest.raises(ValueError, match="window_s"):
        AutopilotClockOffset(window_s=0.0)


def test_a_refused_policy_sample_is_counted_in_the_status(
    rig: tuple[Daemon, _FakeLink, _Clock],
) -> None:
    d, link, clock = rig
    d.mocap = NatNetClient(NatNetClientConfig(), clock)  # never started: its stats only
    step = d.pipeline.step

    def faulty(inp: FrameInput, vehicle: VehicleView) -> StepOutput:
        out = step(inp, vehicle)
        return replace(out, policy_fault="non-finite action nan") if inp.frame_number == 3 else out

    d.pipeline.step = faulty  # type: ignore[method-assign]
    _fly_frames(d, link, clock, 5, telemetry_every=1)
    assert d.counters["policy_faults"] == 1
    doc = d.status_document()
    assert doc["loop"]["policy_faults"] == 1
    assert doc["mocap"]["duplicates"] == 0 and doc["mocap"]["ignored"] == 0


def test_external_vision_follows_mocap_time_at_the_configured_rate(
    rig: tuple[Daemon, _FakeLink, _Clock],
) -> None:
    d, link, clock = rig
    _fly_frames(d, link, clock, 1000, telemetry_every=8)  # 4 s of 250 Hz frames
    rate = d.cfg.link.vision_rate_hz
    assert abs(len(link.vision) - 4.0 * rate) <= 1
    assert link.vision == sorted(link.vision) and link.vision[0] == round(PERIOD_S * 1e6)
    gaps_s = np.diff(link.vision) / 1e6
    assert gaps_s.max() <= 1.0 / rate + PERIOD_S + 1e-9  # never more than a frame late
    # after a gap in the frames the stream restarts at the next frame
    link.vision.clear()
    sent = d.counters["vision"]
    d._on_frame(_frame(2000, 8.0, clock.now_s + 4.0))
    assert link.vision == [8_000_000] and d.counters["vision"] == sent + 1


def test_the_link_is_lost_after_link_lost_after_s_of_mocap_time(
    rig: tuple[Daemon, _FakeLink, _Clock],
) -> None:
    """A lockstep simulation free-runs while the link is down: seconds of simulated time in
    a fraction of wall time. The heartbeat's age is judged on mocap time as well."""
    d, link, clock = rig
    link.status.value = replace(link.status.value, heartbeats=1)
    lost_after = d.cfg.link.link_lost_after_s
    n = round(lost_after / PERIOD_S)
    for k in range(1, 2 * n + 1):
        t = k * PERIOD_S
        clock.now_s = 100.0 + 0.1 * t  # wall time: a tenth of mocap time (the link's clock)
        if k <= n // 2:  # heartbeats for the first half second ... then none
            link.status.value = replace(link.status.value, heartbeats=1 + k // 250)
        d._on_frame(_frame(k, t, clock.now_s))
        view = d._vehicle_view()
        if k <= n:
            assert view.link_up, k  # within link_lost_after_s of the last new heartbeat
    assert not d._vehicle_view().link_up  # link.is_link_alive() (wall clock) is still True
    assert link.is_link_alive()
    # the link returns: the next heartbeat counts from its frame
    link.status.value = replace(link.status.value, heartbeats=link.status.value.heartbeats + 1)
    d._on_frame(_frame(2 * n + 1, (2 * n + 1) * PERIOD_S, clock.now_s))
    assert d._vehicle_view().link_up


def test_a_frame_log_that_refuses_rows_never_stops_the_control(
    rig: tuple[Daemon, _FakeLink, _Clock],
) -> None:
    d, link, clock = rig

    class _Refusing:
        def write(self, row: object) -> bool:
            raise ValueError("frame log row has columns outside the schema")

    d._framelog = _Refusing()  # type: ignore[assignment]
    _fly_frames(d, link, clock, 50, telemetry_every=8)
    assert len(link.setpoints) == 50 and d.counters["log_errors"] == 50
    assert d.counters["control_errors"] == 0 and not d._done.is_set()
