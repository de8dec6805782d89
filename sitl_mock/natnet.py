"""OptiTrack NatNet emitter: the mock's motion-capture system on the wire.

Implements the NatNet bitstream **4.1** (Motive 3.1 and later; 3.0, 3.1 and
4.0 can be chosen with ``mocap.natnet_version``) as laid out by the NatNet
SDK's ``PacketClient.cpp``: little-endian, every packet a ``uint16 message id,
uint16 payload bytes`` header. Frames (NAT_FRAMEOFDATA, id 7) hold, in order:
frame number; marker sets; legacy unlabeled markers; rigid bodies (id,
position, quaternion x y z w, mean marker error, params bit 0 = tracking
valid); skeletons; assets (4.1); labeled markers (id = asset id << 16 |
member id, position, size, params, residual); force plates; devices; the
suffix (timecode, sub-frame, double timestamp, the three high-resolution
timestamps in clock ticks: camera mid-exposure, data received, transmit;
4.1's precision timestamp; params; end-of-data 0). From 4.1 on, each section's
count is followed by its size in bytes, and each data description by its size.

Three layers: pure ``encode_*`` functions (values -> bytes); a
:class:`FrameSource` that turns NED poses into OptiTrack frames with the
vehicle file's imperfections (noise, latency, dropouts, lost frames, frozen
tracker), deterministic with the injected rng; and :class:`NatNetServer`, the
asyncio shell answering the command port (NAT_CONNECT -> NAT_SERVERINFO,
NAT_REQUEST_MODELDEF -> NAT_MODELDEF, NAT_KEEPALIVE, NAT_REQUEST_FRAMEOFDATA)
and sending frames by unicast (the multicast flag is False).

Axes: OptiTrack streams Y-up; from NED, ``x_opt = x_ned, y_opt = -z_ned,
z_opt = y_ned``, a proper rotation applied to positions, marker offsets and
the quaternion's vector part alike.
"""

from __future__ import annotations

import asyncio
import logging
import math
import struct
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from sitl_mock.geometry import Quat, Vec3, q_from_body_z_yaw, q_mul, q_normalize, q_yaw
from sitl_mock.physics import PhysicsState
from sitl_mock.vehicle_config import MocapConfig, VehicleConfig

log = logging.getLogger(__name__)

NAT_CONNECT: Final = 0
NAT_SERVERINFO: Final = 1
NAT_REQUEST: Final = 2
NAT_RESPONSE: Final = 3
NAT_REQUEST_MODELDEF: Final = 4
NAT_MODELDEF: Final = 5
NAT_REQUEST_FRAMEOFDATA: Final = 6
NAT_FRAMEOFDATA: Final = 7
NAT_MESSAGESTRING: Final = 8
NAT_DISCONNECT: Final = 9
NAT_KEEPALIVE: Final = 10
NAT_UNRECOGNIZED_REQUEST: Final = 100

CLOCK_FREQUENCY_HZ: Final = 10_000_000
"""The high-resolution clock of the timing fields: 100 ns ticks."""
APP_VERSION = (3, 1, 0, 0)
SUPPORTED_VERSIONS = ((3, 0), (3, 1), (4, 0), (4, 1))
MARKER_SIZE_M: Final = 0.014
MAX_PAYLOAD_BYTES: Final = 65535

Version = tuple[int, int]


def ned_to_optitrack(v: Vec3) -> Vec3:
    """A NED vector in OptiTrack's Y-up axes: ``(x, -z, y)``."""
    return (v[0], -v[2], v[1])


def ned_quat_to_optitrack_xyzw(q_wxyz: Quat) -> tuple[float, float, float, float]:
    """A body->NED quaternion as OptiTrack sends it: ``(qx, qy, qz, qw)`` in Y-up axes."""
    w, x, y, z = q_wxyz
    return (x, -z, y, w)


# --------------------------------------------------------------------------- values


@dataclass(frozen=True, slots=True)
class Pose:
    """A pose in local NED: position (m) and body FRD -> NED quaternion (w, x, y, z)."""

    pos_ned_m: Vec3
    q_wxyz: Quat


@dataclass(frozen=True, slots=True)
class RigidBodyDescription:
    """A rigid body of the model definitions; ``marker_offsets_m`` in OptiTrack body axes."""

    name: str
    body_id: int
    marker_offsets_m: tuple[Vec3, ...]
    parent_id: int = -1


@dataclass(frozen=True, slots=True)
class RigidBodySample:
    """One rigid body in a frame, OptiTrack axes (m), quaternion (qx, qy, qz, qw)."""

    body_id: int
    pos_m: Vec3
    q_xyzw: tuple[float, float, float, float]
    mean_error_m: float
    tracking_valid: bool


