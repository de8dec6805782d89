"""``sitl-mock``: run a mock PX4 vehicle with a slung load on loopback.

The process form of :class:`sitl_mock.vehicle.MockVehicle`. It prints one JSON
line when ready (``{"event": "ready", "mavlink": [host, port], "natnet_command":
[...], ...}``) so scripts can find ephemeral ports, runs until SIGINT/SIGTERM,
``quit`` on stdin or ``--duration`` seconds of simulation time, then prints (and
with ``--json`` writes) a summary: mode changes, failsafes, faults, counters.
With ``--control-stdin`` it takes run-time fault commands, one per line
(``link down``, ``mocap frozen``, ``cable 0.8`` ...), answering each with JSON.

Defaults are PX4 SITL's: MAVLink bound on 127.0.0.1:14580, sent to 14540;
NatNet command 1510, data 1511; real-time clock.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import signal
import sys
import time
from typing import Any

from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.events import EventKind
from sitl_mock.faults import FaultControl, LinkFaults
from sitl_mock.mavlink_io import MavlinkConfig, signing_timestamp_now
from sitl_mock.mocap_link import MocapLinkConfig
from sitl_mock.vehicle import MockVehicle, VehicleOptions
from sitl_mock.vehicle_config import VehicleConfig, VehicleConfigError


def _port_or_none(text: str) -> int | None:
    if text.lower() in ("none", "off", "-"):
        return None
    port = int(text)
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port {port} outside 0..65535")
    return port


def _key(text: str) -> bytes:
    try:
        key = bytes.fromhex(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError("the signing key must be hexadecimal") from exc
    if len(key) != 32:
        raise argparse.ArgumentTypeError(f"the signing key must be 32 bytes (64 hex digits), got {len(key)}")
    return key


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return name.strip(), float(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{name}: {value!r} is not a number") from exc


def build_parser() -> argparse.ArgumentParser:
    """The command line (see ``sitl-mock --help``)."""
    ap = argparse.ArgumentParser(prog="sitl-mock", description=__doc__.split("\n")[0])
    ap.add_argument("--vehicle", help="vehicle YAML file (default: the paper's QDrone, sitl_mock/vehicles/qdrone.yaml)")
    ap.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
    ap.add_argument("--host", default="127.0.0.1", help="address to bind and send to (default 127.0.0.1)")
    g = ap.add_argument_group("MAVLink")
    g.add_argument("--mavlink-port", type=int, default=14580, help="UDP port the vehicle binds (0: ephemeral)")
    g.add_argument("--mavlink-target", type=_port_or_none, default=14540,
                   help="UDP port the vehicle sends to ('none': only whoever sends to it); default 14540")
    g.add_argument("--signing-key", type=_key, default=None, metavar="HEX",
                   help="MAVLink 2 signing key (64 hex digits): sign everything, refuse unsigned frames")
    g.add_argument("--accept-unsigned", action="store_true", help="with --signing-key: still accept unsigned frames")
    g.add_argument("--param", type=_param, action="append", default=[], metavar="NAME=VALUE",
                   help="PX4 parameter override (repeatable), e.g. COM_OBL_RC_ACT=4")
    g = ap.add_argument_group("motion capture (NatNet)")
    g.add_argument("--natnet-command-port", type=int, default=1510, help="NatNet command port (0: ephemeral)")
    g.add_argument("--natnet-data-port", type=_port_or_none, default=1511,
                   help="where frames go ('none': to the client that sent NAT_CONNECT); default 1511")
    g.add_argument("--no-mocap", action="store_true", help="emit no motion-capture frames")
    g = ap.add_argument_group("clock")
    g.add_argument("--clock", choices=["realtime", "lockstep"], default="realtime", help="pacing (default realtime)")
    g.add_argument("--speed", type=float, default=1.0, help="real-time clock: simulation seconds per wall second")
    g.add_argument("--lockstep-timeout", type=float, default=0.5,
                   help="lockstep: wall seconds to wait for a frame's setpoint before free-running")
    g.add_argument("--lockstep-wait-peer", type=float, default=10.0,
                   help="lockstep: wall seconds to wait before frame 1 for a NatNet client (default 10; 0: none)")
    g.add_argument("--free-run-max-rtf", type=float, default=None, help="lockstep: cap on the free-running speed")
    g.add_argument("--duration", type=float, default=None, help="stop after this much simulation time [s]")
    g = ap.add_argument_group("faults (steady; timed faults come from the vehicle file)")
    g.add_argument("--loss", type=float, default=None, help="MAVLink per-datagram loss probability")
    g.add_argument("--corrupt", type=float, default=None, help="MAVLink per-datagram corruption probability")
    g.add_argument("--delay", type=float, default=None, help="MAVLink one-way delay [s, simulation time]")
    ap.add_argument("--control-stdin", action="store_true",
                    help=f"read run-time fault commands from stdin: {FAULT_COMMANDS}")
    ap.add_argument("--json", help="write the summary as JSON to this file")
    return ap


def options_from_args(args: argparse.Namespace) -> VehicleOptions:
    """Validated :class:`VehicleOptions` from parsed arguments (raises ValueError)."""
    vehicle = VehicleConfig.from_yaml(args.vehicle) if args.vehicle else VehicleConfig.default()
    link_faults = None
    if args.loss is not None or args.corrupt is not None or args.delay is not None:
        f = vehicle.faults
        link_faults = LinkFaults(
            loss_probability=f.link_loss_probability if args.loss is None else args.loss,
            corrupt_probability=f.link_corrupt_probability if args.corrupt is None else args.corrupt,
            delay_s=f.link_delay_s if args.delay is None else args.delay,
        )
        link_faults.validate()
    clock = ClockConfig(
        mode=ClockMode(args.clock),
        speed_factor=args.speed,
        lockstep_timeout_s=args.lockstep_timeout,
        lockstep_first_timeout_s=args.lockstep_wait_peer or None,
        free_run_max_rtf=args.free_run_max_rtf,
    )
    return VehicleOptions(
        vehicle=vehicle,
        mavlink=MavlinkConfig(
            host=args.host,
            bind_port=args.mavlink_port,
            target_port=args.mavlink_target,
            signing_key=args.signing_key,
            accept_unsigned=args.accept_unsigned,
            signing_timestamp=signing_timestamp_now(time.time()),
        ),
        mocap=MocapLinkConfig(
            enabled=not args.no_mocap,
            host=args.host,
            command_port=args.natnet_command_port,
            data_port_target=args.natnet_data_port,
        ),
        clock=clock,
        seed=args.seed,
        params=dict(args.param),
        link_faults=link_faults,
    )


def summary(v: MockVehicle) -> dict[str, Any]:
    """What the run did: time, mode changes, failsafes, counters, clock statistics."""
    stats = v.clock_stats
    return {
        "event": "summary",
        "sim_time_s": round(v.sim_time_s, 6),
        "frames": v.frame,
        "mode": v.mode.name,
        "is_armed": v.is_armed,
        "modes": [[round(e.t_s, 3), e.tag, e.text] for e in v.events.of_kind(EventKind.MODE)],
        "failsafes": [[round(e.t_s, 3), e.tag, e.text] for e in v.events.of_kind(EventKind.FAILSAFE)],
        "faults": [[round(e.t_s, 3), e.tag, e.text] for e in v.events.of_kind(EventKind.FAULT)],
        "counters": dict(sorted(v.events.counters.items())),
        "clock": {
            "answered": stats.answered,
            "timeouts": stats.timeouts,
            "free_run_frames": stats.free_run_frames,
            "overruns": stats.overruns,
            "unanswerable": stats.unanswerable,
            "prompt_answers": stats.prompt_answers,
        },
    }


FAULT_COMMANDS = (
    "link down | link up | link loss P | link corrupt P | link delay S | "
    "mocap frozen | mocap live | mocap dropped | mocap restored | cable L_M | load M_KG | quit"
)


def fault_command(faults: FaultControl, line: str) -> dict[str, Any]:
    """Apply one run-time fault command (see FAULT_COMMANDS); the JSON-ready reply."""
    words = line.split()
    try:
        match words:
            case ["link", "down"]:
                faults.link_down(True)
            case ["link", "up"]:
                faults.link_down(False)
            case ["link", "loss", p]:
                faults.set_link(loss_probability=float(p))
            case ["link", "corrupt", p]:
                faults.set_link(corrupt_probability=float(p))
            case ["link", "delay", s]:
                faults.set_link(delay_s=float(s))
            case ["mocap", "frozen" | "live" as what]:
                faults.mocap_frozen(what == "frozen")
            case ["mocap", "dropped" | "restored" as what]:
                faults.mocap_dropped(what == "dropped")
            case ["cable", length]:
                faults.set_cable_length(float(length))
            case ["load", mass]:
                faults.set_load_mass(float(mass))
            case _:
                return {"event": "fault", "ok": False, "command": line, "error": f"expected one of: {FAULT_COMMANDS}"}
    except ValueError as exc:
        return {"event": "fault", "ok": False, "command": line, "error": str(exc)}
    return {"event": "fault", "ok": True, "command": line}


async def control_loop(faults: FaultControl, stop: asyncio.Event) -> None:
    """Read fault commands from stdin, one per line, answering each with a JSON line."""
    loop = asyncio.get_running_loop()
    reader = asyncio.StreamReader()
    transport, _ = await loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(reader), sys.stdin)
    try:
        while not stop.is_set():
            raw = await reader.readline()
            if not raw:
                return  # stdin closed: keep running, stop listening
            line = raw.decode("utf-8", errors="replace").strip()
            if not line:
                continue
            if line == "quit":
                stop.set()
                return
            print(json.dumps(fault_command(faults, line)), flush=True)
    finally:
        transport.close()


async def run(options: VehicleOptions, duration_s: float | None, control_stdin: bool = False) -> dict[str, Any]:
    """Run a vehicle until a signal, ``quit`` or ``duration_s`` of simulation time; return the summary."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    async with MockVehicle.start(options) as v:
        ready: dict[str, Any] = {"event": "ready", "mavlink": list(v.mavlink_address)}
        if options.mocap.enabled:
            ready["natnet_command"] = list(v.natnet_command_address)
            data = v.natnet_data_address
            ready["natnet_data"] = list(data) if data is not None else None
        ready["clock"] = options.clock.mode.value
        print(json.dumps(ready), flush=True)
        control = asyncio.create_task(control_loop(v.faults, stop)) if control_stdin else None
        try:
            while not stop.is_set():
                if duration_s is not None and v.sim_time_s >= duration_s:
                    break
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(0.05):
                        await stop.wait()
        finally:
            if control is not None:
                control.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await control
        return summary(v)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``sitl-mock``."""
    args = build_parser().parse_args(argv)
    try:
        options = options_from_args(args)
    except (VehicleConfigError, ValueError, KeyError) as exc:
        print(f"sitl-mock: {exc}", file=sys.stderr)
        return 2
    try:
        result = asyncio.run(run(options, args.duration, args.control_stdin))
    except OSError as exc:
        print(f"sitl-mock: cannot open sockets: {exc}", file=sys.stderr)
        return 1
    except (KeyError, ValueError) as exc:
        print(f"sitl-mock: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result), flush=True)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(result, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
