"""The terminal dashboard: a pure ``render(snapshot)`` and one task that feeds ``rich.live.Live``.

:class:`DashboardSnapshot` is everything the dashboard shows, frozen: the
vehicles it watches (one for ``companion dashboard`` attached to a daemon,
one per running trial during ``companion fly --dashboard``) and the running
campaign results. :func:`render` turns a snapshot into a rich renderable and
touches nothing else, so it is tested by rendering a fixed snapshot to
``Console(file=io.StringIO())``. :func:`vehicle_from_status` maps the JSON
status document the daemon publishes (:mod:`companion.status`) to a
:class:`VehicleRow`, tolerating missing or malformed fields (shown as "-").
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from rich.console import Group, RenderableType
from rich.panel import Panel
from rich.table import Table
from rich.text import Text


@dataclass(frozen=True, slots=True)
class VehicleRow:
    """One vehicle (one companion) as the dashboard shows it; NaN or None = unknown."""

    name: str
    link: str = "-"
    """e.g. ``PX4 ok`` or ``lost 2.1 s``."""
    mode: str = "-"
    armed: bool | None = None
    mocap_rate_hz: float = math.nan
    mocap_age_ms: float = math.nan
    loop_p99_ms: float = math.nan
    cable_measured_m: float = math.nan
    cable_estimated_m: float = math.nan
    swing_deg: float = math.nan
    phase: str = "-"
    abort: str = ""
    t_s: float = math.nan


@dataclass(frozen=True, slots=True)
class ResultRow:
    """A running campaign's tally."""

    campaign: str
    done: int
    total: int
    successes: int
    rmse_m: float


@dataclass(frozen=True, slots=True)
class DashboardSnapshot:
    """Everything on screen at one instant."""

    title: str
    vehicles: tuple[VehicleRow, ...] = ()
    results: tuple[ResultRow, ...] = ()
    messages: tuple[str, ...] = field(default_factory=tuple)


def _num(x: float, fmt: str, unit: str = "") -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:{fmt}}{unit}"


def _armed(a: bool | None) -> Text:
    if a is None:
        return Text("-")
    return Text("ARMED", style="bold red") if a else Text("disarmed", style="green")


def _phase_style(phase: str, abort: str) -> Text:
    if abort:
        return Text(f"{phase} ({abort})", style="bold yellow")
    style = {"swing": "bold magenta", "hold": "cyan", "idle": "dim", "land": "blue"}.get(phase, "")
    return Text(phase, style=style)


def render(s: DashboardSnapshot) -> RenderableType:
    """The whole screen for one snapshot (pure)."""
    vt = Table(expand=True, title="vehicles", title_justify="left")
    for col, just in [
        ("vehicle", "left"),
        ("link", "left"),
        ("mode", "left"),
        ("armed", "left"),
        ("mocap", "right"),
        ("age", "right"),
        ("loop p99", "right"),
        ("cable meas.", "right"),
        ("cable est.", "right"),
        ("swing", "right"),
        ("phase", "left"),
        ("t", "right"),
    ]:
        vt.add_column(col, justify=just)  # type: ignore[arg-type]
    for v in s.vehicles:
        link_style = "green" if v.link.endswith("ok") else "bold red"
        vt.add_row(
            v.name,
            Text(v.link, style=link_style),
            v.mode,
            _armed(v.armed),
            _num(v.mocap_rate_hz, ".0f", " Hz"),
            _num(v.mocap_age_ms, ".1f", " ms"),
            _num(v.loop_p99_ms, ".2f", " ms"),
            _num(v.cable_measured_m, ".3f", " m"),
            _num(v.cable_estimated_m, ".3f", " m"),
            _num(v.swing_deg, ".1f", "°"),
            _phase_style(v.phase, v.abort),
            _num(v.t_s, ".1f", " s"),
        )
    parts: list[RenderableType] = [vt]
    if s.results:
        rt = Table(expand=True, title="results", title_justify="left")
        for col in ("campaign", "trials", "success", "3-D RMSE"):
            rt.add_column(col, justify="left" if col == "campaign" else "right")
        for r in s.results:
            rate = f"{100 * r.successes / r.done:.0f} % ({r.successes}/{r.done})" if r.done else "-"
            rt.add_row(r.campaign, f"{r.done}/{r.total}", rate, _num(100 * r.rmse_m, ".2f", " cm"))
        parts.append(rt)
    if s.messages:
        parts.append(Text("\n".join(s.messages[-6:]), style="dim"))
    return Panel(Group(*parts), title=s.title, border_style="blue")


