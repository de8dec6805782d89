"""The fault campaign (``flights/faults.yaml``): one trial per fault, expected vs observed reactions.

``flights/faults.yaml`` is an ordinary campaign file (:mod:`flights.spec`) whose
``faults`` list holds every case. ``companion faults FILE --sim`` flies each fault
alone, as its own one-trial campaign named after the case (``companion fly FILE
--sim`` would apply all of them to every trial at once, and refuses this file's mix of
``nan_policy`` and ``kill_companion``). The expected reaction of
each case is derived here from the thresholds the trial actually flies with (the
companion configuration :func:`flights.trial.companion_config` builds, the
vehicle's PX4 parameters), not typed in:

* mocap dropout/freeze in an active phase (take-off .. swing): ``mocap_stale`` once
  it lasts ``safety.stale_frames_hold`` frames (either outcome within one control
  tick of that threshold), none if shorter; in ``hold`` ``mocap_lost`` only if it
  outlasts ``stale_s_land`` before the hold ends; in ``land`` none. The vehicle: a
  position failsafe only without GNSS (``SYS_HAS_GPS = 0``) once vision is silent
  for ``VISION_LOSS_S``;
* link loss: ``link_lost`` once it outlasts ``link.link_lost_after_s``; the
  vehicle's ``offboard`` failsafe once it outlasts ``COM_OF_LOSS_T``;
* packet loss ``p``: none, or ``link_lost`` too when ``p`` makes every HEARTBEAT
  of a ``link_lost_after_s`` window likely enough to be lost during the trial;
* corrupted bytes, a cable change inside the policy's validity: none (counted
  rejections, the measured length flown);
* a NaN policy: ``policy_fault`` (the swing aborted: hold, then land) when the swing
  samples the policy while the fault is on: from the swing, or from an earlier active
  phase to the end of the trial, for at least one sample period (``dt_tau sqrt(l/g)``)
  or to the end; either outcome when it may end before a sample; none from hold or land;
* SIGKILL of the companion: the vehicle's ``offboard`` failsafe.

A case's row: expected, observed (the supervisor's first abort after the fault,
the phases that followed, the vehicle's failsafe and action), the time to react,
whether both logs survived, and whether the vehicle was left in a defined
behaviour: the companion idle and the vehicle disarmed at the end, or (companion
killed) the vehicle's failsafe within ``COM_OF_LOSS_T`` and its action within
``COM_OF_LOSS_T + COM_FAIL_ACT_T``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from flights.fault_process import failsafe_in_time
from flights.faults import logs_survived
from flights.results import TrialResult
from flights.spec import CampaignSpec, FaultSpec, load_campaign
from policies.models import G_M_S2

ACTIVE_PHASES = ("takeoff", "go_to_start", "settle", "swing")
VISION_LOSS_S = 0.5
"""The mock autopilot's vision timeout without GNSS (``sitl_mock.autopilot.VISION_LOSS_S``)."""
CONTROL_TICK_S = 0.02
"""The daemon's synthetic tick period while frames are missing (the resolution of mocap staleness)."""


@dataclass(frozen=True, slots=True)
class FaultCase:
    """One case: its name, the fault, and the reactions that count as expected."""

    name: str
    fault: FaultSpec
    expect: tuple[str, ...]
    expect_vehicle: tuple[str, ...]


def case_name(f: FaultSpec) -> str:
    """``mocap_dropout_500ms_swing``, ``link_loss_10s_swing``, ``packet_loss_30pct_takeoff``, ..."""
    when = f.at_phase if f.at_phase is not None else f"t{f.at_s:g}s"
    size = {
        "mocap_dropout": f"{1000 * f.duration_s:g}ms", "mocap_freeze": f"{1000 * f.duration_s:g}ms",
        "link_loss": f"{f.duration_s:g}s", "packet_loss": f"{100 * f.value:g}pct",
        "corrupt_bytes": f"{100 * f.value:g}pct", "cable_change": f"{f.value:g}m",
    }.get(f.kind)  # fmt: skip
    return "_".join(x for x in (f.kind, size, when) if x)


