"""What every link backend shares: its configuration, the vehicle's state, counters,
errors, and the :class:`Link` protocol the daemon codes against.

Two backends implement :class:`Link`: :class:`companion.link.mavlink.MavlinkLink`
(pymavlink codec over asyncio UDP; PX4 and ArduPilot; signing) and
:class:`companion.link.mavsdk_backend.MavsdkLink` (MAVSDK 4; PX4 only; no signing).
Setpoint senders are synchronous (encode and ``sendto``, no await): the control loop
streams its own setpoints and never relies on a backend's automatic resend.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from companion.latest import Latest

if TYPE_CHECKING:
    from companion.link.preflight import FailsafePolicy, PreflightReport

Vec = NDArray[np.float64]


class AutopilotKind(enum.Enum):
    """Which mode scheme the vehicle speaks, from its HEARTBEAT's ``autopilot`` field."""

    UNKNOWN = "unknown"
    PX4 = "px4"
    ARDUPILOT = "ardupilot"
    GENERIC = "generic"


class FlightMode(enum.Enum):
    """Flight modes the companion commands or recognizes, independent of the autopilot."""

    OFFBOARD = "offboard"
    """PX4 OFFBOARD (main 6); ArduPilot GUIDED (4)."""
    HOLD = "hold"
    """PX4 AUTO.LOITER (main 4, sub 3); ArduPilot BRAKE (17)."""
    LAND = "land"
    """PX4 AUTO.LAND (main 4, sub 6); ArduPilot LAND (9)."""
    POSITION = "position"
    """PX4 POSCTL (main 3); ArduPilot LOITER (5)."""
    TAKEOFF = "takeoff"
    """PX4 AUTO.TAKEOFF (main 4, sub 2); ArduPilot takes off in GUIDED."""
    RETURN = "return"
    """PX4 AUTO.RTL (main 4, sub 5); ArduPilot RTL (6). Decoded only."""
    MANUAL = "manual"
    """PX4 MANUAL/STABILIZED/ACRO/ALTCTL; ArduPilot STABILIZE/ACRO/ALT_HOLD. Decoded only."""
    OTHER = "other"
    """Any other mode (missions, ...). Decoded only."""
    UNKNOWN = "unknown"
    """No heartbeat yet, or no custom mode."""


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE from EXTENDED_SYS_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class LinkError(RuntimeError):
    """A link-level failure with a readable message."""


class CommandTimeoutError(LinkError):
    """No COMMAND_ACK (or PARAM_VALUE) after every retry."""


class CommandRejectedError(LinkError):
    """The vehicle answered a command with a result other than MAV_RESULT_ACCEPTED."""

    def __init__(self, command: str, result: int, result_name: str) -> None:
        super().__init__(f"{command} rejected by the vehicle: {result_name} ({result})")
        self.command = command
        self.result = result
        self.result_name = result_name


class NoVehicleError(LinkError):
    """No vehicle heartbeat (or no vehicle address) yet."""


class SigningKeyError(LinkError):
    """The signing key file is missing, malformed or readable by others."""


def _nan3() -> Vec:
    out = np.full(3, np.nan)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, slots=True)
class StatusText:
    """One STATUSTEXT from the vehicle: ``severity`` is MAV_SEVERITY (0 emergency .. 7 debug)."""

    time_s: float
    severity: int
    text: str


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    """The vehicle as last heard, on the link's clock.

    Arrays are read-only, shape (3,), NaN until the first corresponding message.
    ``pos_ned_m``/``vel_ned_m_s`` come from LOCAL_POSITION_NED (``local_time_boot_ms``
    is its vehicle timestamp), ``attitude_rpy_rad``/``rates_rad_s`` from ATTITUDE.
    """

    autopilot: AutopilotKind = AutopilotKind.UNKNOWN
    system_id: int = 0
    component_id: int = 0
    vehicle_type: int = 0
    is_armed: bool = False
    mode: FlightMode = FlightMode.UNKNOWN
    base_mode: int = 0
    custom_mode: int = 0
    system_status: int = 0
    landed_state: LandedState = LandedState.UNDEFINED
    pos_ned_m: Vec = field(default_factory=_nan3)
    vel_ned_m_s: Vec = field(default_factory=_nan3)
    local_time_boot_ms: int = 0
    local_position_time_s: float = math.nan
    attitude_rpy_rad: Vec = field(default_factory=_nan3)
    rates_rad_s: Vec = field(default_factory=_nan3)
    attitude_time_s: float = math.nan
    last_heartbeat_s: float = math.nan
    heartbeats: int = 0
    is_link_alive: bool = False
    statustexts: tuple[StatusText, ...] = ()


