"""Adapters between the configuration / the edge modules and the core.

The ``link`` and ``mocap`` sections of :class:`companion.config.CompanionConfig`
become the backends' own configurations (:class:`companion.link.base.LinkConfig`,
:class:`companion.mocap.natnet.NatNetClientConfig`); a :class:`MocapFrame` becomes the
pipeline's :class:`FrameInput`; a quaternion becomes the roll/pitch/yaw of
VISION_POSITION_ESTIMATE.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companion.config import CompanionConfig, LoadSource, UpAxis
from companion.link.base import LinkConfig
from companion.mocap.frames import MocapFrame
from companion.mocap.natnet import NatNetClientConfig
from companion.pipeline import FrameInput


def link_config_from(cfg: CompanionConfig) -> LinkConfig:
    """The link backend's configuration from ``link.url`` and the rest of the section."""
    lc = cfg.link
    kind, host, port = lc.url.split(":")
    common: dict[str, Any] = {
        "backend": lc.backend.value,
        "source_system": lc.system_id,
        "source_component": lc.component_id,
        "target_system": lc.target_system,
        "target_component": lc.target_component,
        "heartbeat_rate_hz": lc.heartbeat_hz,
        "heartbeat_timeout_s": lc.link_lost_after_s,
        "command_timeout_s": lc.command_timeout_s,
        "command_retries": lc.command_retries,
        "signing_key_file": lc.signing_key_file,
    }
    if kind == "udpout":
        local = "127.0.0.1" if host in ("127.0.0.1", "localhost") else "0.0.0.0"
        return LinkConfig(
            mode="udpout", local_host=local, remote_host=host, remote_port=int(port), **common
        )
    return LinkConfig(mode="udpin", local_host=host, local_port=int(port), **common)


def natnet_config_from(cfg: CompanionConfig) -> NatNetClientConfig:
    """The NatNet client's configuration from the ``mocap`` section."""
    m = cfg.mocap
    drone: str | int = m.drone_id if m.drone_id is not None else m.drone_body
    load: str | int | None = m.load_id if m.load_id is not None else m.load_body
    marker_set = None
    if m.load_source is LoadSource.MARKERS:
        load, marker_set = None, m.load_body
    return NatNetClientConfig(
        server_host=m.server_address,
        command_port=m.command_port,
        local_host=m.local_address,
        data_port=m.data_port,
        multicast_group=m.multicast_address,
        drone=drone,
        load=load,
        load_marker_set=marker_set,
        axes="y_up" if m.up_axis is UpAxis.Y else "z_up",
        connect_timeout_s=m.first_frame_timeout_s,
        stale_timeout_s=cfg.safety.stale_frames_hold * m.period_s,
    )


def frame_input(frame: MocapFrame) -> FrameInput:
    """A mocap frame as the pipeline's input (untracked bodies as ``None``)."""
    d, ld = frame.drone, frame.load
    drone_ok = d is not None and d.tracking_valid
    load_ok = ld is not None and ld.tracking_valid
    return FrameInput(
        t_s=frame.timestamp_s,
        frame_number=frame.frame_number,
        drone_pos_ned_m=d.pos_ned_m if drone_ok else None,  # type: ignore[union-attr]
        drone_q_wxyz=d.q_wxyz if drone_ok else None,  # type: ignore[union-attr]
        load_pos_ned_m=ld.pos_ned_m if load_ok else None,  # type: ignore[union-attr]
    )


def quat_to_rpy(q_wxyz: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (rad, ZYX) of a body-to-NED quaternion."""
    w, x, y, z = (float(c) for c in q_wxyz)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.array([roll, pitch, yaw])
