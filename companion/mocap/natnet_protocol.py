"""NatNet wire format, written from the layout the NatNet SDK's PacketClient documents.

Every message starts with ``uint16 message id, uint16 payload bytes`` (little-endian).
NAT_SERVERINFO's payload is the server's name (256 bytes), its version and NatNet
version (4 bytes each), the high-resolution clock frequency (uint64), the data port
(uint16), a multicast flag (uint8) and the multicast group (4 bytes). NAT_FRAMEOFDATA
is the frame number, then sections each introduced by an int32 count, and from NatNet
4.1 on an int32 byte count after it: marker sets (name, markers), legacy unlabeled
markers, rigid bodies (id, position, quaternion xyzw, mean error, int16 params with
bit 0 "tracking valid"), skeletons, assets (4.1+), labeled markers, force plates,
devices; then the timecode, a float64 timestamp and (3.0+) three uint64 high-resolution
stamps. NAT_MODELDEF lists datasets (int32 type, 4.1+: int32 byte count) of which the
client keeps marker-set and rigid-body names.

Every parser here raises :class:`NatNetParseError` on malformed input (never another
exception), checks every count against the bytes left, and never allocates from a
count it has not bounded.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_UNRECOGNIZED_REQUEST = 100

DATASET_MARKERSET = 0
DATASET_RIGIDBODY = 1
DATASET_SKELETON = 2

_U16 = struct.Struct("<H")
_I32 = struct.Struct("<i")
_I32_PAIR = struct.Struct("<ii")
_F64 = struct.Struct("<d")
_U64 = struct.Struct("<Q")
_RIGID_BODY = struct.Struct("<i3f4ffh")
_HEADER = struct.Struct("<HH")

Version = tuple[int, int]


class NatNetParseError(ValueError):
    """A NatNet packet did not match the layout for its version."""


@dataclass(frozen=True, slots=True)
class ServerInfo:
    app_name: str
    app_version: tuple[int, int, int, int]
    natnet_version: tuple[int, int, int, int]
    clock_frequency_hz: int
    data_port: int
    is_multicast: bool
    multicast_group: str

    @property
    def version(self) -> Version:
        return self.natnet_version[0], self.natnet_version[1]


@dataclass(frozen=True, slots=True)
class ModelDefs:
    """Names from NAT_MODELDEF: rigid-body id -> name, and the marker-set names."""

    rigid_bodies: dict[int, str] = field(default_factory=dict)
    marker_sets: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class RawRigidBody:
    """A rigid body as on the wire (mocap axes, quaternion x, y, z, w)."""

    id: int
    pos_m: tuple[float, float, float]
    q_xyzw: tuple[float, float, float, float]
    mean_error_m: float
    tracking_valid: bool


@dataclass(frozen=True, slots=True)
class RawFrame:
    frame_number: int
    marker_sets: dict[str, NDArray[np.float64]]
    rigid_bodies: tuple[RawRigidBody, ...]
    timestamp_s: float
    mid_exposure_ticks: int = 0
    transmit_ticks: int = 0
    models_changed: bool = False
    """Frame params bit 1: Motive's tracked-model list changed (re-read NAT_MODELDEF)."""


def at_least(version: Version, major: int, minor: int) -> bool:
    return version >= (major, minor)


def encode_message(message_id: int, payload: bytes = b"") -> bytes:
    """A NatNet message: id, payload size, payload."""
    return _HEADER.pack(message_id, len(payload)) + payload


def encode_connect(requested: tuple[int, int, int, int] = (4, 1, 0, 0)) -> bytes:
    """NAT_CONNECT as the SDK sends it: "Ping", padding, the requested NatNet version at byte 265."""
    payload = b"Ping".ljust(265, b"\0") + bytes(requested) + b"\0\0"
    return encode_message(NAT_CONNECT, payload)


def split_message(datagram: bytes) -> tuple[int, memoryview]:
    """The message id and its payload (the declared size, capped at what arrived)."""
    if len(datagram) < _HEADER.size:
        raise NatNetParseError(f"packet of {len(datagram)} bytes is shorter than a NatNet header")
    message_id, size = _HEADER.unpack_from(datagram, 0)
    payload = memoryview(datagram)[_HEADER.size :]
    if size > len(payload) and message_id != NAT_FRAMEOFDATA:
        raise NatNetParseError(
            f"message {message_id} declares {size} bytes, {len(payload)} arrived"
        )
    if size <= len(payload):
        payload = payload[:size]
    return message_id, payload


