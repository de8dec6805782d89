"""The companion's MAVLink link to the autopilot.

:class:`~companion.link.mavlink.MavlinkLink` speaks MAVLink 2 itself (pymavlink's codec
in an asyncio datagram protocol, signing, ``.tlog`` taps);
:class:`~companion.link.mavsdk_backend.MavsdkLink` drives a PX4 vehicle through MAVSDK 4.
Both satisfy the :class:`~companion.link.base.Link` protocol.
"""

from companion.link.base import (
    AutopilotKind,
    CommandRejectedError,
    CommandTimeoutError,
    FlightMode,
    LandedState,
    Link,
    LinkConfig,
    LinkError,
    LinkStats,
    VehicleStatus,
)

__all__ = [
    "AutopilotKind",
    "CommandRejectedError",
    "CommandTimeoutError",
    "FlightMode",
    "LandedState",
    "Link",
    "LinkConfig",
    "LinkError",
    "LinkStats",
    "VehicleStatus",
]
