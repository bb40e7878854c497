"""Small array helpers shared by the track and the simulator model."""

from __future__ import annotations

import numpy as np
from numpy.typing import DTypeLike


def readonly(a: object, dtype: DTypeLike | None = None) -> np.ndarray:
    """A read-only copy of ``a`` (as ``dtype`` when given): frozen dataclasses hand out
    their arrays without the risk of a caller changing them in place."""
    out = np.array(a, dtype=dtype)
    out.flags.writeable = False
    return out


#: Mantissa bits kept by :func:`canonical`: a relative resolution of 2**-26 (1.5e-8),
#: far below any physical meaning of a track's heading or curvature, and far above the
#: few-ulp (1e-16) spread of numpy's vectorised transcendental kernels.
CANONICAL_BITS = 26


def canonical(a: object, bits: int = CANONICAL_BITS) -> np.ndarray:
    """``a`` (float64) rounded to ``bits`` mantissa bits, by exact operations only.

    Why: numpy picks its kernels for sin, cos, arctan2, power and hypot by CPU (AVX-512
    or not), and their results differ in the last bits. Such values enter IPOPT through
    the track (heading, curvature) and the solo lap's quasi-steady guess, and IPOPT's
    path, hence which local optimum a solve reaches, depends on every bit. Rounded here,
    the inputs are the same bits on every machine unless a value lies within a few ulps
    of a rounding boundary (about 1e-8 chance per value)."""
    x = np.asarray(a, dtype=float)
    mantissa, exponent = np.frexp(x)
    scale = float(2**bits)
    return np.ldexp(np.round(mantissa * scale) / scale, exponent)
