"""Trial definitions: the YAML schema of a flight campaign, validated when loaded.

A campaign file names the vehicle, the load, the cable lengths, the target,
the success tolerance, the number of trials, the seed, the noise and faults,
and the policy. Unknown keys are rejected and every error names the key path
and the problem (:class:`SpecError`). Trials are laid out deterministically:
trial ``i`` flies cable ``cables_m[i % len(cables_m)]`` (and load mass
``load_masses_kg[(i // len(cables_m)) % len(load_masses_kg)]``) with seed
``seed + i``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

SCHEMA_VERSION = 1


class SpecError(ValueError):
    """A campaign file that cannot be flown; the message names the key and the problem."""


@dataclass(frozen=True, slots=True)
class TargetSpec:
    """Where the load must go, in the homogeneous task's terms."""

    swing_angle_deg: float = 45.0
    """Load angle ahead of the drone at the first-swing peak."""
    step_nd: float = 1.5
    """Drone displacement D in units of the cable length (0.75 m at l = 0.5 m)."""
    tolerance_m: float = 0.05
    """Success: the load's closest approach to the target during its first swing."""
    heading_deg: float = 0.0
    """Direction of the swing axis in the horizontal plane, degrees from north."""
    distance_m: float = 1.1
    """Horizontal distance of the target from the take-off point, along the heading."""
    height_m: float = 1.0
    """Height of the target above the take-off point."""


@dataclass(frozen=True, slots=True)
class FaultSpec:
    """One injected fault: what, when (phase or time), how long, how strong."""

    kind: str
    at_phase: str | None = None
    at_s: float | None = None
    duration_s: float = 0.0
    value: float = 0.0


FAULT_KINDS = (
    "mocap_dropout",
    "mocap_freeze",
    "link_loss",
    "packet_loss",
    "corrupt_bytes",
    "cable_change",
    "kill_companion",
    "nan_policy",
)


