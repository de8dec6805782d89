"""Failsafes of the daemon against ``sitl_mock`` over real sockets: each fault injected in flight.

Mocap dropped (hold on the last good estimate, then land), link down (the
autopilot's own failsafe flies; the companion holds and rejoins when the link
returns), SIGTERM (hold, land, logs closed), a cable outside the policy's validity
(refuse to swing), garbage bytes on the MAVLink and NatNet ports (counted and
survived), signing on against an unsigned vehicle (its frames dropped and counted,
no flight).
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import os
import re
import signal
import socket
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.daemon import Daemon
from companion.estimator import ConfiguredCable
from companion.logs.framelog import read_framelog
from companion.status import parse_status
from companion.supervisor import AbortReason, Phase
from sitl_mock.events import EventKind
from sitl_mock.mavlink_io import MavlinkConfig, signing_timestamp_now
from sitl_mock.vehicle import MockVehicle
from sitl_mock.vehicle_config import VehicleConfig
from tests.companion.test_daemon_sitl import companion_config, fly, lockstep_options, make_runner

pytestmark = pytest.mark.timeout(180)


def _phases(d: Daemon) -> list[Phase]:
    return [ph for _, ph in d.phase_history]


async def test_mocap_dropped_holds_then_lands(tmp_path: Path) -> None:
    async with MockVehicle.start(lockstep_options(seed=2)) as v:
        cfg = companion_config(v, tmp_path)

        def on_frame(k: int, d: Daemon) -> None:
            if d.pipeline.phase is Phase.SETTLE and not v.events.first(
                EventKind.FAULT, "mocap_dropped"
            ):
                v.faults.mocap_dropped(True)

        d, code, _trace = await fly(v, cfg, make_runner(tmp_path), tmp_path, on_frame)
        was_armed = v.is_armed
    assert code == 1
    assert d.pipeline.supervisor.abort is AbortReason.MOCAP_STALE
    phases = _phases(d)
    assert phases[phases.index(Phase.SETTLE) :] == [
        Phase.SETTLE,
        Phase.HOLD,
        Phase.LAND,
        Phase.IDLE,
    ]
    assert d.counters["synthetic_ticks"] > 0  # the setpoint stream went on without frames
    assert not was_armed


async def test_link_down_autopilot_failsafe_then_rejoin(tmp_path: Path) -> None:
    # The vehicle waits at most 50 ms for an answer that the downed link swallows (a longer
    # lockstep stall would look like a mocap outage to the companion, which it is on a vehicle).
    # lockstep_options sends HEARTBEAT at 10 Hz of simulation time: the 1 s wall-clock
    # link-loss threshold does not fire just because a loaded machine runs the vehicle slowly.
    params = {"COM_FAIL_ACT_T": 0.5, "COM_OBL_RC_ACT": 5}
    opts = lockstep_options(seed=3, lockstep_timeout_s=0.05, params=params)
    async with MockVehicle.start(opts) as v:
        cfg = companion_config(v, tmp_path, link={"link_lost_after_s": 1.0})
        restored: list[Any] = []

        def on_frame(k: int, d: Daemon) -> None:
            if d.pipeline.phase is Phase.SWING and not v.events.first(EventKind.FAULT, "link_down"):
                v.faults.link_down(True)
            elif not restored and d.pipeline.supervisor.abort is AbortReason.LINK_LOST:
                failsafe = v.events.first(EventKind.FAILSAFE, "offboard")
                if failsafe is not None:  # both reacted: the autopilot's failsafe flies, we hold
                    restored.append(failsafe)
                    v.faults.link_down(False)

        d, code, _trace = await fly(v, cfg, make_runner(tmp_path), tmp_path, on_frame)
        armed = v.is_armed
    assert code == 1
    assert d.pipeline.supervisor.abort is AbortReason.LINK_LOST
    assert restored  # the autopilot's own failsafe acted before the link came back
    phases = _phases(d)
    assert phases[phases.index(Phase.SWING) :] == [Phase.SWING, Phase.HOLD, Phase.LAND, Phase.IDLE]
    assert not armed


async def test_sigterm_holds_lands_and_closes_the_logs(tmp_path: Path) -> None:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the dashboard's side of the status
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    async with MockVehicle.start(lockstep_options(seed=4)) as v:
        host, port = rx.getsockname()
        cfg = companion_config(
            v, tmp_path, status={"enabled": True, "address": f"udp:{host}:{port}", "rate_hz": 20.0}
        )
        sent: list[int] = []
        runner = make_runner(tmp_path)
        d = Daemon(
            cfg,
            runner,
            ConfiguredCable(0.5),
            run_dir=tmp_path / "run",
            install_signal_handlers=True,
        )

        def on_frame(k: int, _state: Any) -> None:
            if d.pipeline.phase is Phase.SWING and not sent:
                sent.append(k)
                os.kill(os.getpid(), signal.SIGTERM)

        v.add_frame_listener(on_frame)
        async with asyncio.timeout(150):
            code = await d.run()
    docs = []
    with contextlib.suppress(BlockingIOError):
        while True:
            docs.append(parse_status(rx.recv(65536)))
    rx.close()
    assert code == 1 and d.pipeline.supervisor.abort is AbortReason.OPERATOR_STOP
    assert d.pipeline.phase is Phase.IDLE
    log = read_framelog(tmp_path / "run" / "frames.hlf")
    assert log.torn_bytes == 0 and log.rows > 1000
    assert log.columns["phase"][-1] == list(Phase).index(Phase.IDLE)
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL  # the handler is removed again
    # the status stream the dashboard reads
    assert len(docs) > 5
    phases = {doc["phase"] for doc in docs}
    assert {"takeoff", "hold"} <= phases
    last = docs[-1]
    assert last["link"]["alive"] is True and last["link"]["autopilot"] == "px4"
    assert last["abort"] == "operator_stop" and last["loop"]["p99_s"] > 0
    assert isinstance(last["estimate"]["cable_geometric_m"], float | None)
    # a configured cable length: neither estimator runs, and neither estimate is called valid
    assert last["estimate"]["cable_geometric_valid"] is False
    assert last["estimate"]["cable_dynamic_valid"] is False


async def test_cable_outside_validity_refuses_to_swing(tmp_path: Path) -> None:
    vehicle = VehicleConfig.default()
    vehicle = dataclasses.replace(
        vehicle, load=dataclasses.replace(vehicle.load, cable_length_m=0.75)
    )
    async with MockVehicle.start(lockstep_options(seed=5, vehicle=vehicle)) as v:
        cfg = companion_config(v, tmp_path)
        runner = make_runner(
            tmp_path,
            name="short_only",
            validity={"cable_length_m": (0.3, 0.6), "mass_ratio": (0.0, 0.5)},
        )
        d, code, _trace = await fly(v, cfg, runner, tmp_path)
    assert code == 1
    assert d.pipeline.supervisor.abort is AbortReason.CABLE_OUT_OF_RANGE
    assert re.search(
        r"cable length 0\.7[45]\d m outside \[0\.300, 0\.600\] m",
        d.pipeline.supervisor.abort_detail,
    )
    assert Phase.SWING not in _phases(d)


async def test_garbage_bytes_on_both_ports_are_counted_and_survived(tmp_path: Path) -> None:
    async with MockVehicle.start(lockstep_options(seed=6)) as v:
        cfg = companion_config(v, tmp_path)
        rng = np.random.default_rng(0)
        junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

        def on_frame(k: int, d: Daemon) -> None:
            if k % 50 == 0 and d.link is not None and d.mocap is not None:
                payload = rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes()
                junk.sendto(b"\xfd" + payload, d.link.local_address)  # looks like a MAVLink 2 start
                junk.sendto(payload, d.link.local_address)
                junk.sendto(b"\x07\x00" + payload, d.mocap.data_address)  # a NAT_FRAMEOFDATA id
                junk.sendto(payload, d.mocap.command_address)

        try:
            d, code, _trace = await fly(v, cfg, make_runner(tmp_path), tmp_path, on_frame)
        finally:
            junk.close()
    assert code == 0, d.exit_reason
    assert d.link is not None and d.mocap is not None
    assert d.link.stats.bad_data > 10
    assert d.mocap.stats.malformed > 10
    assert _phases(d)[-1] is Phase.IDLE


async def test_signing_on_against_an_unsigned_vehicle_refuses_to_fly(tmp_path: Path) -> None:
    key = tmp_path / "key.bin"
    key.write_bytes(bytes(range(32)))
    key.chmod(0o600)
    async with MockVehicle.start(lockstep_options(seed=7)) as v:
        cfg = companion_config(
            v, tmp_path, link={"signing_key_file": str(key), "connect_timeout_s": 2.0}
        )
        d, code, _trace = await fly(v, cfg, make_runner(tmp_path), tmp_path, timeout_s=60.0)
        armed = v.is_armed
    assert code == 1 and d.pipeline.supervisor.abort is AbortReason.NO_AUTOPILOT
    assert d.link is not None and d.link.stats.unsigned_dropped > 0
    assert not armed


async def test_signed_link_flies(tmp_path: Path) -> None:
    """Signing on both sides: the vehicle takes our signed commands and setpoints, we take its frames."""
    key = bytes(range(100, 132))
    key_file = tmp_path / "key.bin"
    key_file.write_bytes(key)
    key_file.chmod(0o600)
    base = lockstep_options(seed=8)
    mav = MavlinkConfig(
        bind_port=0,
        target_port=None,
        signing_key=key,
        signing_timestamp=signing_timestamp_now(time.time()),
    )
    async with MockVehicle.start(dataclasses.replace(base, mavlink=mav)) as v:
        cfg = companion_config(v, tmp_path, link={"signing_key_file": str(key_file)})

        def on_frame(k: int, d: Daemon) -> None:
            if d.pipeline.phase is Phase.GO_TO_START:
                d.request_stop()

        d, code, _ = await fly(v, cfg, make_runner(tmp_path), tmp_path, on_frame)
        armed_event = v.events.first(EventKind.ARM)
        accepted = v.events.counters.get("setpoint.accepted", 0)
    assert d.link is not None and d.link.is_signing
    assert armed_event is not None and accepted > 500
    assert d.link.stats.unsigned_dropped == 0 and d.link.stats.bad_signature == 0
    assert code == 1 and d.pipeline.supervisor.abort is AbortReason.OPERATOR_STOP
    assert _phases(d)[-1] is Phase.IDLE
