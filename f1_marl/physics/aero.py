"""External powers, wake reduction curves and the collision ellipse (docs/spec.md).

The four wake curves are smooth closed forms whose coefficients are vehicle fields
(``wake_<curve>_<coefficient>``), read from a wake set (``f1_marl/presets/wake/``: the
paper's 2017-2021 wake, the ground-effect cars' wake) by a preset's ``[wake]`` table:

* longitudinal, of the longitudinal gap g (positive: this car is behind)::

      d(g) = S((g - t0) / (t1 - t0)) * A * exp(-b g - c g^2)

  with S the quintic smoothstep clamped to [0, 1] (S, S', S'' vanish at both ends, so d
  is C2) and g the time gap [s] (``wake_gap = "time"``, the paper) or the distance
  t_gap * v [m] (``"distance"``, v this car's speed). d is exactly 0 for g <= t0: the
  car ahead feels no wake.
* lateral, of the normalized lateral gap x = y_gap / w_car, even in x::

      d(x) = w exp(-(x/s1)^2) + (1 - w) exp(-(x/s2)^2)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from f1_marl.physics.ops import NP
from f1_marl.vehicle import VehicleParams
from f1_marl.wake_curves import (  # the curve forms, written once below the physics
    LateralCurve,
    LongitudinalCurve,
    lateral_reduction,
    longitudinal_reduction,
    smoothstep5,
)

__all__ = [
    "LateralCurve",
    "LongitudinalCurve",
    "lateral_reduction",
    "longitudinal_reduction",
    "smoothstep5",
]


#: (id of a parameter set, curve) -> (that set, its curve): the scalar env's step asks
#: for the same four curves of the same cars every step, and building them from the
#: attributes was a tenth of its time. The set is held, so its id is not reused while
#: cached; parameter sets are not changed in place (copies are made instead).
_CURVES: dict[tuple[int, str], tuple[Any, LongitudinalCurve | LateralCurve]] = {}
_CURVES_MAX = 256


def wake_curve(p: Any, curve: str) -> LongitudinalCurve | LateralCurve:
    """The coefficients of wake curve ``curve`` ("drag_long", "down_long", "drag_lat",
    "down_lat") of the car with parameters ``p`` (floats, or arrays for a batch)."""
    key = (id(p), curve)
    hit = _CURVES.get(key)
    if hit is not None and hit[0] is p:
        return hit[1]
    kind = LongitudinalCurve if curve.endswith("long") else LateralCurve
    out = kind(*(getattr(p, f"wake_{curve}_{k}") for k in kind._fields))
    if len(_CURVES) >= _CURVES_MAX:
        _CURVES.clear()
    _CURVES[key] = (p, out)
    return out


def longitudinal_gap(t_gap: Any, p: Any, v: Any = None) -> Any:
    """The longitudinal curves' argument: the time gap t_gap [s] itself (``wake_gap =
    "time"``) or the distance t_gap * v [m] at this car's speed v [m/s] ("distance")."""
    if p.wake_gap == "time":
        return t_gap
    if v is None:
        raise ValueError(
            f"wake set {p.wake_set!r} takes the distance gap t_gap * v: pass this car's "
            "speed v [m/s]"
        )
    return t_gap * v


def wake_gate(p: Any) -> Any:
    """Longitudinal gap (s or m, as :func:`longitudinal_gap`) at or below which both
    longitudinal curves are exactly 0 (the car is ahead): no wake to evaluate there."""
    gate = np.minimum(p.wake_drag_long_t0, p.wake_down_long_t0)
    return float(gate) if np.ndim(gate) == 0 else gate


def d_drag_long(gap: Any, p: Any, ops: Any = NP) -> Any:
    """delta_drag,long(gap) [-], the gap in the wake set's unit (s or m)."""
    return longitudinal_reduction(gap, wake_curve(p, "drag_long"), ops)


def d_down_long(gap: Any, p: Any, ops: Any = NP) -> Any:
    """delta_down,long(gap) [-], the gap in the wake set's unit (s or m)."""
    return longitudinal_reduction(gap, wake_curve(p, "down_long"), ops)


def d_drag_lat(y_gap_rel: Any, p: Any, ops: Any = NP) -> Any:
    """delta_drag,lat(y_gap / w_car) [-]."""
    return lateral_reduction(y_gap_rel, wake_curve(p, "drag_lat"), ops)


def d_down_lat(y_gap_rel: Any, p: Any, ops: Any = NP) -> Any:
    """delta_down,lat(y_gap / w_car) [-]."""
    return lateral_reduction(y_gap_rel, wake_curve(p, "down_lat"), ops)


def wake_factors(
    t_gap: Any, y_gap: Any, p: VehicleParams, ops: Any = NP, v: Any = None
) -> tuple[Any, Any]:
    """(C_x_int, C_z_int) [-] felt by a car at time gap t_gap [s] and lateral gap y_gap [m]
    to one other car (gaps are this car minus the other, docs/spec.md), with the wake set
    of this car's parameters ``p``; v [m/s] is this car's speed, needed by a set whose
    longitudinal curves take the distance (``wake_gap = "distance"``)."""
    g = longitudinal_gap(t_gap, p, v)
    x = y_gap / p.w_car
    c_x = d_drag_long(g, p, ops) * d_drag_lat(x, p, ops)
    c_z = d_down_long(g, p, ops) * d_down_lat(x, p, ops)
    return c_x, c_z