@dataclass(frozen=True, slots=True)
class MarkerSample:
    """One labeled marker: id (asset << 16 | member), position (m), size, params, residual."""

    marker_id: int
    pos_m: Vec3
    size_m: float = MARKER_SIZE_M
    params: int = 0
    residual_m: float = 0.0


@dataclass(frozen=True, slots=True)
class MocapFrame:
    """Everything one NAT_FRAMEOFDATA carries (empty sections are sent as zero counts)."""

    frame_number: int
    marker_sets: tuple[tuple[str, tuple[Vec3, ...]], ...]
    rigid_bodies: tuple[RigidBodySample, ...]
    labeled_markers: tuple[MarkerSample, ...]
    timestamp_s: float
    mid_exposure_ticks: int
    data_received_ticks: int
    transmit_ticks: int
    timecode: int = 0
    timecode_subframe: int = 0
    params: int = 0


@dataclass(frozen=True, slots=True)
class ServerInfo:
    """The NAT_SERVERINFO payload (``sSender_Server`` of the SDK)."""

    name: str
    app_version: tuple[int, int, int, int]
    natnet_version: tuple[int, int, int, int]
    clock_frequency_hz: int
    data_port: int
    is_multicast: bool = False
    multicast_group: tuple[int, int, int, int] = (239, 255, 42, 99)


# --------------------------------------------------------------------------- encoders


def _v41(version: Version) -> bool:
    return version >= (4, 1)


def encode_packet(message_id: int, payload: bytes) -> bytes:
    """Header ``<HH`` (message id, payload size) + payload; ValueError if it cannot fit."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise ValueError(f"NatNet payload of {len(payload)} bytes exceeds {MAX_PAYLOAD_BYTES}")
    return struct.pack("<HH", message_id, len(payload)) + payload


def _cstr(s: str) -> bytes:
    b = s.encode("utf-8")
    if b"\0" in b:
        raise ValueError(f"NatNet names cannot contain NUL: {s!r}")
    return b + b"\0"


def encode_server_info(info: ServerInfo) -> bytes:
    """NAT_SERVERINFO: name[256], app version[4], NatNet version[4], clock Hz (u64), data port, multicast."""
    name = info.name.encode("utf-8")[:255]
    payload = struct.pack(
        "<256s4B4BQH?4B",
        name,
        *info.app_version,
        *info.natnet_version,
        info.clock_frequency_hz,
        info.data_port,
        info.is_multicast,
        *info.multicast_group,
    )
    return encode_packet(NAT_SERVERINFO, payload)


def _section(count: int, body: bytes, version: Version) -> bytes:
    """A frame section: count, then (4.1+) its size in bytes, then its data."""
    if _v41(version):
        return struct.pack("<ii", count, len(body)) + body
    return struct.pack("<i", count) + body


def encode_frame(frame: MocapFrame, version: Version = (4, 1)) -> bytes:
    """NAT_FRAMEOFDATA (message id 7) for the given bitstream version."""
    parts = [struct.pack("<i", frame.frame_number % 2**31)]  # int32 on the wire: wraps, never raises
    ms = b"".join(
        _cstr(name) + struct.pack("<i", len(pts)) + b"".join(struct.pack("<3f", *p) for p in pts)
        for name, pts in frame.marker_sets
    )
    parts.append(_section(len(frame.marker_sets), ms, version))
    parts.append(_section(0, b"", version))  # legacy unlabeled ("other") markers
    rb = b"".join(
        struct.pack("<i3f4ffh", b.body_id, *b.pos_m, *b.q_xyzw, b.mean_error_m, 1 if b.tracking_valid else 0)
        for b in frame.rigid_bodies
    )
    parts.append(_section(len(frame.rigid_bodies), rb, version))
    parts.append(_section(0, b"", version))  # skeletons
    if _v41(version):
        parts.append(_section(0, b"", version))  # assets
    lm = b"".join(
        struct.pack("<i3ffh", m.marker_id, *m.pos_m, m.size_m, m.params) + struct.pack("<f", m.residual_m)
        for m in frame.labeled_markers
    )
    parts.append(_section(len(frame.labeled_markers), lm, version))
    parts.append(_section(0, b"", version))  # force plates
    parts.append(_section(0, b"", version))  # devices
    suffix = struct.pack(
        "<IIdQQQ",
        frame.timecode,
        frame.timecode_subframe,
        frame.timestamp_s,
        frame.mid_exposure_ticks,
        frame.data_received_ticks,
        frame.transmit_ticks,
    )
    if _v41(version):
        secs = int(frame.timestamp_s)
        frac = int((frame.timestamp_s - secs) * 2**32) & 0xFFFFFFFF
        suffix += struct.pack("<II", secs & 0xFFFFFFFF, frac)
    suffix += struct.pack("<hi", frame.params, 0)
    parts.append(suffix)
    return encode_packet(NAT_FRAMEOFDATA, b"".join(parts))


def encode_model_def(bodies: Sequence[RigidBodyDescription], version: Version = (4, 1)) -> bytes:
    """NAT_MODELDEF: a marker set and a rigid body description per body."""
    descs: list[tuple[int, bytes]] = []
    for b in bodies:
        names = [f"Marker{i + 1}" for i in range(len(b.marker_offsets_m))]
        descs.append((0, _cstr(b.name) + struct.pack("<i", len(names)) + b"".join(_cstr(n) for n in names)))
    for b in bodies:
        body = _cstr(b.name) + struct.pack("<ii3f", b.body_id, b.parent_id, 0.0, 0.0, 0.0)
        body += struct.pack("<i", len(b.marker_offsets_m))
        body += b"".join(struct.pack("<3f", *o) for o in b.marker_offsets_m)
        body += b"".join(struct.pack("<i", 0) for _ in b.marker_offsets_m)  # required active labels
        if version >= (4, 0):
            body += b"".join(_cstr(f"Marker{i + 1}") for i in range(len(b.marker_offsets_m)))
        descs.append((1, body))
    out = [struct.pack("<i", len(descs))]
    for kind, body in descs:
        out.append(struct.pack("<ii", kind, len(body)) + body if _v41(version) else struct.pack("<i", kind) + body)
    return encode_packet(NAT_MODELDEF, b"".join(out))


# --------------------------------------------------------------------------- frame source


_RawPoses = tuple[Vec3, Quat, Vec3, Quat]
"""Drone position and quaternion, load position and quaternion (NED, wxyz): a frame's input."""


