"""The fault campaign file (``flights/faults.yaml``) and its table: expected vs observed reactions.

A fault campaign is one base campaign (the :mod:`flights.spec` schema, without
``faults``) and a list of cases; each case is one fault and its expectation::

    schema_version: 1
    name: faults
    campaign: {policy: slung_load_accel, cables_m: [0.5], trials: 1, seed: 21}
    cases:
      - name: mocap_dropout_500ms_swing
        fault: {kind: mocap_dropout, at_phase: swing, duration_s: 0.5}
        expect: [mocap_stale]          # the supervisor's first AbortReason value(s), or none
        expect_vehicle: [none]         # the vehicle's first failsafe tag(s) (offboard, position, ...)

Each case flies as its own campaign (named after the case). A case's row says
what was expected, what was observed (the supervisor's first abort after the
fault, the phases that followed, the vehicle's failsafe and action), the time to
react, whether both logs survived, and whether the vehicle was left in a defined
behaviour: the mission ended with the companion idle and the vehicle disarmed,
or (companion killed) the vehicle's offboard-loss failsafe acted within
``COM_OF_LOSS_T + COM_FAIL_ACT_T``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from companion.supervisor import AbortReason
from flights.fault_process import failsafe_in_time
from flights.faults import logs_survived
from flights.results import TrialResult
from flights.spec import CampaignSpec, SpecError, parse_campaign

REACTIONS = ("none", *(r.value for r in AbortReason))
VEHICLE_FAILSAFES = ("none", "offboard", "position", "geofence", "terminate")


@dataclass(frozen=True, slots=True)
class FaultCase:
    """One case: the fault, and the reactions that count as expected."""

    name: str
    fault: Mapping[str, Any]
    expect: tuple[str, ...]
    expect_vehicle: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class FaultCampaign:
    """The whole file: a base campaign and the cases."""

    name: str
    base: Mapping[str, Any]
    cases: tuple[FaultCase, ...]

    def specs(self) -> list[CampaignSpec]:
        """One validated campaign per case (the base with the case's name and fault)."""
        return [
            parse_campaign({**self.base, "name": c.name, "faults": [dict(c.fault)]}, source=f"cases[{c.name}]")
            for c in self.cases
        ]


def _choices(path: str, v: Any, allowed: Sequence[str]) -> tuple[str, ...]:
    items = [v] if isinstance(v, str) else v
    if not isinstance(items, list) or not items or not all(isinstance(x, str) for x in items):
        raise SpecError(f"{path}: expected a reaction or a list of them, got {v!r}")
    bad = [x for x in items if x not in allowed]
    if bad:
        raise SpecError(f"{path}: {bad} not among {', '.join(allowed)}")
    return tuple(items)


def parse_fault_campaign(data: Any, source: str = "<faults>") -> FaultCampaign:
    """Validate a parsed fault campaign document (every error names the key)."""
    if not isinstance(data, dict):
        raise SpecError(f"{source}: expected a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - {"schema_version", "name", "description", "campaign", "cases"})
    if unknown:
        raise SpecError(f"{source}: unknown key(s) {', '.join(map(str, unknown))}")
    if data.get("schema_version") != 1:
        raise SpecError(f"schema_version: expected 1, got {data.get('schema_version')!r}")
    base = data.get("campaign")
    if not isinstance(base, dict) or "faults" in base:
        raise SpecError("campaign: expected a campaign mapping without faults (each case brings its fault)")
    cases_raw = data.get("cases")
    if not isinstance(cases_raw, list) or not cases_raw:
        raise SpecError("cases: expected a non-empty list")
    cases = []
    for i, c in enumerate(cases_raw):
        path = f"cases[{i}]"
        if not isinstance(c, dict) or set(c) - {"name", "fault", "expect", "expect_vehicle"}:
            raise SpecError(f"{path}: expected a mapping of name, fault, expect, expect_vehicle")
        if not isinstance(c.get("name"), str) or not c["name"]:
            raise SpecError(f"{path}.name: expected a non-empty string")
        if not isinstance(c.get("fault"), dict):
            raise SpecError(f"{path}.fault: expected a fault mapping")
        cases.append(
            FaultCase(
                c["name"], dict(c["fault"]), _choices(f"{path}.expect", c.get("expect", "none"), REACTIONS),
                _choices(f"{path}.expect_vehicle", c.get("expect_vehicle", "none"), VEHICLE_FAILSAFES),
            )
        )  # fmt: skip
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise SpecError("cases: names repeat")
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise SpecError("name: expected a non-empty string")
    fc = FaultCampaign(name, base, tuple(cases))
    fc.specs()  # validate every case's campaign now
    return fc


def load_fault_campaign(path: str | Path) -> FaultCampaign:
    """Read and validate a fault campaign YAML file."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise SpecError(f"{p}: cannot read: {exc.strerror or exc}") from exc
    except yaml.YAMLError as exc:
        raise SpecError(f"{p}: not valid YAML: {exc}") from exc
    return parse_fault_campaign(data, source=str(p))


# ---------------------------------------------------------------------- evaluation


@dataclass(frozen=True, slots=True)
class CaseRow:
    """One line of the table."""

    case: str
    fault: str
    expected: str
    observed: str
    react_s: float
    logs_ok: bool
    defined: bool
    matches: bool
    detail: str

    def to_json(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _fault_text(r: Mapping[str, Any]) -> str:
    kind, d, v = r["kind"], r["duration_s"], r["value"]
    what = {
        "mocap_dropout": f"mocap dropout {1000 * d:g} ms", "mocap_freeze": f"mocap frozen {1000 * d:g} ms",
        "link_loss": f"link loss {d:g} s", "packet_loss": f"packet loss {100 * v:g} %",
        "corrupt_bytes": f"corrupted bytes ({100 * v:g} % of datagrams)", "cable_change": f"cable -> {v:g} m",
        "kill_companion": "SIGKILL of the companion", "nan_policy": "policy emits NaN",
    }.get(kind, kind)  # fmt: skip
    return f"{what} @ {r['trigger']}"


def evaluate(case: FaultCase, trial: TrialResult) -> CaseRow:
    """Expected vs observed for one case's trial."""
    if not trial.faults:
        return CaseRow(case.name, str(case.fault.get("kind")), "", "no fault record", math.nan, False, False, False,
                       trial.outcome)  # fmt: skip
    r = trial.faults[0]
    x = r.get("extra", {})
    killed = r["kind"] == "kill_companion"
    started = math.isfinite(r["started_s"])
    if killed:
        defined = started and failsafe_in_time(r)
    else:
        defined = started and r["final_phase"] == "idle" and not r["vehicle_armed_at_end"]
    ok_abort = r["abort"] in case.expect
    ok_vehicle = r["vehicle_failsafe"] in case.expect_vehicle
    react = [t for t in (r["abort_after_s"], r["vehicle_failsafe_after_s"]) if math.isfinite(t)]
    observed = f"{r['abort']}; vehicle {r['vehicle_failsafe']}"
    if r["vehicle_action"] != "none":
        observed += f" -> {r['vehicle_action']} after {r['vehicle_action_after_s']:.2f} s"
    phases = " > ".join(r["phases_after"])
    detail = f"{trial.outcome}; phases {phases}"
    if r["kind"] == "nan_policy":
        detail += f"; {r['policy_nan_outputs']} NaN actions replaced"
    if "loss_window_s" in x:
        detail += (f"; log loss window {1000 * x['frame_loss_window_s']:.0f} ms (frames), "
                   f"{1000 * x['tlog_loss_window_s']:.0f} ms (tlog)")  # fmt: skip
    if x.get("vehicle_rx_garbage", 0.0):
        detail += f"; vehicle rejected {x['vehicle_rx_garbage']:.0f} bad datagrams"
    return CaseRow(
        case=case.name, fault=_fault_text(r),
        expected=f"{'/'.join(case.expect)}; vehicle {'/'.join(case.expect_vehicle)}", observed=observed,
        react_s=min(react) if react else math.nan, logs_ok=logs_survived(x), defined=defined,
        matches=ok_abort and ok_vehicle, detail=detail,
    )  # fmt: skip


def evaluate_all(fc: FaultCampaign, trials: Mapping[str, TrialResult]) -> list[CaseRow]:
    """Rows in the file's order (``trials`` by case name)."""
    return [evaluate(c, trials[c.name]) for c in fc.cases if c.name in trials]


def summary(rows: Sequence[CaseRow]) -> dict[str, int]:
    """The figures: cases tried, matching expectations, lost data, left without a defined behaviour."""
    return {
        "cases": len(rows),
        "as_expected": sum(r.matches for r in rows),
        "lost_data": sum(not r.logs_ok for r in rows),
        "undefined_behaviour": sum(not r.defined for r in rows),
    }


def markdown(rows: Sequence[CaseRow], command: str) -> str:
    """The README table."""
    s = summary(rows)
    head = [
        f"Fault campaign (`{command}`): {s['cases']} cases, {s['as_expected']} as expected, "
        f"{s['lost_data']} lost data, {s['undefined_behaviour']} left the vehicle without a defined behaviour.",
        "",
        "| case | fault | expected (supervisor; vehicle) | observed | react [s] | logs | defined | detail |",
        "| --- | --- | --- | --- | ---: | --- | --- | --- |",
    ]
    body = [
        f"| {r.case} | {r.fault} | {r.expected} | {r.observed}{'' if r.matches else ' **(differs)**'} | "
        f"{'-' if not math.isfinite(r.react_s) else f'{r.react_s:.3f}'} | {'ok' if r.logs_ok else 'LOST'} | "
        f"{'yes' if r.defined else 'NO'} | {r.detail} |"
        for r in rows
    ]
    return "\n".join(head + body) + "\n"
