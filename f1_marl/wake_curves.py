"""The two closed forms of the wake curves (docs/spec.md, "The wake"), below every other
module: the physics evaluates them (:mod:`f1_marl.physics.aero`, on numpy or CasADi
through its ``ops``) and the vehicle parameters' validation checks a wake set with them.

* longitudinal, of the longitudinal gap g (> 0: this car behind; s or m)::

      d(g) = S((g - t0) / (t1 - t0)) * A * exp(-b g - c g^2),  S the quintic smoothstep

* lateral, of x = y_gap / w_car::

      d(x) = w exp(-(x/s1)^2) + (1 - w) exp(-(x/s2)^2)
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np

#: numpy's clamp and exp, the default ``ops`` (the physics passes its own).
NUMPY_OPS = SimpleNamespace(clamp=np.clip, exp=np.exp)


class LongitudinalCurve(NamedTuple):
    """Coefficients of a longitudinal wake curve (see module docstring)."""

    t0: Any  # s or m, gate start (curve exactly 0 below)
    t1: Any  # s or m, gate end
    A: Any  # -
    b: Any  # 1/s or 1/m
    c: Any  # 1/s^2 or 1/m^2


class LateralCurve(NamedTuple):
    """Coefficients of a lateral wake curve (see module docstring)."""

    w: Any  # -, weight of the first Gaussian
    s1: Any  # -, width of the first Gaussian (in car widths)
    s2: Any  # -, width of the second Gaussian (in car widths)


def smoothstep5(u: Any, ops: Any = NUMPY_OPS) -> Any:
    """Quintic smoothstep of u clamped to [0, 1]: 0 below, 1 above, C2 everywhere."""
    u = ops.clamp(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def longitudinal_reduction(gap: Any, curve: LongitudinalCurve, ops: Any = NUMPY_OPS) -> Any:
    """Longitudinal wake factor [-] of the longitudinal gap (> 0: this car is behind), in
    the unit of the curve's coefficients (s or m)."""
    gate = smoothstep5((gap - curve.t0) / (curve.t1 - curve.t0), ops)
    return gate * curve.A * ops.exp(-curve.b * gap - curve.c * gap * gap)


def lateral_reduction(y_gap_rel: Any, curve: LateralCurve, ops: Any = NUMPY_OPS) -> Any:
    """Lateral wake factor [-] of the normalized lateral gap y_gap / w_car [-]."""
    x2 = y_gap_rel * y_gap_rel
    return curve.w * ops.exp(-x2 / curve.s1**2) + (1.0 - curve.w) * ops.exp(-x2 / curve.s2**2)


def longitudinal_peak(curve: LongitudinalCurve) -> tuple[float, float]:
    """(g, value) of the largest value of a longitudinal curve: sampled finely on its
    gate [t0, t1] and exact beyond it, where the exponential peaks at -b / (2c)."""
    g = np.linspace(curve.t0, curve.t1, 2001)
    if curve.c > 0 and -curve.b / (2.0 * curve.c) > curve.t1:
        g = np.append(g, -curve.b / (2.0 * curve.c))
    values = longitudinal_reduction(g, curve)
    k = int(np.argmax(values))
    return float(g[k]), float(values[k])
