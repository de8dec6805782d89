"""Pure-core tests of the autopilot: the mode table, PX4 mode encoding, parameters, setpoint decoding."""

from __future__ import annotations

import math
import os
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

os.environ.setdefault("MAVLINK20", "1")

from sitl_mock.geofence import FenceBox, clamp_inside, is_outside
from sitl_mock.modes import (
    TRANSITIONS,
    Event,
    GeofenceAction,
    Mode,
    OffboardLossAction,
    geofence_event,
    landed_state,
    mode_from_custom,
    mode_from_custom_mode,
    next_mode,
    offboard_loss_event,
    system_status,
)
from sitl_mock.params import MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32, ParamStore
from sitl_mock.setpoints import (
    Rejection,
    StreamMeter,
    decode_attitude_target,
    decode_position_target,
)
from sitl_mock.telemetry import TelemetryScheduler

# (mode, event) -> mode, the rows that matter; every other pair leaves the mode unchanged.
TABLE = [
    (Mode.AUTO_LOITER, Event.REQ_OFFBOARD, Mode.OFFBOARD),
    (Mode.AUTO_LOITER, Event.REQ_TAKEOFF, Mode.AUTO_TAKEOFF),
    (Mode.OFFBOARD, Event.REQ_LAND, Mode.AUTO_LAND),
    (Mode.OFFBOARD, Event.REQ_LOITER, Mode.AUTO_LOITER),
    (Mode.POSCTL, Event.REQ_RTL, Mode.AUTO_RTL),
    (Mode.AUTO_TAKEOFF, Event.TAKEOFF_DONE, Mode.AUTO_LOITER),
    (Mode.AUTO_RTL, Event.RTL_ARRIVED, Mode.AUTO_LAND),
    (Mode.OFFBOARD, Event.OFFBOARD_LOST, Mode.AUTO_LOITER),
    (Mode.AUTO_LOITER, Event.OFFBOARD_REGAINED, Mode.OFFBOARD),
    (Mode.AUTO_LOITER, Event.FAILSAFE_LAND, Mode.AUTO_LAND),
    (Mode.AUTO_LOITER, Event.FAILSAFE_RTL, Mode.AUTO_RTL),
    (Mode.OFFBOARD, Event.GEOFENCE_HOLD, Mode.AUTO_LOITER),
    (Mode.OFFBOARD, Event.GEOFENCE_LAND, Mode.AUTO_LAND),
    (Mode.OFFBOARD, Event.GEOFENCE_RTL, Mode.AUTO_RTL),
    # a landing vehicle is never sent back up by a failsafe
    (Mode.AUTO_LAND, Event.FAILSAFE_HOLD, Mode.AUTO_LAND),
    (Mode.AUTO_LAND, Event.GEOFENCE_RTL, Mode.AUTO_LAND),
    # events that do not apply are ignored
    (Mode.AUTO_LOITER, Event.TAKEOFF_DONE, Mode.AUTO_LOITER),
    (Mode.OFFBOARD, Event.RTL_ARRIVED, Mode.OFFBOARD),
    (Mode.AUTO_LAND, Event.OFFBOARD_LOST, Mode.AUTO_LAND),
    (Mode.OFFBOARD, Event.OFFBOARD_REGAINED, Mode.OFFBOARD),
    (Mode.AUTO_LAND, Event.OFFBOARD_REGAINED, Mode.AUTO_LAND),
]


@pytest.mark.parametrize(("mode", "event", "expected"), TABLE)
def test_transition_table(mode: Mode, event: Event, expected: Mode) -> None:
    assert next_mode(mode, event) == expected


def test_every_request_reaches_its_mode_from_everywhere() -> None:
    for source in Mode:
        for target in Mode:
            event = next(e for e in Event if e.name == f"REQ_{target.name.removeprefix('AUTO_')}")
            assert TRANSITIONS[(source, event)] == target


@pytest.mark.parametrize(
    ("mode", "custom_mode"),
    [
        (Mode.MANUAL, 1 << 16),
        (Mode.ALTCTL, 2 << 16),
        (Mode.POSCTL, 3 << 16),
        (Mode.AUTO_TAKEOFF, (4 << 16) | (2 << 24)),
        (Mode.AUTO_LOITER, (4 << 16) | (3 << 24)),
        (Mode.AUTO_RTL, (4 << 16) | (5 << 24)),
        (Mode.AUTO_LAND, (4 << 16) | (6 << 24)),
        (Mode.OFFBOARD, 6 << 16),
    ],
)
def test_px4_custom_mode_encoding(mode: Mode, custom_mode: int) -> None:
    assert mode.custom_mode == custom_mode
    assert mode_from_custom_mode(custom_mode) == mode


def test_unknown_custom_modes() -> None:
    assert mode_from_custom(5, 0) is None  # ACRO
    assert mode_from_custom(4, 4) is None  # AUTO.MISSION
    assert mode_from_custom(9, 0) is None
    assert mode_from_custom(4, 0) == Mode.AUTO_LOITER