def _raw_poses(state: PhysicsState) -> _RawPoses:
    """The drone's pose, and the load as a rigid body: body z along the cable (drone -> load), the drone's heading."""
    d: list[float] = state.drone_pos_ned_m.tolist()
    lo: list[float] = state.load_pos_ned_m.tolist()
    qd: list[float] = state.drone_q_wxyz.tolist()
    pdx, pdy, pdz = d[0], d[1], d[2]  # floats, not Any: native arithmetic under mypyc
    plx, ply, plz = lo[0], lo[1], lo[2]
    q = (qd[0], qd[1], qd[2], qd[3])
    dx, dy, dz = plx - pdx, ply - pdy, plz - pdz
    r = math.sqrt(dx * dx + dy * dy + dz * dz)
    bz = (dx / r, dy / r, dz / r) if r > 1e-6 else (0.0, 0.0, 1.0)
    return (pdx, pdy, pdz), q, (plx, ply, plz), q_from_body_z_yaw(bz, q_yaw(q))


def poses_from_state(state: PhysicsState) -> tuple[Pose, Pose]:
    """Drone and load poses of a physics snapshot."""
    pd, qd, pl, ql = _raw_poses(state)
    return Pose(pd, qd), Pose(pl, ql)


@dataclass(slots=True)
class FrameStats:
    """Counters of the frame source and the server."""

    frames_built: int = 0
    frames_lost: int = 0
    dropouts_started: int = 0
    frames_sent: int = 0
    requests: int = 0
    bad_packets: int = 0
    send_errors: int = 0


@dataclass(slots=True)
class _Body:
    desc: RigidBodyDescription
    offsets_frd: tuple[Vec3, ...]
    dropout_until_s: float = -math.inf


