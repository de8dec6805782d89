"""The mock vehicle's description: one YAML file, validated when loaded.

A vehicle file holds everything the physics, the cascaded controller, the
motion-capture emitter and the fault injector need (airframe, cable and load,
gains, mocap behaviour, wind, faults) plus PX4 parameter overrides for the
autopilot's parameter table. Every section is a frozen dataclass; every field
carries its unit in its name and its allowed range in its metadata, so the
loader checks each value (type, finite, range), rejects unknown keys and names
the offending key in its error (``drone.mass_kg: must be > 0, got -1``).
The default vehicle is the paper's Quanser QDrone (M = 0.85 kg, thrust-to-
weight 1.9) carrying the 62 g three-marker payload on a 0.5 m cable
(``sitl_mock/vehicles/qdrone.yaml``, identical to :meth:`VehicleConfig.default`).
"""

from __future__ import annotations

import functools
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml

SCHEMA_VERSION = 1
VEHICLES_DIR = Path(__file__).resolve().parent / "vehicles"
DEFAULT_VEHICLE_FILE = VEHICLES_DIR / "qdrone.yaml"

T = TypeVar("T")


class VehicleConfigError(ValueError):
    """A vehicle file that does not validate; the message starts with the dotted key."""


def _rng(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
         hi_open: bool = False, doc: str = "") -> dict[str, Any]:
    return {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "doc": doc}


def _f(default: Any, lo: float | None = None, hi: float | None = None, *,
       lo_open: bool = False, hi_open: bool = False, doc: str = "") -> Any:
    """A dataclass field with a range: ``lo <= v <= hi`` (``<`` where open)."""
    return field(default=default, metadata=_rng(lo, hi, lo_open=lo_open, hi_open=hi_open, doc=doc))


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True, slots=True)
class DroneConfig:
    """Airframe: mass, thrust, the attitude loop's response, limits and drag."""

    mass_kg: float = _f(0.85, 0.0, 100.0, lo_open=True, doc="drone mass M")
    thrust_to_weight: float = _f(1.9, 1.0, 10.0, lo_open=True, doc="max thrust / (M g)")
    attitude_time_constant_s: float = _f(0.05, 0.0, 2.0, doc="first-order lag of the attitude response (0: none)")
    attitude_delay_s: float = _f(0.01, 0.0, 1.0, doc="transport delay of attitude and thrust commands")
    thrust_time_constant_s: float = _f(0.02, 0.0, 2.0, doc="first-order lag of the collective thrust (0: none)")
    max_tilt_deg: float = _f(60.0, 1.0, 89.0, doc="tilt the attitude loop can reach (commands beyond are clipped)")
    drag_linear_n_s_m: float = _f(0.05, 0.0, 100.0, doc="linear drag coefficient")
    drag_quadratic_n_s2_m2: float = _f(0.02, 0.0, 100.0, doc="quadratic drag coefficient")


@dataclass(frozen=True, slots=True)
class LoadConfig:
    """The slung load and its cable (an inextensible line that can go slack)."""

    mass_kg: float = _f(0.062, 0.0, 100.0, lo_open=True, doc="load mass m")
    cable_length_m: float = _f(0.5, 0.01, 50.0, doc="cable length l")
    drag_quadratic_n_s2_m2: float = _f(0.0005, 0.0, 10.0, doc="quadratic drag coefficient of the load")
    cable_restitution: float = _f(0.0, 0.0, 1.0, doc="radial restitution when a slack cable snaps taut (0: inelastic)")
    cable_reel_rate_m_s: float = _f(0.5, 0.0, 10.0, lo_open=True, doc="rate at which a shortened cable reels in")
    marker_offsets_frd_m: tuple[tuple[float, float, float], ...] = field(
        default=((0.02, 0.0, -0.01), (-0.01, 0.0173, -0.01), (-0.01, -0.0173, -0.01)),
        metadata=_rng(-1.0, 1.0, doc="the payload's three markers, body FRD offsets"),
    )


