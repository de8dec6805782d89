"""The NatNet emitter, read back by an independent parser written here from the SDK's layout.

The parser below follows the NatNet SDK documentation (PacketClient.cpp's
unpack order, the 4.1 byte counts) and shares no code with
``sitl_mock.natnet``: a layout mistake on either side breaks the round trip.
"""

from __future__ import annotations

import asyncio
import json
import math
import socket
import struct
import sys
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl_mock.geometry import q_from_euler
from sitl_mock.natnet import (
    CLOCK_FREQUENCY_HZ,
    FrameSource,
    MarkerSample,
    MocapFrame,
    NatNetServer,
    Pose,
    RigidBodySample,
    encode_frame,
    poses_from_state,
)
from sitl_mock.physics import PhysicsState, hover_state
from sitl_mock.vehicle_config import VehicleConfig

# --------------------------------------------------------------------------- independent parser


class Reader:
    """Little-endian cursor over a packet."""

    def __init__(self, data: bytes, offset: int = 0) -> None:
        self.data, self.pos = data, offset

    def take(self, fmt: str) -> tuple[Any, ...]:
        vals = struct.unpack_from("<" + fmt, self.data, self.pos)
        self.pos += struct.calcsize("<" + fmt)
        return vals

    def one(self, fmt: str) -> Any:
        return self.take(fmt)[0]

    def cstr(self) -> str:
        end = self.data.index(b"\0", self.pos)
        s = self.data[self.pos : end].decode("utf-8")
        self.pos = end + 1
        return s


def parse_header(data: bytes) -> tuple[int, int]:
    msg, n = struct.unpack_from("<HH", data, 0)
    assert n == len(data) - 4, "payload size field disagrees with the datagram"
    return msg, n


@dataclass
class ParsedBody:
    body_id: int
    pos: tuple[float, float, float]
    q_xyzw: tuple[float, float, float, float]
    error: float
    valid: bool


def parse_frame(data: bytes, major: int, minor: int) -> dict[str, Any]:
    """NAT_FRAMEOFDATA for bitstream major.minor (3.0 .. 4.1)."""
    msg, _ = parse_header(data)
    assert msg == 7
    v41 = (major, minor) >= (4, 1)
    r = Reader(data, 4)

    def count() -> tuple[int, int]:
        n = r.one("i")
        size = r.one("i") if v41 else -1
        return n, size

    out: dict[str, Any] = {"frame": r.one("i")}
    n, size = count()
    start = r.pos
    sets = []
    for _ in range(n):
        name = r.cstr()
        k = r.one("i")
        sets.append((name, [r.take("fff") for _ in range(k)]))
    assert size in (-1, r.pos - start)
    out["marker_sets"] = sets
    n, size = count()
    r.pos += 12 * n  # legacy other markers
    n, size = count()
    start = r.pos
    bodies = []
    for _ in range(n):
        bid = r.one("i")
        pos = r.take("fff")
        q = r.take("ffff")
        err = r.one("f")
        params = r.one("h")
        bodies.append(ParsedBody(bid, pos, q, err, bool(params & 0x01)))
    assert size in (-1, r.pos - start)
    out["bodies"] = bodies
    n, size = count()
    assert n == 0  # skeletons
    if v41:
        n, size = count()  # assets
        assert n == 0 and size == 0
    n, size = count()
    start = r.pos
    markers = []
    for _ in range(n):
        mid = r.one("i")
        pos = r.take("fff")
        msize = r.one("f")
        params = r.one("h")
        resid = r.one("f")
        markers.append((mid >> 16, mid & 0xFFFF, pos, msize, params, resid))
    assert size in (-1, r.pos - start)
    out["markers"] = markers
    for _ in range(2):  # force plates, devices
        n, size = count()
        assert n == 0
    out["timecode"] = r.take("II")
    out["timestamp"] = r.one("d")
    out["mid_exposure"], out["received"], out["transmit"] = r.take("QQQ")
    if v41:
        out["precision"] = r.take("II")
    out["params"] = r.one("h")
    assert r.one("i") == 0  # end of data
    assert r.pos == len(data), "trailing bytes"
    return out


