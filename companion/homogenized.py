"""The homogenized policy: the nominal artifact flown on the measured cable length.

Theorem 2 of the paper (``policies.homogeneity.DriverLoadHomogeneity``): the
nominal policy ``pi_n`` observes ``z = g(x, l) = [theta, sqrt(l/g) theta', x/l,
x'/sqrt(l g)]`` (positions along the swing axis, relative to the start point),
runs at the scaled sample period ``dt_tau sqrt(l/g)`` (its output held between
samples while the loop runs at every mocap frame), and its normalized action maps
to the physical command with the scaled saturation: ``a = g u_nd`` for an
acceleration-action policy, ``F = m g u_nd`` for a force-action one, with
``|u_nd| <= action_limit_nd`` applied in normalized units before the scaling.

Baselines (``homogeneous: false`` in the manifest) observe physical quantities
and run at their fixed ``sample_period_s``; they are flown the same way so that
the comparison is fair. :func:`load_artifact` reads an artifact from
``policies/zoo`` by name; :meth:`PolicyRunner.check` refuses a cable length or
mass ratio outside the manifest's validity range, with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from companion.estimation import Estimate
from companion.setpoints import driver_load_accel
from companion.supervisor import AbortReason, ValidityRange, check_validity
from policies.homogeneity import ActionForm, DriverLoadHomogeneity
from policies.models import G_M_S2
from policies.runtime import PolicyManifest, load_policy
from policies.smallvec import all_finite

Array = NDArray[np.float64]
ActFn = Callable[[Array], Array]

HOMOGENEOUS_OBSERVATIONS = frozenset({"theta", "theta_rate_nd", "x_nd", "x_rate_nd"})
PHYSICAL_OBSERVATIONS = frozenset(
    {"theta", "theta_rate_rad_s", "x_m", "x_rate_m_s", "target_dx_m", "target_dz_m"}
)
_SAMPLE_EPS_S = 1e-6
"""Frame timestamps within this of a sample instant count as on it."""


class PolicyLoadError(ValueError):
    """The artifact cannot be flown by the companion (wrong system, unknown observation...)."""


@dataclass(frozen=True, slots=True)
class PhysicalParams:
    """What the homogenization needs to know about the vehicle."""

    drone_mass_kg: float
    load_mass_kg: float
    g_m_s2: float = G_M_S2

    @property
    def mass_ratio(self) -> float:
        """mu = m / (M + m)."""
        return self.load_mass_kg / (self.drone_mass_kg + self.load_mass_kg)


@dataclass(frozen=True, slots=True)
class PolicyCommand:
    """The policy's output at one frame."""

    t_s: float
    observation: Array
    """The observation of the last sample (z for a homogeneous policy)."""
    u_nd: float
    """Normalized action, saturated, held since the last sample."""
    accel_m_s2: float
    """Drone acceleration along the swing axis that the command implies now."""
    force_n: float
    """Horizontal force along the swing axis (attitude mode), F = m g u_nd or its equivalent."""
    sampled: bool
    """A new sample was taken at this frame."""
    sample_index: int
    fault: str = ""
    """Why this frame's sample was refused: a non-finite observation or action ('' = none).
    The action is then 0 (never a NaN towards the vehicle); the supervisor aborts the swing."""


@dataclass(frozen=True, slots=True)
class SwingState:
    """State of one swing: the sampler and the held action."""

    t0_s: float
    origin_ned_m: Array
    cable_length_m: float
    period_s: float
    next_index: int = 0
    u_nd: float = 0.0
    observation: Array | None = None


