"""``companion faults FILE --sim``: fly a fault campaign and print expected vs observed reactions.

Each case of the file (see :mod:`flights.fault_report`) flies as its own
lockstep trial (``companion fly``'s runner: a mock vehicle and the real daemon;
a ``kill_companion`` case runs ``companion run`` as a subprocess and SIGKILLs it).
Prints the table; ``--json OUT`` writes every row, the trials' fault records and
the summary; ``--markdown OUT`` the README table. Exit code 0 when every case left
the vehicle in a defined behaviour with its logs intact, 1 otherwise, 2 when the
file cannot be flown.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

NAME = "faults"
HELP = "fly a fault campaign (flights/faults.yaml) against mock vehicles and print the reactions table"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The file and output options."""
    parser.add_argument("file", type=Path, metavar="FILE", help="fault campaign YAML (flights/faults.yaml)")
    parser.add_argument("--sim", action="store_true", help="fly against lockstep sitl_mock vehicles (required)")
    parser.add_argument("--jobs", type=int, default=2, metavar="N", help="parallel trial processes (default 2)")
    parser.add_argument("--json", type=Path, metavar="OUT", help="write rows, fault records and summary as JSON")
    parser.add_argument("--markdown", type=Path, metavar="OUT", help="write the Markdown table")
    parser.add_argument("--logs", type=Path, metavar="DIR", help="keep every case's logs here")
    parser.add_argument("--only", default=None, metavar="TEXT", help="fly only the cases whose name contains TEXT")


def run(args: argparse.Namespace) -> int:
    """Load, fly, tabulate; see the module docstring for the exit codes."""
    import dataclasses

    from rich.console import Console
    from rich.table import Table

    from flights.fault_report import evaluate_all, load_fault_campaign, markdown, summary
    from flights.runner import Progress, fly_campaigns
    from flights.spec import SpecError

    console = Console()
    if not args.sim or args.jobs < 1:
        console.print("[red]companion faults needs --sim and --jobs >= 1[/]")
        return 2
    try:
        fc = load_fault_campaign(args.file)
    except SpecError as exc:
        console.print(f"[red]cannot fly:[/] {exc}")
        return 2
    if args.only:
        fc = dataclasses.replace(fc, cases=tuple(c for c in fc.cases if args.only in c.name))
        if not fc.cases:
            console.print(f"[red]no case matches {args.only!r}[/]")
            return 2
    command = "companion faults " + " ".join(shlex.quote(a) for a in sys.argv[2:])

    def on_progress(p: Progress) -> None:
        for t in p.done[len(seen) :]:
            console.print(f"{t.campaign}: {t.outcome} ({t.wall_s:.1f} s)")
        seen[:] = p.done

    seen: list[object] = []
    t0 = time.perf_counter()
    results = fly_campaigns(fc.specs(), args.jobs, args.logs, on_progress, status=False)
    trials = {c.name: c.trials[0] for c in results if c.trials}
    rows = evaluate_all(fc, trials)
    table = Table(title=f"{fc.name}: expected vs observed reactions")
    for col in ("case", "expected", "observed", "react [s]", "logs", "defined"):
        table.add_column(col)
    for r in rows:
        style = "" if r.matches else "yellow"
        table.add_row(r.case, r.expected, r.observed, f"{r.react_s:.3f}", "ok" if r.logs_ok else "LOST",
                      "yes" if r.defined else "NO", style=style)  # fmt: skip
    console.print(table)
    s = summary(rows)
    console.print(json.dumps(s) + f"  ({time.perf_counter() - t0:.0f} s)")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        doc = {"command": command, "summary": s, "rows": [r.to_json() for r in rows],
               "trials": {k: [dict(f) for f in t.faults] for k, t in trials.items()}}  # fmt: skip
        args.json.write_text(json.dumps(doc, indent=2))
    if args.markdown is not None:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(markdown(rows, command))
    return 0 if s["lost_data"] == 0 and s["undefined_behaviour"] == 0 else 1