class FrameSource:
    """Turns NED poses into OptiTrack frames with noise, latency, dropouts, lost frames, freezing."""

    def __init__(self, cfg: MocapConfig, load_marker_offsets_frd_m: Sequence[Vec3], rng: np.random.Generator) -> None:
        self.cfg = cfg
        self._rng = rng
        self.frozen = cfg.frozen
        self.stats = FrameStats()
        self._bodies = (
            _Body(
                RigidBodyDescription("drone", cfg.drone_body_id, tuple(ned_to_optitrack(o) for o in cfg.drone_marker_offsets_frd_m)),
                tuple(cfg.drone_marker_offsets_frd_m),
            ),
            _Body(
                RigidBodyDescription("load", cfg.load_body_id, tuple(ned_to_optitrack(o) for o in load_marker_offsets_frd_m)),
                tuple(load_marker_offsets_frd_m),
            ),
        )
        self._history: deque[tuple[float, _RawPoses]] = deque()
        self._last: _RawPoses | None = None
        # the per-frame draws fill these (standard_normal(12) and random(3), the same numbers)
        self._normals12 = np.empty(12)
        self._uniforms3 = np.empty(3)
        self._layouts: dict[tuple[Version, bool, bool, bool], _FrameLayout] = {}

    @property
    def descriptions(self) -> tuple[RigidBodyDescription, ...]:
        """The rigid bodies of the model definitions: "drone" and "load"."""
        return tuple(b.desc for b in self._bodies)

    def frame(self, frame_number: int, timestamp_s: float, drone: Pose, load: Pose) -> MocapFrame | None:
        """The frame emitted at ``timestamp_s`` (poses sampled ``latency_s`` earlier), or None if lost."""
        self._history.append((timestamp_s, (drone.pos_ned_m, drone.q_wxyz, load.pos_ned_m, load.q_wxyz)))
        sample = self._sample(timestamp_s)
        if sample is None:
            return None
        sampled_t, seen = sample
        c = self.cfg
        bodies: list[RigidBodySample] = []
        markers: list[MarkerSample] = []
        marker_sets: list[tuple[str, tuple[Vec3, ...]]] = []
        for body, (valid, pos, q_xyzw, pts) in zip(self._bodies, seen, strict=True):
            if valid:
                bodies.append(RigidBodySample(body.desc.body_id, pos, q_xyzw, c.noise_pos_m, True))
                marker_sets.append((body.desc.name, pts))
                markers.extend(
                    MarkerSample((body.desc.body_id << 16) | (i + 1), p, params=_MARKER_PARAMS, residual_m=c.noise_pos_m)
                    for i, p in enumerate(pts)
                )
            else:
                marker_sets.append((body.desc.name, ()))
                if not c.dropout_omits_body:
                    bodies.append(RigidBodySample(body.desc.body_id, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, False))
        return MocapFrame(
            frame_number=frame_number,
            marker_sets=tuple(marker_sets),
            rigid_bodies=tuple(bodies),
            labeled_markers=tuple(markers),
            timestamp_s=sampled_t,
            mid_exposure_ticks=_ticks(sampled_t),
            data_received_ticks=_ticks(sampled_t),
            transmit_ticks=_ticks(timestamp_s),
        )

    def packet(
        self, frame_number: int, timestamp_s: float, drone: Pose, load: Pose, version: Version = (4, 1)
    ) -> bytes | None:
        """``encode_frame(self.frame(...), version)`` without the intermediate objects; None if lost.

        The same draws and counters as :meth:`frame`, the same bytes: the frame's
        layout (which bodies are valid, how many markers) picks the packet's constant
        bytes (:class:`_FrameLayout`, cached); one ``pack`` of the frame's floats and one
        join put the variable ones between them.
        """
        poses = (drone.pos_ned_m, drone.q_wxyz, load.pos_ned_m, load.q_wxyz)
        return self._packet(frame_number, timestamp_s, poses, version)

    def packet_from_state(
        self, frame_number: int, timestamp_s: float, state: PhysicsState, version: Version = (4, 1)
    ) -> bytes | None:
        """:meth:`packet` for the poses of a physics snapshot (``poses_from_state``), built without Pose objects."""
        return self._packet(frame_number, timestamp_s, _raw_poses(state), version)

    @property
    def can_send_ahead(self) -> bool:
        """True when the next frame shows only poses already recorded, whatever the current one is.

        With a positive latency a frame samples the newest pose at least
        ``latency_s`` old, and the poses are recorded at frame instants only, so
        the frame at ``t`` never shows the pose of ``t`` itself: it can be sent
        (:meth:`packet_ahead`) before that pose exists, then the pose recorded
        (:meth:`record_state`). The first frame (nothing recorded yet) cannot.
        """
        return self.cfg.latency_s > 1e-9 and bool(self._history)

    def packet_ahead(self, frame_number: int, timestamp_s: float, version: Version = (4, 1)) -> bytes | None:
        """:meth:`packet_from_state` for ``timestamp_s`` before its state exists (see :attr:`can_send_ahead`).

        Followed by ``record_state(timestamp_s, state)``, the same bytes, draws and
        history as ``packet_from_state(frame_number, timestamp_s, state, version)``.
        """
        if not self.can_send_ahead:
            raise RuntimeError("a frame can be sent ahead only with a positive latency and a recorded pose")
        return self._packet_recorded(frame_number, timestamp_s, version)

    def record_state(self, timestamp_s: float, state: PhysicsState) -> None:
        """Record the poses at ``timestamp_s`` without building a frame.

        For the frame :meth:`packet_ahead` sent, and for a frame withheld (the mocap
        dropped): the tracker goes on tracking, so the frame after a drop shows the
        pose ``latency_s`` before it, not the last one before the drop. Poses no
        later frame can sample are let go here (the next sample would drop them),
        so a long drop holds one latency's worth.
        """
        history = self._history
        history.append((timestamp_s, _raw_poses(state)))
        t_sample = timestamp_s - self.cfg.latency_s
        while len(history) > 1 and history[1][0] <= t_sample + 1e-9:
            history.popleft()

    def _packet(self, frame_number: int, timestamp_s: float, poses: _RawPoses, version: Version) -> bytes | None:
        self._history.append((timestamp_s, poses))
        return self._packet_recorded(frame_number, timestamp_s, version)

    def _packet_recorded(self, frame_number: int, timestamp_s: float, version: Version) -> bytes | None:
        sample = self._sample(timestamp_s)
        if sample is None:
            return None
        sampled_t, seen = sample
        key = (version, seen[0][0], seen[1][0], self.cfg.dropout_omits_body)
        layout = self._layouts.get(key)
        if layout is None:
            layout = self._layouts[key] = _FrameLayout.build(self._bodies, key, version, self.cfg.noise_pos_m)
        # the frame's floats in the layout's order: the tracked bodies' marker points, then
        # their positions and quaternions (constant indices: mypyc reads its tuples in place)
        d_valid, d_pos, d_q, d_pts = seen[0]
        l_valid, l_pos, l_q, l_pts = seen[1]
        vals: list[float] = []
        if d_valid:
            for p in d_pts:
                vals.extend(p)
        if l_valid:
            for p in l_pts:
                vals.extend(p)
        if d_valid:
            vals.extend(d_pos)
            vals.extend(d_q)
        if l_valid:
            vals.extend(l_pos)
            vals.extend(l_q)
        raw = layout.floats.pack(*vals)  # float32 as struct packs them (OverflowError beyond its range)
        mid_ticks = _ticks(sampled_t)
        if layout.v41:
            secs = int(sampled_t)
            frac = int((sampled_t - secs) * 4294967296.0) & 0xFFFFFFFF  # 2**32
            suffix = _SUFFIX_41.pack(sampled_t, mid_ticks, mid_ticks, _ticks(timestamp_s), secs & 0xFFFFFFFF, frac)
        else:
            suffix = _SUFFIX.pack(sampled_t, mid_ticks, mid_ticks, _ticks(timestamp_s))
        chunks = layout.chunks
        parts: list[bytes] = [chunks[0], _FRAME_NUMBER.pack(frame_number % 0x80000000)]
        for i, (src, size) in enumerate(layout.runs):
            parts.append(chunks[i + 1])
            parts.append(raw[src : src + size])
        parts.append(chunks[-2])
        parts.append(suffix)
        parts.append(chunks[-1])
        return b"".join(parts)

    def _sample(self, timestamp_s: float) -> tuple[float, tuple[_Seen, _Seen]] | None:
        """Latency, noise, freezing, lost frames and dropouts for one frame (the rng draws).

        The frame's own poses, if recorded, are already in the history. Returns
        the sample instant and, per body (drone, load), whether it is tracked,
        its position and quaternion in OptiTrack axes and its markers; None for
        a lost frame.
        """
        c = self.cfg
        self.stats.frames_built += 1
        history = self._history
        t_sample = timestamp_s - c.latency_s
        while len(history) > 1 and history[1][0] <= t_sample + 1e-9:
            history.popleft()
        sampled_t, sampled = history[0]
        if self.frozen and self._last is not None:
            noisy = self._last
        else:
            if c.noise_pos_m == 0.0 and c.noise_att_rad == 0.0:
                noisy = sampled
            else:
                # one draw of 12 normals is the same stream as two draws of 6 (drone, then load);
                # the draws stay per frame: the campaigns' results depend on this stream
                self._rng.standard_normal(out=self._normals12)
                n = self._normals12.tolist()
                dp, dq = self._noisy(sampled[0], sampled[1], n, 0)
                lp, lq = self._noisy(sampled[2], sampled[3], n, 6)
                noisy = (dp, dq, lp, lq)
            self._last = noisy
        self._rng.random(out=self._uniforms3)
        u0, u1, u2 = self._uniforms3.tolist()
        if u0 < c.lost_frame_probability:
            self.stats.frames_lost += 1
            return None
        seen: list[_Seen] = []
        for body, pos, q, ub in ((self._bodies[0], noisy[0], noisy[1], u1), (self._bodies[1], noisy[2], noisy[3], u2)):
            if timestamp_s >= body.dropout_until_s and ub < c.dropout_probability:
                body.dropout_until_s = timestamp_s + c.dropout_duration_s
                self.stats.dropouts_started += 1
            if timestamp_s < body.dropout_until_s:
                seen.append(_UNSEEN)
                continue
            # marker = pos + R(q) offset (q_rotate's arithmetic), then NED -> Y-up axes
            px, py, pz = pos
            w, x, y, z = q
            pts: list[Vec3] = []
            for vx, vy, vz in body.offsets_frd:
                tx = 2.0 * (y * vz - z * vy)
                ty = 2.0 * (z * vx - x * vz)
                tz = 2.0 * (x * vy - y * vx)
                pts.append((
                    px + (vx + w * tx + (y * tz - z * ty)),
                    -(pz + (vz + w * tz + (x * ty - y * tx))),
                    py + (vy + w * ty + (z * tx - x * tz)),
                ))  # fmt: skip
            seen.append((True, (px, -pz, py), (x, -z, y, w), tuple(pts)))
        return sampled_t, (seen[0], seen[1])

    def _noisy(self, p: Vec3, q: Quat, n: list[float], i: int) -> tuple[Vec3, Quat]:
        """The pose ``(p, q)`` perturbed by the standard normals ``n[i:i + 6]`` (position, then a small rotation)."""
        c = self.cfg
        sp = c.noise_pos_m
        pos = (p[0] + sp * n[i], p[1] + sp * n[i + 1], p[2] + sp * n[i + 2])
        sa = c.noise_att_rad
        a0, a1, a2 = sa * n[i + 3], sa * n[i + 4], sa * n[i + 5]
        angle = math.sqrt(a0**2 + a1**2 + a2**2)  # pow, not a0 * a0: the same bits as ever (pow may round differently)
        if angle < 1e-15:
            return pos, q
        s = math.sin(0.5 * angle) / angle
        dq = (math.cos(0.5 * angle), a0 * s, a1 * s, a2 * s)
        return pos, q_normalize(q_mul(q, dq))


