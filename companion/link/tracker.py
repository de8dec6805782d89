"""The vehicle's state from its MAVLink messages: a :class:`VehicleTracker`.

It picks the vehicle (the first autopilot HEARTBEAT from the configured system and
component, or from any system when none is configured), derives the autopilot kind
and the decoded flight mode, and folds HEARTBEAT, LOCAL_POSITION_NED, ATTITUDE,
EXTENDED_SYS_STATE and STATUSTEXT into a frozen :class:`VehicleStatus` published in a
:class:`Latest` on the injected clock. Messages from other systems are ignored.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any, ClassVar

import numpy as np

from companion.latest import Clock, Latest
from companion.link import modes
from companion.link.base import LandedState, StatusText, Vec, VehicleStatus

log = logging.getLogger(__name__)

MAV_TYPE_GCS = 6
MAV_TYPE_ONBOARD_CONTROLLER = 18
_NON_VEHICLE_TYPES = {MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER}


def _frozen3(x: float, y: float, z: float) -> Vec:
    out = np.array((x, y, z), dtype=np.float64)
    out.flags.writeable = False
    return out


class VehicleTracker:
    """Folds the vehicle's messages into :class:`VehicleStatus` snapshots."""

    def __init__(
        self,
        clock: Clock,
        target_system: int | None,
        target_component: int,
        heartbeat_timeout_s: float,
        statustext_history: int = 20,
    ) -> None:
        self._clock = clock
        self.target_system = target_system
        self.target_component = target_component
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.statustext_history = statustext_history
        self.status: Latest[VehicleStatus] = Latest(clock)
        self.vehicle = VehicleStatus()

    def _publish(self, status: VehicleStatus) -> None:
        self.vehicle = status
        self.status.set(status)

    def is_link_alive(self) -> bool:
        last = self.vehicle.last_heartbeat_s
        return math.isfinite(last) and self._clock() - last <= self.heartbeat_timeout_s

    def refresh_alive(self) -> None:
        """Publish a status when the link-alive flag flips (called periodically)."""
        alive = self.is_link_alive()
        if alive != self.vehicle.is_link_alive:
            self._publish(replace(self.vehicle, is_link_alive=alive))

    def handle(self, msg: Any) -> bool:
        """Fold ``msg`` in; True if it is the vehicle's own HEARTBEAT."""
        msg_type = msg.get_type()
        if msg_type == "HEARTBEAT":
            return self._on_heartbeat(msg)
        if msg.get_srcSystem() == self.target_system:
            handler = self._HANDLERS.get(msg_type)
            if handler is not None:
                handler(self, msg)
        return False

    def _on_heartbeat(self, msg: Any) -> bool:
        if msg.autopilot == modes.MAV_AUTOPILOT_INVALID or msg.type in _NON_VEHICLE_TYPES:
            return False
        if msg.get_srcComponent() != self.target_component:
            return False
        src_system = msg.get_srcSystem()
        if self.target_system is None:
            self.target_system = src_system
        elif src_system != self.target_system:
            return False
        kind = modes.autopilot_kind(msg.autopilot)
        prev = self.vehicle
        self._publish(
            replace(
                prev,
                autopilot=kind,
                system_id=src_system,
                component_id=msg.get_srcComponent(),
                vehicle_type=msg.type,
                is_armed=bool(msg.base_mode & modes.MAV_MODE_FLAG_SAFETY_ARMED),
                mode=modes.decode_mode(kind, msg.base_mode, msg.custom_mode),
                base_mode=msg.base_mode,
                custom_mode=msg.custom_mode,
                system_status=msg.system_status,
                last_heartbeat_s=self._clock(),
                heartbeats=prev.heartbeats + 1,
                is_link_alive=True,
            )
        )
        return True

    def _on_local_position(self, msg: Any) -> None:
        self._publish(
            replace(
                self.vehicle,
                pos_ned_m=_frozen3(msg.x, msg.y, msg.z),
                vel_ned_m_s=_frozen3(msg.vx, msg.vy, msg.vz),
                local_time_boot_ms=int(msg.time_boot_ms),
                local_position_time_s=self._clock(),
            )
        )

    def _on_attitude(self, msg: Any) -> None:
        self._publish(
            replace(
                self.vehicle,
                attitude_rpy_rad=_frozen3(msg.roll, msg.pitch, msg.yaw),
                rates_rad_s=_frozen3(msg.rollspeed, msg.pitchspeed, msg.yawspeed),
                attitude_time_s=self._clock(),
            )
        )

    def _on_extended_sys_state(self, msg: Any) -> None:
        try:
            landed = LandedState(int(msg.landed_state))
        except ValueError:
            landed = LandedState.UNDEFINED
        if landed is not self.vehicle.landed_state:
            self._publish(replace(self.vehicle, landed_state=landed))

    def _on_statustext(self, msg: Any) -> None:
        keep = self.statustext_history
        if keep == 0:
            return
        text = StatusText(self._clock(), int(msg.severity), str(msg.text))
        log.info("vehicle: %s", text.text)
        texts = (*self.vehicle.statustexts, text)[-keep:]
        self._publish(replace(self.vehicle, statustexts=texts))

    _HANDLERS: ClassVar[dict[str, Callable[[VehicleTracker, Any], None]]] = {
        "LOCAL_POSITION_NED": _on_local_position,
        "ATTITUDE": _on_attitude,
        "EXTENDED_SYS_STATE": _on_extended_sys_state,
        "STATUSTEXT": _on_statustext,
    }
