"""Quadrotor with a slung load on a cable that can go slack: the mock's own physics.

Written independently of ``policies.models`` (the tests compare the two).

Model
-----
* **Drone**: a point mass ``M`` (NED, gravity ``+g e_z``) pushed by the
  collective thrust along its body ``-z`` axis, linear + quadratic drag on the
  air-relative velocity, optional wind. Its attitude follows the commanded one
  (an :class:`AttitudeCommand` with a normalized thrust) through a transport
  delay (``drone.attitude_delay_s``, rounded up to whole sub-steps) and a
  first-order lag (``attitude_time_constant_s``, stepped exactly as a slerp by
  ``1 - exp(-h / tau)``); the collective thrust has its own first-order lag.
  The commanded tilt is clipped to ``drone.max_tilt_deg`` and the thrust to
  ``[0, thrust_to_weight * M g]``.
* **Cable**: inextensible and unilateral, modelled as a constraint with slack
  detection (the choice of ArduPilot's SIM_SLUP is a stiff ramp over 10 cm;
  a constraint needs no stiff spring, so RK4 runs at the frame rate). At the
  start of every sub-step the cable is *taut* if the load is at the cable's
  length, not moving inwards and the constraint tension is positive; then the
  tension is the one that keeps ``|p_l - p_d| = l`` (for ``l' = 0``)::

      T = mu_r ( n.(F_l/m - F_d/M) + (|v_rel|^2 - l'^2) / l ),  mu_r = M m / (M + m)

  acting as ``+T n`` on the drone and ``-T n`` on the load (``n`` from drone to
  load). Otherwise the cable is *slack* (``T = 0``) and the load flies freely;
  when it reaches the full length moving outwards, an impulse removes the
  relative radial velocity (times ``1 + load.cable_restitution``), conserving
  momentum: the slack-to-taut snap. After each taut sub-step positions and
  velocities are projected back onto the constraint (mass-weighted), which
  removes RK4's drift. With a taut cable, no drag and the drone's altitude
  held, the planar motion is the driver-load of ``eq:qq1``/``eq:qq2``.
* **Ground** at ``z = 0`` (NED): a drone pressed against it is *landed*
  (position fixed, velocity zero, so it cannot slide or sink); a load on the
  ground cannot go below it and its horizontal speed decays at
  ``physics.ground_friction_1_s``.
* **Cable-length change** (:meth:`SlungLoadPhysics.set_cable_length`): a
  longer cable pays out at once (the load falls slack, then snaps taut); a
  shorter one reels in at ``load.cable_reel_rate_m_s`` through the same
  constraint with ``l' < 0``.

Integration: classical RK4 on drone and load positions and velocities with
the thrust vector held over a sub-step; ``step(dt)`` uses
``ceil(dt / physics.max_substep_s)`` equal sub-steps. All randomness (wind
gusts) comes from the injected ``numpy.random.Generator``. The inner loop is
written on Python floats: numpy calls on 3-vectors would cost more than the
arithmetic.
"""

from __future__ import annotations

import math
import struct
from collections import deque
from collections.abc import Sequence
from typing import Final, NamedTuple

import numpy as np
from mypy_extensions import mypyc_attr
from numpy.typing import NDArray

from sitl_mock.geometry import (
    IDENTITY_Q,
    Quat,
    Vec3,
    as_quat,
    body_rates_from_quats,
    q_body_z_ned,
    q_from_euler,
    q_limit_tilt,
    q_normalize,
    q_slerp,
)
from sitl_mock.vehicle_config import VehicleConfig

Array = NDArray[np.float64]

_R_TOL_M: Final = 1e-6
"""Distance below the cable length still counted as at full length."""
_VR_TOL_M_S: Final = 1e-3
"""Inward radial speed above which a load at full length is leaving it (slack)."""
_GROUND_TOL_M: Final = 1e-9
_PACK_STATE = struct.Struct("=25d").pack
"""The 25 floats of a state snapshot as native doubles (numpy reads them without copying)."""
_TENSION_TOL: Final = 1e-9
"""Tension below this fraction of the load's weight counts as none (round-off in free fall)."""


class _AttitudeCommandFields(NamedTuple):
    q_wxyz: Quat
    thrust_nd: float