@dataclass(frozen=True, slots=True)
class CampaignSpec:
    """A whole campaign file."""

    name: str
    policy: str
    cables_m: tuple[float, ...]
    trials: int
    seed: int = 0
    description: str = ""
    schema_version: int = SCHEMA_VERSION
    vehicle: str = "qdrone"
    policy_dir: str | None = None
    """A folder of artifacts to take ``policy`` from instead of the shipped ``policies/zoo``."""
    fly_outside_validity: bool = False
    """Simulation only: fly the policy even where its manifest's validity range excludes the
    trial (a baseline trained at one cable length, flown on others to measure how it fails)."""
    start_from: str = "policy"
    """Where the drone starts: ``policy`` = target minus l times the homogeneous policy's own
    first-swing point (:mod:`policies.landing`, measured on the nominal model), provided that
    point lies within ``max_start_calibration_nd`` of the training target T (a policy that does
    the task, with a small systematic bias); otherwise, and with ``target``, target minus l
    times T (the plain and DR baselines always use T)."""
    max_start_calibration_nd: float = 0.1
    """Largest distance (units of l) between the policy's first-swing point and T that the start
    placement calibrates away; a policy that lands further from T is flown uncalibrated."""
    drone_mass_kg: float = 0.85
    load_masses_kg: tuple[float, ...] = (0.062,)
    setpoint_mode: str = "trajectory"
    target: TargetSpec = field(default_factory=TargetSpec)
    mocap_noise_m: float = 0.0005
    mocap_latency_s: float = 0.0
    mocap_dropout_prob: float = 0.0
    attitude_lag_s: float = 0.05
    attitude_delay_s: float = 0.0
    wind_m_s: float = 0.0
    faults: tuple[FaultSpec, ...] = ()
    max_trial_s: float = 90.0

    def trial_layout(self) -> list[tuple[int, float, float, int]]:
        """``(index, cable_m, load_kg, seed)`` of every trial, in order."""
        out = []
        nc = len(self.cables_m)
        for i in range(self.trials):
            load = self.load_masses_kg[(i // nc) % len(self.load_masses_kg)]
            out.append((i, self.cables_m[i % nc], load, self.seed + i))
        return out


_TOP_KEYS = {f for f in CampaignSpec.__dataclass_fields__}


def _num(path: str, v: Any, lo: float, hi: float, integer: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise SpecError(f"{path}: expected a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x) or not lo <= x <= hi:
        raise SpecError(f"{path}: {v!r} is outside [{lo}, {hi}]")
    if integer and x != int(x):
        raise SpecError(f"{path}: expected a whole number, got {v!r}")
    return x


def _str(path: str, v: Any, choices: tuple[str, ...] | None = None) -> str:
    if not isinstance(v, str) or not v:
        raise SpecError(f"{path}: expected a non-empty string, got {v!r}")
    if choices is not None and v not in choices:
        raise SpecError(f"{path}: {v!r} is not one of {', '.join(choices)}")
    return v


def _bool(path: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise SpecError(f"{path}: expected true or false, got {v!r}")
    return v


def _list(path: str, v: Any, lo: float, hi: float) -> tuple[float, ...]:
    if isinstance(v, int | float) and not isinstance(v, bool):
        v = [v]
    if not isinstance(v, list) or not v:
        raise SpecError(f"{path}: expected a non-empty list of numbers, got {v!r}")
    return tuple(_num(f"{path}[{i}]", x, lo, hi) for i, x in enumerate(v))


def _mapping(path: str, v: Any, allowed: set[str]) -> Mapping[str, Any]:
    if not isinstance(v, dict):
        raise SpecError(f"{path}: expected a mapping, got {type(v).__name__}")
    unknown = sorted(set(v) - allowed)
    if unknown:
        raise SpecError(f"{path}: unknown key(s) {', '.join(map(str, unknown))}; allowed: {', '.join(sorted(allowed))}")
    return v


def _target(v: Any) -> TargetSpec:
    d = _mapping("target", v, set(TargetSpec.__dataclass_fields__))
    t = TargetSpec()
    return TargetSpec(
        swing_angle_deg=_num("target.swing_angle_deg", d.get("swing_angle_deg", t.swing_angle_deg), 5.0, 80.0),
        step_nd=_num("target.step_nd", d.get("step_nd", t.step_nd), 0.1, 5.0),
        tolerance_m=_num("target.tolerance_m", d.get("tolerance_m", t.tolerance_m), 1e-4, 1.0),
        heading_deg=_num("target.heading_deg", d.get("heading_deg", t.heading_deg), -360.0, 360.0),
        distance_m=_num("target.distance_m", d.get("distance_m", t.distance_m), -100.0, 100.0),
        height_m=_num("target.height_m", d.get("height_m", t.height_m), 0.2, 50.0),
    )


def _faults(v: Any) -> tuple[FaultSpec, ...]:
    if not isinstance(v, list):
        raise SpecError(f"faults: expected a list, got {type(v).__name__}")
    out = []
    for i, f in enumerate(v):
        path = f"faults[{i}]"
        d = _mapping(path, f, set(FaultSpec.__dataclass_fields__))
        if "kind" not in d:
            raise SpecError(f"{path}.kind: missing")
        at_phase = d.get("at_phase")
        at_s = d.get("at_s")
        if (at_phase is None) == (at_s is None):
            raise SpecError(f"{path}: give exactly one of at_phase and at_s")
        out.append(
            FaultSpec(
                kind=_str(f"{path}.kind", d["kind"], FAULT_KINDS),
                at_phase=None if at_phase is None else _str(f"{path}.at_phase", at_phase),
                at_s=None if at_s is None else _num(f"{path}.at_s", at_s, 0.0, 3600.0),
                duration_s=_num(f"{path}.duration_s", d.get("duration_s", 0.0), 0.0, 3600.0),
                value=_num(f"{path}.value", d.get("value", 0.0), -1e6, 1e6),
            )
        )
    return tuple(out)


def parse_campaign(data: Any, source: str = "<campaign>") -> CampaignSpec:
    """Validate a parsed YAML document into a :class:`CampaignSpec`."""
    d = _mapping(source, data, _TOP_KEYS)
    for key in ("name", "policy", "cables_m", "trials"):
        if key not in d:
            raise SpecError(f"{key}: missing (required)")
    version = int(_num("schema_version", d.get("schema_version", SCHEMA_VERSION), 1, 1e6, integer=True))
    if version != SCHEMA_VERSION:
        raise SpecError(f"schema_version: {version} is not supported (this build reads {SCHEMA_VERSION})")
    base = CampaignSpec(name="x", policy="x", cables_m=(1.0,), trials=1)
    return CampaignSpec(
        name=_str("name", d["name"]),
        policy=_str("policy", d["policy"]),
        cables_m=_list("cables_m", d["cables_m"], 0.05, 10.0),
        trials=int(_num("trials", d["trials"], 1, 100_000, integer=True)),
        seed=int(_num("seed", d.get("seed", 0), 0, 2**31 - 1, integer=True)),
        description=str(d.get("description", "")),
        schema_version=version,
        vehicle=_str("vehicle", d.get("vehicle", base.vehicle)),
        policy_dir=None if d.get("policy_dir") is None else _str("policy_dir", d["policy_dir"]),
        start_from=_str("start_from", d.get("start_from", "policy"), ("policy", "target")),
        max_start_calibration_nd=_num(
            "max_start_calibration_nd", d.get("max_start_calibration_nd", 0.1), 0.0, 1.0
        ),
        fly_outside_validity=_bool("fly_outside_validity", d.get("fly_outside_validity", False)),
        drone_mass_kg=_num("drone_mass_kg", d.get("drone_mass_kg", base.drone_mass_kg), 0.05, 50.0),
        load_masses_kg=_list("load_masses_kg", d.get("load_masses_kg", list(base.load_masses_kg)), 0.001, 10.0),
        setpoint_mode=_str("setpoint_mode", d.get("setpoint_mode", base.setpoint_mode), ("trajectory", "attitude")),
        target=_target(d.get("target", {})),
        mocap_noise_m=_num("mocap_noise_m", d.get("mocap_noise_m", base.mocap_noise_m), 0.0, 0.1),
        mocap_latency_s=_num("mocap_latency_s", d.get("mocap_latency_s", base.mocap_latency_s), 0.0, 1.0),
        mocap_dropout_prob=_num("mocap_dropout_prob", d.get("mocap_dropout_prob", 0.0), 0.0, 1.0),
        attitude_lag_s=_num("attitude_lag_s", d.get("attitude_lag_s", base.attitude_lag_s), 0.0, 1.0),
        attitude_delay_s=_num("attitude_delay_s", d.get("attitude_delay_s", 0.0), 0.0, 1.0),
        wind_m_s=_num("wind_m_s", d.get("wind_m_s", 0.0), 0.0, 30.0),
        faults=_faults(d.get("faults", [])),
        max_trial_s=_num("max_trial_s", d.get("max_trial_s", base.max_trial_s), 5.0, 36_000.0),
    )


def load_campaign(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign YAML file."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise SpecError(f"{p}: cannot read: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise SpecError(f"{p}: not UTF-8 text ({exc.reason} at byte {exc.start})") from exc
    except yaml.YAMLError as exc:
        raise SpecError(f"{p}: not valid YAML: {exc}") from exc
    return parse_campaign(data, source=str(p))
