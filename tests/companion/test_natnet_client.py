"""Mocap input: the NatNet client against a NatNet server written here from the SDK's
documented layout, and (at the end) the ``motioncapture`` adapter.

The server packs NAT_SERVERINFO, NAT_MODELDEF and NAT_FRAMEOFDATA with ``struct`` for
NatNet 3.1 and 4.1 (with the 4.1 byte counts), including sections the client must skip
(skeletons, assets, labeled markers, force plates, devices), on real UDP sockets.
"""

from __future__ import annotations

import asyncio
import contextlib
import struct
import sys
import threading
import time
from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, cast

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.mocap import natnet_protocol as wire
from companion.mocap.axes import axis_matrix, quaternion_xyzw_to_ned_wxyz
from companion.mocap.frames import MocapFrame
from companion.mocap.motioncapture_adapter import (
    MotionCaptureAdapter,
    MotionCaptureAdapterConfig,
    MotionCaptureUnavailableError,
    import_motioncapture,
)
from companion.mocap.natnet import MocapConnectError, NatNetClient, NatNetClientConfig


def cstr(text: str) -> bytes:
    return text.encode() + b"\0"


def section(version: tuple[int, int], count: int, body: bytes) -> bytes:
    """A count, then from 4.1 on the section's byte count, then its items."""
    out = struct.pack("<i", count)
    if version >= (4, 1):
        out += struct.pack("<i", len(body))
    return out + body


@dataclass
class Body:
    id: int
    pos: tuple[float, float, float]
    q_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    error: float = 0.001
    tracked: bool = True


@dataclass
class Scene:
    bodies: list[Body] = field(default_factory=list)
    marker_sets: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)


def pack_frame(
    version: tuple[int, int], number: int, scene: Scene, timestamp_s: float, params: int = 0
) -> bytes:
    sets = b"".join(
        cstr(name) + struct.pack("<i", len(ms)) + b"".join(struct.pack("<3f", *m) for m in ms)
        for name, ms in scene.marker_sets.items()
    )
    out = struct.pack("<i", number) + section(version, len(scene.marker_sets), sets)
    out += section(version, 1, struct.pack("<3f", 9.0, 9.0, 9.0))  # legacy unlabeled marker
    rbs = b"".join(
        struct.pack("<i3f4ffh", b.id, *b.pos, *b.q_xyzw, b.error, 1 if b.tracked else 0)
        for b in scene.bodies
    )
    out += section(version, len(scene.bodies), rbs)
    bone = struct.pack("<i3f4ffh", 77, 1, 2, 3, 0, 0, 0, 1, 0.0, 1)
    out += section(version, 1, struct.pack("<ii", 5, 2) + bone + bone)  # one skeleton, two bones
    if version >= (4, 1):
        out += section(version, 1, b"\x01" * 30)  # one asset, opaque to the client
    labeled = struct.pack("<i3ffhf", 65537, 0.1, 0.2, 0.3, 0.014, 0, 0.0002)
    out += section(version, 2, labeled * 2)
    channels = (
        struct.pack("<ii", 7, 2) + struct.pack("<i2f", 2, 1.0, 2.0) + struct.pack("<i1f", 1, 3.0)
    )
    out += section(version, 1, channels)  # force plate
    out += section(version, 1, channels)  # device
    out += struct.pack("<II", 0, 0) + struct.pack("<d", timestamp_s)
    out += struct.pack("<QQQ", 1000, 1100, 1200)
    if version >= (4, 1):
        out += struct.pack("<II", 0, 0)  # precision timestamp
    out += struct.pack("<h", params) + struct.pack("<i", 0)
    return wire.encode_message(wire.NAT_FRAMEOFDATA, out)


def pack_server_info(version: tuple[int, int], data_port: int) -> bytes:
    payload = cstr("Motive").ljust(256, b"\0") + bytes((3, 1, 0, 0)) + bytes((*version, 0, 0))
    payload += struct.pack("<QHB4B", 10_000_000, data_port, 0, 239, 255, 42, 99)
    return wire.encode_message(wire.NAT_SERVERINFO, payload)


