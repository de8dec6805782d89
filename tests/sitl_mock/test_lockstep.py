"""Lockstep clock: one setpoint per mocap frame, exact repeatability, free-running when the peer is silent."""

from __future__ import annotations

import asyncio
import dataclasses
import os
from collections.abc import Callable

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.events import EventKind
from sitl_mock.mavlink_client import MavlinkClient
from sitl_mock.peer import LockstepPeer, hold_answer
from sitl_mock.vehicle import MockVehicle, VehicleOptions
from sitl_mock.vehicle_config import VehicleConfig

pytestmark = pytest.mark.timeout(90)

LAST_ANSWERED = 600  # frames (2.4 s at 250 Hz)


def gusty() -> VehicleConfig:
    cfg = VehicleConfig.default()
    return dataclasses.replace(cfg, wind=dataclasses.replace(cfg.wind, enabled=True, gust_std_m_s=0.5))


def options(seed: int) -> VehicleOptions:
    return VehicleOptions.ephemeral(
        ClockConfig(mode=ClockMode.LOCKSTEP, lockstep_timeout_s=0.5, lockstep_first_timeout_s=10.0),
        vehicle=gusty(),
        seed=seed,
        params={"COM_FAIL_ACT_T": 0.5, "COM_OBL_RC_ACT": 4},
    )


def answer(frame: int, c: MavlinkClient) -> None:
    """Hover at 1 m; OFFBOARD at frame 20, arm at frame 21; silent after LAST_ANSWERED."""
    if frame > LAST_ANSWERED:
        return
    if frame == 20:
        c.send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0))
    if frame == 21:
        c.send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    c.position_target(frame * 4, (0.2, 0.0, -1.0))


async def fly(seed: int) -> tuple[list[np.ndarray], MockVehicle]:
    trace: list[np.ndarray] = []
    async with MockVehicle.start(options(seed)) as v:
        v.add_frame_listener(lambda k, s: trace.append(np.concatenate([s.drone_pos_ned_m, s.load_pos_ned_m])))
        client = await MavlinkClient.open(v.mavlink_address)
        peer = await LockstepPeer.open(v.natnet_command_address, client, answer)
        try:
            assert await v.wait_until(lambda v: v.events.first(EventKind.FAILSAFE, "action.land") is not None, 30.0)
        finally:
            peer.close()
            client.close()
        return trace[:LAST_ANSWERED], v


async def test_lockstep_repeats_exactly_and_free_runs_when_silent() -> None:
    trace_a, v = await fly(seed=3)
    stats = v.clock_stats
    assert stats.answered >= LAST_ANSWERED - 1  # every frame up to the last answered one
    assert stats.timeouts == 1 and stats.free_run_frames > 0
    assert v.events.counters["setpoint.accepted"] == LAST_ANSWERED
    assert v.events.counters["setpoint.stale"] == 0  # every answer carried its frame's time
    assert v.events.first(EventKind.MODE, "OFFBOARD") is not None and v.events.first(EventKind.ARM) is not None
    lost = v.events.first(EventKind.FAILSAFE, "offboard")
    assert lost is not None
    assert lost.t_s == pytest.approx(LAST_ANSWERED * v.dt_s + 1.0, abs=2 * v.dt_s)  # COM_OF_LOSS_T in sim time
    assert trace_a[-1][2] < -0.5  # it flew

    trace_b, _ = await fly(seed=3)
    np.testing.assert_array_equal(np.array(trace_a), np.array(trace_b))
    trace_c, _ = await fly(seed=4)
    assert not np.array_equal(np.array(trace_a), np.array(trace_c))  # the gusts come from the seed


async def test_frames_that_never_went_out_are_not_waited_for() -> None:
    opts = dataclasses.replace(options(seed=0), clock=ClockConfig(
        mode=ClockMode.LOCKSTEP, lockstep_timeout_s=5.0, lockstep_first_timeout_s=10.0))
    async with MockVehicle.start(opts) as v:
        client = await MavlinkClient.open(v.mavlink_address)
        peer = await LockstepPeer.open(v.natnet_command_address, client, hold_answer((0.0, 0.0, 0.0), v.dt_s))
        try:
            assert await v.wait_until(lambda v: v.frame >= 100, 20.0)
            v.faults.mocap_dropped()
            f0 = v.frame
            assert await v.wait_until(lambda v: v.frame >= f0 + 100, 20.0)  # no 5 s waits
            v.faults.mocap_dropped(False)
            f1 = v.frame
            assert await v.wait_until(lambda v: v.frame >= f1 + 100, 20.0)
        finally:
            peer.close()
            client.close()
        stats = v.clock_stats
        assert stats.timeouts == 0 and stats.unanswerable >= 100
        assert stats.answered >= 190 and not stats.is_free_running


