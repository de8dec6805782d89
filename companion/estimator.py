"""The estimator around the pure core: cable-length sources and the stateful wrapper.

:class:`Estimator` holds the :class:`companion.estimation.EstimatorState` and a
:class:`CableSource`: :class:`ConfiguredCable` (the configured length) or
:class:`PoliciesCable` (both estimators of :mod:`policies.cable`, geometric and
dynamic, the configured one flying). The kinematic update is the latency-critical
part; the cable update runs after the setpoint has left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from companion.estimation import (
    Estimate,
    EstimationParams,
    EstimatorState,
    estimate_update,
)

Array = NDArray[np.float64]
_NAN3 = np.full(3, np.nan)


@dataclass(frozen=True, slots=True)
class CableReading:
    """The cable length the homogenization uses, and both estimates for the logs."""

    length_m: float
    sigma_m: float
    is_valid: bool
    confidence: float
    geometric_m: float = math.nan
    dynamic_m: float = math.nan
    geometric_valid: bool = False
    dynamic_valid: bool = False


class CableSource(Protocol):
    """Anything that turns frames into a :class:`CableReading` (see :mod:`policies.cable`)."""

    def update(
        self,
        t_s: float,
        drone_pos_ned_m: Array | None,
        drone_q_wxyz: Array | None,
        load_pos_ned_m: Array | None,
        est: Estimate | None,
    ) -> CableReading: ...


@dataclass(frozen=True, slots=True)
class ConfiguredCable:
    """The configured length, taken as measured (``policy.cable_length_source: configured``)."""

    length_m: float

    def update(
        self,
        t_s: float,
        drone_pos_ned_m: Array | None,
        drone_q_wxyz: Array | None,
        load_pos_ned_m: Array | None,
        est: Estimate | None,
    ) -> CableReading:
        """Always the configured value, valid, full confidence."""
        return CableReading(self.length_m, 0.0, True, 1.0)


class PoliciesCable:
    """Both estimators of :mod:`policies.cable`; the configured source decides which one flies.

    ``source`` is ``"geometric"`` or ``"dynamic"``; the other estimate is still computed
    and logged. A frame without the drone is passed on as NaN (the estimators count it).
    """

    def __init__(self, source: str, attach_offset_body_m: Array, prior_length_m: float) -> None:
        from policies.cable import (
            DynamicCableConfig,
            DynamicCableEstimator,
            GeometricCableConfig,
            GeometricCableEstimator,
        )

        if source not in ("geometric", "dynamic"):
            raise ValueError(f"cable source must be geometric or dynamic, got {source!r}")
        offset = tuple(float(v) for v in attach_offset_body_m)
        self.source = source
        self.geometric = GeometricCableEstimator(GeometricCableConfig(attach_offset_body_m=offset))  # type: ignore[arg-type]
        self.dynamic = DynamicCableEstimator(
            DynamicCableConfig(attach_offset_body_m=offset, l_prior_m=prior_length_m)  # type: ignore[arg-type]
        )

    def update(
        self,
        t_s: float,
        drone_pos_ned_m: Array | None,
        drone_q_wxyz: Array | None,
        load_pos_ned_m: Array | None,
        est: Estimate | None,
    ) -> CableReading:
        """Feed both estimators one frame; the chosen one's length, both for the logs."""
        p = _NAN3 if drone_pos_ned_m is None else drone_pos_ned_m
        q = np.array([math.nan] * 4) if drone_q_wxyz is None else drone_q_wxyz
        g = self.geometric.update(t_s, p, q, load_pos_ned_m)
        d = self.dynamic.update(t_s, p, q, load_pos_ned_m)
        c = g if self.source == "geometric" else d
        return CableReading(c.length_m, c.sigma_m, c.is_valid, c.confidence, g.length_m, d.length_m,
                            g.is_valid, d.is_valid)  # fmt: skip


class Estimator:
    """Thin stateful wrapper: the pure :func:`estimate_update` plus a cable source.

    :meth:`update` is the latency-critical part (kinematics, with the cable reading
    of the previous frame); :meth:`update_cable` feeds the cable estimators and runs
    after the setpoint has left (the cable length changes slowly and is locked for
    the swing anyway).
    """

    def __init__(self, params: EstimationParams, cable: CableSource) -> None:
        self.params = params
        self.cable = cable
        self.state = EstimatorState()
        self.last: Estimate | None = None
        self.last_cable = CableReading(math.nan, math.nan, False, 0.0)

    def update(
        self,
        t_s: float,
        drone_pos_ned_m: Array | None,
        drone_q_wxyz: Array | None,
        load_pos_ned_m: Array | None,
    ) -> Estimate:
        """Fuse one frame (``None`` for an untracked body) and return the estimate at ``t_s``."""
        reading = self.last_cable
        self.state, est = estimate_update(
            self.state,
            t_s,
            drone_pos_ned_m,
            drone_q_wxyz,
            load_pos_ned_m,
            self.params,
            (reading.length_m, reading.sigma_m, reading.is_valid),
            reading.geometric_m,
            reading.dynamic_m,
            reading.geometric_valid,
            reading.dynamic_valid,
        )
        self.last = est
        return est

    def update_cable(
        self,
        t_s: float,
        drone_pos_ned_m: Array | None,
        drone_q_wxyz: Array | None,
        load_pos_ned_m: Array | None,
    ) -> CableReading:
        """Feed the cable source the same frame; the next :meth:`update` uses the result."""
        self.last_cable = self.cable.update(
            t_s, drone_pos_ned_m, drone_q_wxyz, load_pos_ned_m, self.last
        )
        return self.last_cable
