"""What a motion-capture source delivers: frozen frames in the local NED frame.

Arrays are float64, read-only: ``pos_ned_m`` shape (3,), ``q_wxyz`` shape (4,) (unit,
scalar first, body to NED), ``load_markers_ned_m`` shape (n, 3). ``timestamp_s`` is the
mocap server's clock (NatNet: seconds since Motive started), ``recv_time_s`` the
companion's injected clock when the packet arrived.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

Vec = NDArray[np.float64]


def frozen(array: Vec) -> Vec:
    """A read-only float64 copy."""
    out = np.array(array, dtype=np.float64)
    out.flags.writeable = False
    return out


EMPTY_MARKERS = frozen(np.zeros((0, 3)))


@dataclass(frozen=True, slots=True)
class RigidBodyPose:
    """One rigid body in one frame."""

    id: int
    name: str
    pos_ned_m: Vec
    q_wxyz: Vec
    tracking_valid: bool
    mean_error_m: float


@dataclass(frozen=True, slots=True)
class MocapFrame:
    """One motion-capture frame: the drone and the load (rigid body, or marker-set centroid)."""

    frame_number: int
    timestamp_s: float
    recv_time_s: float
    drone: RigidBodyPose | None
    load: RigidBodyPose | None
    load_markers_ned_m: Vec = field(default_factory=lambda: EMPTY_MARKERS)
    server_latency_s: float = math.nan
    """Camera mid-exposure to transmit, on the server's clock (NatNet 3.0+; NaN if unknown)."""


@dataclass(frozen=True, slots=True)
class MocapStats:
    """Counters since the source started (a snapshot)."""

    frames: int = 0
    """Frames accepted."""
    gaps: int = 0
    """Discontinuities in the frame number (skips, or a restart going backwards)."""
    lost_frames: int = 0
    """Frame numbers skipped over in forward gaps."""
    malformed: int = 0
    """Packets that failed to parse (dropped)."""
    stale: int = 0
    """Times the stream went stale (no frame within the staleness timeout)."""
    duplicates: int = 0
    """Frames dropped because they repeated the last frame number (a duplicated datagram)."""
    ignored: int = 0
    """Well-formed packets dropped because the client does not handle their message id."""