_Seen = tuple[bool, Vec3, tuple[float, float, float, float], tuple[Vec3, ...]]
"""One body in one frame: tracked, position and quaternion (x, y, z, w) in OptiTrack axes, markers."""
_UNSEEN: _Seen = (False, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), ())
_MARKER_PARAMS: Final = 0x08


_FRAME_NUMBER: Final = struct.Struct("<i")
_FRAME_NUMBER_OFFSET: Final = 4  # after the packet header
_SUFFIX: Final = struct.Struct("<dQQQ")  # timestamp, then mid-exposure, data-received, transmit ticks
_SUFFIX_41: Final = struct.Struct("<dQQQII")  # ... and 4.1's precision timestamp (seconds, fraction)
_POINT_BYTES: Final = 12  # 3f
_POSE_BYTES: Final = 28  # 3f position, 4f quaternion
_RIGID_BODY_BYTES: Final = 38  # i3f4ffh
_LABELED_MARKER_BYTES: Final = 26  # i3ffhf


@dataclass(frozen=True, slots=True)
class _FrameLayout:
    """A NAT_FRAMEOFDATA of one layout as constant chunks, and where a frame's bytes go between them.

    The layout is (version, drone tracked, load tracked, dropped bodies omitted).
    The constant bytes are those of :func:`encode_frame`'s packet of that layout with
    every pose zero (the encoder's own bytes), cut into ``chunks`` around the
    variable fields: the frame number (after ``chunks[0]``), the float runs (after
    ``chunks[i + 1]`` the ``runs[i]``: offset and length in the frame's packed
    ``floats``, which are the tracked bodies' marker points, then their positions
    and quaternions; the labeled markers take the marker points a second time) and
    the timing suffix (between the last two chunks, after the timecode and sub-frame).
    """

    chunks: tuple[bytes, ...]
    floats: struct.Struct
    runs: tuple[tuple[int, int], ...]
    v41: bool

    @staticmethod
    def build(
        bodies: Sequence[_Body], key: tuple[Version, bool, bool, bool], version: Version, noise_m: float
    ) -> _FrameLayout:
        _, drone_valid, load_valid, omit = key
        v41 = _v41(version)
        tracked = (drone_valid, load_valid)
        zero: Vec3 = (0.0, 0.0, 0.0)
        marker_sets: list[tuple[str, tuple[Vec3, ...]]] = []
        rigid_bodies: list[RigidBodySample] = []
        labeled: list[MarkerSample] = []
        for body, ok in zip(bodies, tracked, strict=True):
            marker_sets.append((body.desc.name, tuple(zero for _ in body.offsets_frd) if ok else ()))
            if ok:
                rigid_bodies.append(RigidBodySample(body.desc.body_id, zero, (0.0, 0.0, 0.0, 0.0), noise_m, True))
                labeled.extend(
                    MarkerSample((body.desc.body_id << 16) | (i + 1), zero, params=_MARKER_PARAMS, residual_m=noise_m)
                    for i in range(len(body.offsets_frd))
                )
            elif not omit:
                rigid_bodies.append(RigidBodySample(body.desc.body_id, zero, (0.0, 0.0, 0.0, 1.0), 0.0, False))
        template = encode_frame(
            MocapFrame(0, tuple(marker_sets), tuple(rigid_bodies), tuple(labeled), 0.0, 0, 0, 0), version
        )
        # walk encode_frame's layout: where each variable float lands
        head = 8 if v41 else 4  # a section's count (and, from 4.1, its size in bytes)
        runs: list[tuple[int, int, int]] = []
        at = _FRAME_NUMBER_OFFSET + 4 + head  # past the frame number and the marker sets' head
        src = 0
        for body, ok in zip(bodies, tracked, strict=True):
            at += len(_cstr(body.desc.name)) + 4  # the set's name and point count
            if ok:
                size = _POINT_BYTES * len(body.offsets_frd)
                runs.append((at, src, size))
                at += size
                src += size
        point_bytes = src
        at += head + head  # the legacy markers (empty), the rigid bodies' head
        for ok in tracked:
            if ok:
                runs.append((at + 4, src, _POSE_BYTES))  # after the id
                src += _POSE_BYTES
            if ok or not omit:
                at += _RIGID_BODY_BYTES
        at += head + (head if v41 else 0) + head  # skeletons, (assets), the labeled markers' head
        for offset in range(0, point_bytes, _POINT_BYTES):
            runs.append((at + 4, offset, _POINT_BYTES))  # after the id
            at += _LABELED_MARKER_BYTES
        at += head + head  # force plates, devices
        suffix_offset = at + 8  # past the timecode and the sub-frame
        suffix = _SUFFIX_41 if v41 else _SUFFIX
        if suffix_offset + suffix.size + 6 != len(template):  # then params (h) and end of data (i)
            raise AssertionError(f"NatNet frame layout {key}: suffix at {suffix_offset}, packet of {len(template)} bytes")
        cuts = [_FRAME_NUMBER_OFFSET, _FRAME_NUMBER_OFFSET + 4]
        for dst, _src, size in runs:
            cuts += [dst, dst + size]
        cuts += [suffix_offset, suffix_offset + suffix.size]
        bounds = [0, *cuts, len(template)]
        chunks = tuple(template[bounds[i] : bounds[i + 1]] for i in range(0, len(bounds), 2))
        return _FrameLayout(chunks, struct.Struct(f"<{src // 4}f"), tuple((r[1], r[2]) for r in runs), v41)