def pack_model_def(
    version: tuple[int, int], names: dict[int, str], marker_sets: Sequence[str]
) -> bytes:
    items = []
    for name in marker_sets:
        items.append((0, cstr(name) + struct.pack("<i", 2) + cstr("m1") + cstr("m2")))
    for rb_id, name in names.items():
        body = cstr(name) + struct.pack("<ii3f", rb_id, -1, 0, 0, 0) + struct.pack("<i", 2)
        body += struct.pack("<6f", 0, 0, 0, 0.1, 0, 0) + struct.pack("<2i", 0, 0)
        if version >= (4, 0):
            body += cstr("Marker1") + cstr("Marker2")
        items.append((1, body))
    out = struct.pack("<i", len(items))
    for kind, body in items:
        out += struct.pack("<i", kind)
        if version >= (4, 1):
            out += struct.pack("<i", len(body))
        out += body
    return wire.encode_message(wire.NAT_MODELDEF, out)


class FakeMotive(asyncio.DatagramProtocol):
    """Answers NAT_CONNECT and NAT_REQUEST_MODELDEF; the test pushes frames."""

    def __init__(
        self, version: tuple[int, int], names: dict[int, str], marker_sets: Sequence[str] = ()
    ) -> None:
        self.version = version
        self.names = names
        self.marker_sets = marker_sets
        self.transport: asyncio.DatagramTransport | None = None
        self.client: tuple[str, int] | None = None
        self.requests: list[int] = []
        self.answer = True

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        message_id = struct.unpack_from("<H", data)[0]
        self.requests.append(message_id)
        self.client = addr
        if not self.answer or self.transport is None:
            return
        if message_id == wire.NAT_CONNECT:
            assert data[4:8] == b"Ping" and tuple(data[4 + 265 : 4 + 269]) == (4, 1, 0, 0)
            self.transport.sendto(pack_server_info(self.version, 0), addr)
        elif message_id == wire.NAT_REQUEST_MODELDEF:
            self.transport.sendto(pack_model_def(self.version, self.names, self.marker_sets), addr)

    def send(self, data: bytes, addr: tuple[str, int] | None = None) -> None:
        assert self.transport is not None
        target = addr or self.client
        assert target is not None
        self.transport.sendto(data, target)


async def start(
    version: tuple[int, int], names: dict[int, str], marker_sets: Sequence[str] = (), **config: Any
) -> tuple[NatNetClient, FakeMotive]:
    loop = asyncio.get_running_loop()
    server = FakeMotive(version, names, marker_sets)
    transport, _ = await loop.create_datagram_endpoint(lambda: server, local_addr=("127.0.0.1", 0))
    port = transport.get_extra_info("sockname")[1]
    defaults: dict[str, Any] = {
        "server_host": "127.0.0.1",
        "command_port": port,
        "local_host": "127.0.0.1",
        "data_port": 0,
        "connect_timeout_s": 1.0,
        "request_period_s": 0.05,
        "stale_timeout_s": 0.05,
    }
    defaults.update(config)
    client = NatNetClient(NatNetClientConfig(**defaults))
    await client.start()
    return client, server


@pytest.fixture(params=[(3, 1), (4, 1)], ids=["natnet3.1", "natnet4.1"])
async def pair(request: pytest.FixtureRequest) -> AsyncIterator[tuple[NatNetClient, FakeMotive]]:
    client, server = await start(request.param, {1: "drone", 2: "load"})
    yield client, server
    await client.close()
    assert server.transport is not None
    server.transport.close()


async def test_connect_modeldef_and_frames(pair: tuple[NatNetClient, FakeMotive]) -> None:
    client, server = pair
    assert client.server_info is not None and client.server_info.app_name == "Motive"
    assert client.model_defs.rigid_bodies == {1: "drone", 2: "load"}
    half = np.sqrt(0.5)
    scene = Scene(
        [Body(1, (1.0, 2.0, 3.0), (half, 0.0, 0.0, half)), Body(2, (1.0, 0.5, 3.0), tracked=False)]
    )
    seen: list[MocapFrame] = []
    client.on_frame = seen.append
    server.send(pack_frame(server.version, 100, scene, 12.5))  # to the command socket
    frame = await client.next_frame(1.0)
    assert frame.frame_number == 100 and frame.timestamp_s == 12.5 and seen == [frame]
    assert frame.server_latency_s == pytest.approx(
        200 / 10_000_000
    )  # (transmit - mid-exposure) ticks
    assert frame.drone is not None and frame.load is not None
    np.testing.assert_allclose(frame.drone.pos_ned_m, [1.0, 3.0, -2.0], atol=1e-6)  # Y-up -> NED
    np.testing.assert_allclose(frame.drone.q_wxyz, [half, half, 0.0, 0.0], atol=1e-6)
    assert frame.drone.name == "drone" and frame.drone.tracking_valid
    assert frame.drone.mean_error_m == pytest.approx(0.001)
    assert not frame.load.tracking_valid
    # the data socket receives frames too
    server.send(pack_frame(server.version, 101, scene, 12.504), client.data_address)
    frame = await client.next_frame(1.0)
    assert frame.frame_number == 101
    assert client.stats.frames == 2 and client.stats.malformed == 0 and client.stats.gaps == 0