def parse_server_info(data: bytes) -> dict[str, Any]:
    msg, _ = parse_header(data)
    assert msg == 1
    r = Reader(data, 4)
    name = r.take("256s")[0].split(b"\0")[0].decode()
    app = r.take("4B")
    nn = r.take("4B")
    freq = r.one("Q")
    port = r.one("H")
    multicast = r.one("?")
    group = r.take("4B")
    return {"name": name, "app": app, "natnet": nn, "freq": freq, "data_port": port, "multicast": multicast, "group": group}


def parse_model_def(data: bytes, major: int, minor: int) -> dict[str, Any]:
    msg, _ = parse_header(data)
    assert msg == 5
    r = Reader(data, 4)
    bodies: dict[str, Any] = {}
    sets: dict[str, list[str]] = {}
    for _ in range(r.one("i")):
        kind = r.one("i")
        size = r.one("i") if (major, minor) >= (4, 1) else -1
        start = r.pos
        if kind == 0:
            name = r.cstr()
            sets[name] = [r.cstr() for _ in range(r.one("i"))]
        elif kind == 1:
            name = r.cstr()
            bid, parent = r.take("ii")
            offset = r.take("fff")
            k = r.one("i")
            positions = [r.take("fff") for _ in range(k)]
            labels = [r.one("i") for _ in range(k)]
            names = [r.cstr() for _ in range(k)] if major >= 4 else []
            bodies[name] = {"id": bid, "parent": parent, "offset": offset, "markers": positions, "labels": labels, "names": names}
        else:
            raise AssertionError(f"unexpected description type {kind}")
        assert size in (-1, r.pos - start)
    assert r.pos == len(data)
    return {"bodies": bodies, "sets": sets}


# --------------------------------------------------------------------------- helpers


def _rotate_xyzw(q: tuple[float, ...], v: tuple[float, ...]) -> np.ndarray:
    x, y, z, w = q
    u = np.array([x, y, z])
    vv = np.array(v)
    t = 2.0 * np.cross(u, vv)
    return vv + w * t + np.cross(u, t)


def _quiet(cfg: VehicleConfig, **mocap: Any) -> VehicleConfig:
    quiet: dict[str, Any] = {"noise_pos_m": 0.0, "noise_att_rad": 0.0, "latency_s": 0.0}
    return replace(cfg, mocap=replace(cfg.mocap, **{**quiet, **mocap}))


def _source(cfg: VehicleConfig, seed: int = 0) -> FrameSource:
    return FrameSource(cfg.mocap, cfg.load.marker_offsets_frd_m, np.random.default_rng(seed))


DRONE = Pose((1.0, 2.0, -3.0), q_from_euler(0.0, 0.0, math.pi / 2))
LOAD = Pose((1.1, 2.0, -2.5), q_from_euler(0.0, 0.0, 0.0))

# --------------------------------------------------------------------------- encoder / parser


@pytest.mark.parametrize("version", [(3, 0), (3, 1), (4, 0), (4, 1)])
def test_frame_axes_and_layout(version: tuple[int, int]) -> None:
    cfg = _quiet(VehicleConfig.default())
    frame = _source(cfg).frame(42, 1.5, DRONE, LOAD)
    assert frame is not None
    parsed = parse_frame(encode_frame(frame, version), *version)
    assert parsed["frame"] == 42
    drone, load = parsed["bodies"]
    assert (drone.body_id, load.body_id) == (1, 2)
    # Y-up: x = north, y = up = -down, z = east
    np.testing.assert_allclose(drone.pos, (1.0, 3.0, 2.0), atol=1e-6)
    np.testing.assert_allclose(load.pos, (1.1, 2.5, 2.0), atol=1e-6)
    # yaw +90 deg about NED down is a rotation about OptiTrack's -Y
    s = math.sqrt(0.5)
    np.testing.assert_allclose(drone.q_xyzw, (0.0, -s, 0.0, s), atol=1e-6)
    assert drone.valid and load.valid
    assert parsed["timestamp"] == 1.5
    assert parsed["transmit"] == round(1.5 * CLOCK_FREQUENCY_HZ)
    assert [n for n, _ in parsed["marker_sets"]] == ["drone", "load"]
    load_markers = [m for m in parsed["markers"] if m[0] == 2]
    assert [m[1] for m in load_markers] == [1, 2, 3]  # the payload's three markers