@dataclass(frozen=True, slots=True)
class PhysicsConfig:
    """Integration and environment."""

    gravity_m_s2: float = _f(9.81, 0.0, 30.0, lo_open=True, doc="gravitational acceleration")
    max_substep_s: float = _f(0.004, 1e-5, 0.02, doc="longest RK4 sub-step; step(dt) splits dt into equal sub-steps")
    ground_friction_1_s: float = _f(20.0, 0.0, 1000.0, doc="decay rate of a grounded load's horizontal speed")
    initial_drone_pos_ned_m: tuple[float, float, float] = field(
        default=(0.0, 0.0, 0.0), metadata=_rng(-1000.0, 0.0, doc="start position (z <= 0: on or above the ground)"))
    initial_yaw_rad: float = _f(0.0, -math.pi, math.pi, doc="start heading")
    initial_load_hanging: bool = field(default=False, metadata=_rng(doc="start hovering with the load hanging still (else landed, load on the ground)"))


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """PX4 multicopter position control gains (PX4 parameter names in the docs)."""

    xy_p: float = _f(0.95, 0.0, 10.0, doc="MPC_XY_P [1/s]")
    z_p: float = _f(1.0, 0.0, 10.0, doc="MPC_Z_P [1/s]")
    xy_vel_p_acc: float = _f(1.8, 0.0, 20.0, doc="MPC_XY_VEL_P_ACC [1/s]")
    xy_vel_i_acc: float = _f(0.4, 0.0, 60.0, doc="MPC_XY_VEL_I_ACC [1/s^2]")
    xy_vel_d_acc: float = _f(0.2, 0.0, 5.0, doc="MPC_XY_VEL_D_ACC [-]")
    z_vel_p_acc: float = _f(4.0, 0.0, 30.0, doc="MPC_Z_VEL_P_ACC [1/s]")
    z_vel_i_acc: float = _f(2.0, 0.0, 30.0, doc="MPC_Z_VEL_I_ACC [1/s^2]")
    z_vel_d_acc: float = _f(0.0, 0.0, 5.0, doc="MPC_Z_VEL_D_ACC [-]")
    xy_vel_max_m_s: float = _f(12.0, 0.0, 50.0, lo_open=True, doc="MPC_XY_VEL_MAX")
    z_vel_max_up_m_s: float = _f(3.0, 0.0, 20.0, lo_open=True, doc="MPC_Z_VEL_MAX_UP")
    z_vel_max_dn_m_s: float = _f(1.5, 0.0, 20.0, lo_open=True, doc="MPC_Z_VEL_MAX_DN")
    tilt_max_deg: float = _f(45.0, 1.0, 89.0, doc="MPC_TILTMAX_AIR")
    thr_min_nd: float = _f(0.05, 0.0, 0.5, doc="MPC_THR_MIN")
    thr_max_nd: float = _f(1.0, 0.1, 1.0, doc="MPC_THR_MAX")
    thr_xy_margin_nd: float = _f(0.3, 0.0, 0.5, doc="MPC_THR_XY_MARG: thrust kept for horizontal control")
    hover_thrust_nd: float = _f(0.5, 0.05, 0.95, doc="MPC_THR_HOVER: the estimator's start value")
    hover_thrust_estimator: bool = field(default=True, metadata=_rng(doc="MPC_USE_HTE"))
    hover_thrust_time_constant_s: float = _f(1.0, 0.01, 100.0, doc="estimator's filter time constant")
    vel_d_filter_time_constant_s: float = _f(0.02, 0.0, 1.0, doc="low-pass on the velocity derivative (D term)")
    vel_int_limit_m_s2: float = _f(5.0, 0.0, 50.0, doc="bound on each axis of the velocity integrator")