def combine_reductions(reductions: Sequence[Any]) -> Any:
    """Total reduction of several independent wakes: 1 - prod(1 - c_j).

    For two cars (one other car) this is that car's reduction unchanged.
    """
    if len(reductions) == 0:
        return 0.0
    keep = 1.0 - reductions[0]
    for c in reductions[1:]:
        keep = keep * (1.0 - c)
    return 1.0 - keep


#: s, half-width of the blend of the collision ellipse's distance floor (see
#: collision_time_axis): the floor is exactly off where L / v <= t_gap_min - this
COLLISION_FLOOR_EPS = 0.005


def smooth_ramp(x: Any, d: float, ops: Any = NP) -> Any:
    """max(x, 0) made twice differentiable on [-d, d] and exact outside it: 0 for
    x <= -d, x for x >= d, its slope the quintic smoothstep in between (the integral
    of :func:`smoothstep5`), never below max(x, 0), at most 5 d / 32 above it (at x = 0)."""
    w = ops.clamp((x + d) / (2.0 * d), 0.0, 1.0)
    inside = 2.0 * d * w * w * w * w * (2.5 + w * (-3.0 + w))
    return inside + ops.fmax(x - d, 0.0)


def collision_floor_on(p: Any) -> bool:
    """Whether any car of ``p`` has the collision ellipse's distance floor (> 0 m)."""
    length = p.collision_length_min
    if isinstance(length, float | int):  # one car's parameters (the scalar env's step)
        return length > 0
    return bool(np.any(np.asarray(length) > 0))


def collision_time_axis(p: Any, v: Any = None, ops: Any = NP) -> Any:
    """Longitudinal semi-axis [s] of the collision ellipse at speed v [m/s] (the pair's
    mean speed): t_gap_min, floored at the time collision_length_min / v a car takes to
    cover a car length (when the floor is set, > 0). The two are joined by
    :func:`smooth_ramp` (twice differentiable for the NLP): exactly t_gap_min where
    L / v <= t_gap_min - COLLISION_FLOOR_EPS (above about 59 m/s for 5.6 m), exactly
    L / v where L / v >= t_gap_min + COLLISION_FLOOR_EPS, at most 0.78 ms above the
    larger of the two between."""
    length = p.collision_length_min
    if not collision_floor_on(p):
        return p.t_gap_min
    if v is None:
        raise ValueError(
            f"collision_length_min = {length} m needs this car's speed v [m/s] to give "
            "the collision ellipse's time axis"
        )
    return p.t_gap_min + smooth_ramp(length / v - p.t_gap_min, COLLISION_FLOOR_EPS, ops)


def collision_margin(
    t_gap: Any, y_gap: Any, p: VehicleParams, ops: Any = NP, v: Any = None
) -> Any:
    """Collision ellipse (t_gap/T)^2 + (y_gap/y_gap_min)^2 - 1 [-]; >= 0 is clear. T is
    t_gap_min [s], or with a distance floor (``collision_length_min`` > 0) the smooth
    maximum of t_gap_min and collision_length_min / v at this car's speed v [m/s]."""
    if not collision_floor_on(p):
        return (t_gap / p.t_gap_min) ** 2 + (y_gap / p.y_gap_min) ** 2 - 1.0
    return (t_gap / collision_time_axis(p, v, ops)) ** 2 + (y_gap / p.y_gap_min) ** 2 - 1.0


def aero_power(v: Any, a_lat: Any, c_x_int: Any, p: VehicleParams, ops: Any = NP) -> Any:
    """Aerodynamic drag power P_aero,tot [W] at speed v [m/s], lateral acceleration a_lat
    [m/s^2] and wake drag reduction c_x_int [-]: c_d1 (1 - C_x) v^3 + c_d2 |a_lat| v."""
    return p.c_d1 * (1.0 - c_x_int) * v * v * v + p.c_d2 * ops.smooth_abs(a_lat, p.abs_eps) * v


def rolling_power(v: Any, theta: Any, p: VehicleParams, ops: Any = NP) -> Any:
    """Rolling resistance power c_roll m g cos(theta) v [W]; theta [rad] the slope."""
    return p.c_roll * p.m * p.g * ops.cos(theta) * v


def slope_power(v: Any, theta: Any, p: VehicleParams, ops: Any = NP) -> Any:
    """Power against gravity m g sin(theta) v [W] (theta > 0 uphill)."""
    return p.m * p.g * ops.sin(theta) * v


def external_power(
    v: Any, a_lat: Any, c_x_int: Any, theta: Any, p: VehicleParams, ops: Any = NP
) -> Any:
    """Total external power P_ext = P_aero,tot + P_roll + P_slope [W]."""
    return (
        aero_power(v, a_lat, c_x_int, p, ops)
        + rolling_power(v, theta, p, ops)
        + slope_power(v, theta, p, ops)
    )
