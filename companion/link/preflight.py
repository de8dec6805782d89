"""Preflight checks of the autopilot's own failsafes, with clear refusals.

The companion only flies when the autopilot will act by itself if the companion dies:
on PX4 the offboard-loss failsafe (``COM_OF_LOSS_T`` seconds without setpoints, then
``COM_OBL_RC_ACT``); on ArduPilot the GCS failsafe (``FS_GCS_ENABLE``, triggered by
missing heartbeats from ``SYSID_MYGCS``, which must be the companion's system id) and
``GUID_TIMEOUT`` (which covers velocity, acceleration and attitude targets only:
GUIDED position targets never time out, so without the GCS failsafe a hung companion
leaves the vehicle holding its last target forever).
"""

from __future__ import annotations

import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from companion.link.base import AutopilotKind, LinkError

PX4_OBL_ACTIONS = {
    0: "Position",
    1: "Altitude",
    2: "Manual",
    3: "Return",
    4: "Land",
    5: "Hold",
    6: "Terminate",
    7: "Disarm",
}
DEFAULT_PX4_ALLOWED_ACTIONS = frozenset({0, 4, 5})
"""Position, Land, Hold: actions that keep the vehicle under control without RC."""
APM_FS_GCS_ACTIONS = {
    0: "Disabled",
    1: "RTL",
    2: "Continue mission (or RTL)",
    3: "SmartRTL or RTL",
    4: "SmartRTL or Land",
    5: "Land",
    6: "Auto DO_LAND_START or RTL",
    7: "Brake or Land",
}
DEFAULT_APM_ALLOWED_ACTIONS = frozenset({5, 7})
"""Land, Brake-or-Land: a lab arena has no room for RTL."""


class PreflightRefusedError(LinkError):
    """One or more failsafe checks failed; the message lists every refusal."""


@dataclass(frozen=True, slots=True)
class PreflightFinding:
    """One parameter checked: its value (NaN if it could not be read) and the verdict."""

    param: str
    value: float
    ok: bool
    message: str


@dataclass(frozen=True, slots=True)
class PreflightReport:
    autopilot: AutopilotKind
    findings: tuple[PreflightFinding, ...]

    @property
    def ok(self) -> bool:
        return all(f.ok for f in self.findings)

    @property
    def refusals(self) -> tuple[str, ...]:
        return tuple(f.message for f in self.findings if not f.ok)

    def raise_if_refused(self) -> None:
        if not self.ok:
            raise PreflightRefusedError("preflight refused: " + "; ".join(self.refusals))


@dataclass(frozen=True, slots=True)
class FailsafePolicy:
    """What the companion accepts from the autopilot's failsafe configuration."""

    max_offboard_loss_s: float = 1.5
    """PX4 COM_OF_LOSS_T upper bound (and ArduPilot GUID_TIMEOUT)."""
    px4_allowed_actions: frozenset[int] = DEFAULT_PX4_ALLOWED_ACTIONS
    apm_allowed_actions: frozenset[int] = DEFAULT_APM_ALLOWED_ACTIONS
    companion_system_id: int = 1
    """Our system id: ArduPilot's SYSID_MYGCS must equal it for the GCS failsafe to watch us."""


ReadParam = Callable[[str], Awaitable[float]]


async def _read(read_param: ReadParam, name: str) -> float | str:
    try:
        return float(await read_param(name))
    except LinkError as exc:
        return str(exc)


def _unreadable(name: str, why: str) -> PreflightFinding:
    return PreflightFinding(name, math.nan, False, f"{name} could not be read ({why})")