@dataclass(frozen=True, slots=True)
class MocapConfig:
    """The motion-capture emitter: rate, imperfections, NatNet identity."""

    rate_hz: float = _f(250.0, 1.0, 2000.0, doc="frame rate")
    noise_pos_m: float = _f(0.0005, 0.0, 1.0, doc="std of the position noise per axis")
    noise_att_rad: float = _f(0.002, 0.0, 1.0, doc="std of the attitude noise per axis (small rotation)")
    latency_s: float = _f(0.004, 0.0, 1.0, doc="delay from the physics instant to the frame's emission")
    dropout_probability: float = _f(0.0, 0.0, 1.0, doc="per-frame chance that a body starts a tracking dropout")
    dropout_duration_s: float = _f(0.1, 0.0, 60.0, doc="length of one dropout")
    dropout_omits_body: bool = field(default=False, metadata=_rng(doc="a dropped body is left out of the frame (else sent with tracking-valid False)"))
    lost_frame_probability: float = _f(0.0, 0.0, 1.0, doc="per-frame chance that the datagram is not sent")
    frozen: bool = field(default=False, metadata=_rng(doc="send the same poses forever (a frozen tracker)"))
    natnet_version: tuple[int, int, int, int] = field(default=(4, 1, 0, 0), metadata=_rng(0, 255, doc="NatNet bitstream version"))
    server_name: str = field(default="Motive", metadata=_rng(doc="server application name"))
    drone_body_id: int = _f(1, 1, 65535, doc="rigid body id of the drone")
    load_body_id: int = _f(2, 1, 65535, doc="rigid body id of the load")
    drone_marker_offsets_frd_m: tuple[tuple[float, float, float], ...] = field(
        default=((0.1, 0.0, -0.05), (-0.1, 0.08, -0.05), (-0.1, -0.08, -0.05), (0.0, 0.0, -0.08)),
        metadata=_rng(-2.0, 2.0, doc="the drone's markers, body FRD offsets"),
    )


@dataclass(frozen=True, slots=True)
class WindConfig:
    """Mean wind plus Gauss-Markov gusts (first-order, per axis)."""

    enabled: bool = field(default=False, metadata=_rng(doc="apply wind"))
    mean_ned_m_s: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), metadata=_rng(-50.0, 50.0, doc="mean wind"))
    gust_std_m_s: float = _f(0.0, 0.0, 20.0, doc="stationary std of the gust per axis")
    gust_time_constant_s: float = _f(2.0, 0.01, 600.0, doc="correlation time of the gusts")