class PolicyRunner:
    """A loaded policy with its manifest, ready to check parameters and fly swings."""

    def __init__(self, manifest: PolicyManifest, act: ActFn, physical: PhysicalParams) -> None:
        if manifest.system != "slung-load":
            raise PolicyLoadError(
                f"policy {manifest.name!r} is for the {manifest.system!r} system, not slung-load"
            )
        if manifest.action_form not in ("acceleration", "force"):
            raise PolicyLoadError(
                f"policy {manifest.name!r}: action form {manifest.action_form!r} cannot fly a drone"
            )
        allowed = HOMOGENEOUS_OBSERVATIONS if manifest.homogeneous else PHYSICAL_OBSERVATIONS
        unknown = [o for o in manifest.observation if o not in allowed]
        if unknown:
            raise PolicyLoadError(
                f"policy {manifest.name!r}: observation(s) {unknown} unknown to the companion "
                f"(a {'homogeneous' if manifest.homogeneous else 'physical'} policy may observe "
                f"{sorted(allowed)})"
            )
        if not manifest.homogeneous and manifest.action_form != "acceleration":
            raise PolicyLoadError("a non-homogeneous policy must use the acceleration action form")
        self.manifest = manifest
        self.act = act
        self.physical = physical
        self.action = ActionForm(manifest.action_form)
        self._obs_names = tuple(manifest.observation)
        self._obs = np.zeros(len(self._obs_names))
        self.target_offset_nd: tuple[float, float] | None = None
        task = manifest.task
        if "target_x_nd" in task and "target_z_nd" in task:
            self.target_offset_nd = (float(task["target_x_nd"]), float(task["target_z_nd"]))

    # ---------------------------------------------------------------- validity

    def validity_range(self, margin: float = 0.0) -> ValidityRange:
        """The manifest's ranges shrunk by ``margin`` (a fraction of the width) on each side."""

        def shrink(key: str, default: tuple[float, float]) -> tuple[float, float]:
            lo, hi = self.manifest.validity.get(key, default)
            w = (hi - lo) * margin
            return (lo + w, hi - w)

        return ValidityRange(
            cable_length_m=shrink("cable_length_m", (0.0, math.inf)),
            mass_ratio=shrink("mass_ratio", (0.0, 1.0)),
        )

    def check(
        self, cable_length_m: float, mass_ratio: float, margin: float = 0.0
    ) -> tuple[AbortReason, str] | None:
        """None if the policy may fly these parameters, else the reason (with the numbers)."""
        v = self.validity_range(margin)
        bad = check_validity(cable_length_m, mass_ratio, v)
        if bad is None:
            return None
        if bad[0] is AbortReason.MASS_RATIO_OUT_OF_RANGE:
            return (
                bad[0],
                f"policy {self.manifest.name!r} is valid for mass ratio in "
                f"[{v.mass_ratio[0]:.4f}, {v.mass_ratio[1]:.4f}], this vehicle has {mass_ratio:.4f}",
            )
        if bad[0] is AbortReason.CABLE_UNMEASURED or cable_length_m <= 0.0:
            return AbortReason.CABLE_UNMEASURED, "no valid cable length measurement"
        return (
            AbortReason.CABLE_OUT_OF_RANGE,
            f"policy {self.manifest.name!r} is valid for cables in "
            f"[{v.cable_length_m[0]:.3f}, {v.cable_length_m[1]:.3f}] m, measured "
            f"{cable_length_m:.3f} m",
        )

    # ---------------------------------------------------------------- swing

    def homogeneity(self, cable_length_m: float) -> DriverLoadHomogeneity:
        """Theorem 2's transformation for this cable length and vehicle."""
        p = self.physical
        return DriverLoadHomogeneity(
            l_m=cable_length_m,
            m_kg=p.load_mass_kg,
            M_kg=p.drone_mass_kg,
            action=self.action,
            g_m_s2=p.g_m_s2,
        )

    def sample_period_s(self, cable_length_m: float) -> float:
        """``dt_tau sqrt(l/g)`` (homogeneous) or the baseline's fixed period."""
        if self.manifest.homogeneous:
            return self.homogeneity(cable_length_m).sample_period_s(self.manifest.dt_tau)
        assert self.manifest.sample_period_s is not None
        return self.manifest.sample_period_s

    def begin(self, t0_s: float, origin_ned_m: Array, cable_length_m: float) -> SwingState:
        """A swing starting at ``t0_s`` from ``origin_ned_m`` (the start point), length locked."""
        if not (math.isfinite(cable_length_m) and cable_length_m > 0.0):
            raise ValueError(f"cable length must be positive, got {cable_length_m}")
        return SwingState(
            t0_s=t0_s,
            origin_ned_m=np.asarray(origin_ned_m, dtype=np.float64).copy(),
            cable_length_m=cable_length_m,
            period_s=self.sample_period_s(cable_length_m),
        )

    def observe(
        self,
        est: Estimate,
        state: SwingState,
        axis_ned: Array,
        target_offset_m: tuple[float, float] = (0.0, 0.0),
    ) -> Array:
        """The observation in the manifest's order: z = g(x, l) (Theorem 2) or physical values."""
        l = state.cable_length_m
        g = self.physical.g_m_s2
        theta = float(est.swing_rad[0])
        theta_rate = float(est.swing_rate_rad_s[0])
        x = float(np.dot(est.drone_pos_ned_m - state.origin_ned_m, axis_ned))
        x_rate = float(np.dot(est.drone_vel_ned_m_s, axis_ned))
        values = {
            "theta": theta,
            "theta_rate_nd": theta_rate * math.sqrt(l / g),
            "x_nd": x / l,
            "x_rate_nd": x_rate / math.sqrt(l * g),
            "theta_rate_rad_s": theta_rate,
            "x_m": x,
            "x_rate_m_s": x_rate,
            "target_dx_m": target_offset_m[0],
            "target_dz_m": target_offset_m[1],
        }
        out = self._obs
        for i, name in enumerate(self._obs_names):
            out[i] = values[name]
        return out.copy()

    def step(
        self,
        state: SwingState,
        est: Estimate,
        axis_ned: Array,
        target_offset_m: tuple[float, float] = (0.0, 0.0),
    ) -> tuple[SwingState, PolicyCommand]:
        """One frame at ``est.t_s``: sample ``pi_n`` when a sample instant has come, else hold.

        Sample instants are ``t0 + k period`` (no drift); after a gap the sampler
        skips to the latest instant. The held action is re-mapped at every frame:
        for a force-action policy the drone acceleration ``x''`` of ``eq:qq1``/
        ``eq:qq2`` under ``F = m g u_nd`` depends on the current swing state.
        A non-finite observation never reaches the network and a non-finite action is
        never flown: the sample's action is 0 and :attr:`PolicyCommand.fault` says why.
        """
        t = est.t_s
        l = state.cable_length_m
        k_now = math.floor((t - state.t0_s + _SAMPLE_EPS_S) / state.period_s)
        sampled = k_now >= state.next_index
        fault = ""
        if sampled:
            obs = self.observe(est, state, axis_ned, target_offset_m)
            u_nd = 0.0
            if not all_finite(obs):
                fault = f"non-finite observation {np.round(obs, 4).tolist()}"
            else:
                u_raw = float(self.act(obs)[0])
                if math.isfinite(u_raw):
                    lim = self.manifest.action_limit_nd
                    u_nd = min(max(u_raw, -lim), lim)
                else:
                    z = np.round(obs, 4).tolist()
                    fault = f"non-finite action {u_raw} for the observation {z}"
            state = SwingState(
                state.t0_s,
                state.origin_ned_m,
                l,
                state.period_s,
                next_index=k_now + 1,
                u_nd=u_nd,
                observation=obs,
            )
        cmd = self.command(state.u_nd, est, l)
        assert state.observation is not None
        return state, PolicyCommand(
            t_s=t,
            observation=state.observation,
            u_nd=state.u_nd,
            accel_m_s2=cmd[0],
            force_n=cmd[1],
            sampled=sampled,
            sample_index=state.next_index - 1,
            fault=fault,
        )

    def command(self, u_nd: float, est: Estimate, cable_length_m: float) -> tuple[float, float]:
        """(drone acceleration along the axis, horizontal force) for the normalized action."""
        p = self.physical
        theta = float(est.swing_rad[0]) if est.swing_valid else 0.0
        rate = float(est.swing_rate_rad_s[0]) if est.swing_valid else 0.0
        M, m, g, l = p.drone_mass_kg, p.load_mass_kg, p.g_m_s2, cable_length_m
        if self.action is ActionForm.FORCE:
            force = float(self.homogeneity(l).control_from_nd(u_nd))  # F = m g u_nd
            return driver_load_accel(force, theta, rate, M, m, l, g), force
        accel = g * u_nd  # a = g u_nd (Theorem 2, acceleration form; also the baselines')
        s, c = math.sin(theta), math.cos(theta)
        # eq:qq1 with eq:qq2's theta'': the force that produces this drone acceleration
        force = (M + m) * accel + m * l * s * rate * rate - m * c * (c * accel - g * s)
        return accel, force


def load_artifact(name: str, physical: PhysicalParams, zoo: Path | None = None) -> PolicyRunner:
    """Load ``name`` from ``policies/zoo`` (or ``zoo``) as a :class:`PolicyRunner`."""
    where: str | Path = name if zoo is None else Path(zoo) / name
    try:
        policy = load_policy(where)
    except FileNotFoundError as exc:
        raise PolicyLoadError(f"policy {name!r}: {exc}") from None
    return PolicyRunner(policy.manifest, policy.act, physical)