async def test_gaps_and_staleness(pair: tuple[NatNetClient, FakeMotive]) -> None:
    client, server = pair
    scene = Scene([Body(1, (0.0, 1.0, 0.0))])
    for number in (10, 11, 15, 16):
        server.send(pack_frame(server.version, number, scene, number / 250))
        await client.next_frame(1.0)
    assert client.stats.gaps == 1 and client.stats.lost_frames == 3
    server.send(pack_frame(server.version, 2, scene, 0.0))  # a restart: backwards
    await client.next_frame(1.0)
    assert client.stats.gaps == 2 and client.stats.lost_frames == 3
    assert not client.is_stale()
    async with asyncio.timeout(2.0):
        while client.stats.stale == 0:
            await asyncio.sleep(0.01)
    assert client.is_stale() and client.stats.stale == 1
    server.send(pack_frame(server.version, 3, scene, 0.004))
    await client.next_frame(1.0)
    assert not client.is_stale()


async def test_garbage_counted_and_survived(pair: tuple[NatNetClient, FakeMotive]) -> None:
    client, server = pair
    scene = Scene([Body(1, (0.0, 1.0, 0.0))])
    good = pack_frame(server.version, 5, scene, 0.02)
    server.send(b"\x07")  # shorter than a header
    server.send(good[:40])  # truncated frame
    server.send(b"\x07\x00\x10\x00" + b"\xff" * 16)  # a frame with a huge count
    server.send(wire.encode_message(wire.NAT_MODELDEF, b"\xff\xff\xff\x7f"))
    server.send(good)
    frame = await client.next_frame(1.0)
    assert frame.frame_number == 5
    assert client.stats.malformed == 4 and client.stats.frames == 1


async def test_duplicates_and_unhandled_messages_are_counted(
    pair: tuple[NatNetClient, FakeMotive],
) -> None:
    client, server = pair
    scene = Scene([Body(1, (0.0, 1.0, 0.0))])
    first = pack_frame(server.version, 20, scene, 0.08)
    seen: list[MocapFrame] = []
    client.on_frame = seen.append
    server.send(first)
    server.send(first)  # a duplicated datagram: dropped, counted
    server.send(wire.encode_message(99, b"\x01\x02"))  # an id the client does not handle
    server.send(wire.encode_message(wire.NAT_KEEPALIVE))
    server.send(pack_frame(server.version, 21, scene, 0.084))  # same socket: arrives after them
    async with asyncio.timeout(2.0):
        while len(seen) < 2:
            await client.next_frame(1.0)
    assert [f.frame_number for f in seen] == [20, 21]
    stats = client.stats
    assert (stats.frames, stats.duplicates, stats.ignored, stats.malformed) == (2, 1, 2, 0)
    assert stats.gaps == 0


async def test_load_as_marker_set_and_rigid_body_by_id() -> None:
    client, server = await start(
        (4, 1), {3: "quad"}, ["payload"], drone=3, load=None, load_marker_set="payload"
    )
    try:
        scene = Scene(
            [Body(3, (0.0, 1.0, 0.0))],
            {"payload": [(1.0, 0.0, 0.0), (3.0, 0.0, 2.0)], "other": [(5, 5, 5)]},
        )
        server.send(pack_frame((4, 1), 1, scene, 0.0))
        frame = await client.next_frame(1.0)
        assert frame.drone is not None and frame.drone.id == 3 and frame.drone.name == "quad"
        assert frame.load is not None and frame.load.name == "payload" and frame.load.tracking_valid
        np.testing.assert_allclose(frame.load.pos_ned_m, [2.0, 1.0, 0.0], atol=1e-6)
        np.testing.assert_allclose(
            frame.load_markers_ned_m, [[1.0, 0.0, 0.0], [3.0, 2.0, 0.0]], atol=1e-6
        )
    finally:
        await client.close()


