"""State estimation from motion capture, on mocap time: a pure update on a state dataclass.

Inputs per frame: the frame's timestamp, the drone's pose (NED position and body-FRD
to NED quaternion) and the load's tracked point, either possibly missing. Outputs
(:class:`Estimate`): the drone's position and velocity (an alpha-beta filter, the
steady-state Kalman filter of a constant-velocity model, run on the frame
timestamps), the cable attachment point (pose + body offset), the cable direction
``n`` (unit, drone to load), the two-axis swing angles and rates, the cable length
(geometric and dynamic estimates from :mod:`policies.cable`, fed by the wrapper
:class:`companion.estimator.Estimator`) and the mass ratio from the configuration, each with a validity
flag.

Swing angles follow the paper's driver-load sign convention (``eq:qq1``/``eq:qq2``,
see :mod:`policies.models`): the load hangs at ``x - l sin(theta)`` along the
swing axis and ``l cos(theta)`` below the drone, so ``theta > 0`` is the load
*behind* the drone along the axis of motion. With the swing axis ``e_a`` and the
across axis ``e_c = e_z x e_a`` (east for a north axis), ``theta_a =
atan2(-n.e_a, n.e_z)`` and ``theta_c = atan2(-n.e_c, n.e_z)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from policies.smallvec import all_finite

Array = NDArray[np.float64]

_NAN3 = np.full(3, np.nan)
_NAN2 = np.full(2, np.nan)


# --------------------------------------------------------------------------- alpha-beta


@dataclass(frozen=True, slots=True)
class AlphaBetaState:
    """One alpha-beta(-gamma) filter: value ``x`` (k,), rate ``v``, acceleration ``a``, time, count."""

    x: Array
    v: Array
    a: Array
    t_s: float
    n_updates: int = 1


def abg_gains(alpha: float) -> tuple[float, float, float]:
    """Alpha-beta-gamma gains from ``alpha`` (Kalata's steady-state relations).

    ``beta = 2 (2 - alpha) - 4 sqrt(1 - alpha)``, ``gamma = beta^2 / (2 alpha)``:
    the steady-state Kalman filter of a constant-acceleration model, so a
    swinging pendulum's rate is tracked without the lag of an alpha-beta filter.
    """
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    beta = 2.0 * (2.0 - alpha) - 4.0 * math.sqrt(1.0 - alpha)
    return alpha, beta, beta * beta / (2.0 * alpha)


def alpha_beta_update(
    state: AlphaBetaState | None,
    z: Array,
    t_s: float,
    gains: tuple[float, float, float],
    max_gap_s: float,
) -> AlphaBetaState:
    """Fuse the measurement ``z`` taken at ``t_s`` with gains ``(alpha, beta, gamma)``.

    Predict at constant acceleration over ``dt``, then correct the value by
    ``alpha r``, the rate by ``beta r / dt`` and the acceleration by ``2 gamma r /
    dt^2`` (``gamma = 0``: a plain alpha-beta filter). A first sample, a time step
    that is not positive, or a gap longer than ``max_gap_s`` restarts the filter
    at ``z`` with zero rate (a stale rate is worse than none).
    """
    if state is None:
        zero = np.zeros(len(z))
        return AlphaBetaState(x=np.array(z, dtype=np.float64), v=zero, a=zero, t_s=t_s)
    dt = t_s - state.t_s
    if not (0.0 < dt <= max_gap_s):
        zero = np.zeros(len(z))
        return AlphaBetaState(x=np.array(z, dtype=np.float64), v=zero, a=zero, t_s=t_s)
    alpha, beta, gamma = gains
    pred = state.x + state.v * dt + (0.5 * dt * dt) * state.a
    vpred = state.v + state.a * dt
    r = z - pred
    return AlphaBetaState(
        x=pred + alpha * r,
        v=vpred + (beta / dt) * r,
        a=state.a + (2.0 * gamma / (dt * dt)) * r,
        t_s=t_s,
        n_updates=state.n_updates + 1,
    )


def alpha_beta_predict(state: AlphaBetaState, t_s: float) -> Array:
    """Value extrapolated to ``t_s`` at the current rate (not the acceleration: coasting stays tame)."""
    return state.x + state.v * (t_s - state.t_s)


def critical_beta(alpha: float) -> float:
    """``beta = alpha^2 / (2 - alpha)``: the critically damped alpha-beta filter."""
    return alpha * alpha / (2.0 - alpha)


# --------------------------------------------------------------------------- geometry


def quat_to_rot(q_wxyz: Array) -> Array:
    """Rotation matrix (3, 3) of a unit quaternion (w, x, y, z), body to world."""
    w, x, y, z = np.asarray(q_wxyz, dtype=np.float64).tolist()
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 0.0 or not math.isfinite(n):
        raise ValueError(f"not a quaternion: {q_wxyz!r}")
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def tilt_rad(q_wxyz: Array) -> float:
    """Angle between the body's down axis and NED down."""
    w, x, y, z = np.asarray(q_wxyz, dtype=np.float64).tolist()
    n2 = w * w + x * x + y * y + z * z
    c = 1.0 - 2.0 * (x * x + y * y) / n2
    return math.acos(max(-1.0, min(1.0, c)))


def across_axis(axis_ned: Array) -> Array:
    """``e_c = e_z x e_a`` for a horizontal swing axis ``e_a`` (north -> east)."""
    return np.array([-axis_ned[1], axis_ned[0], 0.0])


def swing_angles(n_ned: Array, axis_ned: Array) -> Array:
    """(theta_along, theta_across) of the unit cable direction ``n`` (drone to load)."""
    nz = float(n_ned[2])
    na = float(n_ned[0] * axis_ned[0] + n_ned[1] * axis_ned[1])
    nc = float(-n_ned[0] * axis_ned[1] + n_ned[1] * axis_ned[0])
    return np.array([math.atan2(-na, nz), math.atan2(-nc, nz)])


# --------------------------------------------------------------------------- estimate


@dataclass(frozen=True, slots=True)
class EstimationParams:
    """Fixed inputs of the estimator."""

    swing_axis_ned: Array = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    """Unit horizontal swing axis."""
    attachment_offset_body_m: Array = field(default_factory=lambda: np.zeros(3))
    """Cable attachment in the drone's body frame (FRD)."""
    mass_ratio: float = 0.062 / 0.912
    """mu = m / (M + m) from the configuration."""
    configured_cable_length_m: float = 0.5
    pos_gains: tuple[float, float, float] = field(default_factory=lambda: abg_gains(0.3))
    """Alpha-beta-gamma gains of the drone's position filter."""
    swing_gains: tuple[float, float, float] = field(default_factory=lambda: abg_gains(0.3))
    """Gains of the swing-angle filter (0.04 rad/s rate noise at 0.5 mm mocap noise, l = 0.5 m)."""
    max_gap_s: float = 0.1
    """A longer gap between valid samples restarts the filters."""
    predict_frames: int = 4
    """Frames an estimate may coast on prediction before it is invalid."""
    min_cable_confidence: float = 0.5
    min_cable_m: float = 0.02
    """A drone-to-load distance below this leaves the direction undefined."""


@dataclass(frozen=True, slots=True)
class EstimatorState:
    """Everything the pure update carries from one frame to the next."""

    drone: AlphaBetaState | None = None
    swing: AlphaBetaState | None = None
    q_wxyz: Array = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    drone_stale_frames: int = 0
    load_stale_frames: int = 0
    last_good_drone_t_s: float = math.nan


@dataclass(frozen=True, slots=True)
class Estimate:
    """The estimated state at mocap time ``t_s``; NaN where not valid."""

    t_s: float
    drone_pos_ned_m: Array
    drone_vel_ned_m_s: Array
    drone_valid: bool
    """Position valid (tracked now, or coasting for at most ``predict_frames``)."""
    drone_vel_valid: bool
    drone_q_wxyz: Array
    tilt_rad: float
    attach_ned_m: Array
    cable_dir_ned: Array
    cable_dir_valid: bool
    swing_rad: Array
    """(theta_along, theta_across), the paper's sign convention."""
    swing_rate_rad_s: Array
    swing_valid: bool
    cable_length_m: float
    """The length the homogenization uses (per ``cable_length_source``)."""
    cable_length_sigma_m: float
    cable_length_valid: bool
    cable_length_geometric_m: float
    cable_length_dynamic_m: float
    mass_ratio: float
    drone_stale_frames: int
    load_stale_frames: int
    load_pos_ned_m: Array
    cable_geometric_valid: bool = False
    """Whether each estimator's own length is valid (the dashboard shows only valid ones)."""
    cable_dynamic_valid: bool = False


def estimate_update(
    state: EstimatorState,
    t_s: float,
    drone_pos_ned_m: Array | None,
    drone_q_wxyz: Array | None,
    load_pos_ned_m: Array | None,
    params: EstimationParams,
    cable_length: tuple[float, float, bool] = (math.nan, math.nan, False),
    cable_geometric_m: float = math.nan,
    cable_dynamic_m: float = math.nan,
    cable_geometric_valid: bool = False,
    cable_dynamic_valid: bool = False,
) -> tuple[EstimatorState, Estimate]:
    """One frame: new filter state and the estimate at ``t_s``.

    ``drone_pos_ned_m`` / ``load_pos_ned_m`` are ``None`` when the body is not
    tracked in this frame (or not finite); the filters then coast on their rate
    for ``params.predict_frames`` frames and count the stale frames.
    ``cable_length`` is (length, sigma, valid) of the source chosen upstream.
    """
    drone_ok = drone_pos_ned_m is not None and all_finite(drone_pos_ned_m)
    q_ok = drone_q_wxyz is not None and all_finite(drone_q_wxyz)
    q_ok = q_ok and float(np.dot(drone_q_wxyz, drone_q_wxyz)) > 1e-6  # type: ignore[arg-type]
    load_ok = load_pos_ned_m is not None and all_finite(load_pos_ned_m)

    drone: AlphaBetaState | None
    if drone_ok and q_ok:
        drone = alpha_beta_update(
            state.drone,
            np.asarray(drone_pos_ned_m, dtype=np.float64),
            t_s,
            params.pos_gains,
            params.max_gap_s,
        )
        q = np.asarray(drone_q_wxyz, dtype=np.float64)
        q = q / math.sqrt(float(np.dot(q, q)))
        drone_stale, last_good = 0, t_s
    else:
        drone, q = state.drone, state.q_wxyz
        drone_stale, last_good = state.drone_stale_frames + 1, state.last_good_drone_t_s
    drone_valid = drone is not None and drone_stale <= params.predict_frames
    if drone is not None:
        pos = alpha_beta_predict(drone, t_s) if drone_stale else drone.x
        vel = drone.v
    else:
        pos, vel = _NAN3, _NAN3
    vel_valid = drone_valid and drone is not None and drone.n_updates >= 3

    rot = quat_to_rot(q)
    attach = pos + rot @ params.attachment_offset_body_m

    swing = state.swing
    n = _NAN3
    dir_ok = False
    if load_ok and drone_ok and q_ok:
        d = np.asarray(load_pos_ned_m, dtype=np.float64) - attach
        dist = math.sqrt(float(np.dot(d, d)))
        if dist >= params.min_cable_m:
            n = d / dist
            dir_ok = True
    if dir_ok:
        angles = swing_angles(n, params.swing_axis_ned)
        swing = alpha_beta_update(swing, angles, t_s, params.swing_gains, params.max_gap_s)
        load_stale = 0
    else:
        load_stale = state.load_stale_frames + 1
    swing_valid = swing is not None and load_stale <= params.predict_frames and swing.n_updates >= 3
    if swing is not None:
        ang = alpha_beta_predict(swing, t_s) if load_stale else swing.x
        rate = swing.v
    else:
        ang, rate = _NAN2, _NAN2

    length, sigma, length_ok = cable_length
    new_state = EstimatorState(
        drone=drone,
        swing=swing,
        q_wxyz=q,
        drone_stale_frames=drone_stale,
        load_stale_frames=load_stale,
        last_good_drone_t_s=last_good,
    )
    est = Estimate(
        t_s=t_s,
        drone_pos_ned_m=pos,
        drone_vel_ned_m_s=vel,
        drone_valid=drone_valid,
        drone_vel_valid=vel_valid,
        drone_q_wxyz=q,
        tilt_rad=tilt_rad(q),
        attach_ned_m=attach,
        cable_dir_ned=n,
        cable_dir_valid=dir_ok,
        swing_rad=ang,
        swing_rate_rad_s=rate,
        swing_valid=swing_valid,
        cable_length_m=float(length),
        cable_length_sigma_m=float(sigma),
        cable_length_valid=bool(length_ok) and math.isfinite(length) and length > 0.0,
        cable_length_geometric_m=float(cable_geometric_m),
        cable_length_dynamic_m=float(cable_dynamic_m),
        mass_ratio=params.mass_ratio,
        drone_stale_frames=drone_stale,
        load_stale_frames=load_stale,
        load_pos_ned_m=np.asarray(load_pos_ned_m, dtype=np.float64) if load_ok else _NAN3,
        cable_geometric_valid=bool(cable_geometric_valid),
        cable_dynamic_valid=bool(cable_dynamic_valid),
    )
    return new_state, est


def with_cable_length(est: Estimate, length_m: float, sigma_m: float, valid: bool) -> Estimate:
    """The same estimate with another cable length (e.g. a configured one)."""
    return replace(
        est, cable_length_m=length_m, cable_length_sigma_m=sigma_m, cable_length_valid=valid
    )


# The cable sources and the stateful wrapper live in :mod:`companion.estimator`;
# they are importable from here too.
_ESTIMATOR_NAMES = frozenset(
    {"CableReading", "CableSource", "ConfiguredCable", "PoliciesCable", "Estimator"}
)


def __getattr__(name: str) -> Any:
    if name in _ESTIMATOR_NAMES:
        from companion import estimator

        return getattr(estimator, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
