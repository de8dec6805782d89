"""A conformance check for any MAVLink vehicle, in the style of Stable-Baselines3's ``check_env``.

Point :func:`check_vehicle` at a vehicle's MAVLink UDP address (the mock, PX4
SITL, a real autopilot over a UDP bridge) and it returns a
:class:`ConformanceReport`: one :class:`CheckResult` per property the
companion relies on, each with what was measured.

* ``heartbeat``: HEARTBEATs from an autopilot component at about 1 Hz
  (0.5-5 Hz accepted), with a known autopilot and vehicle type;
* ``command_ack``: a COMMAND_ACK that echoes the command and the sender's ids
  (REQUEST_MESSAGE for AUTOPILOT_VERSION), an ACK for SET_MESSAGE_INTERVAL, and
  MAV_RESULT_UNSUPPORTED for a command no autopilot implements;
* ``capabilities``: AUTOPILOT_VERSION announces MAVLink 2, the offboard setpoint
  messages and COMMAND_INT;
* ``offboard_loss_failsafe`` (only with ``allow_arming=True``: it arms and
  lifts the vehicle): stream position setpoints, switch to OFFBOARD, arm, climb,
  stop streaming, and time how long the vehicle stays in OFFBOARD, in the
  vehicle's own clock (``time_boot_ms``), against COM_OF_LOSS_T; then land.

Every wait is bounded; nothing here knows the mock's internals. Command line:
``python -m sitl_mock.conformance 127.0.0.1:14580 [--arm] [--json OUT]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import sys
from dataclasses import asdict, dataclass, field
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.mavlink_client import Address, MavlinkClient

PX4_MAIN_OFFBOARD = 6
UNKNOWN_COMMAND = 31999
"""A command id in MAVLink's reserved range that no autopilot implements."""


@dataclass(frozen=True, slots=True)
class CheckResult:
    """One check: its name, whether it passed, a sentence, and the measured values."""

    name: str
    passed: bool
    detail: str
    measured: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class ConformanceReport:
    """All checks against one vehicle address."""

    address: Address
    checks: tuple[CheckResult, ...]

    @property
    def passed(self) -> bool:
        """True when every check ran and passed."""
        return all(c.passed for c in self.checks)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"address": list(self.address), "passed": self.passed, "checks": [asdict(c) for c in self.checks]}

    def format(self) -> str:
        """One line per check."""
        lines = [f"vehicle {self.address[0]}:{self.address[1]}: {'PASS' if self.passed else 'FAIL'}"]
        lines += [f"  [{'ok' if c.passed else 'FAIL'}] {c.name}: {c.detail}" for c in self.checks]
        return "\n".join(lines)


async def _check_heartbeat(c: MavlinkClient, window_s: float) -> CheckResult:
    start = len(c.arrival_times.get("HEARTBEAT", []))
    try:
        await c.wait_message("HEARTBEAT", timeout_s=3.0)
    except TimeoutError:
        return CheckResult("heartbeat", False, "no HEARTBEAT within 3 s")
    await asyncio.sleep(window_s)
    times = c.arrival_times.get("HEARTBEAT", [])[start:]
    hb = c.latest["HEARTBEAT"]
    rate_hz = (len(times) - 1) / (times[-1] - times[0]) if len(times) >= 2 else 0.0
    measured = {
        "rate_hz": round(rate_hz, 3),
        "count": len(times),
        "autopilot": int(hb.autopilot),
        "type": int(hb.type),
        "component_id": int(hb.get_srcComponent()),
        "system_id": int(hb.get_srcSystem()),
    }
    problems = []
    if not 0.5 <= rate_hz <= 5.0:
        problems.append(f"rate {rate_hz:.2f} Hz outside 0.5-5 Hz")
    if hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
        problems.append("not an autopilot (MAV_AUTOPILOT_INVALID)")
    if hb.get_srcComponent() != mavlink.MAV_COMP_ID_AUTOPILOT1:
        problems.append(f"component {hb.get_srcComponent()} is not MAV_COMP_ID_AUTOPILOT1")
    detail = "; ".join(problems) or f"{rate_hz:.2f} Hz from {hb.get_srcSystem()}/{hb.get_srcComponent()}"
    return CheckResult("heartbeat", not problems, detail, measured)


