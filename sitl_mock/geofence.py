"""The box geofence: pure tests of a position against the GF_* parameters.

The mock's fence is a box around home in local NED (GF_BOX_N_MIN/MAX,
GF_BOX_E_MIN/MAX, metres from home) with a ceiling GF_MAX_VER_DIST above home
(0: none). PX4 fences a cylinder (GF_MAX_HOR_DIST); a box fits an indoor
motion-capture volume. What to do on a breach (GF_ACTION) is the autopilot's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class Params(Protocol):
    """Anything indexable by parameter name (a ParamStore, a dict)."""

    def __getitem__(self, name: str) -> float: ...


HOLD_MARGIN_M = 0.3
"""A geofence Hold stops this far inside the box (so it does not sit on the boundary)."""


@dataclass(frozen=True, slots=True)
class FenceBox:
    """Box limits relative to home [m]; ``ceiling_m`` above home (0: no ceiling)."""

    n_min_m: float
    n_max_m: float
    e_min_m: float
    e_max_m: float
    ceiling_m: float

    @staticmethod
    def from_params(p: Params) -> FenceBox:
        """The fence the parameter table describes."""
        return FenceBox(p["GF_BOX_N_MIN"], p["GF_BOX_N_MAX"], p["GF_BOX_E_MIN"], p["GF_BOX_E_MAX"], p["GF_MAX_VER_DIST"])


def is_outside(box: FenceBox, pos_ned_m: np.ndarray, home_ned_m: np.ndarray) -> bool:
    """True when ``pos_ned_m`` is outside the box or above the ceiling."""
    rel_n = float(pos_ned_m[0] - home_ned_m[0])
    rel_e = float(pos_ned_m[1] - home_ned_m[1])
    alt = float(home_ned_m[2] - pos_ned_m[2])
    inside = box.n_min_m <= rel_n <= box.n_max_m and box.e_min_m <= rel_e <= box.e_max_m
    return not inside or (box.ceiling_m > 0.0 and alt > box.ceiling_m)


def clamp_inside(
    box: FenceBox, pos_ned_m: np.ndarray, home_ned_m: np.ndarray, margin_m: float = HOLD_MARGIN_M
) -> np.ndarray:
    """``pos_ned_m`` moved inside the box by ``margin_m`` (the centre line if the box is narrower)."""
    out = np.array(pos_ned_m, dtype=np.float64)
    for axis, lo, hi in ((0, box.n_min_m, box.n_max_m), (1, box.e_min_m, box.e_max_m)):
        lo_m, hi_m = (lo + margin_m, hi - margin_m) if hi - lo > 2 * margin_m else ((lo + hi) / 2, (lo + hi) / 2)
        out[axis] = home_ned_m[axis] + float(np.clip(out[axis] - home_ned_m[axis], lo_m, hi_m))
    if box.ceiling_m > 0.0:
        out[2] = max(out[2], float(home_ned_m[2]) - max(box.ceiling_m - margin_m, 0.5 * box.ceiling_m))
    return out
