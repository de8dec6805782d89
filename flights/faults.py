"""Fault injection for trials: a campaign's ``faults`` applied at their phase or time, observed.

:class:`FaultDriver` reads a trial's :class:`flights.spec.FaultSpec` list and
applies each fault through the mock vehicle's run-time fault API
(``MockVehicle.faults``) from the trial's per-frame listener: at the first frame
the companion is in ``at_phase`` (its ``pipeline.phase.value``) or at simulation
time ``at_s``, for ``duration_s`` of simulation time (0: to the end of the
trial). Kinds and their knob:

* ``mocap_dropout`` / ``mocap_freeze``: no NatNet frames / frozen poses. While
  frames are withheld the lockstep vehicle has nothing to wait for, so the driver
  puts it in its free-running pace (``free_run_max_rtf``): a dropout lasts its
  duration on the companion's clocks too, as on a vehicle, instead of passing in
  a few milliseconds of wall time;
* ``link_loss``: every MAVLink datagram dropped; ``packet_loss``: each datagram
  dropped with probability ``value``; ``corrupt_bytes``: one byte of each datagram
  flipped with probability ``value``;
* ``cable_change``: the cable becomes ``value`` metres long (in flight; not undone);
* ``nan_policy``: the policy's ``act`` callable is wrapped to return NaN;
* ``kill_companion``: SIGKILL of the companion process (``kill`` callback; only in
  the separate-process mode of :mod:`flights.fault_process`).

Each fault's :class:`FaultReaction` records what the companion's supervisor and
the vehicle did after it (first abort reason, phases, first failsafe of the
vehicle), the time to react on the simulation clock, and the trial's ending.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from flights.spec import FaultSpec
from sitl_mock.events import EventKind
from sitl_mock.vehicle import MockVehicle

PROCESS_KINDS = frozenset({"kill_companion"})
"""Kinds that need the companion in its own process."""

LINK_KINDS = frozenset({"link_loss", "packet_loss", "corrupt_bytes"})
"""Kinds that swallow lockstep answers (setpoints): the vehicle must not wait long for each."""

LINK_FAULT_LOCKSTEP_TIMEOUT_S = 0.05
"""The lockstep wait for an answer in a trial with link faults (each lost setpoint costs it)."""

KILL_AFTER_PHASE_S = 1.0
"""A ``kill_companion`` at a phase fires this long after the phase began (mid-swing)."""
FORWARD_CHAIN = ("takeoff", "go_to_start", "settle", "swing")
"""Phases each reachable only through the one before it (aborts leave the chain for hold)."""


@dataclass(frozen=True, slots=True)
class FaultReaction:
    """What one injected fault led to (times on the simulation clock, seconds)."""

    kind: str
    trigger: str
    value: float
    duration_s: float
    started_s: float = math.nan
    """When the fault was applied (NaN: its trigger never came)."""
    ended_s: float = math.nan
    phase_at_start: str = ""
    abort: str = "none"
    """The supervisor's first :class:`companion.supervisor.AbortReason` after the fault (value)."""
    abort_after_s: float = math.nan
    phases_after: tuple[str, ...] = ()
    """The companion's phases from the fault's start to the end of the trial."""
    vehicle_failsafe: str = "none"
    """The vehicle's first FAILSAFE event tag after the fault (``offboard``, ``position``, ...)."""
    vehicle_failsafe_after_s: float = math.nan
    vehicle_action: str = "none"
    """The failsafe's action event (``action.hold``, ``action.land``, ...), if one fired."""
    vehicle_action_after_s: float = math.nan
    final_phase: str = ""
    vehicle_armed_at_end: bool = False
    policy_nan_outputs: int = 0
    extra: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON values (NaN stays NaN: ``json`` writes it as ``NaN``)."""
        d = asdict(self)
        d["phases_after"] = list(self.phases_after)
        return d


def needs_process(faults: Sequence[FaultSpec]) -> bool:
    """True when a trial with these faults needs the companion in a separate process."""
    return any(f.kind in PROCESS_KINDS for f in faults)


def lockstep_timeout_s(faults: Sequence[FaultSpec], default_s: float) -> float:
    """The vehicle's lockstep wait for a trial: short when link faults swallow setpoints."""
    return LINK_FAULT_LOCKSTEP_TIMEOUT_S if any(f.kind in LINK_KINDS for f in faults) else default_s


def _trigger(f: FaultSpec) -> str:
    return f"phase {f.at_phase}" if f.at_phase is not None else f"t = {f.at_s:g} s"


@dataclass(slots=True)
class _Active:
    spec: FaultSpec
    started_s: float = math.nan
    ended_s: float = math.nan
    phase_at_start: str = ""
    abort_before: str | None = None
    abort: str = "none"
    abort_t_s: float = math.nan
    phases: list[str] = field(default_factory=list)
    due_s: float = math.nan

    @property
    def is_on(self) -> bool:
        return math.isfinite(self.started_s) and not math.isfinite(self.ended_s)