async def _check_acks(c: MavlinkClient) -> CheckResult:
    problems: list[str] = []
    measured: dict[str, Any] = {}
    try:
        ack = await c.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION])
        measured["request_message"] = int(ack.result)
        sys_id, comp_id = c.mav.srcSystem, c.mav.srcComponent
        if (ack.target_system, ack.target_component) not in ((sys_id, comp_id), (0, 0)):
            problems.append(f"ACK addressed to {ack.target_system}/{ack.target_component}, not {sys_id}/{comp_id}")
        if ack.result != mavlink.MAV_RESULT_ACCEPTED:
            problems.append(f"REQUEST_MESSAGE(AUTOPILOT_VERSION) result {ack.result}")
    except TimeoutError:
        problems.append("no ACK for REQUEST_MESSAGE")
    try:
        ack = await c.command_long(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 1_000_000]
        )
        measured["set_message_interval"] = int(ack.result)
    except TimeoutError:
        problems.append("no ACK for SET_MESSAGE_INTERVAL")
    try:
        ack = await c.command_long(UNKNOWN_COMMAND, retries=2)
        measured["unknown_command"] = int(ack.result)
        if ack.result != mavlink.MAV_RESULT_UNSUPPORTED:
            problems.append(f"unknown command answered {ack.result}, not MAV_RESULT_UNSUPPORTED")
    except TimeoutError:
        problems.append("no ACK for an unknown command")
    return CheckResult("command_ack", not problems, "; ".join(problems) or "ACKs echo command and ids", measured)


REQUIRED_CAPABILITIES = {
    "MAVLINK2": mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
    "SET_POSITION_TARGET_LOCAL_NED": mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
    "SET_ATTITUDE_TARGET": mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET,
    "COMMAND_INT": mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
}


async def _check_capabilities(c: MavlinkClient) -> CheckResult:
    name = "capabilities"
    av = c.latest.get("AUTOPILOT_VERSION")
    if av is None:
        try:
            waiter = asyncio.ensure_future(c.wait_message("AUTOPILOT_VERSION", timeout_s=2.0))
            await asyncio.sleep(0)
            await c.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION])
            av = await waiter
        except TimeoutError:
            return CheckResult(name, False, "no AUTOPILOT_VERSION")
    missing = [k for k, bit in REQUIRED_CAPABILITIES.items() if not av.capabilities & bit]
    measured = {"capabilities": int(av.capabilities), "flight_sw_version": int(av.flight_sw_version)}
    detail = f"missing {', '.join(missing)}" if missing else "MAVLink 2, offboard setpoints, COMMAND_INT"
    return CheckResult(name, not missing, detail, measured)


def _vehicle_ms(c: MavlinkClient) -> int | None:
    msg = c.latest.get("LOCAL_POSITION_NED") or c.latest.get("ATTITUDE")
    return None if msg is None else int(msg.time_boot_ms)