@dataclass(frozen=True, slots=True)
class LinkStats:
    """Counters since the link opened (a snapshot)."""

    rx: int = 0
    """MAVLink messages accepted."""
    tx: int = 0
    """MAVLink messages sent."""
    bad_data: int = 0
    """Malformed bytes or frames (bad prefix, CRC, length, truncated datagram)."""
    bad_signature: int = 0
    """Signed frames whose signature did not verify."""
    replayed: int = 0
    """Correctly signed frames with an old timestamp (replays), dropped."""
    unsigned_dropped: int = 0
    """Unsigned frames dropped because a signing key is configured."""
    unknown_msgid: int = 0
    """Valid frames of message ids this dialect does not know."""
    tx_no_peer: int = 0
    """Sends skipped because the vehicle's address is not known yet."""
    tx_errors: int = 0
    """Socket errors on send (e.g. ICMP port unreachable)."""
    tx_dropped: int = 0
    """Setpoints dropped because the backend was still busy with earlier ones (MAVSDK)."""
    command_retries: int = 0
    """COMMAND_LONG / PARAM resends after a missing answer."""
    command_timeouts: int = 0
    """Commands that got no answer after every retry."""
    tlog_dropped: int = 0
    """Frames the .tlog writer could not take (its buffer was full)."""


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """How to reach the autopilot.

    ``mode="udpin"`` listens on ``local_host:local_port`` (PX4 SITL sends its offboard
    stream to 14540) and learns the vehicle's address from its first valid message;
    ``mode="udpout"`` sends to ``remote_host:remote_port`` from an ephemeral port.
    ``signing_key_file`` turns MAVLink 2 signing on: outgoing frames signed, unsigned
    or replayed incoming frames dropped and counted.
    """

    mode: Literal["udpin", "udpout"] = "udpin"
    local_host: str = "0.0.0.0"
    local_port: int = 14540
    remote_host: str = "127.0.0.1"
    remote_port: int = 14580
    backend: Literal["pymavlink", "mavsdk"] = "pymavlink"
    source_system: int = 1
    """Our system id (ArduPilot's GCS failsafe watches heartbeats from SYSID_MYGCS)."""
    source_component: int = 191
    """MAV_COMP_ID_ONBOARD_COMPUTER."""
    target_system: int | None = None
    """The vehicle's system id; ``None`` takes the first autopilot heard."""
    target_component: int = 1
    heartbeat_rate_hz: float = 1.0
    heartbeat_timeout_s: float = 3.0
    """The link is dead after this long without a vehicle HEARTBEAT."""
    command_timeout_s: float = 1.0
    """Wait for a COMMAND_ACK / PARAM_VALUE per try."""
    command_retries: int = 3
    """Resends after the first try."""
    signing_key_file: Path | None = None
    signing_link_id: int = 0
    statustext_history: int = 20

    def __post_init__(self) -> None:
        if self.mode not in ("udpin", "udpout"):
            raise ValueError(f"link.mode must be 'udpin' or 'udpout', got {self.mode!r}")
        if self.backend not in ("pymavlink", "mavsdk"):
            raise ValueError(f"link.backend must be 'pymavlink' or 'mavsdk', got {self.backend!r}")
        for name in ("local_port", "remote_port"):
            port = getattr(self, name)
            if not (isinstance(port, int) and 0 <= port <= 65535):
                raise ValueError(f"link.{name} must be an integer in 0..65535, got {port!r}")
        if self.mode == "udpout" and self.remote_port == 0:
            raise ValueError("link.remote_port must be set (non-zero) for mode 'udpout'")
        for name in ("source_system", "source_component", "target_component"):
            value = getattr(self, name)
            if not (isinstance(value, int) and 1 <= value <= 255):
                raise ValueError(f"link.{name} must be an integer in 1..255, got {value!r}")
        if self.target_system is not None and not 1 <= self.target_system <= 255:
            raise ValueError(
                f"link.target_system must be in 1..255 or null, got {self.target_system!r}"
            )
        for name in ("heartbeat_rate_hz", "heartbeat_timeout_s", "command_timeout_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"link.{name} must be a positive number, got {value!r}")
        if not (isinstance(self.command_retries, int) and 0 <= self.command_retries <= 20):
            raise ValueError(
                f"link.command_retries must be an integer in 0..20, got {self.command_retries!r}"
            )
        if not 0 <= self.signing_link_id <= 255:
            raise ValueError(
                f"link.signing_link_id must be in 0..255, got {self.signing_link_id!r}"
            )
        if self.statustext_history < 0:
            raise ValueError("link.statustext_history must be >= 0")

    @classmethod
    def from_url(cls, url: str, **fields: object) -> LinkConfig:
        """A config from ``udpin:HOST:PORT`` (listen) or ``udpout:HOST:PORT`` (send to), plus fields.

        The ``://`` forms MAVSDK uses (``udpin://HOST:PORT``) are accepted too.
        """
        scheme, sep, rest = url.partition(":")
        rest = rest.removeprefix("//")
        host, _, port_text = rest.rpartition(":")
        if not sep or scheme not in ("udpin", "udpout") or not host or not port_text.isdigit():
            raise ValueError(f"link url must be udpin:HOST:PORT or udpout:HOST:PORT, got {url!r}")
        port = int(port_text)
        if scheme == "udpin":
            return cls(mode="udpin", local_host=host, local_port=port, **fields)  # type: ignore[arg-type]
        return cls(mode="udpout", remote_host=host, remote_port=port, **fields)  # type: ignore[arg-type]


@runtime_checkable
class Link(Protocol):
    """The calls the daemon makes on any link backend."""

    @property
    def status(self) -> Latest[VehicleStatus]:
        """The vehicle's state, updated on every message that changes it."""
        ...

    @property
    def stats(self) -> LinkStats:
        """A snapshot of the link's counters."""
        ...

    def is_link_alive(self) -> bool:
        """Whether a vehicle HEARTBEAT arrived within ``heartbeat_timeout_s``."""
        ...

    async def wait_vehicle(self, timeout_s: float) -> VehicleStatus:
        """The first vehicle status with a heartbeat; :class:`TimeoutError` otherwise."""
        ...

    async def wait_status(
        self, predicate: Callable[[VehicleStatus], bool], timeout_s: float
    ) -> VehicleStatus:
        """The first status satisfying ``predicate``; :class:`TimeoutError` otherwise."""
        ...

    async def check_preflight(self, policy: FailsafePolicy | None = None) -> PreflightReport:
        """Read and judge the autopilot's failsafe parameters (:mod:`companion.link.preflight`)."""
        ...

    async def arm(self) -> None: ...

    async def disarm(self, force: bool = False) -> None: ...

    async def set_mode(self, mode: FlightMode) -> None: ...

    async def takeoff(self, alt_m: float) -> None: ...

    async def land(self) -> None: ...

    async def read_param(self, name: str) -> float: ...

    def send_position_target_local_ned(
        self,
        time_boot_ms: int,
        pos_ned_m: Vec | None = None,
        vel_ned_m_s: Vec | None = None,
        acc_ned_m_s2: Vec | None = None,
        yaw_rad: float | None = None,
    ) -> bool: ...

    def send_attitude_target(
        self,
        time_boot_ms: int,
        q_wxyz: Vec | None,
        thrust_nd: float,
        body_rates: Vec | None = None,
    ) -> bool: ...

    def send_vision_position_estimate(self, usec: int, pos_ned_m: Vec, rpy_rad: Vec) -> bool: ...

    def send_odometry(
        self, usec: int, pos_ned_m: Vec, q_wxyz: Vec, vel_ned_m_s: Vec | None = None
    ) -> bool: ...

    async def close(self) -> None: ...