def test_markers_agree_with_the_model_definitions() -> None:
    """What a NatNet client does: body pose (frame) x marker offsets (model def) = marker positions."""
    cfg = _quiet(VehicleConfig.default())
    src = _source(cfg)
    from sitl_mock.natnet import encode_model_def

    model = parse_model_def(encode_model_def(src.descriptions, (4, 1)), 4, 1)
    assert model["bodies"]["drone"]["id"] == 1 and model["bodies"]["load"]["id"] == 2
    assert len(model["bodies"]["load"]["markers"]) == 3
    assert model["bodies"]["load"]["names"] == ["Marker1", "Marker2", "Marker3"]
    assert model["sets"]["load"] == ["Marker1", "Marker2", "Marker3"]
    tilted = Pose((0.5, -0.2, -1.0), q_from_euler(0.2, -0.1, 0.7))
    frame = src.frame(1, 0.0, tilted, LOAD)
    assert frame is not None
    parsed = parse_frame(encode_frame(frame), 4, 1)
    body = parsed["bodies"][0]
    for (_, member, pos, _, _, _), offset in zip(
        [m for m in parsed["markers"] if m[0] == 1], model["bodies"]["drone"]["markers"], strict=True
    ):
        expected = np.array(body.pos) + _rotate_xyzw(body.q_xyzw, offset)
        np.testing.assert_allclose(pos, expected, atol=1e-5)
        assert member >= 1


_f32 = st.floats(-100.0, 100.0, allow_nan=False, width=32)
_vec = st.tuples(_f32, _f32, _f32)


@st.composite
def _frames(draw: st.DrawFn) -> MocapFrame:
    bodies = draw(
        st.lists(
            st.builds(
                RigidBodySample,
                body_id=st.integers(0, 2**31 - 1),
                pos_m=_vec,
                q_xyzw=st.tuples(_f32, _f32, _f32, _f32),
                mean_error_m=st.floats(0.0, 1.0, width=32),
                tracking_valid=st.booleans(),
            ),
            max_size=5,
        )
    )
    markers = draw(
        st.lists(
            st.builds(
                MarkerSample,
                marker_id=st.integers(0, 2**31 - 1),
                pos_m=_vec,
                size_m=st.floats(0.0, 0.125, width=32),
                params=st.integers(0, 0x3F),
                residual_m=st.floats(0.0, 0.0078125, width=32),
            ),
            max_size=12,
        )
    )
    names = st.text(st.characters(min_codepoint=33, max_codepoint=126), min_size=1, max_size=12)
    sets = draw(st.lists(st.tuples(names, st.lists(_vec, max_size=4).map(tuple)), max_size=3))
    t = draw(st.floats(0.0, 1e5))
    return MocapFrame(
        frame_number=draw(st.integers(0, 2**31 - 1)),
        marker_sets=tuple(sets),
        rigid_bodies=tuple(bodies),
        labeled_markers=tuple(markers),
        timestamp_s=t,
        mid_exposure_ticks=draw(st.integers(0, 2**63)),
        data_received_ticks=draw(st.integers(0, 2**63)),
        transmit_ticks=draw(st.integers(0, 2**63)),
    )


