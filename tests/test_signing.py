"""MAVLink 2 signing between the companion and the mock vehicle, on real loopback sockets.

With one key on both sides every frame each way is signed and accepted; unsigned,
wrongly signed and replayed frames are refused and counted by the side that
receives them (the mock's ``rx.bad_signature``, the companion's ``unsigned_dropped``,
``bad_signature`` and ``replayed``); a key file others may read is refused with a
clear error (``companion run`` exits 2); a ``SETUP_SIGNING`` that arrives unsigned
changes no key on either side. (The rejections of the companion's link against a
scripted vehicle are in ``tests/companion/test_mavlink_link.py``.)
"""

from __future__ import annotations

import asyncio
import os
import socket
import time
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.cli import main as companion_main
from companion.link.base import LinkConfig, SigningKeyError
from companion.link.codec import signing_timestamp_now
from companion.link.mavlink import MavlinkLink
from companion.logs.tlog import TlogWriter
from flights.faults import read_tlog_stamps
from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.mavlink_io import MavlinkConfig
from sitl_mock.mocap_link import MocapLinkConfig
from sitl_mock.vehicle import MockVehicle, VehicleOptions

pytestmark = pytest.mark.timeout(60)

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
REQUEST_MESSAGE = 512
IFLAG_SIGNED = 0x01


def _key_file(tmp_path: Path, key: bytes = KEY, mode: int = 0o600) -> Path:
    path = tmp_path / "signing.key"
    path.write_bytes(key)
    path.chmod(mode)
    return path


def _options(key: bytes | None) -> VehicleOptions:
    ts = signing_timestamp_now()
    return VehicleOptions(
        mavlink=MavlinkConfig(bind_port=0, target_port=None, signing_key=key, signing_timestamp=ts),
        mocap=MocapLinkConfig(enabled=False),
        clock=ClockConfig(mode=ClockMode.STEPPED),
    )


@pytest.fixture
async def keyed_vehicle() -> AsyncIterator[MockVehicle]:
    async with MockVehicle.start(_options(KEY)) as v:
        yield v


def _codec(key: bytes | None, timestamp: int | None = None, sys_id: int = 1, comp: int = 191) -> Any:
    mav = mavlink2.MAVLink(None, srcSystem=sys_id, srcComponent=comp)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = signing_timestamp_now() if timestamp is None else timestamp
    return mav


def _command(mav: Any) -> bytes:
    return bytes(mav.command_long_encode(1, 1, REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0).pack(mav))


class _Raw:
    """A bare UDP socket that sends prepared frames to the vehicle and keeps what comes back."""

    def __init__(self, target: tuple[str, int]) -> None:
        self.target = target
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)

    def received(self) -> list[bytes]:
        out = []
        while True:
            try:
                out.append(self.sock.recv(65535))
            except BlockingIOError:
                return out

    def close(self) -> None:
        self.sock.close()


async def _until(pred: Callable[[], bool], timeout_s: float = 2.0) -> None:
    async with asyncio.timeout(timeout_s):
        while not pred():
            await asyncio.sleep(0.005)


async def test_keys_on_both_sides_every_frame_signed_and_accepted(
    keyed_vehicle: MockVehicle, tmp_path: Path
) -> None:
    v = keyed_vehicle
    tlog = TlogWriter(tmp_path / "signed.tlog").start()
    host, port = v.mavlink_address
    link = await MavlinkLink.open(
        LinkConfig(mode="udpout", local_host="127.0.0.1", remote_host=host, remote_port=port,
                   signing_key_file=_key_file(tmp_path), heartbeat_rate_hz=20.0),
        tlog=tlog,
    )  # fmt: skip
    try:
        for _ in range(60):
            await v.step(25)
            if link.vehicle.heartbeats >= 2:
                break
        assert link.vehicle.heartbeats >= 2  # the vehicle's signed telemetry accepted
        await link.request_message(148)  # a command acknowledged both ways
        assert v.events.counters["rx.messages"] > 0
        assert v.events.counters["rx.bad_signature"] == 0
        stats = link.stats
        assert (stats.unsigned_dropped, stats.bad_signature, stats.replayed, stats.bad_data) == (0, 0, 0, 0)
    finally:
        await link.close()
        await tlog.aclose()
    raw = (tmp_path / "signed.tlog").read_bytes()
    assert len(read_tlog_stamps(tmp_path / "signed.tlog")) >= 4
    # every record: 8-byte stamp, then a MAVLink 2 frame whose incompat flags say signed
    i, frames = 0, 0
    while i < len(raw):
        frame = raw[i + 8 :]
        assert frame[0] == 0xFD and frame[2] & IFLAG_SIGNED
        i += 8 + 12 + frame[1] + 13
        frames += 1
    assert frames >= 4


async def test_mock_refuses_unsigned_wrongly_signed_and_replayed(keyed_vehicle: MockVehicle) -> None:
    v = keyed_vehicle
    raw = _Raw(v.mavlink_address)
    try:
        good = _command(_codec(KEY))
        raw.send(good)
        await _until(lambda: v.events.counters["command.512"] == 1)
        raw.send(_command(_codec(None)))  # unsigned
        raw.send(_command(_codec(OTHER_KEY)))  # signed with another key
        raw.send(good)  # the same signed frame again: its timestamp is not newer
        raw.send(_command(_codec(KEY, timestamp=1000)))  # a new stream far in the past
        await _until(lambda: v.events.counters["rx.bad_signature"] == 4)
        assert v.events.counters["command.512"] == 1
        raw.send(_command(_codec(KEY, sys_id=2)))  # a fresh signed frame still gets through
        await _until(lambda: v.events.counters["command.512"] == 2)
        assert v.events.counters["rx.garbage"] == 0
    finally:
        raw.close()


