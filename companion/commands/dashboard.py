"""``companion dashboard``: attach the live terminal dashboard to a running ``companion run``.

The daemon publishes a JSON status document per datagram (:mod:`companion.status`)
to ``status.address`` (default ``udp:127.0.0.1:14660``); this command binds that
address and shows the latest document with :func:`companion.dashboard.render`,
refreshed a few times a second. Datagrams that are not status documents are
counted and ignored. ``--count N`` exits after N documents (scripts, tests);
``--timeout S`` exits (code 1) when nothing arrives for S seconds.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import socket
import time

NAME = "dashboard"
HELP = "live terminal dashboard of a running companion (status over a local socket)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--address``, ``--count``, ``--timeout``."""
    parser.add_argument("--address", default="udp:127.0.0.1:14660", help="udp:HOST:PORT or unix:PATH to bind")
    parser.add_argument("--count", type=int, default=0, help="exit after this many documents (0: run until Ctrl-C)")
    parser.add_argument("--timeout", type=float, default=0.0, help="exit 1 after this long without a document (0: never)")


def run(args: argparse.Namespace) -> int:
    """Bind, receive, render; Ctrl-C ends it (exit 0)."""
    from rich.console import Console
    from rich.live import Live

    from companion.dashboard import DashboardSnapshot, render, vehicle_from_status
    from companion.status import parse_address, parse_status

    console = Console()
    try:
        family, addr = parse_address(args.address)
    except ValueError as exc:
        console.print(f"[red]{exc}[/]")
        return 2
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        if family == socket.AF_UNIX and os.path.exists(addr):
            os.unlink(addr)
        sock.bind(addr)
    except OSError as exc:
        console.print(f"[red]cannot bind {args.address}: {exc}[/]")
        sock.close()
        return 2
    sock.settimeout(0.25)
    received = ignored = 0
    last_doc_t = time.monotonic()
    snap = DashboardSnapshot(f"companion dashboard {args.address}", messages=("waiting for status...",))
    try:
        with Live(render(snap), console=console, refresh_per_second=4) as live:
            while args.count <= 0 or received < args.count:
                try:
                    data = sock.recv(65536)
                except TimeoutError:
                    if args.timeout > 0 and time.monotonic() - last_doc_t > args.timeout:
                        live.update(render(DashboardSnapshot(snap.title, snap.vehicles, messages=(
                            f"no status for {args.timeout:.1f} s",))))
                        return 1
                    continue
                try:
                    doc = parse_status(data)
                except ValueError:
                    ignored += 1
                    continue
                received += 1
                last_doc_t = time.monotonic()
                msg = f"{received} documents, {ignored} ignored"
                snap = DashboardSnapshot(snap.title, (vehicle_from_status("companion", doc),), messages=(msg,))
                live.update(render(snap))
    except KeyboardInterrupt:
        return 0
    finally:
        sock.close()
        if family == socket.AF_UNIX:
            with contextlib.suppress(OSError):
                os.unlink(addr)
    return 0