class FaultDriver:
    """Applies faults from a trial's frame listener and observes the reactions.

    ``phase()`` is the companion's phase value; ``abort()`` its supervisor's abort
    reason value (None while none); ``runner`` the :class:`companion.homogenized.PolicyRunner`
    whose ``act`` a ``nan_policy`` wraps; ``kill`` the SIGKILL of a separate companion.
    """

    def __init__(
        self,
        faults: Sequence[FaultSpec],
        vehicle: MockVehicle,
        phase: Callable[[], str],
        abort: Callable[[], str | None] = lambda: None,
        runner: Any = None,
        kill: Callable[[], None] | None = None,
    ) -> None:
        self.vehicle = vehicle
        self._phase = phase
        self._abort = abort
        self._runner = runner
        self._kill = kill
        self._faults = [_Active(f) for f in faults]
        self._phase_seen: dict[str, float] = {}
        self._nan_calls = 0
        self._nan_on = False
        self._dropouts_on = 0
        if runner is not None and any(f.kind == "nan_policy" for f in faults):
            inner = runner.act

            def act(obs: np.ndarray) -> np.ndarray:
                if self._nan_on:
                    self._nan_calls += 1
                    return np.full(1, math.nan)
                return np.asarray(inner(obs))

            runner.act = act
        for f in faults:
            if f.kind in PROCESS_KINDS and kill is None:
                raise ValueError(f"fault {f.kind} needs the companion in its own process (kill callback)")
            if f.kind == "nan_policy" and runner is None:
                raise ValueError("fault nan_policy needs the policy runner in this process (not with kill_companion)")

    # ------------------------------------------------------------------ per frame

    def on_frame(self, t_s: float) -> None:
        """Call once per simulated frame, with the frame's simulation time."""
        phase = self._phase()
        self._phase_seen.setdefault(phase, t_s)
        abort = self._abort()
        for a in self._faults:
            f = a.spec
            if not math.isfinite(a.started_s):
                if f.at_s is not None:
                    due = f.at_s
                elif (seen_t := self._phase_first_seen(f.at_phase)) is not None:
                    delay = KILL_AFTER_PHASE_S if f.kind in PROCESS_KINDS else 0.0
                    due = seen_t + delay
                else:
                    continue
                if t_s + 1e-9 < due:
                    continue
                a.started_s, a.phase_at_start, a.abort_before = t_s, phase, abort
                a.phases.append(phase)
                self._apply(f, True)
                continue
            if a.is_on and f.duration_s > 0.0 and t_s + 1e-9 >= a.started_s + f.duration_s:
                a.ended_s = t_s
                self._apply(f, False)
            if not a.phases or a.phases[-1] != phase:
                a.phases.append(phase)
            if a.abort == "none" and abort is not None and abort != a.abort_before:
                a.abort, a.abort_t_s = abort, t_s
        if self._dropouts_on:
            self._free_run()

    def _phase_first_seen(self, phase: str | None) -> float | None:
        """When ``phase`` was first seen at a frame; for a phase of the mission's forward chain
        that passed between two frames (a go-to-start that is already there), when the next
        phase of the chain was (only reachable through it). None: not reached."""
        if phase in self._phase_seen:
            return self._phase_seen[phase]
        if phase in FORWARD_CHAIN:
            for later in FORWARD_CHAIN[FORWARD_CHAIN.index(phase) + 1 :]:
                if later in self._phase_seen:
                    return self._phase_seen[later]
        return None

    def _free_run(self) -> None:
        """Frames withheld: pace the lockstep vehicle as free-running (see the module docstring)."""
        pacer = getattr(self.vehicle, "_pacer", None)
        if pacer is not None and self.vehicle.options.clock.free_run_max_rtf is not None:
            pacer.is_free_running = True

    def _apply(self, f: FaultSpec, on: bool) -> None:
        fc = self.vehicle.faults
        if f.kind == "mocap_dropout":
            fc.mocap_dropped(on)
            self._dropouts_on += 1 if on else -1
        elif f.kind == "mocap_freeze":
            fc.mocap_frozen(on)
        elif f.kind == "link_loss":
            fc.link_down(on)
        elif f.kind == "packet_loss":
            fc.set_link(loss_probability=f.value if on else 0.0)
        elif f.kind == "corrupt_bytes":
            fc.set_link(corrupt_probability=f.value if on else 0.0)
        elif f.kind == "cable_change":
            if on:
                fc.set_cable_length(f.value)
        elif f.kind == "nan_policy":
            self._nan_on = on
        elif f.kind == "kill_companion":
            if on and self._kill is not None:
                self._kill()
        else:  # pragma: no cover - the spec validates kinds
            raise ValueError(f"unknown fault kind {f.kind!r}")

    # ------------------------------------------------------------------ results

    def started_s(self, kind: str) -> float:
        """Start time of the first fault of ``kind`` (NaN if none started)."""
        for a in self._faults:
            if a.spec.kind == kind:
                return a.started_s
        return math.nan

    def reactions(self, final_phase: str = "", extra: dict[str, float] | None = None) -> tuple[FaultReaction, ...]:
        """One :class:`FaultReaction` per fault, read from the observations and the vehicle's event log."""
        events = self.vehicle.events.events
        counters = self.vehicle.events.counters
        extra = dict(extra or {})
        for name in ("rx.garbage", "rx.bad_signature", "setpoint.stale"):
            extra[f"vehicle_{name.replace('.', '_')}"] = float(counters.get(name, 0))
        out = []
        for a in self._faults:
            f = a.spec
            fs_tag, fs_t, act_tag, act_t = "none", math.nan, "none", math.nan
            if math.isfinite(a.started_s):
                for e in events:
                    if e.kind is not EventKind.FAILSAFE or e.t_s + 1e-9 < a.started_s:
                        continue
                    if e.tag.startswith("action.") and act_tag == "none":
                        act_tag, act_t = e.tag, e.t_s - a.started_s
                    elif not e.tag.startswith("action.") and e.tag != "cleared" and fs_tag == "none":
                        fs_tag, fs_t = e.tag, e.t_s - a.started_s
            out.append(
                FaultReaction(
                    kind=f.kind, trigger=_trigger(f), value=f.value, duration_s=f.duration_s,
                    started_s=a.started_s, ended_s=a.ended_s, phase_at_start=a.phase_at_start,
                    abort=a.abort, abort_after_s=a.abort_t_s - a.started_s,
                    phases_after=tuple(a.phases), vehicle_failsafe=fs_tag, vehicle_failsafe_after_s=fs_t,
                    vehicle_action=act_tag, vehicle_action_after_s=act_t, final_phase=final_phase,
                    vehicle_armed_at_end=self.vehicle.is_armed,
                    policy_nan_outputs=self._nan_calls if f.kind == "nan_policy" else 0,
                    extra=dict(extra),
                )
            )  # fmt: skip
        return tuple(out)