async def check_failsafes(
    autopilot: AutopilotKind, read_param: ReadParam, policy: FailsafePolicy | None = None
) -> PreflightReport:
    """Read and judge the failsafe parameters of a PX4 or ArduPilot vehicle."""
    pol = policy or FailsafePolicy()
    findings: list[PreflightFinding] = []
    if autopilot is AutopilotKind.PX4:
        loss = await _read(read_param, "COM_OF_LOSS_T")
        if isinstance(loss, str):
            findings.append(_unreadable("COM_OF_LOSS_T", loss))
        elif not 0.0 < loss <= pol.max_offboard_loss_s:
            findings.append(
                PreflightFinding(
                    "COM_OF_LOSS_T",
                    loss,
                    False,
                    f"COM_OF_LOSS_T is {loss:g} s: the offboard-loss timeout must be in "
                    f"(0, {pol.max_offboard_loss_s:g}] s so PX4 reacts when the companion stops",
                )
            )
        else:
            findings.append(
                PreflightFinding("COM_OF_LOSS_T", loss, True, f"COM_OF_LOSS_T {loss:g} s")
            )
        action = await _read(read_param, "COM_OBL_RC_ACT")
        if isinstance(action, str):
            findings.append(_unreadable("COM_OBL_RC_ACT", action))
        else:
            name = PX4_OBL_ACTIONS.get(int(action), f"unknown ({int(action)})")
            allowed = ", ".join(PX4_OBL_ACTIONS[a] for a in sorted(pol.px4_allowed_actions))
            ok = int(action) in pol.px4_allowed_actions
            findings.append(
                PreflightFinding(
                    "COM_OBL_RC_ACT",
                    action,
                    ok,
                    f"COM_OBL_RC_ACT is {int(action)} ({name})"
                    + ("" if ok else f": the offboard-loss action must be one of {allowed}"),
                )
            )
    elif autopilot is AutopilotKind.ARDUPILOT:
        fs = await _read(read_param, "FS_GCS_ENABLE")
        if isinstance(fs, str):
            findings.append(_unreadable("FS_GCS_ENABLE", fs))
        else:
            name = APM_FS_GCS_ACTIONS.get(int(fs), f"unknown ({int(fs)})")
            ok = int(fs) in pol.apm_allowed_actions
            allowed = ", ".join(
                f"{a} ({APM_FS_GCS_ACTIONS[a]})" for a in sorted(pol.apm_allowed_actions)
            )
            findings.append(
                PreflightFinding(
                    "FS_GCS_ENABLE",
                    fs,
                    ok,
                    f"FS_GCS_ENABLE is {int(fs)} ({name})"
                    + (
                        ""
                        if ok
                        else (
                            f": must be one of {allowed}, since GUIDED position targets never time out "
                            "and only the GCS failsafe catches a dead companion"
                        )
                    ),
                )
            )
        gcs = await _read(read_param, "SYSID_MYGCS")
        if isinstance(gcs, str):
            findings.append(_unreadable("SYSID_MYGCS", gcs))
        else:
            ok = int(gcs) == pol.companion_system_id
            findings.append(
                PreflightFinding(
                    "SYSID_MYGCS",
                    gcs,
                    ok,
                    f"SYSID_MYGCS is {int(gcs)}"
                    + (
                        ""
                        if ok
                        else (
                            f": the GCS failsafe watches that system id, not the companion's "
                            f"({pol.companion_system_id})"
                        )
                    ),
                )
            )
        timeout = await _read(read_param, "GUID_TIMEOUT")
        if isinstance(timeout, str):
            findings.append(_unreadable("GUID_TIMEOUT", timeout))
        else:
            ok = 0.0 < timeout <= pol.max_offboard_loss_s
            findings.append(
                PreflightFinding(
                    "GUID_TIMEOUT",
                    timeout,
                    ok,
                    f"GUID_TIMEOUT is {timeout:g} s"
                    + (
                        ""
                        if ok
                        else (
                            f": must be in (0, {pol.max_offboard_loss_s:g}] s for velocity, "
                            "acceleration and attitude targets"
                        )
                    ),
                )
            )
    else:
        findings.append(
            PreflightFinding(
                "autopilot",
                math.nan,
                False,
                f"cannot check failsafes of an autopilot of kind {autopilot.value!r}: need PX4 or ArduPilot",
            )
        )
    return PreflightReport(autopilot, tuple(findings))