@mypyc_attr(native_class=False)  # a tuple subclass: a Python class under mypyc too
class AttitudeCommand(_AttitudeCommandFields):
    """Attitude setpoint: ``q_wxyz`` body FRD -> NED (normalized on creation), thrust 0..1.

    ``q_wxyz`` may be given as any 4-sequence or (4,) array; it is kept as a
    ``(w, x, y, z)`` float tuple (what the physics reads). ``thrust_nd`` is the
    collective thrust as a fraction of the maximum thrust (SET_ATTITUDE_TARGET's
    thrust field); the physics clips it to [0, 1]. Raises ValueError on a
    non-finite or zero quaternion or a non-finite thrust. Immutable: a named
    tuple (the controller builds one per frame; a frozen dataclass costs more to
    build); ``_replace`` would skip the validation, so build a new one instead.
    """

    __slots__ = ()

    def __new__(cls, q_wxyz: Quat | Array | Sequence[float], thrust_nd: float) -> AttitudeCommand:
        # a 4-tuple of floats (the controller's output) skips numpy's conversion
        q = q_normalize(q_wxyz) if type(q_wxyz) is tuple and len(q_wxyz) == 4 else as_quat(q_wxyz)  # type: ignore[arg-type]
        thrust = float(thrust_nd)
        if not math.isfinite(thrust):
            raise ValueError(f"thrust_nd must be finite, got {thrust_nd!r}")
        return _AttitudeCommandFields.__new__(cls, q, thrust)  # mypyc has no super().__new__ here

    @staticmethod
    def level(thrust_nd: float = 0.0, yaw_rad: float = 0.0) -> AttitudeCommand:
        """Level attitude at heading ``yaw_rad`` with the given thrust."""
        return AttitudeCommand(q_from_euler(0.0, 0.0, yaw_rad), thrust_nd)


def _read_only_zeros3() -> Array:
    z = np.zeros(3)
    z.flags.writeable = False
    return z


_ZEROS3 = _read_only_zeros3()


class PhysicsState(NamedTuple):
    """Snapshot of the simulated vehicle at ``t_s``; arrays are (3,) NED or (4,) wxyz.

    ``drone_rates_rad_s`` are body FRD rates (mean over the last step),
    ``thrust_n`` the collective thrust produced, ``landed`` True when the drone
    rests on the ground, ``cable_taut`` True when the cable carries tension.
    Immutable: a named tuple (built once per frame: a tenth of a frozen
    dataclass's construction cost); the arrays :meth:`SlungLoadPhysics.step`
    returns are read-only views. ``state._replace(...)`` gives a modified copy.
    """

    t_s: float
    drone_pos_ned_m: Array
    drone_vel_ned_m_s: Array
    drone_q_wxyz: Array
    drone_rates_rad_s: Array
    load_pos_ned_m: Array
    load_vel_ned_m_s: Array
    cable_taut: bool
    thrust_n: float
    landed: bool
    cable_length_m: float = 0.0
    cable_tension_n: float = 0.0
    drone_acc_ned_m_s2: Array = _ZEROS3
    wind_ned_m_s: Array = _ZEROS3

    @property
    def cable_vector_ned_m(self) -> Array:
        """Load position relative to the drone."""
        return self.load_pos_ned_m - self.drone_pos_ned_m


def hover_state(cfg: VehicleConfig, pos_ned_m: Vec3 | Array, yaw_rad: float = 0.0) -> PhysicsState:
    """The drone hovering at ``pos_ned_m`` with the load hanging still ``l`` below it."""
    p = tuple(float(v) for v in np.asarray(pos_ned_m, dtype=np.float64).reshape(3))
    l = cfg.load.cable_length_m
    return PhysicsState(
        t_s=0.0,
        drone_pos_ned_m=np.array(p),
        drone_vel_ned_m_s=np.zeros(3),
        drone_q_wxyz=np.array(q_from_euler(0.0, 0.0, yaw_rad)),
        drone_rates_rad_s=np.zeros(3),
        load_pos_ned_m=np.array((p[0], p[1], p[2] + l)),
        load_vel_ned_m_s=np.zeros(3),
        cable_taut=True,
        thrust_n=(cfg.drone.mass_kg + cfg.load.mass_kg) * cfg.physics.gravity_m_s2,
        landed=False,
        cable_length_m=l,
        cable_tension_n=cfg.load.mass_kg * cfg.physics.gravity_m_s2,
    )


