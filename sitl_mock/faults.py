"""Fault injection: the MAVLink link's impairments and the vehicle file's fault schedule.

This module owns two things. :class:`LinkFaultInjector` applies the link
faults to every MAVLink datagram, in both directions: the link down (nothing
passes), a per-datagram loss probability, a per-datagram chance of one
corrupted byte, and a one-way delay measured on the simulation clock (so a
delayed link stays deterministic in lockstep). :class:`FaultSchedule` turns the
vehicle file's ``faults`` section (link down, mocap frozen or dropped, a cable
length change, each at a simulation time) into the set of faults active at
time ``t``. The run-time fault API of :class:`sitl_mock.vehicle.MockVehicle`
sets the same knobs while the vehicle runs. All randomness comes from the
injected ``numpy.random.Generator``. :class:`FaultControl` is that run-time API.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sitl_mock.mocap_link import MocapOutput
from sitl_mock.physics import SlungLoadPhysics
from sitl_mock.vehicle_config import FaultsConfig


@dataclass(slots=True)
class LinkFaults:
    """The MAVLink link's impairments (mutable: the run-time fault API edits them)."""

    loss_probability: float = 0.0
    corrupt_probability: float = 0.0
    delay_s: float = 0.0
    is_down: bool = False

    def validate(self) -> None:
        """Raise ValueError on an impossible setting."""
        for name in ("loss_probability", "corrupt_probability"):
            p = getattr(self, name)
            if not (math.isfinite(p) and 0.0 <= p <= 1.0):
                raise ValueError(f"{name} must be in [0, 1], got {p!r}")
        if not (math.isfinite(self.delay_s) and 0.0 <= self.delay_s <= 60.0):
            raise ValueError(f"delay_s must be in [0, 60] s, got {self.delay_s!r}")


class LinkFaultInjector:
    """Decides each datagram's fate (passed, dropped, corrupted) and holds items for the delay.

    Received datagrams are dropped or corrupted as bytes, then decoded, then
    the decoded messages are held for the delay (so the lockstep clock can see
    that an answer is on its way); sent datagrams are held as bytes.
    """

    def __init__(self, rng: np.random.Generator, faults: LinkFaults | None = None) -> None:
        self._rng = rng
        self.faults = faults or LinkFaults()
        self._held: list[tuple[float, int, object]] = []
        self._seq = 0
        self.dropped = 0
        self.corrupted = 0
        self.delayed = 0
        self.schedule_down = False

    @property
    def is_down(self) -> bool:
        """True while the link is down (run-time API or the vehicle file's schedule)."""
        return self.faults.is_down or self.schedule_down

    def admit(self, data: bytes) -> bytes | None:
        """The datagram to pass on (possibly with one corrupted byte), or None if dropped."""
        f = self.faults
        if self.is_down:
            self.dropped += 1
            return None
        if f.loss_probability > 0.0 and self._rng.random() < f.loss_probability:
            self.dropped += 1
            return None
        if f.corrupt_probability > 0.0 and data and self._rng.random() < f.corrupt_probability:
            buf = bytearray(data)
            i = int(self._rng.integers(0, len(buf)))
            buf[i] ^= int(self._rng.integers(1, 256))
            data = bytes(buf)
            self.corrupted += 1
        return data

    def hold(self, item: object, now_s: float) -> bool:
        """Hold ``item`` for the link delay (True), or say it may pass at once (False)."""
        if self.faults.delay_s <= 0.0:
            return False
        self._seq += 1
        heapq.heappush(self._held, (now_s + self.faults.delay_s, self._seq, item))
        self.delayed += 1
        return True

    def release(self, now_s: float) -> list[object]:
        """Held items whose delay has elapsed on the simulation clock, oldest first."""
        out: list[object] = []
        while self._held and self._held[0][0] <= now_s:
            out.append(heapq.heappop(self._held)[2])
        return out

    @property
    def held_count(self) -> int:
        """Datagrams waiting out the delay."""
        return len(self._held)


