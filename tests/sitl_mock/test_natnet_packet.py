"""FrameSource.packet (the emitter's template path) is encode_frame(FrameSource.frame(...)).

Two sources with the same seed see the same poses: one builds MocapFrame
objects and encodes them, the other packs directly. Every version, with
noise, latency, dropouts (sent invalid or omitted), lost frames and a frozen
tracker, must give the same bytes, the same lost frames and the same counters.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sitl_mock.geometry import q_from_euler, q_normalize
from sitl_mock.natnet import SUPPORTED_VERSIONS, FrameSource, Pose, encode_frame, poses_from_state
from sitl_mock.physics import AttitudeCommand, SlungLoadPhysics, hover_state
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


@pytest.mark.parametrize("variant", range(len(_variants())))
def test_packet_from_state_is_the_packet_of_its_poses(variant: int) -> None:
    """The server's path (a physics snapshot, no Pose objects) gives the bytes and draws of the Pose path."""
    mocap = _variants()[variant]
    offsets = _CFG.load.marker_offsets_frd_m
    by_pose = FrameSource(mocap, offsets, np.random.default_rng(3))
    by_state = FrameSource(mocap, offsets, np.random.default_rng(3))
    physics = SlungLoadPhysics(_CFG, np.random.default_rng(0), hover_state(_CFG, (0.0, 0.0, -1.0)))
    tilt = AttitudeCommand(q_from_euler(0.15, -0.1, 0.3), 0.6)
    for k in range(300):
        state = physics.step(0.004, tilt if k < 100 else AttitudeCommand.level(0.55))
        drone, load = poses_from_state(state)
        t_s = 50.0 + k * 0.004
        assert by_state.packet_from_state(k, t_s, state) == by_pose.packet(k, t_s, drone, load), f"frame {k}"
    assert by_state.stats == by_pose.stats


@pytest.mark.parametrize("variant", range(len(_variants())))
def test_a_frame_sent_ahead_of_its_state_is_the_same_frame(variant: int) -> None:
    """packet_ahead, then record_state once the step ran: the bytes, draws and counters of
    packet_from_state after the step (the vehicle's order with a positive latency)."""
    mocap = _variants()[variant]
    offsets = _CFG.load.marker_offsets_frd_m
    after = FrameSource(mocap, offsets, np.random.default_rng(9))
    ahead = FrameSource(mocap, offsets, np.random.default_rng(9))
    physics = SlungLoadPhysics(_CFG, np.random.default_rng(0), hover_state(_CFG, (0.0, 0.0, -1.0)))
    tilt = AttitudeCommand(q_from_euler(0.1, 0.2, -0.4), 0.62)
    sent_ahead = 0
    for k in range(300):
        t_s = 7.0 + k * 0.004
        go_ahead = ahead.can_send_ahead
        early = ahead.packet_ahead(k, t_s) if go_ahead else None
        state = physics.step(0.004, tilt if k % 50 < 25 else AttitudeCommand.level(0.5))
        expected = after.packet_from_state(k, t_s, state)
        if go_ahead:
            sent_ahead += 1
            assert early == expected, f"frame {k}"
            ahead.record_state(t_s, state)
        else:
            assert ahead.packet_from_state(k, t_s, state) == expected, f"frame {k}"
    assert ahead.stats == after.stats
    if mocap.latency_s > 0.0:
        assert sent_ahead == 299  # all but the first, which has nothing earlier to show
    else:
        assert sent_ahead == 0  # without latency a frame shows its own state: it cannot go first


@pytest.mark.parametrize("version", [(3, 0), (4, 1)])
def test_a_pose_beyond_float32_raises_as_the_encoder_does(version: tuple[int, int]) -> None:
    mocap = dataclasses.replace(_CFG.mocap, noise_pos_m=0.0, noise_att_rad=0.0, latency_s=0.0)
    offsets = _CFG.load.marker_offsets_frd_m
    objects = FrameSource(mocap, offsets, np.random.default_rng(0))
    packed = FrameSource(mocap, offsets, np.random.default_rng(0))
    far = Pose((1e39, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
    frame = objects.frame(1, 0.0, far, far)
    assert frame is not None
    with pytest.raises(OverflowError):
        encode_frame(frame, version)
    with pytest.raises(OverflowError):
        packed.packet(1, 0.0, far, far, version)
    odd = Pose((math.inf, 0.0, math.nan), (1.0, 0.0, 0.0, 0.0))  # not finite: packed as they are
    frame = objects.frame(2, 0.004, odd, odd)
    assert frame is not None
    assert packed.packet(2, 0.004, odd, odd, version) == encode_frame(frame, version)
