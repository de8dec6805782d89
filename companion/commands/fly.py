"""``companion fly FILE... --sim``: fly trial campaigns against lockstep mock vehicles.

Each trial starts a ``sitl_mock`` vehicle and flies the real companion daemon
against it over MAVLink and NatNet on loopback, the same code as on a
vehicle; trials run in ``--jobs`` parallel processes. Several files in one
call (the homogenized campaign and its baselines) give one comparison table.
Outputs: a rich table on the terminal, ``--json`` (every trial, per cable
length and per campaign success rate and 3-D RMSE), ``--report DIR``
(Markdown and figures), ``--logs DIR`` (each trial's .tlog and per-frame log).
Exit code 0, or 1 when a campaign's success rate is below ``--min-success``,
or 2 when a file cannot be flown.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

NAME = "fly"
HELP = "fly trial campaigns (YAML) against mock vehicles (--sim), with results, report and dashboard"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Campaign files and output options."""
    parser.add_argument("files", nargs="+", type=Path, metavar="FILE", help="campaign YAML file(s)")
    parser.add_argument("--sim", action="store_true", help="start lockstep sitl_mock vehicles (required)")
    parser.add_argument("--dashboard", action="store_true", help="live terminal dashboard")
    parser.add_argument("--json", type=Path, metavar="OUT", help="write the results as JSON")
    parser.add_argument("--report", type=Path, metavar="DIR", help="write a Markdown report with figures")
    parser.add_argument("--logs", type=Path, metavar="DIR", help="keep every trial's .tlog and frame log here")
    parser.add_argument("--jobs", type=int, default=2, metavar="N", help="parallel trial processes (default 2)")
    parser.add_argument("--trials", type=int, default=None, metavar="N", help="fly only the first N trials of each file")
    parser.add_argument(
        "--min-success", type=float, default=0.0, metavar="RATE",
        help="exit 1 when a campaign's success rate is below RATE (0..1; default 0)",
    )


def run(args: argparse.Namespace) -> int:
    """Load, fly, print, write; see the module docstring for the exit codes."""
    import dataclasses

    from rich.console import Console
    from rich.live import Live

    from companion.dashboard import DashboardSnapshot, render, results_rows, vehicle_from_status
    from flights.report import write_report
    from flights.results import campaign_json, comparison_table
    from flights.runner import Progress, fly_campaigns
    from flights.spec import SpecError, load_campaign

    console = Console()
    if not args.sim:
        console.print(
            "[red]companion fly needs --sim[/]: it flies campaigns against mock vehicles. "
            "On a vehicle, fly each mission with `companion run --config FILE`."
        )
        return 2
    if args.jobs < 1 or not 0.0 <= args.min_success <= 1.0:
        console.print("[red]--jobs must be >= 1 and --min-success in [0, 1][/]")
        return 2
    try:
        specs = [load_campaign(f) for f in args.files]
    except SpecError as exc:
        console.print(f"[red]cannot fly:[/] {exc}")
        return 2
    if args.trials is not None:
        specs = [dataclasses.replace(s, trials=min(s.trials, max(1, args.trials))) for s in specs]
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        console.print(f"[red]cannot fly:[/] campaign names repeat: {names}")
        return 2
    command = "companion fly " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if len(sys.argv) > 2 else "companion fly"
    total = {s.name: s.trials for s in specs}
    tol = {s.name: s.target.tolerance_m for s in specs}
    title = "companion fly " + " ".join(f.name for f in args.files)

    def snapshot(p: Progress) -> DashboardSnapshot:
        vehicles = []
        for slot in sorted(p.running):
            name, index, cable = p.running[slot]
            row = vehicle_from_status(f"{name} #{index} (l={cable:g} m)", p.status.get(slot, {}))
            vehicles.append(row)
        tallies = []
        for s in specs:
            errs = [t.error_m for t in p.done if t.campaign == s.name]
            tallies.append((s.name, len(errs), total[s.name], errs, tol[s.name]))
        msgs = tuple(
            f"{t.campaign} #{t.index} l={t.cable_m:g} m: {100 * t.error_m:.2f} cm {'ok' if t.success else 'MISS'} ({t.outcome})"
            for t in p.done[-6:]
        )
        return DashboardSnapshot(title, tuple(vehicles), results_rows(tallies), msgs)

    t0 = time.perf_counter()
    if args.dashboard:
        with Live(render(snapshot(Progress({}, {}, []))), console=console, refresh_per_second=4) as live:
            last = [0.0]

            def on_progress(p: Progress) -> None:
                now = time.perf_counter()
                if now - last[0] >= 0.25:
                    last[0] = now
                    live.update(render(snapshot(p)))

            results = fly_campaigns(specs, args.jobs, args.logs, on_progress, status=True)
    else:
        done_count = [0]

        def on_progress(p: Progress) -> None:
            for t in p.done[done_count[0]:]:
                ok = "[green]ok[/]" if t.success else "[red]MISS[/]"
                console.print(f"{t.campaign} #{t.index} l={t.cable_m:g} m m={1000 * t.load_kg:.0f} g: "
                              f"{100 * t.error_m:.2f} cm {ok} ({t.outcome}, {t.wall_s:.1f} s)")
            done_count[0] = len(p.done)

        results = fly_campaigns(specs, args.jobs, args.logs, on_progress, status=False)
    console.print(comparison_table(results))
    console.print(f"{sum(len(c.trials) for c in results)} trials in {time.perf_counter() - t0:.1f} s")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        doc = campaign_json(results)
        doc["command"] = command
        args.json.write_text(json.dumps(doc, indent=2))
        console.print(f"results: {args.json}")
    if args.report is not None:
        md = write_report(results, args.report, command,
                          step_nd=specs[0].target.step_nd, angle_deg=specs[0].target.swing_angle_deg)
        console.print(f"report: {md}")
    low = [c.name for c in results if c.overall.success_rate < args.min_success]
    if low:
        console.print(f"[red]success below {100 * args.min_success:.0f} %:[/] {', '.join(low)}")
        return 1
    return 0