@dataclass(frozen=True, slots=True)
class FaultsConfig:
    """Faults injected from the vehicle file (times from the simulation start; None: never)."""

    link_loss_probability: float = _f(0.0, 0.0, 1.0, doc="per-datagram chance a MAVLink datagram is dropped")
    link_corrupt_probability: float = _f(0.0, 0.0, 1.0, doc="per-datagram chance of a flipped byte")
    link_delay_s: float = _f(0.0, 0.0, 10.0, doc="added one-way MAVLink delay")
    link_down_at_s: float | None = _f(None, 0.0, None, doc="the MAVLink link goes silent at this time")
    link_down_duration_s: float = _f(1.0, 0.0, 3600.0, doc="for this long")
    mocap_freeze_at_s: float | None = _f(None, 0.0, None, doc="mocap repeats its last frame from this time")
    mocap_freeze_duration_s: float = _f(1.0, 0.0, 3600.0, doc="for this long")
    mocap_drop_at_s: float | None = _f(None, 0.0, None, doc="mocap sends nothing from this time")
    mocap_drop_duration_s: float = _f(0.3, 0.0, 3600.0, doc="for this long")
    cable_change_at_s: float | None = _f(None, 0.0, None, doc="the cable length changes at this time")
    cable_change_length_m: float = _f(0.75, 0.01, 50.0, doc="to this length")


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """A whole vehicle file. ``params`` are PX4 parameter overrides (name -> value)."""

    schema_version: int = _f(SCHEMA_VERSION, SCHEMA_VERSION, SCHEMA_VERSION, doc="file format version")
    name: str = field(default="qdrone", metadata=_rng(doc="vehicle name"))
    description: str = field(default="", metadata=_rng(doc="free text"))
    drone: DroneConfig = field(default_factory=DroneConfig)
    load: LoadConfig = field(default_factory=LoadConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    mocap: MocapConfig = field(default_factory=MocapConfig)
    wind: WindConfig = field(default_factory=WindConfig)
    faults: FaultsConfig = field(default_factory=FaultsConfig)
    params: Mapping[str, float] = field(default_factory=dict, metadata=_rng(doc="PX4 parameter overrides"))

    @property
    def max_thrust_n(self) -> float:
        """Maximum collective thrust ``thrust_to_weight * M * g``."""
        return self.drone.thrust_to_weight * self.drone.mass_kg * self.physics.gravity_m_s2

    @property
    def hover_thrust_nd(self) -> float:
        """Normalized thrust that holds drone and hanging load: ``(M + m) g / max thrust``."""
        return (self.drone.mass_kg + self.load.mass_kg) * self.physics.gravity_m_s2 / self.max_thrust_n

    @staticmethod
    def default() -> VehicleConfig:
        """The paper's QDrone with its 62 g load on a 0.5 m cable (``vehicles/qdrone.yaml``, read once)."""
        return _default_vehicle()

    @staticmethod
    def from_yaml(path: str | Path) -> VehicleConfig:
        """Load and validate a vehicle file; raises :class:`VehicleConfigError` naming the key."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise VehicleConfigError(f"{p}: cannot read vehicle file: {exc}") from exc
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise VehicleConfigError(f"{p}: not valid YAML: {exc}") from exc
        return VehicleConfig.from_mapping(data, source=str(p))

    @staticmethod
    def from_mapping(data: Any, source: str = "<mapping>") -> VehicleConfig:
        """Validate a parsed mapping (e.g. from YAML). Missing keys take their defaults."""
        if not isinstance(data, Mapping):
            raise VehicleConfigError(f"{source}: a vehicle file must be a mapping, got {type(data).__name__}")
        if "schema_version" not in data:
            raise VehicleConfigError(f"schema_version: missing (this loader reads version {SCHEMA_VERSION})")
        version = data["schema_version"]
        if isinstance(version, bool) or version != SCHEMA_VERSION:
            raise VehicleConfigError(
                f"schema_version: unsupported version {version!r} (this loader reads {SCHEMA_VERSION})"
            )
        cfg = _build(VehicleConfig, data, "")
        _cross_check(cfg)
        return cfg

    def to_mapping(self) -> dict[str, Any]:
        """Plain dict/list form, suitable for ``yaml.safe_dump`` and round-trips through :meth:`from_mapping`."""
        return _dump(self)  # type: ignore[no-any-return]


# --------------------------------------------------------------------------- validation


@functools.cache
def _default_vehicle() -> VehicleConfig:
    return VehicleConfig.from_yaml(DEFAULT_VEHICLE_FILE)


def _key(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _check_range(key: str, v: float, meta: Mapping[str, Any]) -> None:
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (v <= lo if meta.get("lo_open") else v < lo):
        op = ">" if meta.get("lo_open") else ">="
        raise VehicleConfigError(f"{key}: must be {op} {lo}, got {v}")
    if hi is not None and (v >= hi if meta.get("hi_open") else v > hi):
        op = "<" if meta.get("hi_open") else "<="
        raise VehicleConfigError(f"{key}: must be {op} {hi}, got {v}")


def _number(key: str, v: Any, meta: Mapping[str, Any], integer: bool) -> float | int:
    if isinstance(v, bool) or not isinstance(v, int | float):
        kind = "an integer" if integer else "a number"
        raise VehicleConfigError(f"{key}: must be {kind}, got {v!r}")
    if integer and not (isinstance(v, int) or float(v).is_integer()):
        raise VehicleConfigError(f"{key}: must be an integer, got {v!r}")
    if not math.isfinite(float(v)):
        raise VehicleConfigError(f"{key}: must be finite, got {v!r}")
    out: float | int = int(v) if integer else float(v)
    _check_range(key, float(out), meta)
    return out


def _value(key: str, tp: Any, v: Any, meta: Mapping[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    if is_dataclass(tp):
        if not isinstance(v, Mapping):
            raise VehicleConfigError(f"{key}: must be a mapping, got {v!r}")
        return _build(tp, v, key)  # type: ignore[arg-type]
    if origin in (typing.Union, types.UnionType):
        members = [a for a in typing.get_args(tp) if a is not type(None)]
        if v is None:
            return None
        return _value(key, members[0], v, meta)
    if tp is bool:
        if not isinstance(v, bool):
            raise VehicleConfigError(f"{key}: must be true or false, got {v!r}")
        return v
    if tp is float or tp is int:
        return _number(key, v, meta, integer=tp is int)
    if tp is str:
        if not isinstance(v, str):
            raise VehicleConfigError(f"{key}: must be a string, got {v!r}")
        return v
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(v, list | tuple):
            raise VehicleConfigError(f"{key}: must be a list, got {v!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            if len(v) == 0:
                raise VehicleConfigError(f"{key}: must not be empty")
            return tuple(_value(f"{key}[{i}]", args[0], x, meta) for i, x in enumerate(v))
        if len(v) != len(args):
            raise VehicleConfigError(f"{key}: must have {len(args)} entries, got {len(v)}")
        return tuple(_value(f"{key}[{i}]", a, x, meta) for i, (a, x) in enumerate(zip(args, v, strict=True)))
    if origin is Mapping:
        if not isinstance(v, Mapping):
            raise VehicleConfigError(f"{key}: must be a mapping of names to numbers, got {v!r}")
        out: dict[str, float] = {}
        for name, x in v.items():
            if not isinstance(name, str) or not name or len(name) > 16:
                raise VehicleConfigError(f"{key}: parameter names are strings of 1..16 characters, got {name!r}")
            out[name] = float(_number(f"{key}.{name}", x, {}, integer=False))
        return types.MappingProxyType(out)
    raise VehicleConfigError(f"{key}: unsupported field type {tp!r}")  # a programming error


def _build(cls: type[T], data: Mapping[str, Any], prefix: str) -> T:
    hints = typing.get_type_hints(cls)
    known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    for k in data:
        if k not in known:
            raise VehicleConfigError(
                f"{_key(prefix, str(k))}: unknown key (known: {', '.join(sorted(known))})"
            )
    kwargs: dict[str, Any] = {}
    for f in fields(cls):  # type: ignore[arg-type]
        key = _key(prefix, f.name)
        if f.name in data:
            kwargs[f.name] = _value(key, hints[f.name], data[f.name], f.metadata)
        elif f.default is MISSING and f.default_factory is MISSING:
            raise VehicleConfigError(f"{key}: missing")
    return cls(**kwargs)


def _cross_check(cfg: VehicleConfig) -> None:
    """Rules that tie fields together; each error names the key to change."""
    if cfg.hover_thrust_nd >= 1.0:
        raise VehicleConfigError(
            f"drone.thrust_to_weight: {cfg.drone.thrust_to_weight} cannot lift drone and load "
            f"(needs > {(cfg.drone.mass_kg + cfg.load.mass_kg) / cfg.drone.mass_kg:.3f})"
        )
    if cfg.controller.thr_min_nd >= cfg.controller.thr_max_nd:
        raise VehicleConfigError("controller.thr_min_nd: must be below controller.thr_max_nd")
    ph = cfg.physics
    if ph.initial_load_hanging and ph.initial_drone_pos_ned_m[2] > -cfg.load.cable_length_m:
        raise VehicleConfigError(
            "physics.initial_drone_pos_ned_m: a hanging load needs the drone at least "
            f"load.cable_length_m = {cfg.load.cable_length_m} m above the ground (z <= -l)"
        )
    if cfg.mocap.drone_body_id == cfg.mocap.load_body_id:
        raise VehicleConfigError("mocap.load_body_id: must differ from mocap.drone_body_id")


def _dump(obj: Any) -> Any:
    if is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _dump(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, tuple):
        return [_dump(x) for x in obj]
    if isinstance(obj, Mapping):
        return {str(k): _dump(v) for k, v in obj.items()}
    return obj


def px4_params(cfg: VehicleConfig) -> dict[str, float]:
    """The PX4 parameters this vehicle file implies (gains, slung-load sim) with ``params`` on top."""
    c = cfg.controller
    out = {
        "MPC_XY_P": c.xy_p,
        "MPC_Z_P": c.z_p,
        "MPC_XY_VEL_P_ACC": c.xy_vel_p_acc,
        "MPC_XY_VEL_I_ACC": c.xy_vel_i_acc,
        "MPC_XY_VEL_D_ACC": c.xy_vel_d_acc,
        "MPC_Z_VEL_P_ACC": c.z_vel_p_acc,
        "MPC_Z_VEL_I_ACC": c.z_vel_i_acc,
        "MPC_Z_VEL_D_ACC": c.z_vel_d_acc,
        "MPC_TILTMAX_AIR": c.tilt_max_deg,
        "MPC_XY_VEL_MAX": c.xy_vel_max_m_s,
        "MPC_Z_VEL_MAX_UP": c.z_vel_max_up_m_s,
        "MPC_Z_VEL_MAX_DN": c.z_vel_max_dn_m_s,
        "SIM_SLUP_LINELEN": cfg.load.cable_length_m,
        "SIM_SLUP_WEIGHT": cfg.load.mass_kg,
    }
    out.update(cfg.params)
    return out
