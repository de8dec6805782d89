"""The vehicle sends each NatNet frame ahead of its physics step when the mocap latency allows.

With a positive latency a frame shows only earlier poses, so the vehicle emits it
before the step and records the step's state afterwards (in lockstep the companion
computes its answer while the step runs). The wire must not tell: a vehicle forced
to emit after the step, flying the same flight from the same seed through noise,
tracking dropouts, lost frames, a scheduled freeze and drop and a cable change,
sends the same NatNet bytes and ends in the same state.
"""

from __future__ import annotations

import dataclasses
import struct
from typing import Any

import numpy as np
import pytest

from sitl_mock.mavlink_client import MavlinkClient
from sitl_mock.mocap_link import MocapLinkConfig, MocapOutput
from sitl_mock.vehicle import MockVehicle, VehicleOptions
from sitl_mock.vehicle_config import VehicleConfig

pytestmark = pytest.mark.timeout(120)


def _vehicle() -> VehicleConfig:
    base = VehicleConfig.default()
    return dataclasses.replace(
        base,
        mocap=dataclasses.replace(
            base.mocap, dropout_probability=0.01, dropout_duration_s=0.02, lost_frame_probability=0.03
        ),
        faults=dataclasses.replace(
            base.faults,
            mocap_freeze_at_s=3.0, mocap_freeze_duration_s=0.2,
            mocap_drop_at_s=4.0, mocap_drop_duration_s=0.1,
            cable_change_at_s=4.5, cable_change_length_m=0.8,
        ),
    )  # fmt: skip


async def _fly(fly: Any) -> tuple[list[bytes], np.ndarray, dict[str, int]]:
    options: VehicleOptions = fly.options(
        mocap=MocapLinkConfig(command_port=0, data_port_target=None), vehicle=_vehicle(), seed=5
    )
    async with MockVehicle.start(options) as v, fly.natnet_frames(v) as frames:
        client = await MavlinkClient.open(v.mavlink_address)
        try:
            client.heartbeat()
            await v.step(1)
            await fly.takeoff_to_offboard(v, client)  # 4.2 s: climbs to 1.5 m
            await fly.stream(v, client, 1.5, pos_ned_m=(0.4, -0.2, -1.2))  # through the faults
        finally:
            client.close()
        s = v.ground_truth
        truth = np.concatenate([s.drone_pos_ned_m, s.drone_vel_ned_m_s, s.load_pos_ned_m, s.load_vel_ned_m_s])
        counts = {"frame": v.frame, "withheld": v._mocap.frames_withheld, "sent": v._mocap.frames_sent}
        return [f for f in frames if struct.unpack_from("<H", f)[0] == 7], truth, counts


async def test_frames_sent_ahead_are_the_frames_sent_after(fly: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = {"ahead": 0}
    emit_ahead = MocapOutput.emit_ahead

    def counted(self: MocapOutput, frame: int, t_s: float) -> bool:
        calls["ahead"] += 1
        return emit_ahead(self, frame, t_s)

    monkeypatch.setattr(MocapOutput, "emit_ahead", counted)
    ahead_frames, ahead_truth, ahead_counts = await _fly(fly)
    assert calls["ahead"] == ahead_counts["frame"] - 1  # every frame but the first went ahead
    monkeypatch.setattr(MocapOutput, "can_emit_ahead", property(lambda self: False))
    after_frames, after_truth, after_counts = await _fly(fly)
    assert ahead_counts == after_counts
    assert ahead_counts["withheld"] == 25  # the scheduled drop: 0.1 s
    assert len(ahead_frames) == len(after_frames) > 1000
    assert ahead_frames == after_frames
    np.testing.assert_array_equal(ahead_truth, after_truth)