@settings(max_examples=150, deadline=None)
@given(frame=_frames(), version=st.sampled_from([(3, 0), (4, 0), (4, 1)]))
def test_round_trip_through_the_independent_parser(frame: MocapFrame, version: tuple[int, int]) -> None:
    parsed = parse_frame(encode_frame(frame, version), *version)
    assert parsed["frame"] == frame.frame_number
    assert [(b.body_id, b.pos, b.q_xyzw, b.error, b.valid) for b in parsed["bodies"]] == [
        (b.body_id, b.pos_m, b.q_xyzw, b.mean_error_m, b.tracking_valid) for b in frame.rigid_bodies
    ]
    assert [(m[0] << 16 | m[1], m[2], m[3], m[4], m[5]) for m in parsed["markers"]] == [
        (m.marker_id, m.pos_m, m.size_m, m.params, m.residual_m) for m in frame.labeled_markers
    ]
    assert [(n, [tuple(p) for p in pts]) for n, pts in parsed["marker_sets"]] == [
        (n, list(pts)) for n, pts in frame.marker_sets
    ]
    assert parsed["timestamp"] == frame.timestamp_s
    assert (parsed["mid_exposure"], parsed["received"], parsed["transmit"]) == (
        frame.mid_exposure_ticks,
        frame.data_received_ticks,
        frame.transmit_ticks,
    )


# --------------------------------------------------------------------------- imperfections


def _positions(src: FrameSource, n: int) -> tuple[list[MocapFrame | None], np.ndarray]:
    frames = [src.frame(k, k / 250.0, DRONE, LOAD) for k in range(n)]
    pos = np.array([f.rigid_bodies[0].pos_m for f in frames if f is not None and f.rigid_bodies])
    return frames, pos


def test_noise_has_the_configured_spread_and_is_seeded() -> None:
    cfg = VehicleConfig.default()  # 0.5 mm
    _, pos = _positions(_source(cfg, seed=3), 4000)
    std = pos.std(axis=0)
    np.testing.assert_allclose(std, 0.0005, rtol=0.1)
    np.testing.assert_allclose(pos.mean(axis=0), (1.0, 3.0, 2.0), atol=1e-4)
    _, again = _positions(_source(cfg, seed=3), 200)
    np.testing.assert_array_equal(again, pos[:200])


def test_latency_delays_the_pose_and_shows_in_the_timestamps() -> None:
    cfg = _quiet(VehicleConfig.default(), latency_s=0.012)
    src = _source(cfg)
    frames = [src.frame(k, k * 0.004, Pose((k * 0.01, 0.0, -1.0), DRONE.q_wxyz), LOAD) for k in range(20)]
    last = frames[-1]
    assert last is not None
    assert last.rigid_bodies[0].pos_m[0] == pytest.approx(0.16, abs=1e-9)  # frame 16's pose at frame 19
    assert last.transmit_ticks - last.mid_exposure_ticks == round(0.012 * CLOCK_FREQUENCY_HZ)


def test_after_a_drop_the_frame_shows_the_current_pose() -> None:
    """A dropped tracker sends nothing but goes on tracking (the vehicle records every frame's
    state): the first frame after the drop samples the pose ``latency_s`` before it, not the
    last one before the drop, and the drop holds no more history than the latency needs."""
    cfg = _quiet(VehicleConfig.default(), latency_s=0.008)
    src = _source(cfg)
    state = hover_state(cfg, (0.0, 0.0, -1.0))

    def at(k: int) -> PhysicsState:
        return state._replace(drone_pos_ned_m=np.array([k * 0.01, 0.0, -1.0]))

    for k in range(10):
        src.packet_from_state(k, k * 0.004, at(k))
    for k in range(10, 510):  # a 2 s drop: states recorded, no frame built
        src.record_state(k * 0.004, at(k))
    assert len(src._history) <= 3
    frame = src.frame(510, 510 * 0.004, *poses_from_state(at(510)))
    assert frame is not None
    assert frame.timestamp_s == pytest.approx(508 * 0.004, abs=1e-12)
    assert frame.rigid_bodies[0].pos_m[0] == pytest.approx(5.08, abs=1e-9)  # frame 508's pose


