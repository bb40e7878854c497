"""Small array helpers shared by the track and the simulator model."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import DTypeLike


def readonly(a: object, dtype: DTypeLike | None = None) -> np.ndarray:
    """A read-only copy of ``a`` (as ``dtype`` when given): frozen dataclasses hand out
    their arrays without the risk of a caller changing them in place."""
    out = np.array(a, dtype=dtype)
    out.flags.writeable = False
    return out


# math's functions are the C library's: the same on every CPU that numpy would dispatch
# to different kernels
_ATAN2 = np.frompyfunc(math.atan2, 2, 1)
_POW = np.frompyfunc(math.pow, 2, 1)


def libm_arctan2(y: object, x: object) -> np.ndarray:
    """``np.arctan2(y, x)`` [rad] computed by the C library, element by element.

    Why: numpy picks its kernels for arctan2, power and exp by CPU: with AVX-512 it uses
    SVML, whose results differ from the C library's in the last bits (1417 of 20 000
    random arguments for arctan2, measured with numpy 2.4.6), and without it the C
    library's. The track's heading and curvature, from which every NLP is built, come
    from them, and IPOPT's path (which local optimum a solve reaches) depends on every
    bit. Through the C library the values are those of numpy without AVX-512 on every
    CPU."""
    return np.asarray(_ATAN2(y, x), dtype=float)


def libm_power(x: object, exponent: object) -> np.ndarray:
    """``np.power(x, exponent)`` computed by the C library, element by element (see
    :func:`libm_arctan2` for why)."""
    return np.asarray(_POW(x, exponent), dtype=float)