@pytest.mark.parametrize(
    ("action", "event"),
    [
        (OffboardLossAction.POSITION, Event.FAILSAFE_LAND),
        (OffboardLossAction.ALTITUDE, Event.FAILSAFE_LAND),
        (OffboardLossAction.MANUAL, Event.FAILSAFE_LAND),
        (OffboardLossAction.RETURN, Event.FAILSAFE_RTL),
        (OffboardLossAction.LAND, Event.FAILSAFE_LAND),
        (OffboardLossAction.HOLD, Event.FAILSAFE_HOLD),
        (OffboardLossAction.TERMINATE, None),
        (OffboardLossAction.DISARM, None),
    ],
)
def test_offboard_loss_actions(action: OffboardLossAction, event: Event | None) -> None:
    assert offboard_loss_event(action) == event


def test_geofence_actions() -> None:
    assert geofence_event(GeofenceAction.HOLD) == Event.GEOFENCE_HOLD
    assert geofence_event(GeofenceAction.LAND) == Event.GEOFENCE_LAND
    assert geofence_event(GeofenceAction.RETURN) == Event.GEOFENCE_RTL
    assert geofence_event(GeofenceAction.WARNING) is None


# ---------------------------------------------------------------------- parameters


@pytest.mark.parametrize(
    ("name", "value", "param_type", "accepted"),
    [
        ("COM_OF_LOSS_T", 2.5, MAV_PARAM_TYPE_REAL32, True),
        ("COM_OF_LOSS_T", -1.0, MAV_PARAM_TYPE_REAL32, False),
        ("COM_OF_LOSS_T", math.nan, MAV_PARAM_TYPE_REAL32, False),
        ("COM_OF_LOSS_T", 2.0, MAV_PARAM_TYPE_INT32, False),
        ("COM_OBL_RC_ACT", 4, MAV_PARAM_TYPE_INT32, True),
        ("COM_OBL_RC_ACT", 8, MAV_PARAM_TYPE_INT32, False),
        ("COM_OBL_RC_ACT", 2.5, MAV_PARAM_TYPE_INT32, False),
        ("COM_OBL_RC_ACT", 4, MAV_PARAM_TYPE_REAL32, False),
        ("NO_SUCH_PARAM", 1.0, MAV_PARAM_TYPE_REAL32, False),
        ("SIM_SLUP_LINELEN", 0.75, MAV_PARAM_TYPE_REAL32, True),
        ("SIM_SLUP_LINELEN", 0.0, MAV_PARAM_TYPE_REAL32, False),
    ],
)
def test_param_validation(name: str, value: float, param_type: int, accepted: bool) -> None:
    store = ParamStore()
    seen: list[tuple[str, float]] = []
    store.add_listener(lambda n, v: seen.append((n, v)))
    before = store.get(name)
    result = store.set(name, value, param_type)
    assert result.accepted == accepted
    if accepted:
        assert store[name] == value and seen == [(name, value)]
    else:
        assert result.reason and seen == []
        if before is not None:
            assert store[name] == before


def test_param_overrides_are_validated() -> None:
    assert ParamStore({"COM_OF_LOSS_T": 0.5})["COM_OF_LOSS_T"] == 0.5
    with pytest.raises(KeyError):
        ParamStore({"NOPE": 1.0})
    with pytest.raises(ValueError, match="COM_OBL_RC_ACT"):
        ParamStore({"COM_OBL_RC_ACT": 9})


# ---------------------------------------------------------------------- setpoints


def _pos_msg(mask: int, frame: int = 1, **kw: float) -> SimpleNamespace:
    base = dict(x=1.0, y=2.0, z=-3.0, vx=0.1, vy=0.2, vz=0.3, afx=0.0, afy=0.0, afz=0.0, yaw=0.5, yaw_rate=0.1)
    base.update(kw)
    return SimpleNamespace(coordinate_frame=frame, type_mask=mask, time_boot_ms=40, **base)


@pytest.mark.parametrize(
    ("mask", "has"),
    [
        (2552, "p"),  # MAVSDK set_position_ned
        (2503, "v"),  # MAVSDK set_velocity_ned
        (2111, "a"),
        (2496, "pv"),
        (2048, "pva"),
    ],
)
def test_position_target_combinations(mask: int, has: str) -> None:
    target = decode_position_target(_pos_msg(mask))
    assert not isinstance(target, Rejection)
    sp = target.setpoint
    assert sp is not None and target.time_boot_ms == 40
    assert (sp.pos_ned_m is not None) == ("p" in has)
    assert (sp.vel_ned_m_s is not None) == ("v" in has)
    assert (sp.acc_ned_m_s2 is not None) == ("a" in has)
    assert sp.yaw_rad == 0.5