def _thresholds(spec: CampaignSpec) -> SimpleNamespace:
    """The thresholds a trial of ``spec`` flies with (its real companion config and vehicle params)."""
    from flights.trial import TrialJob, companion_config, vehicle_config
    from policies.artifacts import ManifestError, load_manifest
    from sitl_mock.params import ParamStore
    from sitl_mock.vehicle_config import px4_params

    job = TrialJob(spec, 0, spec.cables_m[0], spec.load_masses_kg[0], spec.seed)
    where = SimpleNamespace(mavlink_address=("127.0.0.1", 9), natnet_command_address=("127.0.0.1", 9))
    cfg = companion_config(job, where, Path("."))  # type: ignore[arg-type]
    params = ParamStore(dict(px4_params(vehicle_config(job))))
    zoo = Path(spec.policy_dir) if spec.policy_dir else Path(__file__).resolve().parents[1] / "policies" / "zoo"
    sample_s = math.nan
    try:
        manifest = load_manifest(zoo / spec.policy)
        validity = tuple(manifest.validity.get("cable_length_m", (0.0, math.inf)))
        if manifest.homogeneous:
            sample_s = manifest.dt_tau * math.sqrt(spec.cables_m[0] / G_M_S2)
        elif manifest.sample_period_s is not None:
            sample_s = manifest.sample_period_s
    except ManifestError:
        validity = (0.0, math.inf)
    return SimpleNamespace(
        stale_s=cfg.safety.stale_frames_hold / cfg.mocap.rate_hz, stale_land_s=cfg.safety.stale_s_land,
        hold_s=cfg.mission.hold_s, link_lost_s=cfg.link.link_lost_after_s, heartbeat_hz=cfg.link.heartbeat_hz,
        of_loss_s=float(params["COM_OF_LOSS_T"]), has_gps=params.get_int("SYS_HAS_GPS") == 1,
        max_trial_s=spec.max_trial_s, cable_validity=validity, policy_sample_s=sample_s,
    )  # fmt: skip


def expected(f: FaultSpec, spec: CampaignSpec) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(supervisor reactions, vehicle failsafes) that count as expected; see the module docstring."""
    th = _thresholds(spec)
    d, kind, phase = f.duration_s, f.kind, f.at_phase
    if kind in ("mocap_dropout", "mocap_freeze"):
        if phase in ACTIVE_PHASES:
            if abs(d - th.stale_s) <= CONTROL_TICK_S:
                comp: tuple[str, ...] = ("none", "mocap_stale")
            else:
                comp = ("mocap_stale",) if d > th.stale_s else ("none",)
        elif phase == "hold" and d >= th.stale_land_s and th.hold_s > th.stale_land_s:
            comp = ("mocap_lost",)
        else:
            comp = ("none",)
        lost = not th.has_gps and d >= VISION_LOSS_S and kind == "mocap_dropout"
        return comp, ("position",) if lost else ("none",)
    if kind == "link_loss":
        return ("link_lost",) if d > th.link_lost_s else ("none",), ("offboard",) if d > th.of_loss_s else ("none",)
    if kind == "packet_loss":
        n_heartbeats = max(1, int(th.link_lost_s * th.heartbeat_hz))
        windows = th.max_trial_s / th.link_lost_s
        likely = windows * f.value**n_heartbeats >= 0.01
        return ("none", "link_lost") if likely else ("none",), ("none",)
    if kind == "cable_change":
        lo, hi = th.cable_validity
        return ("none",) if lo <= f.value <= hi else ("cable_out_of_range",), ("none",)
    if kind == "kill_companion":
        return ("none",), ("offboard",)
    if kind == "nan_policy":
        if f.at_s is None and phase not in ACTIVE_PHASES:
            return ("none",), ("none",)
        sampled = f.at_s is None and (d == 0.0 or (phase == "swing" and d >= th.policy_sample_s))
        return (("policy_fault",) if sampled else ("none", "policy_fault")), ("none",)
    return ("none",), ("none",)


@dataclass(frozen=True, slots=True)
class FaultCampaign:
    """A campaign file read as fault cases."""

    name: str
    spec: CampaignSpec
    cases: tuple[FaultCase, ...]

    def specs(self) -> list[CampaignSpec]:
        """One one-trial campaign per case (the file's campaign with the case's name and fault)."""
        return [dataclasses.replace(self.spec, name=c.name, faults=(c.fault,), trials=1) for c in self.cases]


def fault_campaign(spec: CampaignSpec) -> FaultCampaign:
    """The cases of a campaign's ``faults`` (names made unique by an index when they repeat)."""
    names = [case_name(f) for f in spec.faults]
    cases = []
    for i, (f, n) in enumerate(zip(spec.faults, names, strict=True)):
        name = n if names.count(n) == 1 else f"{n}_{i}"
        comp, veh = expected(f, spec)
        cases.append(FaultCase(name, f, comp, veh))
    return FaultCampaign(spec.name, spec, tuple(cases))


def load_fault_campaign(path: str | Path) -> FaultCampaign:
    """Read a campaign file (:func:`flights.spec.load_campaign`) as fault cases."""
    return fault_campaign(load_campaign(path))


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
    """A readable description of the fault of a reaction record."""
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
        return CaseRow(case.name, case.fault.kind, "", "no fault record", math.nan, False, False, False,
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
        detail += f"; {r['policy_nan_outputs']} NaN actions from the policy"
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