class _Reader:
    __slots__ = ("buf", "pos", "size")

    def __init__(self, buf: memoryview | bytes) -> None:
        self.buf = memoryview(buf)
        self.pos = 0
        self.size = len(self.buf)

    def left(self) -> int:
        return self.size - self.pos

    def take(self, fmt: struct.Struct) -> tuple[Any, ...]:
        try:
            out = fmt.unpack_from(self.buf, self.pos)
        except struct.error:
            raise NatNetParseError(
                f"truncated at byte {self.pos}: need {fmt.size}, have {self.left()}"
            ) from None
        self.pos += fmt.size
        return out

    def i32(self) -> int:
        pos = self.pos
        if pos + 4 > self.size:
            raise NatNetParseError(f"truncated at byte {pos}: need 4, have {self.size - pos}")
        self.pos = pos + 4
        return int(_I32.unpack_from(self.buf, pos)[0])

    def skip(self, n: int) -> None:
        if n < 0 or n > self.size - self.pos:
            raise NatNetParseError(f"cannot skip {n} bytes at {self.pos} ({self.left()} left)")
        self.pos += n

    def count(self, min_item_bytes: int, what: str) -> int:
        n = self.i32()
        if n < 0 or n * (min_item_bytes or 1) > self.size - self.pos:
            raise NatNetParseError(f"{what} count {n} does not fit the {self.left()} bytes left")
        return n

    def cstring(self, limit: int = 256) -> str:
        view = self.buf[self.pos : self.pos + limit + 1]
        end = bytes(view).find(b"\0")
        if end < 0:
            raise NatNetParseError(f"unterminated string at byte {self.pos}")
        raw = bytes(view[:end])
        self.pos += end + 1
        return raw.decode("utf-8", errors="replace")


def parse_server_info(payload: memoryview | bytes) -> ServerInfo:
    """NAT_SERVERINFO (sSender_Server); fields after the NatNet version default when absent."""
    r = _Reader(payload)
    if r.left() < 264:
        raise NatNetParseError(f"NAT_SERVERINFO needs at least 264 bytes, got {r.left()}")
    name = bytes(r.buf[:256]).split(b"\0", 1)[0].decode("utf-8", errors="replace")
    r.skip(256)
    a, n = bytes(r.buf[256:260]), bytes(r.buf[260:264])
    app = (a[0], a[1], a[2], a[3])
    natnet = (n[0], n[1], n[2], n[3])
    r.skip(8)
    clock_hz, data_port, multicast, group = 0, 0, False, ""
    if r.left() >= 8 + 2 + 1 + 4:
        clock_hz = int(r.take(_U64)[0])
        data_port = int(r.take(_U16)[0])
        multicast = bool(r.buf[r.pos])
        group = ".".join(str(b) for b in bytes(r.buf[r.pos + 1 : r.pos + 5]))
    return ServerInfo(name, app, natnet, clock_hz, data_port, multicast, group)


def _skip_rigid_body_description(r: _Reader, version: Version) -> tuple[int, str]:
    name = r.cstring() if version[0] >= 2 or version[0] == 0 else ""
    rb_id = r.i32()
    r.skip(4 + 12)  # parent id, offset
    if version[0] >= 3 or version[0] == 0:
        n = r.count(16, "rigid-body marker")
        r.skip(16 * n)  # positions, active labels
        if version[0] >= 4 or version[0] == 0:
            for _ in range(n):
                r.cstring()
    return rb_id, name


def parse_model_def(payload: memoryview | bytes, version: Version) -> ModelDefs:
    """Rigid-body ids/names and marker-set names from NAT_MODELDEF.

    Before 4.1 the datasets carry no byte count: parsing stops (keeping what it has)
    at the first type other than marker set, rigid body or skeleton.
    """
    r = _Reader(payload)
    n = r.count(4, "dataset")
    bodies: dict[int, str] = {}
    sets: list[str] = []
    sized = at_least(version, 4, 1)
    for _ in range(n):
        kind = r.i32()
        end = None
        if sized:
            size = r.i32()
            if size < 0 or size > r.left():
                raise NatNetParseError(
                    f"dataset size {size} does not fit the {r.left()} bytes left"
                )
            end = r.pos + size
        if kind == DATASET_MARKERSET:
            sets.append(r.cstring())
            for _ in range(r.count(1, "marker name")):
                r.cstring()
        elif kind == DATASET_RIGIDBODY:
            rb_id, name = _skip_rigid_body_description(r, version)
            bodies[rb_id] = name
        elif kind == DATASET_SKELETON and not sized:
            r.cstring()
            r.skip(4)
            for _ in range(r.count(20, "bone")):
                _skip_rigid_body_description(r, version)
        elif not sized:
            break
        if end is not None:
            r.pos = end
    return ModelDefs(bodies, tuple(sets))