# ---------------------------------------------------------------------- logs


def read_tlog_stamps(path: Any, max_records: int = 10_000_000) -> list[float]:
    """Unix timestamps [s] of every record pymavlink reads from a ``.tlog`` (to its last whole one)."""
    import os

    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out: list[float] = []
    try:
        for _ in range(max_records):
            msg = conn.recv_match(blocking=False)
            if msg is None:
                break
            out.append(float(msg._timestamp))
    finally:
        conn.close()
    return out


def log_check(run_dir: Any, frames_processed: int | None = None) -> dict[str, float]:
    """Both logs of a run parsed back: rows, records, and frames missing from the frame log.

    ``frames_lost`` counts frames the daemon processed (``counters["frames"]``) with no
    row in ``frames.hlf`` (NaN when unknown); ``frame_gaps`` counts breaks in the
    logged frame numbers' order.
    """
    from pathlib import Path

    from companion.logs.framelog import FrameLogError, read_framelog

    d = Path(run_dir)
    out: dict[str, float] = {"frame_rows": 0.0, "tlog_records": 0.0, "frames_lost": math.nan, "frame_gaps": 0.0}
    try:
        log = read_framelog(d / "frames.hlf")
    except (OSError, FrameLogError):
        log = None
    if log is not None and log.rows:
        real = log.columns["synthetic"] == 0.0
        numbers = log.columns["frame"][real]
        out["frame_rows"] = float(log.rows)
        out["frame_gaps"] = float(np.count_nonzero(np.diff(numbers) <= 0))
        out["last_frame_t_s"] = float(log.columns["t_s"][-1])
        if frames_processed is not None:
            out["frames_lost"] = float(frames_processed - int(np.count_nonzero(real)))
    if (d / "flight.tlog").exists():
        out["tlog_records"] = float(len(read_tlog_stamps(d / "flight.tlog")))
    return out


def logs_survived(check: dict[str, float]) -> bool:
    """Both logs parse with records, no frame missing (when known), frame numbers in order."""
    lost = check.get("frames_lost", math.nan)
    return bool(
        check.get("frame_rows", 0.0) > 0
        and check.get("tlog_records", 0.0) > 0
        and check.get("frame_gaps", 0.0) == 0
        and (not math.isfinite(lost) or lost == 0)
        and check.get("loss_window_s", 0.0) <= 0.1
    )
