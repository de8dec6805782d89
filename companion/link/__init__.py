"""The companion's MAVLink link to the autopilot.

:class:`~companion.link.mavlink.MavlinkLink` speaks MAVLink 2 itself (pymavlink's codec
in an asyncio datagram protocol, signing, ``.tlog`` taps);
:class:`~companion.link.mavsdk_backend.MavsdkLink` drives a PX4 vehicle through MAVSDK 4.
Both satisfy the :class:`~companion.link.base.Link` protocol.
"""

import time
from collections.abc import Callable

from companion.latest import Clock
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
from companion.link.transport import FrameSink


async def open_link(
    config: LinkConfig,
    clock: Clock = time.monotonic,
    tlog: FrameSink | None = None,
    wall_clock: Callable[[], float] = time.time,
    connect_timeout_s: float = 10.0,
) -> Link:
    """Open the configured backend: :class:`MavlinkLink` (``pymavlink``) or :class:`MavsdkLink`.

    The MAVSDK backend waits (bounded) for an autopilot and records no ``.tlog``.
    """
    if config.backend == "mavsdk":
        from companion.link.mavsdk_backend import MavsdkLink

        return await MavsdkLink.open(config, clock, timeout_s=connect_timeout_s)
    from companion.link.mavlink import MavlinkLink

    return await MavlinkLink.open(config, clock, tlog, wall_clock)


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
    "open_link",
]