def _add(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _ticks(t_s: float) -> int:
    return max(0, round(t_s * CLOCK_FREQUENCY_HZ))


# --------------------------------------------------------------------------- server


Address = tuple[str, int]


class _CommandProtocol(asyncio.DatagramProtocol):
    def __init__(self, server: NatNetServer) -> None:
        self._server = server

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self._server._on_command(data, addr)

    def error_received(self, exc: Exception) -> None:
        log.debug("natnet command socket error: %s", exc)


class NatNetServer:
    """A NatNet server on loopback: command port answers, frames by unicast."""

    def __init__(self, cfg: VehicleConfig, rng: np.random.Generator) -> None:
        mv = cfg.mocap.natnet_version
        self.version: Version = (mv[0], mv[1])
        if self.version not in SUPPORTED_VERSIONS:
            raise ValueError(f"mocap.natnet_version {mv} not supported (supported: {SUPPORTED_VERSIONS})")
        self.cfg = cfg
        self.source = FrameSource(cfg.mocap, cfg.load.marker_offsets_frd_m, rng)
        self._cmd: asyncio.DatagramTransport | None = None
        self._data: asyncio.DatagramTransport | None = None
        self._target: Address | None = None
        self._fixed_target = False
        self._last_frame: bytes | None = None
        self.clients: set[Address] = set()

    @property
    def stats(self) -> FrameStats:
        """Counters: frames built/lost/sent, dropouts, requests, bad packets."""
        return self.source.stats

    @property
    def frozen(self) -> bool:
        """A frozen tracker repeats its last poses (fresh frame numbers and timestamps)."""
        return self.source.frozen

    @frozen.setter
    def frozen(self, value: bool) -> None:
        self.source.frozen = bool(value)

    async def start(self, host: str = "127.0.0.1", command_port: int = 1510, data_port_target: int | None = 1511) -> None:
        """Bind the command socket (port 0: ephemeral) and a data socket; frames go to
        ``(host, data_port_target)``, or, with None, to the address each NAT_CONNECT came from."""
        loop = asyncio.get_running_loop()
        cmd, _ = await loop.create_datagram_endpoint(lambda: _CommandProtocol(self), local_addr=(host, command_port))
        self._cmd = cmd
        data, _ = await loop.create_datagram_endpoint(asyncio.DatagramProtocol, local_addr=(host, 0))
        self._data = data
        if data_port_target is not None:
            self._target = (host, int(data_port_target))
            self._fixed_target = True

    @property
    def command_address(self) -> Address:
        """Bound address of the command socket."""
        if self._cmd is None:
            raise RuntimeError("NatNetServer not started")
        host, port = self._cmd.get_extra_info("sockname")[:2]
        return (str(host), int(port))

    @property
    def data_address(self) -> Address | None:
        """Where frames go (None until a client connects when no target was given)."""
        return self._target

    def server_info(self) -> ServerInfo:
        """What NAT_SERVERINFO announces."""
        data_port = self._target[1] if self._target is not None else 0
        if self._target is None and self._data is not None:
            data_port = int(self._data.get_extra_info("sockname")[1])
        mv = self.cfg.mocap.natnet_version
        return ServerInfo(self.cfg.mocap.server_name, APP_VERSION, mv, CLOCK_FREQUENCY_HZ, data_port)

    def send_frame(
        self,
        frame_number: int,
        timestamp_s: float,
        drone_pose: Pose | PhysicsState,
        load_pose: Pose | None = None,
    ) -> bool:
        """Emit one frame (poses in NED, or a whole :class:`PhysicsState`); False if not sent."""
        if isinstance(drone_pose, PhysicsState):
            packet = self.source.packet_from_state(frame_number, timestamp_s, drone_pose, self.version)
        else:
            if load_pose is None:
                raise ValueError("send_frame needs the load pose with an explicit drone pose")
            packet = self.source.packet(frame_number, timestamp_s, drone_pose, load_pose, self.version)
        return self._send(frame_number, packet)

    def send_frame_ahead(self, frame_number: int, timestamp_s: float) -> bool:
        """Emit the frame at ``timestamp_s`` before its state exists (``FrameSource.packet_ahead``);
        record that state with :meth:`record_state` once it does. False if not sent."""
        return self._send(frame_number, self.source.packet_ahead(frame_number, timestamp_s, self.version))

    def record_state(self, timestamp_s: float, state: PhysicsState) -> None:
        """The state of the frame :meth:`send_frame_ahead` sent at ``timestamp_s``."""
        self.source.record_state(timestamp_s, state)

    def _send(self, frame_number: int, packet: bytes | None) -> bool:
        if packet is None:
            return False
        self._last_frame = packet
        if self._data is None or self._target is None:
            return False
        try:
            self._data.sendto(packet, self._target)
        except OSError as exc:
            self.stats.send_errors += 1
            log.warning("natnet: frame %d not sent: %s", frame_number, exc)
            return False
        self.stats.frames_sent += 1
        return True

    def close(self) -> None:
        """Close both sockets (idempotent)."""
        for t in (self._cmd, self._data):
            if t is not None:
                t.close()
        self._cmd = self._data = None

    def _on_command(self, data: bytes, addr: Address) -> None:
        if len(data) < 4:
            self._bad(addr, f"{len(data)} bytes, shorter than a header")
            return
        message_id, n_bytes = struct.unpack_from("<HH", data)
        if n_bytes > len(data) - 4:
            self._bad(addr, f"header says {n_bytes} payload bytes, datagram has {len(data) - 4}")
            return
        self.stats.requests += 1
        reply: bytes | None
        if message_id == NAT_CONNECT:
            self.clients.add(addr)
            if not self._fixed_target:
                self._target = addr
            reply = encode_server_info(self.server_info())
        elif message_id == NAT_REQUEST_MODELDEF:
            reply = encode_model_def(self.source.descriptions, self.version)
        elif message_id == NAT_REQUEST_FRAMEOFDATA:
            reply = self._last_frame
        elif message_id == NAT_KEEPALIVE:
            self.clients.add(addr)
            reply = None
        elif message_id == NAT_DISCONNECT:
            self.clients.discard(addr)
            if not self._fixed_target and self._target == addr:
                self._target = None
            reply = None
        else:
            reply = encode_packet(NAT_UNRECOGNIZED_REQUEST, b"")
        if reply is not None and self._cmd is not None:
            self._cmd.sendto(reply, addr)

    def _bad(self, addr: Address, why: str) -> None:
        self.stats.bad_packets += 1
        log.warning("natnet: bad command packet from %s: %s", addr, why)


__all__ = [
    "CLOCK_FREQUENCY_HZ",
    "NAT_FRAMEOFDATA",
    "FrameSource",
    "MocapFrame",
    "NatNetServer",
    "Pose",
    "RigidBodyDescription",
    "ServerInfo",
    "encode_frame",
    "encode_model_def",
    "encode_packet",
    "encode_server_info",
    "ned_quat_to_optitrack_xyzw",
    "ned_to_optitrack",
    "poses_from_state",
]
