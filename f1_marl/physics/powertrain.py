"""Hybrid power unit (docs/spec.md, "Power unit"): engine, MGU-K, battery, gearbox. Powers in W.

Polynomials only, so every function works on numpy arrays and CasADi symbols alike.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from f1_marl.physics.ops import NP
from f1_marl.vehicle import VehicleParams


def engine_power(P_f: Any, p: VehicleParams) -> Any:
    """Engine shaft power P_e = eta_e P_f - P_e0 [W] from fuel power P_f [W] (Willans line)."""
    return p.eta_e * P_f - p.P_e0


def pu_power(P_f: Any, P_k: Any, p: VehicleParams) -> Any:
    """Power-unit power P_u = P_e + P_k [W] (engine plus MGU-K mechanical power)."""
    return engine_power(P_f, p) + P_k


def gearbox_power(P_u: Any, p: VehicleParams) -> Any:
    """Power at the wheels before braking, P_g = P_u + a_g P_u^2 [W] (a_g < 0: losses)."""
    return P_u + p.a_g * P_u * P_u


def gearbox_peak_power(p: Any) -> float:
    """Highest power the gearbox curve delivers, -1/(4 a_g) [W] (at P_u = -1/(2 a_g));
    inf for a lossless gearbox (a_g = 0), whose P_g = P_u has no peak."""
    return -0.25 / p.a_g if p.a_g < 0 else math.inf


#: [-] share of the gearbox's peak power that the planned drives (the solver's initial
#: guess, the scripted driver, the RL line law) aim at: 1 % below the peak, where the
#: curve is flat and a small change of P_u changes P_g little.
GEARBOX_MARGIN = 0.99


def usable_gearbox_power(p: Any) -> float:
    """The gearbox power a planned drive aims at, GEARBOX_MARGIN times its peak [W]
    (inf for a lossless gearbox)."""
    return GEARBOX_MARGIN * gearbox_peak_power(p)


def propulsive_power(P_f: Any, P_k: Any, P_brk: Any, p: VehicleParams) -> Any:
    """Net propulsive power P_p = P_g - P_brk [W]."""
    return gearbox_power(pu_power(P_f, P_k, p), p) - P_brk


def mguk_dc_power(P_k: Any, p: VehicleParams) -> Any:
    """MGU-K electrical power P_kdc = P_k + a_k P_k^2 [W] (> 0 deploying, < 0 harvesting)."""
    return P_k + p.a_k * P_k * P_k


def mguk_mech_power(P_kdc: Any, p: VehicleParams, ops: Any = NP) -> Any:
    """Inverse of :func:`mguk_dc_power` on its physical branch: P_k [W] from P_kdc [W].

    Written as 2 P_kdc / (1 + sqrt(1 + 4 a_k P_kdc)) so it stays exact as a_k -> 0.
    """
    return 2.0 * P_kdc / (1.0 + ops.sqrt(1.0 + 4.0 * p.a_k * P_kdc))


def battery_power(P_k: Any, p: VehicleParams) -> Any:
    """Battery terminal power P_b = P_kdc + P_aux [W]."""
    return mguk_dc_power(P_k, p) + p.P_aux


def internal_battery_power(P_k: Any, p: VehicleParams) -> Any:
    """Internal battery power P_i = P_b + a_b P_b^2 [W]; dE_b/dt = -P_i."""
    P_b = battery_power(P_k, p)
    return P_b + p.a_b * P_b * P_b


def pu_power_from_gearbox(P_g: Any, p: VehicleParams, ops: Any = NP) -> Any:
    """Inverse of :func:`gearbox_power` on its physical branch: P_u [W] from P_g [W]."""
    return 2.0 * P_g / (1.0 + ops.sqrt(1.0 + 4.0 * p.a_g * P_g))


def fuel_power_for(P_u: Any, P_k: Any, p: VehicleParams) -> Any:
    """Fuel power P_f [W] that makes the power-unit power P_u [W] with MGU-K power P_k [W]."""
    return (P_u - P_k + p.P_e0) / p.eta_e


def mguk_dc_power_for_internal(P_i: Any, p: VehicleParams, ops: Any = NP) -> Any:
    """Inverse of :func:`internal_battery_power` in terms of the MGU-K electrical power:
    the P_kdc [W] that draws the internal battery power P_i [W] (P_i = P_b + a_b P_b^2,
    P_b = P_kdc + P_aux), on the physical branch; defined for P_i >= -1/(4 a_b)."""
    return 2.0 * P_i / (1.0 + ops.sqrt(1.0 + 4.0 * p.a_b * P_i)) - p.P_aux


def fuel_and_brake_for(
    P_p: Any, P_k: Any, p: VehicleParams, *, P_g_max: float = math.inf
) -> tuple[Any, Any]:
    """Split of a wanted net propulsive power P_p [W] at MGU-K power P_k [W] into fuel
    and brake power (P_f, P_brk) [W]: above the coasting power (fuel off, the engine's
    drag only) by fuel alone, its gearbox power capped at ``P_g_max`` [W] and P_f at
    [0, P_f_max]; below it by brake alone, capped at P_brk_max. Floats give floats;
    arrays (the RL "racing" action map's rows) give arrays."""
    if np.ndim(P_p) == 0 and np.ndim(P_k) == 0:
        P_coast = gearbox_power(pu_power(0.0, P_k, p), p)
        if P_p >= P_coast:
            P_u = pu_power_from_gearbox(min(P_p, P_g_max), p)
            return min(max(float(fuel_power_for(P_u, P_k, p)), 0.0), p.P_f_max), 0.0
        return 0.0, min(P_coast - P_p, p.P_brk_max)
    P_p, P_k = np.broadcast_arrays(np.asarray(P_p, float), np.asarray(P_k, float))
    P_coast = gearbox_power(pu_power(0.0, P_k, p), p)
    drive = P_p >= P_coast
    P_u = pu_power_from_gearbox(np.minimum(np.where(drive, P_p, P_coast), P_g_max), p)
    P_f = np.clip(fuel_power_for(P_u, P_k, p), 0.0, p.P_f_max)
    return np.where(drive, P_f, 0.0), np.where(drive, 0.0, np.minimum(P_coast - P_p, p.P_brk_max))