async def test_realtime_pacing_on_an_injected_wall_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    """The real-time pacer sleeps until each frame's wall deadline and re-anchors when far behind."""
    from sitl_mock import clock as clock_module
    from sitl_mock.clock import Pacer

    wall = [100.0]
    sleeps: list[float] = []
    real_sleep = asyncio.sleep

    async def fake_sleep(delay: float) -> None:
        sleeps.append(delay)
        wall[0] += max(delay, 0.0)
        await real_sleep(0)

    monkeypatch.setattr(clock_module.asyncio, "sleep", fake_sleep)
    pacer = Pacer(ClockConfig(mode=ClockMode.REALTIME, speed_factor=2.0, max_lag_s=0.25), lambda: wall[0])
    await pacer.after_frame(0.004)  # anchors: due now
    await pacer.after_frame(0.008)  # 4 ms of sim at 2x: 2 ms of wall later
    assert sleeps[-1] == pytest.approx(0.002)
    wall[0] += 0.001  # the frame's own work took 1 ms
    await pacer.after_frame(0.012)
    assert sleeps[-1] == pytest.approx(0.001)
    wall[0] += 1.0  # a stall: far behind, count an overrun and re-anchor instead of racing
    await pacer.after_frame(0.016)
    assert pacer.overruns == 1 and sleeps[-1] == 0
    await pacer.after_frame(0.020)
    assert sleeps[-1] == pytest.approx(0.002)


# --------------------------------------------------------------------------- answers already waiting


def _setpoint_bytes(mav: mavlink.MAVLink, time_boot_ms: int) -> bytes:
    return bytes(mavlink.MAVLink_set_position_target_local_ned_message(
        time_boot_ms, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b1101_1111_1000, 0.0, 0.0, -1.0,
        0, 0, 0, 0, 0, 0, 0, 0).pack(mav))  # fmt: skip


async def test_receive_pending_handles_waiting_datagrams_as_the_event_loop_does() -> None:
    import socket

    from sitl_mock.events import EventLog
    from sitl_mock.faults import LinkFaultInjector
    from sitl_mock.mavlink_io import MavlinkConfig, MavlinkEndpoint

    log = EventLog()
    delivered: list[str] = []
    arrived: list[str] = []
    endpoint = await MavlinkEndpoint.open(
        MavlinkConfig(bind_port=0, target_port=None), lambda m, a: delivered.append(m.get_type()), log,
        LinkFaultInjector(np.random.default_rng(0)), lambda: 0.0,
    )
    endpoint.on_arrival = lambda m: arrived.append(m.get_type())
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    heartbeat = bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
        peer.bind(("127.0.0.1", 0))
        try:
            assert endpoint.receive_pending() == 0  # nothing waiting: returns at once
            # sent without yielding to the event loop: all three wait in the socket
            for data in (heartbeat, b"\xfd\x09garbage", _setpoint_bytes(mav, 4)):
                peer.sendto(data, endpoint.local_address)
            assert endpoint.receive_pending(limit=1) == 1
            assert endpoint.receive_pending() == 2
            assert endpoint.receive_pending() == 0
            assert delivered == arrived == ["HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED"]
            assert log.counters["rx.datagrams"] == 3 and log.counters["rx.garbage"] == 1
            assert log.counters["rx.messages"] == 2
            assert endpoint.last_peer == peer.getsockname()

            def broken(_msg: object) -> None:
                raise ZeroDivisionError

            endpoint.on_arrival = broken  # a bug in the handling: counted, the read goes on
            peer.sendto(heartbeat, endpoint.local_address)
            peer.sendto(heartbeat, endpoint.local_address)
            assert endpoint.receive_pending() == 2
            assert log.counters["rx.handler_error"] == log.counters["rx.handler_error.ZeroDivisionError"] == 2
            peer.sendto(heartbeat, endpoint.local_address)
        finally:
            endpoint.close()
    assert endpoint.receive_pending() == 0  # closed: nothing read, nothing raised
    assert delivered == ["HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED"]


async def test_receive_pending_stops_at_the_answer_and_leaves_the_rest_queued_in_order() -> None:
    import socket

    from sitl_mock.events import EventLog
    from sitl_mock.faults import LinkFaultInjector
    from sitl_mock.mavlink_io import MavlinkConfig, MavlinkEndpoint

    log = EventLog()
    delivered: list[tuple[str, int]] = []
    endpoint = await MavlinkEndpoint.open(
        MavlinkConfig(bind_port=0, target_port=None),
        lambda m, a: delivered.append((m.get_type(), getattr(m, "time_boot_ms", -1))), log,
        LinkFaultInjector(np.random.default_rng(0)), lambda: 0.0,
    )
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    heartbeat = bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav))

    def answered() -> bool:
        return any(kind == "SET_POSITION_TARGET_LOCAL_NED" for kind, _ in delivered)

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
        peer.bind(("127.0.0.1", 0))
        try:
            for data in (heartbeat, _setpoint_bytes(mav, 4), heartbeat, _setpoint_bytes(mav, 8)):
                peer.sendto(data, endpoint.local_address)
            assert endpoint.receive_pending(answered) == 2  # read up to the answer, not past it
            assert delivered == [("HEARTBEAT", -1), ("SET_POSITION_TARGET_LOCAL_NED", 4)]
            delivered.clear()
            assert endpoint.receive_pending(answered) == 2  # the next read starts where it stopped
            assert delivered == [("HEARTBEAT", -1), ("SET_POSITION_TARGET_LOCAL_NED", 8)]
            assert endpoint.receive_pending(answered) == 0
            assert log.counters["rx.datagrams"] == 4
        finally:
            endpoint.close()


