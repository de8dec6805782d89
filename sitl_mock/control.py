"""PX4-like multicopter position control: position P -> velocity PID -> acceleration -> attitude.

The structure of PX4's ``PositionControl`` (``mc_pos_control``):

1. position P: ``v_sp = v_ff + K_p (p_sp - p)`` per axis (NaN or None = that
   input absent), horizontal speed limited to ``MPC_XY_VEL_MAX``, vertical to
   ``MPC_Z_VEL_MAX_UP`` / ``_DN``;
2. velocity PID: ``a_sp = a_ff + K_v (v_sp - v) + integral - K_d v_dot``, with
   PX4's anti-windup (vertical: stop integrating into a saturated thrust;
   horizontal: tracking anti-reset windup with gain ``2 / K_v``);
3. acceleration to thrust: the body z axis along ``(-a_x, -a_y, g)`` (PX4's
   decoupled horizontal/vertical mode), tilt limited to ``MPC_TILTMAX_AIR``,
   collective thrust ``(a_z h / g - h) / cos(tilt)`` from the hover-thrust
   estimate ``h``; vertical thrust has priority, a horizontal margin
   ``MPC_THR_XY_MARG`` is kept;
4. thrust vector and yaw setpoint to a quaternion (``bodyzToAttitude``).

The hover thrust ``h`` starts at ``MPC_THR_HOVER`` and is estimated in flight
from the measured vertical acceleration (a first-order filter standing for
PX4's hover-thrust estimator); changes of ``h`` are absorbed by the vertical
integrator as PX4's ``updateHoverThrust`` does. An :class:`AttitudeCommand`
setpoint passes straight through. Everything is plain float arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import cast

import numpy as np
from numpy.typing import NDArray

from sitl_mock.geometry import Vec3, q_body_z_ned, q_from_body_z_yaw, q_yaw
from sitl_mock.physics import AttitudeCommand, PhysicsState
from sitl_mock.vehicle_config import ControllerConfig, VehicleConfig

Array = NDArray[np.float64]
_NAN = float("nan")


def _vec_or_none(v: Array | tuple[float, ...] | list[float] | None, what: str) -> Array | None:
    if v is None:
        return None
    if type(v) is tuple and len(v) == 3:  # what the setpoint decoder builds
        a, b, c = v
        vals = [float(a), float(b), float(c)]
    elif isinstance(v, np.ndarray):
        # a float64 (3,) array (what the decoders build) converts as is
        vals = v.tolist() if v.dtype == np.float64 and v.shape == (3,) else np.asarray(v, dtype=np.float64).reshape(-1).tolist()
    else:
        vals = [float(x) for x in v]
    if len(vals) != 3:
        raise ValueError(f"{what} needs 3 components, got {len(vals)}")
    if math.isinf(vals[0]) or math.isinf(vals[1]) or math.isinf(vals[2]):
        raise ValueError(f"{what} must not be infinite (NaN means: not controlled), got {vals}")
    arr = np.array(vals)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, slots=True)
class Setpoint:
    """A PX4 trajectory setpoint in local NED: any of position, velocity, acceleration, yaw.

    ``None`` (or a NaN component) means "not controlled". PX4's multicopter
    combinations are position, velocity, acceleration, position + velocity
    feed-forward, position + velocity + acceleration feed-forward. ``yaw_rad``
    None holds the current heading.
    """

    pos_ned_m: Array | None = None
    vel_ned_m_s: Array | None = None
    acc_ned_m_s2: Array | None = None
    yaw_rad: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "pos_ned_m", _vec_or_none(self.pos_ned_m, "pos_ned_m"))
        object.__setattr__(self, "vel_ned_m_s", _vec_or_none(self.vel_ned_m_s, "vel_ned_m_s"))
        object.__setattr__(self, "acc_ned_m_s2", _vec_or_none(self.acc_ned_m_s2, "acc_ned_m_s2"))
        if self.yaw_rad is not None:
            yaw = float(self.yaw_rad)
            if not math.isfinite(yaw):
                raise ValueError(f"yaw_rad must be finite or None, got {self.yaw_rad!r}")
            object.__setattr__(self, "yaw_rad", yaw)
        if self.pos_ned_m is None and self.vel_ned_m_s is None and self.acc_ned_m_s2 is None:
            raise ValueError("a setpoint needs a position, a velocity or an acceleration")

    @classmethod
    def from_triples(
        cls, pos_ned_m: Vec3 | None, vel_ned_m_s: Vec3 | None, acc_ned_m_s2: Vec3 | None, yaw_rad: float | None
    ) -> Setpoint:
        """A setpoint from plain float triples (what the MAVLink decoder builds), validated as any other."""
        return cls(cast(Array, pos_ned_m), cast(Array, vel_ned_m_s), cast(Array, acc_ned_m_s2), yaw_rad)


def _triple(v: Array | None) -> Vec3:
    if v is None:
        return (_NAN, _NAN, _NAN)
    a, b, c = v.tolist()
    return (a, b, c)


#: PX4 parameter name -> ControllerConfig field, for the parameter protocol.
PX4_PARAM_FIELDS: dict[str, str] = {
    "MPC_XY_P": "xy_p",
    "MPC_Z_P": "z_p",
    "MPC_XY_VEL_P_ACC": "xy_vel_p_acc",
    "MPC_XY_VEL_I_ACC": "xy_vel_i_acc",
    "MPC_XY_VEL_D_ACC": "xy_vel_d_acc",
    "MPC_Z_VEL_P_ACC": "z_vel_p_acc",
    "MPC_Z_VEL_I_ACC": "z_vel_i_acc",
    "MPC_Z_VEL_D_ACC": "z_vel_d_acc",
    "MPC_XY_VEL_MAX": "xy_vel_max_m_s",
    "MPC_Z_VEL_MAX_UP": "z_vel_max_up_m_s",
    "MPC_Z_VEL_MAX_DN": "z_vel_max_dn_m_s",
    "MPC_TILTMAX_AIR": "tilt_max_deg",
    "MPC_THR_MIN": "thr_min_nd",
    "MPC_THR_MAX": "thr_max_nd",
    "MPC_THR_XY_MARG": "thr_xy_margin_nd",
    "MPC_THR_HOVER": "hover_thrust_nd",
}


class CascadedController:
    """PX4-like position/velocity/acceleration controller producing attitude + thrust."""

    def __init__(self, cfg: VehicleConfig) -> None:
        self._g = cfg.physics.gravity_m_s2
        self.gains = cfg.controller
        self.reset()

    # ------------------------------------------------------------------ configuration

    @property
    def gains(self) -> ControllerConfig:
        """The gains in use (a :class:`ControllerConfig`)."""
        return self._gains

    @gains.setter
    def gains(self, gains: ControllerConfig) -> None:
        self._gains = gains
        self._tilt_max_rad = math.radians(gains.tilt_max_deg)

    def apply_px4_param(self, name: str, value: float) -> bool:
        """Set one gain by its PX4 name; False if this controller has no such parameter."""
        field_name = PX4_PARAM_FIELDS.get(name)
        if field_name is None:
            return False
        if not math.isfinite(float(value)):
            raise ValueError(f"{name} must be finite, got {value!r}")
        self.gains = replace(self._gains, **{field_name: float(value)})  # type: ignore[arg-type]
        if name == "MPC_THR_HOVER":
            self._hover = float(value)
        return True

    @property
    def hover_thrust_nd(self) -> float:
        """The current hover-thrust estimate (normalized)."""
        return self._hover

    def reset(self) -> None:
        """Forget integrators, filters and the held heading; hover thrust back to MPC_THR_HOVER."""
        self._vel_int = [0.0, 0.0, 0.0]
        self._vel_dot = [0.0, 0.0, 0.0]
        self._prev_vel: Vec3 | None = None
        self._yaw_hold: float | None = None
        self._hover = self._gains.hover_thrust_nd
        self._last_thrust_nd = 0.0
        self._acc_sp: Vec3 = (0.0, 0.0, 0.0)
        self._active = False

    # ------------------------------------------------------------------ update

    def update(self, state: PhysicsState, sp: Setpoint | AttitudeCommand, dt_s: float) -> AttitudeCommand:
        """One control period: the attitude command for ``state`` and ``sp`` (``dt_s`` since the last)."""
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
        if isinstance(sp, AttitudeCommand):
            self._active = False
            self._prev_vel = None
            self._last_thrust_nd = sp.thrust_nd
            return sp
        if not self._active:
            self._vel_int = [0.0, 0.0, 0.0]
            self._vel_dot = [0.0, 0.0, 0.0]
            self._active = True
        gn, g = self._gains, self._g
        px, py, pz = state.drone_pos_ned_m.tolist()
        vx, vy, vz = state.drone_vel_ned_m_s.tolist()
        qw, qx, qy, qz = state.drone_q_wxyz.tolist()
        q = (qw, qx, qy, qz)
        self._estimate(state, (vx, vy, vz), q, dt_s)

        # 1. position P (+ velocity feed-forward), per axis
        spx, spy, spz = _triple(sp.pos_ned_m)
        vfx, vfy, vfz = _triple(sp.vel_ned_m_s)
        vsx = _p_axis(spx, px, vfx, gn.xy_p)
        vsy = _p_axis(spy, py, vfy, gn.xy_p)
        vsz = _p_axis(spz, pz, vfz, gn.z_p)
        if vsx == vsx and vsy == vsy:  # not NaN: limit the horizontal speed
            n = math.hypot(vsx, vsy)
            if n > gn.xy_vel_max_m_s:
                vsx, vsy = vsx * gn.xy_vel_max_m_s / n, vsy * gn.xy_vel_max_m_s / n
        if vsz == vsz:
            vsz = min(max(vsz, -gn.z_vel_max_up_m_s), gn.z_vel_max_dn_m_s)

        # 2. velocity PID + acceleration feed-forward
        afx, afy, afz = _triple(sp.acc_ned_m_s2)
        ex, ey, ez = vsx - vx, vsy - vy, vsz - vz  # NaN where no velocity setpoint
        vi, vdot = self._vel_int, self._vel_dot
        ax = _add_nan(afx, gn.xy_vel_p_acc * ex + vi[0] - gn.xy_vel_d_acc * vdot[0])
        ay = _add_nan(afy, gn.xy_vel_p_acc * ey + vi[1] - gn.xy_vel_d_acc * vdot[1])
        az = _add_nan(afz, gn.z_vel_p_acc * ez + vi[2] - gn.z_vel_d_acc * vdot[2])
        ax, ay, az = (0.0 if ax != ax else ax), (0.0 if ay != ay else ay), (0.0 if az != az else az)
        self._acc_sp = (ax, ay, az)

        # 3. acceleration -> thrust vector (PX4 _accelerationControl, decoupled)
        h = self._hover
        bx, by, bz = _limit_tilt_up(-ax, -ay, g, self._tilt_max_rad)
        thrust_ned_z = az * (h / g) - h
        collective = min(thrust_ned_z / bz, -gn.thr_min_nd)
        tx, ty, tz = bx * collective, by * collective, bz * collective

        # saturation: vertical priority, horizontal margin (PX4 _velocityControl)
        if (tz >= -gn.thr_min_nd and ez >= 0.0) or (tz <= -gn.thr_max_nd and ez <= 0.0):
            ez = 0.0
        txy = math.hypot(tx, ty)
        alloc_xy = min(txy, gn.thr_xy_margin_nd)
        tz = max(tz, -math.sqrt(max(gn.thr_max_nd**2 - alloc_xy**2, 0.0)))
        txy_max = math.sqrt(max(gn.thr_max_nd**2 - tz * tz, 0.0))
        if txy > txy_max:
            tx, ty = tx / txy * txy_max, ty / txy * txy_max
        # tracking anti-reset windup, horizontal
        k = g / h
        apx, apy = tx * k, ty * k
        if ax * ax + ay * ay > apx * apx + apy * apy:
            arw = 2.0 / gn.xy_vel_p_acc if gn.xy_vel_p_acc > 0.0 else 0.0
            ex -= arw * (ax - apx)
            ey -= arw * (ay - apy)
        if not state.landed:
            lim = gn.vel_int_limit_m_s2
            if ex == ex:  # not NaN
                vi[0] = _clip(vi[0] + gn.xy_vel_i_acc * ex * dt_s, lim)
            if ey == ey:
                vi[1] = _clip(vi[1] + gn.xy_vel_i_acc * ey * dt_s, lim)
            if ez == ez:
                vi[2] = _clip(vi[2] + gn.z_vel_i_acc * ez * dt_s, lim)

        # 4. thrust vector + yaw -> attitude
        yaw = self._yaw_setpoint(sp, q)
        thrust_nd = math.sqrt(tx * tx + ty * ty + tz * tz)
        if thrust_nd > 1e-9:
            body_z = (-tx / thrust_nd, -ty / thrust_nd, -tz / thrust_nd)
        else:
            body_z = (0.0, 0.0, 1.0)
        self._last_thrust_nd = thrust_nd
        return AttitudeCommand(q_from_body_z_yaw(body_z, yaw), thrust_nd)  # a float tuple: no numpy conversion

    # ------------------------------------------------------------------ helpers

    def _yaw_setpoint(self, sp: Setpoint, q: tuple[float, float, float, float]) -> float:
        if sp.yaw_rad is not None:
            self._yaw_hold = sp.yaw_rad
        elif self._yaw_hold is None:
            self._yaw_hold = q_yaw(q)
        return self._yaw_hold

    def _estimate(self, state: PhysicsState, vel: Vec3, q: tuple[float, float, float, float], dt_s: float) -> None:
        """Velocity derivative (D term) and the hover-thrust estimate, from successive states."""
        if self._prev_vel is None:
            self._prev_vel = vel
            return
        gn = self._gains
        pv, vdot = self._prev_vel, self._vel_dot
        rx, ry, rz = (vel[0] - pv[0]) / dt_s, (vel[1] - pv[1]) / dt_s, (vel[2] - pv[2]) / dt_s
        self._prev_vel = vel
        tau = gn.vel_d_filter_time_constant_s
        a = 1.0 - math.exp(-dt_s / tau) if tau > 0.0 else 1.0
        vdot[0] += a * (rx - vdot[0])
        vdot[1] += a * (ry - vdot[1])
        vdot[2] += a * (rz - vdot[2])
        if not gn.hover_thrust_estimator or state.landed:
            return
        g = self._g
        az = rz
        thrust_up_nd = self._last_thrust_nd * q_body_z_ned(q)[2]
        if thrust_up_nd < 0.05 or abs(az) > 0.5 * g:
            return
        measured = thrust_up_nd * g / (g - az)
        alpha = dt_s / gn.hover_thrust_time_constant_s
        new = self._hover + min(alpha, 1.0) * (measured - self._hover)
        new = min(max(new, 0.05), 0.95)
        # PX4 updateHoverThrust: the vertical integrator absorbs the change
        a_sp_z = self._acc_sp[2]
        self._vel_int[2] += (a_sp_z - g) * self._hover / new + g - a_sp_z
        self._hover = new


def _clip(v: float, lim: float) -> float:
    return -lim if v < -lim else (lim if v > lim else v)


def _p_axis(p_sp: float, p: float, v_ff: float, k_p: float) -> float:
    """PX4 ``_positionControl`` on one axis: v_ff + k_p (p_sp - p), NaN-aware."""
    if p_sp == p_sp:
        return (v_ff if v_ff == v_ff else 0.0) + k_p * (p_sp - p)
    return v_ff


def _add_nan(a_ff: float, a_fb: float) -> float:
    """PX4 ``addIfNotNan``: the feedback term adds only where it is defined."""
    if a_fb != a_fb:
        return a_ff
    if a_ff != a_ff:
        return a_fb
    return a_ff + a_fb


def _limit_tilt_up(x: float, y: float, z: float, max_tilt_rad: float) -> Vec3:
    """Normalize ``(x, y, z)`` (z > 0 is NED down) and limit its angle to down (``limitTilt``)."""
    n = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / n, y / n, z / n
    tilt = math.acos(max(-1.0, min(1.0, z)))
    if tilt <= max_tilt_rad:
        return (x, y, z)
    hn = math.hypot(x, y)
    s = math.sin(max_tilt_rad)
    return (x / hn * s, y / hn * s, math.cos(max_tilt_rad))