def test_dropouts_lost_frames_and_freezing() -> None:
    base = _quiet(VehicleConfig.default())
    src = _source(_quiet(base, dropout_probability=1.0, dropout_duration_s=0.1))
    f = src.frame(0, 0.0, DRONE, LOAD)
    assert f is not None
    assert [b.tracking_valid for b in f.rigid_bodies] == [False, False]
    assert f.labeled_markers == ()
    omit = _source(_quiet(base, dropout_probability=1.0, dropout_omits_body=True)).frame(0, 0.0, DRONE, LOAD)
    assert omit is not None and omit.rigid_bodies == ()

    frames, _ = _positions(_source(_quiet(base, lost_frame_probability=0.3), seed=1), 1000)
    lost = sum(f is None for f in frames)
    assert 240 < lost < 360
    numbers = [f.frame_number for f in frames if f is not None]
    assert numbers == sorted(numbers) and len(numbers) == 1000 - lost

    frozen = _source(replace(base, mocap=replace(VehicleConfig.default().mocap, frozen=True)))
    a = frozen.frame(0, 0.0, DRONE, LOAD)
    b = frozen.frame(1, 0.004, Pose((9.0, 9.0, -9.0), DRONE.q_wxyz), LOAD)
    assert a is not None and b is not None
    assert a.rigid_bodies == b.rigid_bodies and b.frame_number == 1


# --------------------------------------------------------------------------- server on loopback


class _Client(asyncio.DatagramProtocol):
    def __init__(self) -> None:
        self.queue: asyncio.Queue[bytes] = asyncio.Queue()

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.queue.put_nowait(data)


async def _endpoint() -> tuple[asyncio.DatagramTransport, _Client]:
    loop = asyncio.get_running_loop()
    transport, proto = await loop.create_datagram_endpoint(_Client, local_addr=("127.0.0.1", 0))
    return transport, proto


async def _recv(client: _Client) -> bytes:
    async with asyncio.timeout(2.0):
        return await client.queue.get()


async def test_server_connect_modeldef_and_frames_on_the_connecting_socket() -> None:
    cfg = VehicleConfig.default()
    server = NatNetServer(cfg, np.random.default_rng(0))
    await server.start("127.0.0.1", 0, None)
    transport, client = await _endpoint()
    try:
        assert server.data_address is None
        transport.sendto(struct.pack("<HH", 0, 0), server.command_address)  # NAT_CONNECT
        info = parse_server_info(await _recv(client))
        assert info["name"] == "Motive"
        assert info["natnet"] == (4, 1, 0, 0)
        assert info["freq"] == CLOCK_FREQUENCY_HZ
        assert info["multicast"] is False
        transport.sendto(struct.pack("<HH", 4, 0), server.command_address)  # NAT_REQUEST_MODELDEF
        model = parse_model_def(await _recv(client), 4, 1)
        assert set(model["bodies"]) == {"drone", "load"}
        assert len(model["bodies"]["load"]["markers"]) == 3
        state = hover_state(cfg, (0.5, -0.5, -1.2))
        assert server.send_frame(7, 0.028, state)
        frame = parse_frame(await _recv(client), 4, 1)
        assert frame["frame"] == 7
        drone, load = frame["bodies"]
        np.testing.assert_allclose(drone.pos, (0.5, 1.2, -0.5), atol=0.003)
        np.testing.assert_allclose(load.pos, (0.5, 0.7, -0.5), atol=0.003)
        transport.sendto(struct.pack("<HH", 10, 0), server.command_address)  # NAT_KEEPALIVE: no reply
        transport.sendto(struct.pack("<HH", 55, 0), server.command_address)  # unknown
        unrecognized = await _recv(client)
        assert struct.unpack_from("<HH", unrecognized) == (100, 0)
    finally:
        transport.close()
        server.close()