async def test_no_server_is_a_clear_error() -> None:
    loop = asyncio.get_running_loop()
    server = FakeMotive((4, 1), {})
    server.answer = False
    transport, _ = await loop.create_datagram_endpoint(lambda: server, local_addr=("127.0.0.1", 0))
    port = transport.get_extra_info("sockname")[1]
    client = NatNetClient(
        NatNetClientConfig(
            server_host="127.0.0.1",
            command_port=port,
            local_host="127.0.0.1",
            data_port=0,
            connect_timeout_s=0.2,
            request_period_s=0.05,
        )
    )
    try:
        with pytest.raises(MocapConnectError, match="no NAT_SERVERINFO"):
            await client.start()
        assert server.requests.count(wire.NAT_CONNECT) >= 2  # retried
    finally:
        transport.close()


async def test_unusable_data_socket_is_a_clear_error() -> None:
    client = NatNetClient(
        NatNetClientConfig(local_host="127.0.0.1", data_port=0, multicast_group="10.0.0.1")
    )  # not a multicast group: the membership fails
    with pytest.raises(MocapConnectError, match="cannot open the NatNet data socket"):
        await client.start()


def test_config_errors() -> None:
    with pytest.raises(ValueError, match="not both"):
        NatNetClientConfig(load="load", load_marker_set="payload")
    with pytest.raises(ValueError, match="proper rotation"):
        NatNetClientConfig(axes=((1, 0, 0), (0, 1, 0), (0, 0, -1)))
    with pytest.raises(ValueError, match="data_port"):
        NatNetClientConfig(data_port=-1)