async def test_the_endpoint_binds_a_host_name() -> None:
    from sitl_mock.events import EventLog
    from sitl_mock.faults import LinkFaultInjector
    from sitl_mock.mavlink_io import MavlinkConfig, MavlinkEndpoint

    endpoint = await MavlinkEndpoint.open(
        MavlinkConfig(host="localhost", bind_port=0, target_port=None), lambda m, a: None, EventLog(),
        LinkFaultInjector(np.random.default_rng(0)), lambda: 0.0,
    )
    try:
        assert endpoint.local_address is not None and endpoint.local_address[0] in ("127.0.0.1", "::1")
        assert endpoint.local_address[1] > 0
    finally:
        endpoint.close()


async def test_pacer_takes_a_waiting_answer_without_a_loop_pass_but_yields_every_few_frames() -> None:
    from sitl_mock.clock import MAX_FRAMES_UNYIELDED, Pacer

    loop = asyncio.get_running_loop()
    waiting = [True]

    def receive_pending(until: Callable[[], bool]) -> None:
        if waiting[0]:
            pacer.setpoint_arrived()
        assert until() == waiting[0]  # the pacer's stop: "this frame is answered"

    pacer = Pacer(ClockConfig(mode=ClockMode.LOCKSTEP, lockstep_timeout_s=5.0), loop.time, receive_pending)
    passes = [0]

    async def ticker() -> None:  # counts the passes of the event loop the pacer allows
        while True:
            passes[0] += 1
            await asyncio.sleep(0)

    task = asyncio.create_task(ticker())
    await asyncio.sleep(0)
    passes[0] = 0
    try:
        for k in range(1, 2 * MAX_FRAMES_UNYIELDED + 1):
            pacer.frame_sent()
            await pacer.after_frame(k * 0.004)
            assert passes[0] == k // MAX_FRAMES_UNYIELDED  # one pass per MAX_FRAMES_UNYIELDED answered frames
        assert pacer.stats().prompt_answers == pacer.stats().answered == 2 * MAX_FRAMES_UNYIELDED

        waiting[0] = False  # not there yet: the event loop's bounded wait delivers it
        pacer.frame_sent()
        loop.call_soon(pacer.setpoint_arrived)
        await pacer.after_frame(0.1)
        stats = pacer.stats()
        assert stats.answered == 2 * MAX_FRAMES_UNYIELDED + 1 and stats.prompt_answers == 2 * MAX_FRAMES_UNYIELDED
        assert stats.timeouts == 0 and not stats.is_free_running
    finally:
        task.cancel()


async def test_vehicle_reads_an_answer_sent_while_it_computes() -> None:
    """A peer that answers before the vehicle's frame is done (as a fast process does) is read at once.

    The frame listener answers every frame synchronously from a plain UDP socket
    (mocap off: every frame waits for a setpoint), so each answer is on the
    socket when the frame ends: every frame is a prompt answer, deterministically.
    """
    import socket

    last = 200
    opts = VehicleOptions.ephemeral(
        ClockConfig(mode=ClockMode.LOCKSTEP, lockstep_timeout_s=10.0, lockstep_first_timeout_s=10.0)
    )
    opts = dataclasses.replace(opts, mocap=dataclasses.replace(opts.mocap, enabled=False))
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
        async with MockVehicle.start(opts) as v:
            def answer(frame: int, _state: object) -> None:
                if frame < last:
                    peer.sendto(_setpoint_bytes(mav, frame * 4), v.mavlink_address)

            v.add_frame_listener(answer)
            peer.sendto(_setpoint_bytes(mav, 0), v.mavlink_address)  # the first peer's first setpoint
            assert await v.wait_until(lambda v: v.frame >= last, 20.0)  # the test runs between frames
            stats = v.clock_stats
            assert v.frame == last  # waiting (bounded) for the answer frame `last` never gets
            assert stats.answered == stats.prompt_answers == last - 1 and stats.timeouts == 0
            assert v.events.counters["setpoint.accepted"] == last and v.events.counters["setpoint.rejected"] == 0
            assert v.events.counters["setpoint.stale"] == 0