@dataclass(frozen=True, slots=True)
class ActiveFaults:
    """The vehicle file's faults in force at one instant."""

    is_link_down: bool
    is_mocap_frozen: bool
    is_mocap_dropped: bool
    cable_length_m: float | None


def _within(t_s: float, start_s: float | None, duration_s: float) -> bool:
    return start_s is not None and start_s <= t_s < start_s + duration_s


class FaultSchedule:
    """The timed faults of a vehicle file's ``faults`` section, as a function of time."""

    def __init__(self, cfg: FaultsConfig) -> None:
        self.cfg = cfg

    def link_faults(self) -> LinkFaults:
        """The link's steady impairments (loss, corruption, delay) from the file."""
        return LinkFaults(
            loss_probability=self.cfg.link_loss_probability,
            corrupt_probability=self.cfg.link_corrupt_probability,
            delay_s=self.cfg.link_delay_s,
        )

    def at(self, t_s: float) -> ActiveFaults:
        """The scheduled faults active at simulation time ``t_s``."""
        c = self.cfg
        cable = None
        if c.cable_change_at_s is not None and t_s >= c.cable_change_at_s:
            cable = c.cable_change_length_m
        return ActiveFaults(
            is_link_down=_within(t_s, c.link_down_at_s, c.link_down_duration_s),
            is_mocap_frozen=_within(t_s, c.mocap_freeze_at_s, c.mocap_freeze_duration_s),
            is_mocap_dropped=_within(t_s, c.mocap_drop_at_s, c.mocap_drop_duration_s),
            cable_length_m=cable,
        )


class FaultControl:
    """The run-time fault API of a running vehicle (``MockVehicle.faults``); each call is logged."""

    def __init__(
        self,
        link: LinkFaultInjector,
        mocap: MocapOutput,
        physics: SlungLoadPhysics,
        log: Callable[[str, str], None],
    ) -> None:
        self._link = link
        self._mocap = mocap
        self._physics = physics
        self._log = log

    def set_link(
        self,
        *,
        loss_probability: float | None = None,
        corrupt_probability: float | None = None,
        delay_s: float | None = None,
    ) -> None:
        """Change the MAVLink link's loss, corruption and one-way delay (validated)."""
        f = self._link.faults
        new = LinkFaults(
            loss_probability=f.loss_probability if loss_probability is None else loss_probability,
            corrupt_probability=f.corrupt_probability if corrupt_probability is None else corrupt_probability,
            delay_s=f.delay_s if delay_s is None else delay_s,
            is_down=f.is_down,
        )
        new.validate()
        self._link.faults = new
        self._log("link", f"loss {new.loss_probability:g} corrupt {new.corrupt_probability:g} delay {new.delay_s:g} s")

    def link_down(self, is_down: bool = True) -> None:
        """Drop every MAVLink datagram in both directions (or restore the link)."""
        self._link.faults.is_down = is_down
        self._log("link_down" if is_down else "link_up", "")

    def mocap_frozen(self, is_frozen: bool = True) -> None:
        """Repeat the last mocap frame's poses (a frozen tracker), or resume."""
        self._mocap.is_frozen = is_frozen
        self._log("mocap_frozen" if is_frozen else "mocap_unfrozen", "")

    def mocap_dropped(self, is_dropped: bool = True) -> None:
        """Send no mocap frames at all, or resume."""
        self._mocap.is_dropped = is_dropped
        self._log("mocap_dropped" if is_dropped else "mocap_restored", "")

    def set_cable_length(self, cable_length_m: float) -> None:
        """Change the cable length in flight (longer at once, shorter by reeling in)."""
        self._physics.set_cable_length(cable_length_m)
        self._log("cable", f"{cable_length_m:g} m")

    def set_load_mass(self, load_mass_kg: float) -> None:
        """Change the load's mass in flight (from the next physics sub-step)."""
        self._physics.set_load_mass(load_mass_kg)
        self._log("load_mass", f"{load_mass_kg:g} kg")