def test_axis_conversion_keeps_rotation_consistent() -> None:
    """Rotating a body vector in mocap axes then converting equals converting then rotating."""
    r = axis_matrix("y_up")
    rng = np.random.default_rng(3)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    x, y, z, w = q
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    qn = quaternion_xyzw_to_ned_wxyz(r, q)
    w2, x2, y2, z2 = qn
    rot_ned = np.array(
        [
            [1 - 2 * (y2 * y2 + z2 * z2), 2 * (x2 * y2 - z2 * w2), 2 * (x2 * z2 + y2 * w2)],
            [2 * (x2 * y2 + z2 * w2), 1 - 2 * (x2 * x2 + z2 * z2), 2 * (y2 * z2 - x2 * w2)],
            [2 * (x2 * z2 - y2 * w2), 2 * (y2 * z2 + x2 * w2), 1 - 2 * (x2 * x2 + y2 * y2)],
        ]
    )
    np.testing.assert_allclose(rot_ned, r @ rot @ r.T, atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(data=st.binary(max_size=400), version=st.sampled_from([(3, 0), (3, 1), (4, 0), (4, 1)]))
def test_parsers_never_raise_anything_but_parse_errors(
    data: bytes, version: tuple[int, int]
) -> None:
    for parse in (
        lambda: wire.parse_frame(data, version),
        lambda: wire.parse_model_def(data, version),
        lambda: wire.parse_server_info(data),
        lambda: wire.split_message(data),
    ):
        with contextlib.suppress(wire.NatNetParseError):
            parse()


@settings(max_examples=150, deadline=None)
@given(
    version=st.sampled_from([(3, 1), (4, 1)]),
    cut=st.integers(min_value=0, max_value=400),
    flip=st.integers(min_value=0, max_value=400),
    number=st.integers(min_value=0, max_value=2**31 - 1),
)
def test_mutated_frames_parse_or_fail_cleanly(
    version: tuple[int, int], cut: int, flip: int, number: int
) -> None:
    scene = Scene([Body(1, (0.5, 1.0, 1.5))], {"payload": [(1.0, 2.0, 3.0)]})
    packet = bytearray(pack_frame(version, number, scene, 1.0))
    _, payload = wire.split_message(bytes(packet))
    frame = wire.parse_frame(payload, version)
    assert frame.frame_number == number and frame.rigid_bodies[0].pos_m == (0.5, 1.0, 1.5)
    packet[flip % len(packet)] ^= 0xA5
    mutated = bytes(packet[: max(len(packet) - cut, 0)])
    with contextlib.suppress(wire.NatNetParseError):
        wire.parse_frame(wire.split_message(mutated)[1], version)


async def test_models_changed_rereads_model_definitions(
    pair: tuple[NatNetClient, FakeMotive],
) -> None:
    client, server = pair
    scene = Scene([Body(1, (0.0, 1.0, 0.0)), Body(7, (2.0, 1.0, 0.0))])
    server.names = {7: "drone", 2: "load"}  # the drone was re-created in Motive with a new id
    requests = server.requests.count(wire.NAT_REQUEST_MODELDEF)
    server.send(pack_frame(server.version, 1, scene, 0.0, params=0x02))
    first = await client.next_frame(1.0)
    assert first.drone is not None and first.drone.id == 1  # the old map, until MODELDEF answers
    async with asyncio.timeout(2.0):
        while client.model_defs.rigid_bodies.get(7) != "drone":
            await asyncio.sleep(0.01)
    assert server.requests.count(wire.NAT_REQUEST_MODELDEF) == requests + 1
    server.send(pack_frame(server.version, 2, scene, 0.004))
    second = await client.next_frame(1.0)
    assert second.drone is not None and second.drone.id == 7


async def test_multicast_frames() -> None:
    """Frames sent to the multicast group (Motive's default mode) reach the data socket."""
    import socket

    group = "239.255.42.99"
    client, server = await start((4, 1), {1: "drone"}, multicast_group=group)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sender.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
        sender.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        sender.sendto(
            pack_frame((4, 1), 9, Scene([Body(1, (0.0, 1.0, 0.0))]), 0.1),
            (group, client.data_address[1]),
        )
        frame = await client.next_frame(2.0)
        assert frame.frame_number == 9 and frame.drone is not None
    finally:
        sender.close()
        await client.close()
        assert server.transport is not None
        server.transport.close()


# ---------------------------------------------------------------- motioncapture adapter


class FakeMotionCapture:
    """The binding's surface: waitForNextFrame() blocks, rigidBodies maps names to bodies."""

    def __init__(self, period_s: float = 0.004) -> None:
        self.period_s = period_s
        self.rigidBodies: dict[str, Any] = {}
        self.frames = 0
        self.calls_off_main_thread = True

    def waitForNextFrame(self) -> None:  # noqa: N802 (the binding's name)
        self.calls_off_main_thread &= threading.current_thread() is not threading.main_thread()
        time.sleep(self.period_s)
        self.frames += 1
        rot = SimpleNamespace(w=1.0, x=0.0, y=0.0, z=0.0)
        self.rigidBodies = {
            "drone": SimpleNamespace(position=np.array([1.0, 2.0, 3.0]), rotation=rot),
            "load": SimpleNamespace(
                position=np.array([1.0, 2.0, 2.0 - 0.001 * self.frames]), rotation=rot
            ),
        }


async def test_fake_binding_frames_reach_the_loop() -> None:
    fake = FakeMotionCapture()
    module = SimpleNamespace(connect=lambda kind, options: fake)
    seen: list[int] = []
    adapter = MotionCaptureAdapter(
        MotionCaptureAdapterConfig(kind="vicon", options={"hostname": "10.0.0.2"}),
        module=module,
        on_frame=lambda f: seen.append(f.frame_number),
    )
    await adapter.start()
    try:
        first = await adapter.next_frame(2.0)
        second = await adapter.next_frame(2.0)
    finally:
        await adapter.close()
    assert second.frame_number == first.frame_number + 1 and seen[:2] == [
        first.frame_number,
        second.frame_number,
    ]
    assert first.drone is not None and first.load is not None
    np.testing.assert_allclose(first.drone.pos_ned_m, [1.0, -2.0, -3.0])  # Z-up -> NED
    np.testing.assert_allclose(first.drone.q_wxyz, [1.0, 0.0, 0.0, 0.0])
    assert fake.calls_off_main_thread and adapter.stats.malformed == 0


async def test_missing_package_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "motioncapture", None)  # import fails
    with pytest.raises(MotionCaptureUnavailableError, match="pip install motioncapture"):
        import_motioncapture()
    adapter = MotionCaptureAdapter(MotionCaptureAdapterConfig(kind="qualisys"))
    with pytest.raises(MotionCaptureUnavailableError):
        await adapter.start()


