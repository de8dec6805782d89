"""Finiteness checks and norms of small float vectors, for the per-frame paths.

A mocap frame's vectors have three or four elements. For those, numpy's generic
machinery costs several times the arithmetic: ``np.all(np.isfinite(v))`` goes through
a ufunc and a reduction (about 3 µs), ``np.linalg.norm(v)`` through its argument
handling (about 2 µs). The helpers here give the same answers, bit for bit, for a
fraction of that: :func:`all_finite` applies :func:`math.isfinite` to the elements
(the same test on the same float64 values), and :func:`norm` does what
``np.linalg.norm`` does for a real vector, ``sqrt(v . v)`` (the same dot product, and
both square roots are IEEE correctly rounded).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

_isfinite = math.isfinite


def all_finite(values: ArrayLike) -> bool:
    """``bool(np.all(np.isfinite(values)))`` for a small array (any shape) of real numbers."""
    arr = np.asarray(values, dtype=np.float64)
    return all(map(_isfinite, arr.ravel().tolist()))


def norm(vector: ArrayLike) -> float:
    """``float(np.linalg.norm(vector))`` of a float64 vector: ``sqrt(v . v)``.

    Other dtypes are converted to float64 first (``np.linalg.norm`` would keep a
    float32 vector in float32): use it on float64 data, as the per-frame paths have.
    """
    v = np.asarray(vector, dtype=np.float64).ravel()
    return math.sqrt(float(v.dot(v)))
