"""Results of trials and campaigns: records, JSON, and the rich comparison table.

A :class:`TrialResult` carries the trial's scalars (error, success, peak
angle, timings) and its time series along the swing axis (for the report's
figures). :func:`campaign_json` is the ``--json`` output of ``companion fly``;
:func:`comparison_table` puts several campaigns (the homogenized one and its
baselines) side by side, per cable length and overall.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rich.table import Table

from flights.metrics import Summary, group_by, summarize

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class TrialSeries:
    """Time series of one trial, on the swing phase, relative to the start point.

    ``along_m`` / ``down_m`` are the drone's and load's coordinates along the
    swing axis and downwards from the start point; ``phi_rad`` the load's
    forward swing angle; ``u_nd`` the policy's normalized action.
    """

    t_s: Array
    drone_along_m: Array
    load_along_m: Array
    load_down_m: Array
    phi_rad: Array
    u_nd: Array
    target_along_m: float = float("nan")
    """The target relative to the same start point (the start is computed from the policy)."""
    target_down_m: float = float("nan")


@dataclass(frozen=True, slots=True)
class TrialResult:
    """One trial."""

    campaign: str
    index: int
    seed: int
    cable_m: float
    load_kg: float
    policy: str
    error_m: float
    success: bool
    peak_angle_deg: float
    cable_measured_m: float
    outcome: str
    """The supervisor's final phase or abort reason (``"landed"`` for a complete trial)."""
    timings_s: dict[str, float] = field(default_factory=dict)
    """Time of each phase's start, trial clock."""
    wall_s: float = 0.0
    series: TrialSeries | None = None
    faults: tuple[dict[str, Any], ...] = ()
    """What each injected fault led to (:meth:`flights.faults.FaultReaction.to_json`)."""

    def to_json(self) -> dict[str, Any]:
        """Scalars only (the series go into the report's figures)."""
        d = asdict(self)
        d.pop("series")
        return d


@dataclass(frozen=True, slots=True)
class CampaignResult:
    """All trials of one campaign file."""

    name: str
    policy: str
    tolerance_m: float
    trials: tuple[TrialResult, ...]
    wall_s: float

    @property
    def overall(self) -> Summary:
        """Success and RMSE over every trial."""
        return summarize([t.error_m for t in self.trials], self.tolerance_m, [t.success for t in self.trials])

    @property
    def per_cable(self) -> dict[float, Summary]:
        """Success and RMSE per cable length."""
        return group_by([t.cable_m for t in self.trials], [t.error_m for t in self.trials], self.tolerance_m,
                        [t.success for t in self.trials])

    @property
    def per_load(self) -> dict[float, Summary]:
        """Success and RMSE per load mass."""
        return group_by([t.load_kg for t in self.trials], [t.error_m for t in self.trials], self.tolerance_m,
                        [t.success for t in self.trials])


def _summary_json(s: Summary) -> dict[str, Any]:
    def num(x: float) -> float | None:
        return None if not math.isfinite(x) else x

    return {
        "trials": s.n,
        "successes": s.successes,
        "success_rate": s.success_rate,
        "rmse_m": num(s.rmse_m),
        "mean_m": num(s.mean_m),
        "max_m": num(s.max_m),
    }


def campaign_json(results: Sequence[CampaignResult]) -> dict[str, Any]:
    """The ``--json`` document: every trial, and per cable length and campaign summaries."""
    return {
        "schema_version": 1,
        "campaigns": [
            {
                "name": c.name,
                "policy": c.policy,
                "tolerance_m": c.tolerance_m,
                "wall_s": c.wall_s,
                "overall": _summary_json(c.overall),
                "per_cable_m": {f"{k:g}": _summary_json(v) for k, v in c.per_cable.items()},
                "per_load_kg": {f"{k:g}": _summary_json(v) for k, v in c.per_load.items()},
                "trials": [t.to_json() for t in c.trials],
            }
            for c in results
        ],
    }


def _cell(s: Summary | None) -> str:
    if s is None or s.n == 0:
        return "-"
    rmse = "inf" if not math.isfinite(s.rmse_m) else f"{100 * s.rmse_m:.2f} cm"
    return f"{100 * s.success_rate:.0f} % ({s.successes}/{s.n}), {rmse}"


def comparison_table(results: Sequence[CampaignResult]) -> Table:
    """Campaigns side by side: success rate and 3-D RMSE per cable length and overall."""
    cables = sorted({k for c in results for k in c.per_cable})
    table = Table(title="First-swing campaigns: success rate (successes/trials), 3-D RMSE")
    table.add_column("campaign")
    table.add_column("policy")
    for k in cables:
        table.add_column(f"l = {k:g} m", justify="right")
    table.add_column("overall", justify="right", style="bold")
    for c in results:
        per = c.per_cable
        table.add_row(c.name, c.policy, *[_cell(per.get(k)) for k in cables], _cell(c.overall))
    return table


def markdown_table(results: Sequence[CampaignResult]) -> str:
    """The comparison table as Markdown (for the report and the README)."""
    cables = sorted({k for c in results for k in c.per_cable})
    head = "| campaign | policy | " + " | ".join(f"l = {k:g} m" for k in cables) + " | overall |"
    sep = "|" + " --- |" * (len(cables) + 3)
    rows = [
        f"| {c.name} | {c.policy} | "
        + " | ".join(_cell(c.per_cable.get(k)) for k in cables)
        + f" | {_cell(c.overall)} |"
        for c in results
    ]
    return "\n".join([head, sep, *rows])