def _section(r: _Reader, sized: bool, min_item: int, what: str) -> tuple[int, int | None]:
    """A section's count and, when ``sized`` (4.1+), the position its byte count says it ends at."""
    pos = r.pos
    if sized and pos + 8 <= r.size:  # both int32 at once when they fit (the checks below, in one)
        n, size = _I32_PAIR.unpack_from(r.buf, pos)
        if n >= 0 and n * (min_item or 1) <= r.size - pos - 4 and 0 <= size <= r.size - pos - 8:
            r.pos = pos + 8
            return n, pos + 8 + size
    # one by one: the general path, and every malformed section with its own error
    n = r.count(min_item, what)
    if not sized:
        return n, None
    size = r.i32()
    if size < 0 or size > r.size - r.pos:
        raise NatNetParseError(f"{what} byte count {size} does not fit the {r.left()} bytes left")
    return n, r.pos + size


def _finish(r: _Reader, end: int | None, fixed_bytes: int) -> None:
    """Move past a section: to its 4.1 end, or over its fixed-size items."""
    if end is None:
        r.skip(fixed_bytes)
    else:
        r.pos = end


def _skip_channels(r: _Reader, what: str) -> None:
    r.skip(4)  # id
    for _ in range(r.count(4, f"{what} channel")):
        r.skip(4 * r.count(4, f"{what} sample"))


def parse_frame(payload: memoryview | bytes, version: Version) -> RawFrame:
    """NAT_FRAMEOFDATA for NatNet ``version`` (major, minor), 3.0 to 4.x."""
    r = _Reader(payload)
    sized = at_least(version, 4, 1)
    frame_number = r.i32()
    marker_sets: dict[str, NDArray[np.float64]] = {}
    n, end = _section(r, sized, 5, "marker set")
    for _ in range(n):
        name = r.cstring()
        m = r.count(12, "marker")
        xyz = np.frombuffer(r.buf, dtype="<f4", count=3 * m, offset=r.pos).reshape(m, 3)
        r.pos += 12 * m
        marker_sets[name] = xyz.astype(np.float64)
    if end is not None:
        r.pos = end
    n, end = _section(r, sized, 12, "unlabeled marker")
    _finish(r, end, 12 * n)
    n, end = _section(r, sized, _RIGID_BODY.size, "rigid body")
    size = n * _RIGID_BODY.size
    bodies = [
        RawRigidBody(rb_id, (x, y, z), (qx, qy, qz, qw), err, bool(params & 0x01))
        for rb_id, x, y, z, qx, qy, qz, qw, err, params in _RIGID_BODY.iter_unpack(
            r.buf[r.pos : r.pos + size]
        )
    ]
    r.pos = r.pos + size if end is None else end
    n, end = _section(r, sized, 8, "skeleton")
    if end is None:
        for _ in range(n):
            r.skip(4)
            r.skip(_RIGID_BODY.size * r.count(_RIGID_BODY.size, "bone"))
    else:
        r.pos = end
    if sized:
        _, end = _section(r, sized, 0, "asset")
        assert end is not None
        r.pos = end
    n, end = _section(r, sized, 26, "labeled marker")
    _finish(r, end, 26 * n)
    for what in ("force plate", "device"):
        n, end = _section(r, sized, 8, what)
        if end is None:
            for _ in range(n):
                _skip_channels(r, what)
        else:
            r.pos = end
    r.skip(8)  # timecode, subframe
    timestamp_s = float(r.take(_F64)[0])
    mid, transmit = 0, 0
    if version[0] >= 3:
        mid = int(r.take(_U64)[0])
        r.skip(8)
        transmit = int(r.take(_U64)[0])
    # frame params (best effort: 4.1 puts an 8-byte precision timestamp before them)
    params_at = r.pos + (8 if sized else 0)
    changed = False
    if version[0] >= 3 and version != (4, 0) and params_at + 2 <= r.size:
        changed = bool(_U16.unpack_from(r.buf, params_at)[0] & 0x02)
    return RawFrame(frame_number, marker_sets, tuple(bodies), timestamp_s, mid, transmit, changed)
