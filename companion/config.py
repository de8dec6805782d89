"""The companion's configuration: one YAML file, frozen dataclasses, checked on load.

The file has ``schema_version`` and the sections ``mocap``, ``link``, ``vehicle``,
``policy``, ``mission``, ``safety``, ``logs`` and ``status``; every key is optional
and defaults to the paper's set-up (Quanser QDrone, M = 0.85 kg, a 62 g load on a
0.5 m cable, OptiTrack at 250 Hz with its default Y-up axes, PX4 reached on
``udpin:127.0.0.1:14540``). Unknown keys are rejected and every error names the
key path and the problem (``ConfigError: safety.tilt_max_deg: must be in (0, 60],
got 75``). ``companion/companion.example.yaml`` is the annotated reference.
The generic YAML-to-dataclass checking lives in :mod:`companion.yaml_schema`.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from companion.yaml_schema import ConfigError as ConfigError  # re-exported
from companion.yaml_schema import build_dataclass, require, to_plain

SCHEMA_VERSION: int = 1
"""The one schema this module reads."""

Vec3 = tuple[float, float, float]


class UpAxis(enum.Enum):
    """Which mocap axis points up (OptiTrack's default is Y-up)."""

    Y = "y"
    Z = "z"


class LoadSource(enum.Enum):
    """How the load's point is measured: a rigid body, or the centroid of its markers."""

    RIGID_BODY = "rigid_body"
    MARKERS = "markers"


class LinkBackend(enum.Enum):
    """The MAVLink implementation the link uses."""

    PYMAVLINK = "pymavlink"
    MAVSDK = "mavsdk"


class ControlMode(enum.Enum):
    """How the policy's command reaches the autopilot."""

    TRAJECTORY = "trajectory"
    """SET_POSITION_TARGET_LOCAL_NED with position, velocity and acceleration."""
    ATTITUDE = "attitude"
    """SET_ATTITUDE_TARGET: thrust direction as a quaternion plus normalized thrust."""


class CableLengthSource(enum.Enum):
    """Which cable length the homogenization uses."""

    GEOMETRIC = "geometric"
    """Attachment point to the load's tracked point (policies.cable)."""
    DYNAMIC = "dynamic"
    """RLS on the swing (policies.cable), for when the markers are off the load's point."""
    CONFIGURED = "configured"
    """``vehicle.cable_length_m`` as given (no measurement)."""


@dataclass(frozen=True, slots=True)
class MocapConfig:
    """Motion capture (OptiTrack NatNet) input and the axis conversion to NED."""

    server_address: str = "127.0.0.1"
    """NatNet server (Motive) address."""
    local_address: str = "127.0.0.1"
    """Local interface to bind."""
    multicast_address: str | None = None
    """Multicast group for frames (Motive's default 239.255.42.99); null = unicast."""
    command_port: int = 1510
    """NatNet command port on the server."""
    data_port: int = 1511
    """NatNet data port (frames)."""
    rate_hz: float = 250.0
    """Expected frame rate; staleness is counted in frames of this period."""
    up_axis: UpAxis = UpAxis.Y
    """Mocap up axis; Y-up maps to NED as x = x, y = z, z = -y."""
    drone_body: str = "drone"
    """Name of the drone's rigid body."""
    drone_id: int | None = None
    """Streaming ID of the drone's rigid body (wins over the name when given)."""
    load_body: str = "load"
    """Name of the load's rigid body or marker set."""
    load_id: int | None = None
    """Streaming ID of the load's rigid body."""
    load_source: LoadSource = LoadSource.RIGID_BODY
    """Load as a rigid body, or as the centroid of its markers."""
    first_frame_timeout_s: float = 5.0
    """Bounded wait for the first frame."""

    def __post_init__(self) -> None:
        for key in ("command_port", "data_port"):
            port = getattr(self, key)
            require(0 <= port <= 65535, key, f"must be a port number 0..65535, got {port}")
        require(
            1.0 <= self.rate_hz <= 2000.0, "rate_hz", f"must be in [1, 2000] Hz, got {self.rate_hz}"
        )
        require(
            bool(self.drone_body) or self.drone_id is not None,
            "drone_body",
            "give a name or drone_id",
        )
        require(
            bool(self.load_body) or self.load_id is not None, "load_body", "give a name or load_id"
        )
        require(self.first_frame_timeout_s > 0, "first_frame_timeout_s", "must be > 0")

    @property
    def period_s(self) -> float:
        """Nominal frame period."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """MAVLink connection to the autopilot."""

    url: str = "udpin:127.0.0.1:14540"
    """``udpin:HOST:PORT`` (listen, as PX4 SITL expects) or ``udpout:HOST:PORT``."""
    backend: LinkBackend = LinkBackend.PYMAVLINK
    """``pymavlink`` (the codec over an asyncio datagram transport) or ``mavsdk`` (PX4 only)."""
    system_id: int = 1
    """This companion's MAVLink system id (same system as the autopilot, as PX4 expects)."""
    component_id: int = 191
    """MAV_COMP_ID_ONBOARD_COMPUTER."""
    target_system: int | None = None
    """The autopilot's system id; null takes the first autopilot heard."""
    target_component: int = 1
    heartbeat_hz: float = 1.0
    """Own HEARTBEAT rate (MAV_TYPE_ONBOARD_CONTROLLER)."""
    connect_timeout_s: float = 10.0
    """Bounded wait for the autopilot's first HEARTBEAT."""
    command_timeout_s: float = 1.0
    """Wait for one COMMAND_ACK before a retry."""
    command_retries: int = 3
    link_lost_after_s: float = 3.0
    """No autopilot HEARTBEAT for this long = link lost."""
    signing_key_file: Path | None = None
    """32-byte key (raw or hex); MAVLink 2 signing is on whenever a key is given."""
    check_failsafe_params: bool = True
    """Refuse to fly unless the autopilot's offboard-loss failsafe is set (COM_OF_LOSS_T, COM_OBL_RC_ACT)."""
    vision_rate_hz: float = 40.0
    """Drone pose to the autopilot as external vision (30-50 Hz for EKF2)."""

    def __post_init__(self) -> None:
        require(
            self.url.startswith(("udpin:", "udpout:", "udp:")) and self.url.count(":") == 2,
            "url",
            f"expected udpin:HOST:PORT or udpout:HOST:PORT, got {self.url!r}",
        )
        for key in ("system_id", "component_id", "target_system", "target_component"):
            v = getattr(self, key)
            require(v is None or 1 <= v <= 255, key, f"must be in 1..255, got {v}")
        require(0.2 <= self.heartbeat_hz <= 10.0, "heartbeat_hz", "must be in [0.2, 10] Hz")
        require(self.connect_timeout_s > 0, "connect_timeout_s", "must be > 0")
        require(self.command_timeout_s > 0, "command_timeout_s", "must be > 0")
        require(0 <= self.command_retries <= 10, "command_retries", "must be in 0..10")
        require(self.link_lost_after_s > 0, "link_lost_after_s", "must be > 0")
        require(
            4.0 <= self.vision_rate_hz <= 100.0,
            "vision_rate_hz",
            f"must be in [4, 100] Hz (EKF2 wants 30-50), got {self.vision_rate_hz}",
        )


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """The physical vehicle: masses, cable, attachment point, thrust."""

    drone_mass_kg: float = 0.85
    """M, the QDrone of the paper."""
    load_mass_kg: float = 0.062
    """m, the paper's steel payload."""
    cable_length_m: float = 0.5
    """Expected cable length (used as is with ``policy.cable_length_source: configured``)."""
    attachment_offset_body_m: Vec3 = (0.0, 0.0, 0.0)
    """Cable attachment point in the drone's body frame (FRD), from the rigid body's origin."""
    hover_thrust_nd: float = 0.5
    """Normalized thrust that holds drone + load in hover (attitude mode)."""
    takeoff_altitude_m: float = 1.5
    """Height above the take-off point after take-off (positive up)."""
    takeoff_speed_m_s: float = 0.5
    """Climb rate of the take-off ramp."""
    max_speed_m_s: float = 2.0
    """Speed of transfers (go to start, return)."""

    def __post_init__(self) -> None:
        require(
            0.05 <= self.drone_mass_kg <= 50.0,
            "drone_mass_kg",
            f"must be in [0.05, 50] kg, got {self.drone_mass_kg}",
        )
        require(
            0.0 < self.load_mass_kg <= 20.0,
            "load_mass_kg",
            f"must be in (0, 20] kg, got {self.load_mass_kg}",
        )
        require(
            0.05 <= self.cable_length_m <= 20.0,
            "cable_length_m",
            f"must be in [0.05, 20] m, got {self.cable_length_m}",
        )
        require(
            0.05 <= self.hover_thrust_nd <= 0.95,
            "hover_thrust_nd",
            f"must be in [0.05, 0.95], got {self.hover_thrust_nd}",
        )
        require(
            0.2 <= self.takeoff_altitude_m <= 50.0, "takeoff_altitude_m", "must be in [0.2, 50] m"
        )
        require(
            0.05 <= self.takeoff_speed_m_s <= 5.0, "takeoff_speed_m_s", "must be in [0.05, 5] m/s"
        )
        require(0.05 <= self.max_speed_m_s <= 10.0, "max_speed_m_s", "must be in [0.05, 10] m/s")

    @property
    def mass_ratio(self) -> float:
        """mu = m / (M + m) of Theorem 2."""
        return self.load_mass_kg / (self.drone_mass_kg + self.load_mass_kg)


@dataclass(frozen=True, slots=True)
class PolicyConfig:
    """The nominal policy and how it is flown."""

    name: str = "slung_load_accel"
    """Artifact name under ``policies/zoo``."""
    mode: ControlMode = ControlMode.TRAJECTORY
    cable_length_source: CableLengthSource = CableLengthSource.GEOMETRIC
    zoo_dir: Path | None = None
    """Another artifact folder (default: the shipped ``policies/zoo``)."""

    def __post_init__(self) -> None:
        require(
            bool(self.name) and "/" not in self.name,
            "name",
            f"must be an artifact name, got {self.name!r}",
        )


@dataclass(frozen=True, slots=True)
class MissionConfig:
    """Where the load should go.

    The homogeneity fixes where the load's first-swing peak lands relative to the
    drone's start, in units of l; the start point is therefore computed from the
    measured cable length: ``start = target - l (offset_along e_a + offset_down e_z)``.
    """

    swing_axis_ned: Vec3 = (1.0, 0.0, 0.0)
    """Horizontal direction of motion (normalized on load; its z must be 0)."""
    target_load_ned_m: Vec3 = (1.10355, 0.0, -1.14645)
    """Point the load should reach at its first swing (local NED); the default puts the
    start 1.5 m above the origin for the paper's 0.5 m cable."""
    target_offset_nd: tuple[float, float] = (1.5 + math.sin(math.pi / 4), math.cos(math.pi / 4))
    """Target relative to the drone's start in units of l: (along the axis, down)."""
    settle_swing_rad: float = 0.02
    """Settled when both swing angles stay below this (rad)..."""
    settle_dwell_s: float = 0.5
    """...for a full swing period 2 pi sqrt(l/g), and at least this long."""
    settle_timeout_s: float = 20.0
    """Abort (hold, land) when the swing does not settle in time..."""
    settle_timeout_periods: float = 15.0
    """...which is at least this many swing periods 2 pi sqrt(l/g) (a longer cable swings,
    and its swing decays, more slowly: 21 s at 0.5 m, 42 s at 2 m); the go-to-start's
    timeout (30 s) too, as it damps the swing on the way."""
    swing_duration_tau: float = 25.0
    """Length of the policy phase in normalized time (physical: x sqrt(l/g))."""
    hold_s: float = 2.0
    """Hold after the swing (and after an abort) before landing."""
    arrive_radius_m: float = 0.05
    """Start point reached within this distance (and 0.1 m/s)."""

    def __post_init__(self) -> None:
        ax = self.swing_axis_ned
        norm = math.hypot(ax[0], ax[1])
        require(abs(ax[2]) < 1e-9, "swing_axis_ned", f"must be horizontal (z = 0), got {ax}")
        require(norm > 1e-6, "swing_axis_ned", "must not be zero")
        require(self.settle_swing_rad > 0, "settle_swing_rad", "must be > 0")
        require(self.settle_dwell_s >= 0, "settle_dwell_s", "must be >= 0")
        require(self.settle_timeout_s > 0, "settle_timeout_s", "must be > 0")
        require(
            0 <= self.settle_timeout_periods <= 1000,
            "settle_timeout_periods",
            f"must be in [0, 1000], got {self.settle_timeout_periods}",
        )
        require(self.swing_duration_tau > 0, "swing_duration_tau", "must be > 0")
        require(self.hold_s >= 0, "hold_s", "must be >= 0")
        require(self.arrive_radius_m > 0, "arrive_radius_m", "must be > 0")

    @property
    def axis_unit_ned(self) -> Vec3:
        """The swing axis as a unit vector."""
        ax = self.swing_axis_ned
        norm = math.hypot(ax[0], ax[1])
        return (ax[0] / norm, ax[1] / norm, 0.0)

    def start_ned_m(self, cable_length_m: float) -> Vec3:
        """Drone start point for a cable of length ``cable_length_m``."""
        e = self.axis_unit_ned
        along, down = self.target_offset_nd
        t = self.target_load_ned_m
        return (
            t[0] - cable_length_m * along * e[0],
            t[1] - cable_length_m * along * e[1],
            t[2] - cable_length_m * down,
        )


@dataclass(frozen=True, slots=True)
class GeofenceConfig:
    """Box geofence in local NED (metres)."""

    min_ned_m: Vec3 = (-3.0, -3.0, -3.0)
    max_ned_m: Vec3 = (3.0, 3.0, 0.5)

    def __post_init__(self) -> None:
        for i, axis in enumerate("xyz"):
            require(
                self.min_ned_m[i] < self.max_ned_m[i],
                "min_ned_m",
                f"{axis}: min {self.min_ned_m[i]} must be below max {self.max_ned_m[i]}",
            )


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    """Limits the supervisor and the setpoint generator enforce."""

    geofence: GeofenceConfig = field(default_factory=GeofenceConfig)
    geofence_margin_m: float = 0.1
    """Setpoints are clamped this far inside the fence; a drone outside the fence = breach."""
    tilt_max_deg: float = 35.0
    """Commanded tilt limit (acceleration / thrust direction), and the breach threshold + 10 deg."""
    stale_frames_hold: int = 25
    """Consecutive frames without a valid drone pose before holding (0.1 s at 250 Hz)."""
    stale_s_land: float = 1.5
    """Land when the drone pose stays invalid this long."""
    validity_margin: float = 0.0
    """Shrink the policy's validity ranges by this fraction on each side before flying."""
    min_cable_confidence: float = 0.5
    """A cable estimate below this confidence is not used to fly."""
    shutdown_timeout_s: float = 20.0
    """Bound on hold + land after SIGINT/SIGTERM before the daemon exits anyway."""

    def __post_init__(self) -> None:
        require(0 <= self.geofence_margin_m < 1.0, "geofence_margin_m", "must be in [0, 1) m")
        require(
            0 < self.tilt_max_deg <= 60.0,
            "tilt_max_deg",
            f"must be in (0, 60], got {self.tilt_max_deg}",
        )
        require(1 <= self.stale_frames_hold <= 10000, "stale_frames_hold", "must be in 1..10000")
        require(self.stale_s_land > 0, "stale_s_land", "must be > 0")
        require(0 <= self.validity_margin < 0.5, "validity_margin", "must be in [0, 0.5)")
        require(0 <= self.min_cable_confidence <= 1, "min_cable_confidence", "must be in [0, 1]")
        require(self.shutdown_timeout_s > 0, "shutdown_timeout_s", "must be > 0")


@dataclass(frozen=True, slots=True)
class LogsConfig:
    """Flight logs."""

    dir: Path = Path("logs")
    """Folder for the .tlog and the per-frame log (one sub-folder per run)."""
    tlog: bool = True
    framelog: bool = True
    flush_interval_s: float = 0.05
    """A SIGKILL loses about this much of the logs at worst: the .tlog's and the per-frame
    log's writer threads write what was buffered every half of it (plus the thread's
    scheduling delay; the default keeps the loss well under 100 ms)."""

    def __post_init__(self) -> None:
        require(0 < self.flush_interval_s <= 1.0, "flush_interval_s", "must be in (0, 1] s")


@dataclass(frozen=True, slots=True)
class StatusConfig:
    """Status snapshots for the dashboard (JSON datagrams)."""

    enabled: bool = True
    address: str = "udp:127.0.0.1:14660"
    """``udp:HOST:PORT`` or ``unix:/path/to/socket`` (a datagram socket the dashboard binds)."""
    rate_hz: float = 10.0

    def __post_init__(self) -> None:
        require(
            self.address.startswith(("udp:", "unix:")),
            "address",
            f"expected udp:HOST:PORT or unix:PATH, got {self.address!r}",
        )
        if self.address.startswith("udp:"):
            require(
                self.address.count(":") == 2,
                "address",
                f"expected udp:HOST:PORT, got {self.address!r}",
            )
        require(0.2 <= self.rate_hz <= 50.0, "rate_hz", "must be in [0.2, 50] Hz")


@dataclass(frozen=True, slots=True)
class CompanionConfig:
    """The whole file."""

    schema_version: int = SCHEMA_VERSION
    mocap: MocapConfig = field(default_factory=MocapConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    logs: LogsConfig = field(default_factory=LogsConfig)
    status: StatusConfig = field(default_factory=StatusConfig)

    def __post_init__(self) -> None:
        require(
            self.schema_version == SCHEMA_VERSION,
            "schema_version",
            f"this companion reads schema_version {SCHEMA_VERSION}, got {self.schema_version}",
        )


def config_from_dict(data: Mapping[str, Any] | None) -> CompanionConfig:
    """Build and check a configuration from parsed YAML (``None`` = all defaults)."""
    if data is not None and not isinstance(data, Mapping):
        raise ConfigError(f"the file: expected a mapping of keys, got {type(data).__name__}")
    if data is not None and "schema_version" not in data:
        raise ConfigError(
            f"schema_version: missing (this companion reads schema_version {SCHEMA_VERSION})"
        )
    return build_dataclass(CompanionConfig, data, "")


def load_config(path: Path | str) -> CompanionConfig:
    """Read ``path`` (YAML) into a checked :class:`CompanionConfig`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the file ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML ({exc})") from None
    if data is None:
        raise ConfigError(
            f"{p}: the file is empty (it needs at least schema_version: {SCHEMA_VERSION})"
        )
    return config_from_dict(data)


def config_to_dict(cfg: Any) -> Any:
    """The configuration as plain YAML-ready values (enums by value, paths as strings)."""
    return to_plain(cfg)
