"""FrameSource.packet (the emitter's precompiled-struct path) is encode_frame(FrameSource.frame(...)).

Two sources with the same seed see the same poses: one builds MocapFrame
objects and encodes them, the other packs directly. Every version, with
noise, latency, dropouts (sent invalid or omitted), lost frames and a frozen
tracker, must give the same bytes, the same lost frames and the same counters.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sitl_mock.geometry import q_normalize
from sitl_mock.natnet import SUPPORTED_VERSIONS, FrameSource, Pose, encode_frame
from sitl_mock.vehicle_config import MocapConfig, VehicleConfig

_CFG = VehicleConfig.default()


def _variants() -> list[MocapConfig]:
    m = _CFG.mocap
    lossy = dataclasses.replace(m, dropout_probability=0.05, dropout_duration_s=0.02, lost_frame_probability=0.1)
    return [
        m,
        lossy,
        dataclasses.replace(lossy, dropout_omits_body=True),
        dataclasses.replace(m, noise_pos_m=0.0, noise_att_rad=0.0, latency_s=0.0),
        dataclasses.replace(m, noise_pos_m=0.0, latency_s=0.02),
        dataclasses.replace(m, frozen=True),
    ]


def _pose(rng: np.random.Generator) -> Pose:
    p = rng.normal(size=3).tolist()
    q = rng.normal(size=4).tolist()
    return Pose((p[0], p[1], p[2]), q_normalize((q[0], q[1], q[2], q[3])))


@pytest.mark.parametrize("version", SUPPORTED_VERSIONS)
@pytest.mark.parametrize("variant", range(len(_variants())))
def test_packet_is_the_encoded_frame(version: tuple[int, int], variant: int) -> None:
    mocap = _variants()[variant]
    offsets = _CFG.load.marker_offsets_frd_m
    objects = FrameSource(mocap, offsets, np.random.default_rng(11))
    packed = FrameSource(mocap, offsets, np.random.default_rng(11))
    poses = np.random.default_rng(5)
    sent = 0
    for k in range(300):
        drone, load = _pose(poses), _pose(poses)
        t_s = 1234.5 + k * 0.004
        frame = objects.frame(k, t_s, drone, load)
        packet = packed.packet(k, t_s, drone, load, version)
        if frame is None:
            assert packet is None
            continue
        assert packet == encode_frame(frame, version), f"frame {k}"
        sent += 1
    assert objects.stats == packed.stats
    assert sent > 200
    if mocap.dropout_probability > 0.0:
        assert packed.stats.dropouts_started > 0 and packed.stats.frames_lost > 0