def test_adapter_config_errors() -> None:
    with pytest.raises(ValueError, match=r"mocap\.kind"):
        MotionCaptureAdapterConfig(kind="kinect")
    with pytest.raises(ValueError, match="stale_timeout_s"):
        MotionCaptureAdapterConfig(kind="vrpn", stale_timeout_s=0.0)


async def test_real_package_mock_source() -> None:
    pytest.importorskip("motioncapture")
    adapter = MotionCaptureAdapter(
        MotionCaptureAdapterConfig(
            kind="mock",
            axes="ned",
            stale_timeout_s=0.2,
            options={
                "rigid_bodies": "drone(1.0,2.0,-3.0,1,0,0,0);load(1.0,2.0,-2.0,1,0,0,0)",
                "frequency": 200,
            },
        )
    )
    await adapter.start()
    try:
        frame = await adapter.next_frame(2.0)
    finally:
        await adapter.close()
    assert frame.drone is not None and frame.load is not None
    np.testing.assert_allclose(frame.drone.pos_ned_m, [1.0, 2.0, -3.0], atol=1e-6)
    np.testing.assert_allclose(
        frame.load.pos_ned_m - frame.drone.pos_ned_m, [0.0, 0.0, 1.0], atol=1e-6
    )


# ---------------------------------------------------------------- against sitl_mock (an independent peer)


@pytest.mark.parametrize("natnet_version", [(3, 1), (4, 1)], ids=["natnet3.1", "natnet4.1"])
async def test_frames_from_sitl_mock_match_its_ground_truth(
    natnet_version: tuple[int, int],
) -> None:
    """The mock's NatNet emitter (written independently) decodes to its own NED ground truth."""
    vehicle_mod = pytest.importorskip("sitl_mock.vehicle")
    from dataclasses import replace

    from sitl_mock.clock import ClockConfig, ClockMode
    from sitl_mock.mavlink_io import MavlinkConfig
    from sitl_mock.mocap_link import MocapLinkConfig

    base = vehicle_mod.VehicleOptions().vehicle
    vehicle_cfg = replace(
        base,
        mocap=replace(base.mocap, natnet_version=(*natnet_version, 0, 0)),
        physics=replace(
            base.physics,
            initial_drone_pos_ned_m=(-1.2, -0.7, -1.5),
            initial_yaw_rad=0.6,
            initial_load_hanging=True,
        ),
    )
    options = vehicle_mod.VehicleOptions(
        vehicle=vehicle_cfg,
        mavlink=MavlinkConfig(bind_port=0, target_port=None),
        mocap=MocapLinkConfig(command_port=0, data_port_target=None),
        clock=ClockConfig(mode=ClockMode.STEPPED),
    )
    async with vehicle_mod.MockVehicle.start(options) as v:
        host, port = v.natnet_command_address
        client = NatNetClient(
            NatNetClientConfig(
                server_host=host,
                command_port=port,
                local_host="127.0.0.1",
                data_port=0,
                stale_timeout_s=5.0,
            )
        )
        await client.start()
        try:
            assert client.version == natnet_version
            assert set(client.model_defs.rigid_bodies.values()) >= {"drone", "load"}
            frames = []
            for _ in range(5):
                waiter = asyncio.ensure_future(client.next_frame(2.0))
                await v.step(1)
                frames.append(await waiter)
            truth = v.ground_truth
        finally:
            await client.close()
    last = frames[-1]
    assert last.drone is not None and last.load is not None and last.drone.tracking_valid
    np.testing.assert_allclose(last.drone.pos_ned_m, truth.drone_pos_ned_m, atol=0.01)
    np.testing.assert_allclose(last.load.pos_ned_m, truth.load_pos_ned_m, atol=0.01)
    assert abs(float(np.dot(last.drone.q_wxyz, truth.drone_q_wxyz))) > 0.999  # same attitude
    assert [f.frame_number for f in frames] == sorted(f.frame_number for f in frames)