def _f(d: Mapping[str, Any], *keys: str) -> float:
    cur: Any = d
    for k in keys:
        if not isinstance(cur, Mapping) or k not in cur:
            return math.nan
        cur = cur[k]
    if isinstance(cur, bool) or not isinstance(cur, int | float):
        return math.nan
    return float(cur)


def _valid_f(status: Mapping[str, Any], key: str, valid_key: str) -> float:
    """An estimate's value, NaN (a dash) while the daemon says it is not valid (e.g. the
    dynamic length before the swing has excited it); a daemon without the flag: as is."""
    est = status.get("estimate")
    if isinstance(est, Mapping) and est.get(valid_key) is False:
        return math.nan
    return _f(status, "estimate", key)


def _s(d: Mapping[str, Any], *keys: str) -> str:
    cur: Any = d
    for k in keys:
        if not isinstance(cur, Mapping) or k not in cur:
            return "-"
        cur = cur[k]
    return str(cur) if cur is not None else "-"


def vehicle_from_status(name: str, status: Mapping[str, Any]) -> VehicleRow:
    """Map a daemon status document to a row; anything missing or of the wrong type shows as "-"."""
    alive = status.get("link", {}).get("alive") if isinstance(status.get("link"), Mapping) else None
    autopilot = _s(status, "link", "autopilot")
    if alive is True:
        link = f"{autopilot} ok"
    elif alive is False:
        link = f"lost {_num(_f(status, 'link', 'heartbeat_age_s'), '.1f', ' s')}"
    else:
        link = "-"
    armed_v = (
        status.get("vehicle", {}).get("armed")
        if isinstance(status.get("vehicle"), Mapping)
        else None
    )
    swing = _f(status, "estimate", "swing_rad")
    return VehicleRow(
        name=name,
        link=link,
        mode=_s(status, "vehicle", "mode"),
        armed=armed_v if isinstance(armed_v, bool) else None,
        mocap_rate_hz=_f(status, "mocap", "rate_hz"),
        mocap_age_ms=1000.0 * _f(status, "mocap", "age_s"),
        loop_p99_ms=1000.0 * _f(status, "loop", "p99_s"),
        cable_measured_m=_valid_f(status, "cable_geometric_m", "cable_geometric_valid"),
        cable_estimated_m=_valid_f(status, "cable_dynamic_m", "cable_dynamic_valid"),
        swing_deg=math.degrees(swing) if math.isfinite(swing) else math.nan,
        phase=_s(status, "phase"),
        abort=_s(status, "abort") if status.get("abort") else "",
        t_s=_f(status, "t_s"),
    )


def results_rows(
    tallies: Sequence[tuple[str, int, int, Sequence[float], float]],
) -> tuple[ResultRow, ...]:
    """``(campaign, done, total, errors_m, tolerance_m)`` tallies to rows."""
    rows = []
    for name, done, total, errors, tol in tallies:
        finite = [e for e in errors if math.isfinite(e)]
        ok = sum(1 for e in finite if e <= tol)
        rmse = (
            math.sqrt(sum(e * e for e in finite) / len(finite))
            if finite and len(finite) == len(errors)
            else math.nan
        )
        rows.append(ResultRow(name, done, total, ok, rmse))
    return tuple(rows)