async def _check_offboard_loss(c: MavlinkClient, climb_m: float, timeout_s: float) -> CheckResult:
    name = "offboard_loss_failsafe"
    try:
        loss_s = (await c.param_read("COM_OF_LOSS_T")).param_value
    except TimeoutError:
        loss_s = 1.0  # PX4's default when the parameter cannot be read
    try:
        pos = c.latest.get("LOCAL_POSITION_NED") or await c.wait_message("LOCAL_POSITION_NED", timeout_s=3.0)
    except TimeoutError:
        return CheckResult(name, False, "no LOCAL_POSITION_NED to hold")
    target = (float(pos.x), float(pos.y), float(pos.z) - climb_m)

    async def stream(seconds: float) -> None:
        for _ in range(max(1, round(seconds * 20))):
            c.position_target(_vehicle_ms(c) or 0, target)
            await asyncio.sleep(0.05)

    await stream(0.5)
    mode_ack = await c.set_mode(PX4_MAIN_OFFBOARD)
    arm_ack = await c.arm()
    if mode_ack.result != mavlink.MAV_RESULT_ACCEPTED or arm_ack.result != mavlink.MAV_RESULT_ACCEPTED:
        return CheckResult(name, False, f"OFFBOARD {mode_ack.result} / arm {arm_ack.result} refused")
    await stream(3.0)
    t_stop_ms = _vehicle_ms(c)
    measured: dict[str, Any] = {"com_of_loss_t_s": loss_s}
    try:
        hb = await c.wait_message(
            "HEARTBEAT", lambda m: (m.custom_mode >> 16) & 0xFF != PX4_MAIN_OFFBOARD, timeout_s=timeout_s
        )
    except TimeoutError:
        await c.command_long(mavlink.MAV_CMD_NAV_LAND)
        return CheckResult(name, False, f"still in OFFBOARD {timeout_s:g} s after the setpoints stopped", measured)
    t_exit_ms = _vehicle_ms(c)
    delay_s = (t_exit_ms - t_stop_ms) / 1000.0 if t_exit_ms is not None and t_stop_ms is not None else math.nan
    measured.update({"delay_s": delay_s, "custom_mode_after": int(hb.custom_mode)})
    await c.command_long(mavlink.MAV_CMD_NAV_LAND)
    # the mode change shows in the next heartbeat: up to one heartbeat period late
    ok = loss_s - 0.1 <= delay_s <= loss_s + 1.5
    detail = f"left OFFBOARD {delay_s:.2f} s (vehicle time) after the last setpoint; COM_OF_LOSS_T {loss_s:g} s"
    return CheckResult(name, ok, detail, measured)


async def check_vehicle(
    address: Address,
    *,
    heartbeat_window_s: float = 3.0,
    allow_arming: bool = False,
    climb_m: float = 1.0,
    failsafe_timeout_s: float = 10.0,
) -> ConformanceReport:
    """Run the checks against the vehicle at ``address`` (see the module docstring)."""
    client = await MavlinkClient.open(address)
    client.track_times.add("HEARTBEAT")
    checks: list[CheckResult] = []
    beat: asyncio.Task[None] | None = None
    try:

        async def heartbeat_loop() -> None:
            while True:
                client.heartbeat()
                await asyncio.sleep(1.0)

        beat = asyncio.create_task(heartbeat_loop(), name="conformance.heartbeat")
        checks.append(await _check_heartbeat(client, heartbeat_window_s))
        if checks[0].passed:
            hb = client.latest["HEARTBEAT"]
            client.target_system, client.target_component = hb.get_srcSystem(), hb.get_srcComponent()
            checks.append(await _check_acks(client))
            checks.append(await _check_capabilities(client))
            if allow_arming:
                checks.append(await _check_offboard_loss(client, climb_m, failsafe_timeout_s))
    finally:
        if beat is not None:
            beat.cancel()
        client.close()
    return ConformanceReport(address, tuple(checks))


def _address(text: str) -> Address:
    host, _, port = text.rpartition(":")
    return (host or "127.0.0.1", int(port))


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl_mock.conformance HOST:PORT [--arm] [--json OUT]``; exit 0 when all pass."""
    ap = argparse.ArgumentParser(prog="sitl_mock.conformance", description=__doc__.split("\n")[0])
    ap.add_argument("address", type=_address, help="the vehicle's MAVLink UDP address, HOST:PORT")
    ap.add_argument("--arm", action="store_true", help="also run the offboard-loss check (arms and lifts!)")
    ap.add_argument("--json", help="write the report as JSON to this file")
    args = ap.parse_args(argv)
    report = asyncio.run(check_vehicle(args.address, allow_arming=args.arm))
    print(report.format())
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(report.to_dict(), f, indent=2)
    return 0 if report.passed else 1


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["CheckResult", "ConformanceReport", "check_vehicle", "main"]