@pytest.mark.parametrize(
    "msg",
    [
        _pos_msg(2552, frame=8),  # body frame
        _pos_msg(2552 | 1),  # x ignored but y, z not
        _pos_msg(2552 & ~(8 | 16 | 32) | 1 | 2 | 4 | 64 | 128 | 256 | 512),  # force
        _pos_msg(2552, x=math.nan),
        _pos_msg(2552, yaw=math.inf),
        _pos_msg(2048 | 1 | 2 | 4),  # velocity + acceleration without position
    ],
)
def test_position_target_rejections(msg: SimpleNamespace) -> None:
    assert isinstance(decode_position_target(msg), Rejection)


def test_yaw_rate_target() -> None:
    target = decode_position_target(_pos_msg(1024 | 8 | 16 | 32 | 64 | 128 | 256))
    assert not isinstance(target, Rejection)
    assert target.yaw_rate_rad_s == 0.1 and target.setpoint is not None and target.setpoint.yaw_rad is None


def _att_msg(q: list[float], thrust: float, mask: int = 7) -> SimpleNamespace:
    return SimpleNamespace(type_mask=mask, q=q, thrust=thrust, time_boot_ms=8)


def test_attitude_target() -> None:
    target = decode_attitude_target(_att_msg([1.0, 0.0, 0.0, 0.0], 0.4))
    assert not isinstance(target, Rejection) and target.attitude is not None
    assert target.attitude.thrust_nd == 0.4
    for bad in (
        _att_msg([1.0, 0.0, 0.0, 0.0], 1.5),
        _att_msg([2.0, 0.0, 0.0, 0.0], 0.5),
        _att_msg([math.nan, 0.0, 0.0, 0.0], 0.5),
        _att_msg([1.0, 0.0, 0.0, 0.0], 0.5, mask=128),
    ):
        assert isinstance(decode_attitude_target(bad), Rejection)


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=11, max_size=11),
       st.integers(0, 4095), st.integers(0, 30))
def test_position_decoder_never_raises(values: list[float], mask: int, frame: int) -> None:
    names = ["x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate"]
    decode_position_target(_pos_msg(mask, frame, **dict(zip(names, values, strict=True))))


def test_stream_meter_rate_rule() -> None:
    m = StreamMeter()
    assert not m.is_streaming(0.0, 2.0)
    m.add(0.0)
    assert m.is_streaming(0.1, 2.0)  # one fresh sample: cannot yet prove < 2 Hz
    assert not m.is_streaming(0.6, 2.0)  # stale
    m.add(1.0)  # 1 Hz stream: the last interval is too long
    assert not m.is_streaming(1.05, 2.0)
    for k in range(1, 11):
        m.add(1.0 + 0.1 * k)
    assert m.is_streaming(2.05, 2.0)
    np.testing.assert_allclose(m.rate_hz(2.0), 10.0)


def test_scheduler_intervals() -> None:
    s = TelemetryScheduler({0: 1.0, 30: 10.0})
    due = [s.due(k * 0.05) for k in range(21)]  # 0 .. 1.0 s
    assert sum(0 in d for d in due) == 2 and sum(30 in d for d in due) == 11
    assert s.set_interval(30, -1) and s.interval_us(30) == -1
    assert s.set_interval(30, 20_000) and s.interval_us(30) == 20_000
    assert not s.set_interval(9999, 1000)


@pytest.mark.parametrize(
    ("mode", "armed", "landed", "expected"),
    [
        (Mode.AUTO_LOITER, False, True, 1),  # ON_GROUND
        (Mode.AUTO_TAKEOFF, True, True, 3),  # TAKEOFF (spinning up)
        (Mode.AUTO_TAKEOFF, True, False, 3),
        (Mode.OFFBOARD, True, False, 2),  # IN_AIR
        (Mode.AUTO_LAND, True, False, 4),  # LANDING
        (Mode.AUTO_LAND, True, True, 1),
    ],
)
def test_landed_state(mode: Mode, armed: bool, landed: bool, expected: int) -> None:
    assert landed_state(mode, armed, landed) == expected


@pytest.mark.parametrize(
    ("armed", "failsafe", "terminated", "expected"),
    [(False, False, False, 3), (True, False, False, 4), (True, True, False, 5), (False, True, False, 3),
     (False, False, True, 6)],
)
def test_system_status(armed: bool, failsafe: bool, terminated: bool, expected: int) -> None:
    assert system_status(armed, failsafe, terminated) == expected


def test_geofence_box() -> None:
    box = FenceBox.from_params(ParamStore({"GF_BOX_N_MAX": 2.0, "GF_MAX_VER_DIST": 3.0}))
    home = np.array([1.0, 0.0, 0.0])
    assert not is_outside(box, np.array([2.9, 0.0, -1.0]), home)
    assert is_outside(box, np.array([3.1, 0.0, -1.0]), home)  # 2.1 m north of home
    assert is_outside(box, np.array([0.0, 0.0, -3.5]), home)  # above the ceiling
    np.testing.assert_allclose(clamp_inside(box, np.array([3.5, 0.0, -4.0]), home), [2.7, 0.0, -2.7])