async def test_vehicle_with_another_key_never_hears_the_companion(tmp_path: Path) -> None:
    async with MockVehicle.start(_options(OTHER_KEY)) as v:
        host, port = v.mavlink_address
        link = await MavlinkLink.open(
            LinkConfig(mode="udpout", local_host="127.0.0.1", remote_host=host, remote_port=port,
                       signing_key_file=_key_file(tmp_path), heartbeat_rate_hz=20.0)
        )  # fmt: skip
        try:
            await _until(lambda: v.events.counters["rx.bad_signature"] >= 2)
            await v.step(300)  # > 1 s of telemetry: none of it goes to a peer it never accepted
            assert v.events.counters["rx.messages"] == 0 and link.vehicle.heartbeats == 0
        finally:
            await link.close()


async def test_companion_refuses_unsigned_wrongly_signed_and_replayed(tmp_path: Path) -> None:
    link = await MavlinkLink.open(
        LinkConfig(mode="udpin", local_host="127.0.0.1", local_port=0, signing_key_file=_key_file(tmp_path))
    )
    raw = _Raw(link.local_address)

    def heartbeat(mav: Any) -> bytes:
        return bytes(mav.heartbeat_encode(2, 12, 129, 0, 4).pack(mav))

    try:
        hb = heartbeat(_codec(KEY, sys_id=1, comp=1))
        raw.send(hb)
        await _until(lambda: link.vehicle.heartbeats == 1)
        raw.send(heartbeat(_codec(None, sys_id=1, comp=1)))  # unsigned
        raw.send(heartbeat(_codec(OTHER_KEY, sys_id=1, comp=1)))  # another key
        raw.send(hb)  # replayed: the stream's timestamp is not newer
        await _until(lambda: (link.stats.unsigned_dropped, link.stats.bad_signature, link.stats.replayed) == (1, 1, 1))
        assert link.vehicle.heartbeats == 1 and link.stats.bad_data == 0
        raw.send(heartbeat(_codec(KEY, sys_id=1, comp=1)))  # a fresh signed frame still gets through
        await _until(lambda: link.vehicle.heartbeats == 2)
    finally:
        raw.close()
        await link.close()


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660])
async def test_key_file_readable_by_others_is_refused(tmp_path: Path, mode: int) -> None:
    with pytest.raises(SigningKeyError, match=f"mode {mode:04o}.*chmod 600"):
        await MavlinkLink.open(
            LinkConfig(mode="udpout", local_host="127.0.0.1", signing_key_file=_key_file(tmp_path, mode=mode))
        )


def test_companion_run_exits_2_on_a_readable_key_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    key = _key_file(tmp_path, mode=0o644)
    cfg = tmp_path / "companion.yaml"
    cfg.write_text(yaml.safe_dump({
        "schema_version": 1,
        "link": {"url": "udpout:127.0.0.1:9", "signing_key_file": str(key), "connect_timeout_s": 0.5},
        "policy": {"name": "tiny_accel", "zoo_dir": str(tmp_path / "zoo")},
        "logs": {"dir": str(tmp_path / "logs")},
    }))  # fmt: skip
    from tests.companion.conftest import make_artifact

    make_artifact(tmp_path / "zoo", name="tiny_accel")
    t0 = time.monotonic()
    assert companion_main(["run", "--config", str(cfg)]) == 2
    assert time.monotonic() - t0 < 20.0
    assert "chmod 600" in capsys.readouterr().out


async def test_unsigned_setup_signing_changes_no_key(keyed_vehicle: MockVehicle, tmp_path: Path) -> None:
    """SETUP_SIGNING over an unsigned link: refused and counted by a keyed vehicle (the old key
    still works, the offered one does not), ignored and counted by an unkeyed one (it keeps
    sending unsigned), and no key on the companion's unkeyed link."""
    v = keyed_vehicle
    raw = _Raw(v.mavlink_address)
    try:
        plain = _codec(None, sys_id=255, comp=190)
        raw.send(bytes(plain.setup_signing_encode(1, 1, OTHER_KEY, 1000).pack(plain)))
        await _until(lambda: v.events.counters["rx.bad_signature"] == 1)
        raw.send(_command(_codec(OTHER_KEY)))
        await _until(lambda: v.events.counters["rx.bad_signature"] == 2)
        raw.send(_command(_codec(KEY)))
        await _until(lambda: v.events.counters["command.512"] == 1)
    finally:
        raw.close()
    async with MockVehicle.start(_options(None)) as open_vehicle:
        raw = _Raw(open_vehicle.mavlink_address)
        try:
            plain = _codec(None, sys_id=255, comp=190)
            raw.send(bytes(plain.setup_signing_encode(1, 1, OTHER_KEY, 1000).pack(plain)))
            await _until(lambda: open_vehicle.events.counters["rx.ignored.SETUP_SIGNING"] == 1)
            raw.send(_command(plain))
            await _until(lambda: open_vehicle.events.counters["command.512"] == 1)
            await open_vehicle.step(2)
            await asyncio.sleep(0.02)
            frames = raw.received()
            assert frames and all(f[0] == 0xFD and not f[2] & IFLAG_SIGNED for f in frames)
        finally:
            raw.close()
    link = await MavlinkLink.open(LinkConfig(mode="udpin", local_host="127.0.0.1", local_port=0))
    raw = _Raw(link.local_address)
    try:
        vehicle = _codec(None, sys_id=1, comp=1)
        raw.send(bytes(vehicle.heartbeat_encode(2, 12, 129, 0, 4).pack(vehicle)))
        raw.send(bytes(vehicle.setup_signing_encode(1, 191, OTHER_KEY, 1000).pack(vehicle)))
        await _until(lambda: link.stats.rx >= 2)
        assert not link.is_signing
    finally:
        raw.close()
        await link.close()