def ground_state(cfg: VehicleConfig, pos_ned_m: Vec3 | Array = (0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> PhysicsState:
    """The drone landed at ``pos_ned_m`` (z = 0) with the load on the ground under it."""
    p = np.asarray(pos_ned_m, dtype=np.float64).reshape(3).copy()
    p[2] = 0.0
    return PhysicsState(
        t_s=0.0,
        drone_pos_ned_m=p,
        drone_vel_ned_m_s=np.zeros(3),
        drone_q_wxyz=np.array(q_from_euler(0.0, 0.0, yaw_rad)),
        drone_rates_rad_s=np.zeros(3),
        load_pos_ned_m=p.copy(),
        load_vel_ned_m_s=np.zeros(3),
        cable_taut=False,
        thrust_n=0.0,
        landed=True,
        cable_length_m=cfg.load.cable_length_m,
    )


def initial_state(cfg: VehicleConfig) -> PhysicsState:
    """The start state the vehicle file asks for (``physics.initial_*``)."""
    ph = cfg.physics
    if ph.initial_load_hanging:
        return hover_state(cfg, ph.initial_drone_pos_ned_m, ph.initial_yaw_rad)
    return ground_state(cfg, ph.initial_drone_pos_ned_m, ph.initial_yaw_rad)


class SlungLoadPhysics:
    """The simulated drone and load; advance with :meth:`step` (see the module docstring)."""

    def __init__(
        self,
        cfg: VehicleConfig,
        rng: np.random.Generator,
        initial: PhysicsState | None = None,
    ) -> None:
        self.cfg = cfg
        self._rng = rng
        d, ld, ph = cfg.drone, cfg.load, cfg.physics
        self._M = d.mass_kg
        self._m = ld.mass_kg
        self._g = ph.gravity_m_s2
        self._max_thrust_n = cfg.max_thrust_n
        self._max_tilt_rad = math.radians(d.max_tilt_deg)
        self._kl_d = d.drag_linear_n_s_m
        self._kq_d = d.drag_quadratic_n_s2_m2
        self._kq_l = ld.drag_quadratic_n_s2_m2
        self._restitution = ld.cable_restitution
        self._reel_rate = ld.cable_reel_rate_m_s
        self._drone_held = False
        self._delay_s = d.attitude_delay_s
        self._wind_on = cfg.wind.enabled
        self._dt_cached = -1.0
        self._step_constants: tuple[int, float, float, float] = (1, 0.0, 1.0, 1.0)
        self._tension_min = _TENSION_TOL * self._m * self._g
        self._k = self._force_constants()
        self._gust: list[float] = [0.0, 0.0, 0.0]
        self.reset(initial if initial is not None else initial_state(cfg))

    # ------------------------------------------------------------------ control surface

    def reset(self, state: PhysicsState) -> None:
        """Put the vehicle in ``state`` (commands in flight are forgotten)."""
        self._t = float(state.t_s)
        self._pd = [float(v) for v in state.drone_pos_ned_m]
        self._vd = [float(v) for v in state.drone_vel_ned_m_s]
        self._pl = [float(v) for v in state.load_pos_ned_m]
        self._vl = [float(v) for v in state.load_vel_ned_m_s]
        self._q: Quat = as_quat(state.drone_q_wxyz)
        self._thrust_n = float(state.thrust_n)
        self._l = float(state.cable_length_m) if state.cable_length_m > 0 else self.cfg.load.cable_length_m
        self._l_target = self._l
        self._queue: deque[tuple[float, Quat, float]] = deque()
        self._applied: tuple[Quat, float] = (self._q, self._thrust_n)
        self._taut = bool(state.cable_taut)
        self._landed = bool(state.landed)
        self._tension_n = float(state.cable_tension_n)
        self._acc_d: Vec3 = (0.0, 0.0, 0.0)
        self._state = state

    @property
    def state(self) -> PhysicsState:
        """The latest snapshot."""
        return self._state

    @property
    def cable_length_m(self) -> float:
        """The cable's current length (moves towards the target while reeling in)."""
        return self._l

    def set_cable_length(self, l_m: float) -> None:
        """Change the cable length in flight (a fault): longer at once, shorter by reeling in."""
        l_m = float(l_m)
        if not (math.isfinite(l_m) and 0.01 <= l_m <= 50.0):
            raise ValueError(f"cable length must be finite and in [0.01, 50] m, got {l_m!r}")
        self._l_target = l_m
        if l_m >= self._l:
            self._l = l_m

    @property
    def load_mass_kg(self) -> float:
        """The load's current mass."""
        return self._m

    def set_load_mass(self, m_kg: float) -> None:
        """Change the load's mass (SIM_SLUP_WEIGHT); takes effect from the next sub-step."""
        m_kg = float(m_kg)
        if not (math.isfinite(m_kg) and 1e-4 <= m_kg <= 100.0):
            raise ValueError(f"load mass must be finite and in [1e-4, 100] kg, got {m_kg!r}")
        self._m = m_kg
        self._tension_min = _TENSION_TOL * m_kg * self._g
        self._k = self._force_constants()

    def _force_constants(self) -> tuple[float, float, float, float, float, float, float, float]:
        """``(M, m, M g, m g, drone linear drag, drone quadratic drag, load drag, M m / (M + m))`` for :meth:`_acc`."""
        M, m, g = self._M, self._m, self._g
        return (M, m, M * g, m * g, self._kl_d, self._kq_d, self._kq_l, M * m / (M + m))

    def set_drone_held(self, held: bool) -> None:
        """Clamp the drone in place (a test gantry): only the load moves."""
        self._drone_held = bool(held)

    # ------------------------------------------------------------------ stepping

    def step(self, dt_s: float, cmd: AttitudeCommand) -> PhysicsState:
        """Advance by ``dt_s`` seconds under ``cmd`` (applied after the transport delay)."""
        if not (math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
            raise ValueError(f"dt_s must be finite and in (0, 1] s, got {dt_s!r}")
        q_cmd = q_limit_tilt(cmd.q_wxyz, self._max_tilt_rad)
        t_nd = cmd.thrust_nd
        thrust_cmd = (0.0 if t_nd < 0.0 else (1.0 if t_nd > 1.0 else t_nd)) * self._max_thrust_n
        self._queue.append((self._t + self._delay_s, q_cmd, thrust_cmd))

        if dt_s != self._dt_cached:
            self._cache_step_constants(dt_s)
        n_sub, h, a_att, a_thr = self._step_constants
        wind = self._wind_step(dt_s) if self._wind_on else (0.0, 0.0, 0.0)
        q_start = self._q
        v_start = tuple(self._vd)
        for _ in range(n_sub):
            queue = self._queue
            while queue and queue[0][0] <= self._t + 1e-9:
                _, qa, ta = queue.popleft()
                self._applied = (qa, ta)
            q_target, thrust_target = self._applied
            self._q = q_slerp(self._q, q_target, a_att) if a_att < 1.0 else q_target
            self._thrust_n += a_thr * (thrust_target - self._thrust_n)
            bz = q_body_z_ned(self._q)
            f = (-self._thrust_n * bz[0], -self._thrust_n * bz[1], -self._thrust_n * bz[2])
            self._substep(h, f, wind)
            self._t += h
        rates = body_rates_from_quats(q_start, self._q, dt_s)
        vd = self._vd
        self._acc_d = ((vd[0] - v_start[0]) / dt_s, (vd[1] - v_start[1]) / dt_s, (vd[2] - v_start[2]) / dt_s)
        # one read-only array over packed bytes, eight views: cheaper than eight small arrays
        buf = np.frombuffer(_PACK_STATE(*self._pd, *vd, *self._q, *rates, *self._pl, *self._vl, *self._acc_d, *wind))
        # positional (the field order of PhysicsState): cheaper than fourteen keywords
        self._state = PhysicsState(
            self._t,
            buf[0:3],  # drone_pos_ned_m
            buf[3:6],  # drone_vel_ned_m_s
            buf[6:10],  # drone_q_wxyz
            buf[10:13],  # drone_rates_rad_s
            buf[13:16],  # load_pos_ned_m
            buf[16:19],  # load_vel_ned_m_s
            self._taut,
            self._thrust_n,
            self._landed,
            self._l,
            self._tension_n,
            buf[19:22],  # drone_acc_ned_m_s2
            buf[22:25],  # wind_ned_m_s
        )
        return self._state

    def _cache_step_constants(self, dt_s: float) -> None:
        """Sub-step count and length and the lag factors for steps of ``dt_s`` (usually constant)."""
        n_sub = max(1, math.ceil(dt_s / self.cfg.physics.max_substep_s - 1e-9))
        h = dt_s / n_sub
        tau_att = self.cfg.drone.attitude_time_constant_s
        tau_thr = self.cfg.drone.thrust_time_constant_s
        a_att = 1.0 - math.exp(-h / tau_att) if tau_att > 0.0 else 1.0
        a_thr = 1.0 - math.exp(-h / tau_thr) if tau_thr > 0.0 else 1.0
        self._step_constants = (n_sub, h, a_att, a_thr)
        self._dt_cached = dt_s

    def _wind_step(self, dt_s: float) -> Vec3:
        """Mean wind plus a first-order Gauss-Markov gust, advanced by ``dt_s``."""
        w = self.cfg.wind
        if not w.enabled:
            return (0.0, 0.0, 0.0)
        if w.gust_std_m_s > 0.0:
            a = math.exp(-dt_s / w.gust_time_constant_s)
            s = w.gust_std_m_s * math.sqrt(1.0 - a * a)
            noise = self._rng.standard_normal(3)
            self._gust = [a * self._gust[i] + s * float(noise[i]) for i in range(3)]
        m = w.mean_ned_m_s
        return (m[0] + self._gust[0], m[1] + self._gust[1], m[2] + self._gust[2])

    # ------------------------------------------------------------------ one sub-step

    def _substep(self, h: float, f: Vec3, wind: Vec3) -> None:
        pd, vd, pl, vl = self._pd, self._vd, self._pl, self._vl
        # cable length: reel in towards a shorter target
        ldot = -self._reel_rate if self._l_target < self._l else 0.0
        # contact mode of the drone, decided for the whole sub-step
        fixed = self._drone_held
        if not fixed and pd[2] >= -_GROUND_TOL_M and vd[2] >= -_GROUND_TOL_M:
            d = (pl[0] - pd[0], pl[1] - pd[1], pl[2] - pd[2])
            _, a0 = self._taut_mode((0.0, 0.0, 0.0), vl, d, pl[2], f, wind, False, ldot)
            if a0 is None:
                a0 = self._acc(0.0, 0.0, 0.0, vl[0], vl[1], vl[2], d[0], d[1], d[2], pl[2], f, wind, False, False, 0.0)
            if a0[2] >= 0.0:
                fixed = True
        self._landed = fixed and not self._drone_held
        if fixed:
            vd[0] = vd[1] = vd[2] = 0.0
            if self._landed:
                pd[2] = 0.0
        vdx, vdy, vdz = vd
        vlx, vly, vlz = vl
        dx, dy, dz = pl[0] - pd[0], pl[1] - pd[1], pl[2] - pd[2]
        plz = pl[2]
        taut, a1 = self._taut_mode(vd, vl, (dx, dy, dz), plz, f, wind, fixed, ldot)
        acc = self._acc
        if a1 is None:
            a1 = acc(vdx, vdy, vdz, vlx, vly, vlz, dx, dy, dz, plz, f, wind, taut, fixed, ldot)
        tension_start = a1[6]
        # RK4 on (p_d, v_d, p_l, v_l); a position's rate at a stage is that stage's velocity
        hh = 0.5 * h
        v2 = (vdx + hh * a1[0], vdy + hh * a1[1], vdz + hh * a1[2], vlx + hh * a1[3], vly + hh * a1[4], vlz + hh * a1[5])
        a2 = acc(
            v2[0], v2[1], v2[2], v2[3], v2[4], v2[5],
            dx + hh * (vlx - vdx), dy + hh * (vly - vdy), dz + hh * (vlz - vdz), plz + hh * vlz,
            f, wind, taut, fixed, ldot,
        )  # fmt: skip
        v3 = (vdx + hh * a2[0], vdy + hh * a2[1], vdz + hh * a2[2], vlx + hh * a2[3], vly + hh * a2[4], vlz + hh * a2[5])
        a3 = acc(
            v3[0], v3[1], v3[2], v3[3], v3[4], v3[5],
            dx + hh * (v2[3] - v2[0]), dy + hh * (v2[4] - v2[1]), dz + hh * (v2[5] - v2[2]), plz + hh * v2[5],
            f, wind, taut, fixed, ldot,
        )  # fmt: skip
        v4 = (vdx + h * a3[0], vdy + h * a3[1], vdz + h * a3[2], vlx + h * a3[3], vly + h * a3[4], vlz + h * a3[5])
        a4 = acc(
            v4[0], v4[1], v4[2], v4[3], v4[4], v4[5],
            dx + h * (v3[3] - v3[0]), dy + h * (v3[4] - v3[1]), dz + h * (v3[5] - v3[2]), plz + h * v3[5],
            f, wind, taut, fixed, ldot,
        )  # fmt: skip
        h6 = h / 6.0
        # the RK4 sums, unrolled (drone position, drone velocity, load position, load velocity)
        pd[0] += h6 * (vdx + 2.0 * (v2[0] + v3[0]) + v4[0])
        pd[1] += h6 * (vdy + 2.0 * (v2[1] + v3[1]) + v4[1])
        pd[2] += h6 * (vdz + 2.0 * (v2[2] + v3[2]) + v4[2])
        vd[0] += h6 * (a1[0] + 2.0 * (a2[0] + a3[0]) + a4[0])
        vd[1] += h6 * (a1[1] + 2.0 * (a2[1] + a3[1]) + a4[1])
        vd[2] += h6 * (a1[2] + 2.0 * (a2[2] + a3[2]) + a4[2])
        pl[0] += h6 * (vlx + 2.0 * (v2[3] + v3[3]) + v4[3])
        pl[1] += h6 * (vly + 2.0 * (v2[4] + v3[4]) + v4[4])
        pl[2] += h6 * (vlz + 2.0 * (v2[5] + v3[5]) + v4[5])
        vl[0] += h6 * (a1[3] + 2.0 * (a2[3] + a3[3]) + a4[3])
        vl[1] += h6 * (a1[4] + 2.0 * (a2[4] + a3[4]) + a4[4])
        vl[2] += h6 * (a1[5] + 2.0 * (a2[5] + a3[5]) + a4[5])
        self._tension_n = tension_start
        if ldot < 0.0:
            self._l = max(self._l_target, self._l + ldot * h)
        snapped = self._project_cable(taut, fixed, ldot)
        self._taut = (taut and self._tension_n > self._tension_min) or snapped
        self._ground_contact(h, fixed)

    def _taut_mode(
        self,
        vd: Sequence[float],
        vl: Sequence[float],
        d: Vec3,
        plz: float,
        f: Vec3,
        wind: Vec3,
        fixed: bool,
        ldot: float,
    ) -> tuple[bool, tuple[float, ...] | None]:
        """Cable taut at the start of a sub-step: at full length, not moving in, tension > 0.

        Returns the mode and, when taut, the accelerations there (RK4's first stage).
        """
        dx, dy, dz = d
        r = math.sqrt(dx * dx + dy * dy + dz * dz)
        if r < self._l - _R_TOL_M or r <= 0.0:
            return False, None
        vr = (dx * (vl[0] - vd[0]) + dy * (vl[1] - vd[1]) + dz * (vl[2] - vd[2])) / r
        if vr < ldot - _VR_TOL_M_S:
            return False, None
        a = self._acc(vd[0], vd[1], vd[2], vl[0], vl[1], vl[2], dx, dy, dz, plz, f, wind, True, fixed, ldot)
        if a[6] > self._tension_min:
            return True, a
        return False, None

    def _acc(
        self,
        vdx: float, vdy: float, vdz: float,
        vlx: float, vly: float, vlz: float,
        dx: float, dy: float, dz: float,
        plz: float,
        f: Vec3,
        wind: Vec3,
        taut: bool,
        fixed: bool,
        ldot: float,
    ) -> tuple[float, float, float, float, float, float, float]:
        """Accelerations of drone and load, and the cable tension, at one RK4 stage.

        Only the velocities, the cable vector ``d = p_l - p_d`` and the load's
        height enter the forces, so a stage is described by those alone.
        """  # fmt: skip
        M, m, Mg, mg, kl_d, kq_d, kq_l, mu_r = self._k
        wx, wy, wz = wind
        # drone forces: thrust, gravity, drag on the air-relative velocity
        rx, ry, rz = vdx - wx, vdy - wy, vdz - wz
        cd = kl_d + kq_d * math.sqrt(rx * rx + ry * ry + rz * rz)
        fdx, fdy, fdz = f[0] - cd * rx, f[1] - cd * ry, f[2] + Mg - cd * rz
        # load forces: gravity, drag
        rx, ry, rz = vlx - wx, vly - wy, vlz - wz
        cd = kq_l * math.sqrt(rx * rx + ry * ry + rz * rz)
        flx, fly, flz = -cd * rx, -cd * ry, mg - cd * rz
        if taut:
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            nx, ny, nz = dx / r, dy / r, dz / r
            wx, wy, wz = vlx - vdx, vly - vdy, vlz - vdz
            v2 = (wx * wx + wy * wy + wz * wz - ldot * ldot) / r
            if fixed:
                tension = nx * flx + ny * fly + nz * flz + m * v2
            else:
                tension = mu_r * (
                    nx * (flx / m - fdx / M) + ny * (fly / m - fdy / M) + nz * (flz / m - fdz / M) + v2
                )
            if tension < 0.0:
                tension = 0.0
            alz = (flz - tension * nz) / m
            if plz >= -_GROUND_TOL_M and alz > 0.0:  # the ground holds the load up
                alz = 0.0
            if fixed:
                return (0.0, 0.0, 0.0, (flx - tension * nx) / m, (fly - tension * ny) / m, alz, tension)
            return (
                (fdx + tension * nx) / M,
                (fdy + tension * ny) / M,
                (fdz + tension * nz) / M,
                (flx - tension * nx) / m,
                (fly - tension * ny) / m,
                alz,
                tension,
            )
        # slack: no tension (the same expressions with T = 0)
        alz = (flz - 0.0) / m
        if plz >= -_GROUND_TOL_M and alz > 0.0:  # the ground holds the load up
            alz = 0.0
        if fixed:
            return (0.0, 0.0, 0.0, (flx - 0.0) / m, (fly - 0.0) / m, alz, 0.0)
        return ((fdx + 0.0) / M, (fdy + 0.0) / M, (fdz + 0.0) / M, (flx - 0.0) / m, (fly - 0.0) / m, alz, 0.0)

    def _project_cable(self, taut: bool, fixed: bool, ldot: float) -> bool:
        """Enforce ``|p_l - p_d| <= l``: back onto the constraint (taut) or snap taut (slack).

        Returns True when a slack cable snapped taut in this sub-step.
        """
        pd, vd, pl, vl = self._pd, self._vd, self._pl, self._vl
        dx, dy, dz = pl[0] - pd[0], pl[1] - pd[1], pl[2] - pd[2]
        r = math.sqrt(dx * dx + dy * dy + dz * dz)
        if r <= 0.0 or (not taut and r <= self._l):
            return False
        nx, ny, nz = dx / r, dy / r, dz / r
        wd = 0.0 if fixed else self._m / (self._M + self._m)  # share of a correction the drone takes
        wl = 1.0 - wd
        err = r - self._l
        a, b = wd * err, wl * err
        pd[0] += a * nx
        pd[1] += a * ny
        pd[2] += a * nz
        pl[0] -= b * nx
        pl[1] -= b * ny
        pl[2] -= b * nz
        vr = nx * (vl[0] - vd[0]) + ny * (vl[1] - vd[1]) + nz * (vl[2] - vd[2]) - ldot
        if taut:
            dv = vr  # stay on the constraint
        elif vr > 0.0:
            dv = (1.0 + self._restitution) * vr  # slack-to-taut snap
        else:
            return True
        a, b = wd * dv, wl * dv
        vd[0] += a * nx
        vd[1] += a * ny
        vd[2] += a * nz
        vl[0] -= b * nx
        vl[1] -= b * ny
        vl[2] -= b * nz
        return not taut

    def _ground_contact(self, h: float, fixed: bool) -> None:
        pd, vd, pl, vl = self._pd, self._vd, self._pl, self._vl
        if not self._drone_held and pd[2] > 0.0:
            pd[2] = 0.0
            vd[2] = min(vd[2], 0.0)
        if pl[2] >= 0.0:
            pl[2] = 0.0
            vl[2] = min(vl[2], 0.0)
            decay = math.exp(-self.cfg.physics.ground_friction_1_s * h)
            vl[0] *= decay
            vl[1] *= decay


__all__ = [
    "IDENTITY_Q",
    "AttitudeCommand",
    "PhysicsState",
    "SlungLoadPhysics",
    "ground_state",
    "hover_state",
    "initial_state",
]