async def test_server_unicasts_to_a_given_data_port_and_survives_garbage() -> None:
    cfg = VehicleConfig.default()
    server = NatNetServer(cfg, np.random.default_rng(0))
    data_transport, data_client = await _endpoint()
    cmd_transport, cmd_client = await _endpoint()
    try:
        port = data_transport.get_extra_info("sockname")[1]
        await server.start("127.0.0.1", 0, port)
        assert server.data_address == ("127.0.0.1", port)
        cmd_transport.sendto(b"\x00", server.command_address)
        cmd_transport.sendto(struct.pack("<HH", 0, 500) + b"xx", server.command_address)
        cmd_transport.sendto(struct.pack("<HH", 0, 0), server.command_address)
        info = parse_server_info(await _recv(cmd_client))
        assert info["data_port"] == port
        assert server.stats.bad_packets == 2
        drone = Pose((0.0, 0.0, -1.0), (1.0, 0.0, 0.0, 0.0))
        load = Pose((0.0, 0.0, -0.5), (1.0, 0.0, 0.0, 0.0))
        for k in range(5):
            server.send_frame(k, k * 0.004, drone, load)
        got = [parse_frame(await _recv(data_client), 4, 1)["frame"] for _ in range(5)]
        assert got == [0, 1, 2, 3, 4]
        assert server.stats.frames_sent == 5
    finally:
        cmd_transport.close()
        data_transport.close()
        server.close()


# --------------------------------------------------------------------------- a standard client

_MOTIONCAPTURE_CLIENT = """
import json, sys
import motioncapture
mc = motioncapture.connect("optitrack", {"hostname": "127.0.0.1", "port_command": sys.argv[1]})
for _ in range(3):
    mc.waitForNextFrame()
bodies = {
    name: [[float(v) for v in rb.position], [float(rb.rotation.w), float(rb.rotation.x), float(rb.rotation.y), float(rb.rotation.z)]]
    for name, rb in mc.rigidBodies.items()
}
print("RESULT " + json.dumps(bodies), flush=True)
"""


async def test_motioncapture_packages_optitrack_client_reads_the_stream() -> None:
    """libmotioncapture (the ``motioncapture`` package, Crazyswarm2's) connects and reads both bodies.

    Its calls block while holding the GIL, so the client runs in a subprocess,
    bounded by a timeout. It binds the data port announced in NAT_SERVERINFO
    (unicast), so the server is given a free port as its data target.
    """
    pytest.importorskip("motioncapture")
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    data_port = probe.getsockname()[1]
    probe.close()
    cfg = VehicleConfig.default()
    server = NatNetServer(cfg, np.random.default_rng(0))
    await server.start("127.0.0.1", 0, data_port)
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-c", _MOTIONCAPTURE_CLIENT, str(server.command_address[1]),
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
    )
    drone = Pose((1.0, 2.0, -3.0), (1.0, 0.0, 0.0, 0.0))
    load = Pose((1.0, 2.0, -2.5), (1.0, 0.0, 0.0, 0.0))

    async def stream() -> None:
        for k in range(5000):  # at most 20 s of frames
            server.send_frame(k, k * 0.004, drone, load)
            await asyncio.sleep(0.004)

    feeder = asyncio.create_task(stream())
    try:
        async with asyncio.timeout(20.0):
            out, err = await proc.communicate()
    finally:
        feeder.cancel()
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
        server.close()
    lines = [ln for ln in out.decode().splitlines() if ln.startswith("RESULT ")]
    assert lines, f"motioncapture client failed: {err.decode()[-800:]}"
    bodies = json.loads(lines[-1][len("RESULT ") :])
    assert set(bodies) == {"drone", "load"}
    np.testing.assert_allclose(bodies["drone"][0], (1.0, 3.0, 2.0), atol=0.003)  # Y-up
    np.testing.assert_allclose(bodies["load"][0], (1.0, 2.5, 2.0), atol=0.003)
    assert abs(bodies["drone"][1][0]) == pytest.approx(1.0, abs=1e-3)
