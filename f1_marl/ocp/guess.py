"""Initial guess for the single-car NLP: a quasi-steady speed profile on the centerline.

Forward pass (traction and power limited, friction ellipse shared with the lateral
acceleration the centerline needs), backward pass (braking limited), repeated around
the closed lap until periodic. Controls are then derived from the speed profile, and
every other state integrated with the model's own Euler step, so that the guess
satisfies the dynamics exactly (energy budgets may be violated; IPOPT repairs them).
"""

from __future__ import annotations

import numpy as np

from f1_marl.physics import (
    CONTROL_NAMES,
    NP,
    STATE_NAMES,
    Control,
    State,
    acc_force_max,
    dec_force_max,
    euler_step,
    external_power,
    lat_force_max,
    mguk_mech_power,
    propulsive_power,
)
from f1_marl.physics.powertrain import fuel_and_brake_for, usable_gearbox_power
from f1_marl.vehicle import VehicleParams


def _grip_speed(curvature: np.ndarray, p: VehicleParams, v_cap: float) -> np.ndarray:
    """Highest speed [m/s] whose centripetal force m v^2 |k| fits the lateral grip."""
    need = p.m * np.abs(curvature) - p.alpha2
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(need > 0, np.sqrt(np.maximum(p.alpha0, 1.0) / need), v_cap)
    return np.minimum(v, v_cap)


def _lat_usage(v: float, curvature: float, p: VehicleParams) -> float:
    # = lateral_usage(v, v^2 |k|) but multiplied in this order: the guess (and so every
    # solve started from it) stays bit-identical to the stored results
    return min(1.0, (p.m * v * v * abs(curvature) / lat_force_max(v, p)) ** 2)


def quasi_steady_speed(
    s: np.ndarray,
    curvature: np.ndarray,
    theta: np.ndarray,
    p: VehicleParams,
    *,
    power_fraction: float = 1.0,
    v_cap: float = 120.0,
) -> np.ndarray:
    """Quasi-steady speed [m/s] at the N mesh nodes of a closed lap.

    curvature and theta are per interval (N-1 values); ``power_fraction`` scales the
    available power (below 1 for a lap that must save fuel).
    """
    ds = np.diff(s)
    n = s.size
    node_k = np.concatenate([curvature[:1], 0.5 * (curvature[1:] + curvature[:-1])])
    node_k = np.append(node_k, node_k[0])
    v_lim = np.maximum(_grip_speed(node_k, p, v_cap), p.v_min + 1.0)
    P_k_max = float(mguk_mech_power(p.P_kdc_max, p))
    P_max = float(propulsive_power(power_fraction * p.P_f_max, P_k_max, 0.0, p))
    v = v_lim.copy()
    for _ in range(3):  # laps until the profile is periodic
        v[0] = min(v[0], v[-1])
        for k in range(n - 1):  # acceleration
            vk = v[k]
            grip = acc_force_max(vk, p) * np.sqrt(1.0 - _lat_usage(vk, node_k[k], p))
            force = min(grip, P_max / vk)
            drag = external_power(vk, 0.0, 0.0, theta[k], p) / vk
            v[k + 1] = min(v[k + 1], vk + ds[k] * (force - drag) / (p.m * vk))
        v[-1] = min(v[-1], v[0])
        v[0] = v[-1]
        for k in range(n - 2, -1, -1):  # braking
            vn = v[k + 1]
            grip = dec_force_max(vn, p) * np.sqrt(1.0 - _lat_usage(vn, node_k[k + 1], p))
            drag = external_power(vn, 0.0, 0.0, theta[k], p) / vn
            v[k] = min(v[k], vn + ds[k] * (grip + drag) / (p.m * vn))
        v[-1] = v[0]
    return np.maximum(v, p.v_min + 1.0)


def quasi_steady_guess(
    s: np.ndarray,
    curvature: np.ndarray,
    theta: np.ndarray,
    p: VehicleParams,
    *,
    t_init: float = 0.0,
    power_fraction: float = 0.9,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States (7 x N, rows STATE_NAMES), controls (5 x N-1, rows CONTROL_NAMES) and F_acc
    (N-1) following the centerline at the quasi-steady speed; dynamics satisfied exactly
    by construction."""
    v_target = quasi_steady_speed(s, curvature, theta, p, power_fraction=power_fraction)
    ds = np.diff(s)
    n = s.size
    X = np.zeros((len(STATE_NAMES), n))
    U = np.zeros((len(CONTROL_NAMES), n - 1))
    F_acc = np.zeros(n - 1)
    x = State(v_target[0], 0.0, p.E_b0, t_init, 0.0, 0.0, 0.0)
    X[:, 0] = x
    P_g_max = usable_gearbox_power(p)  # W, inf for a lossless gearbox (a_g = 0)
    for k in range(n - 1):
        v = x.v
        a_lat = v * v * curvature[k]
        P_ext = external_power(v, a_lat, 0.0, theta[k], p)
        # propulsive power that reaches the target speed at the next node (Euler in s)
        P_p = P_ext + p.m * v * v * (v_target[k + 1] - v) / ds[k]
        P_k = 0.0
        P_f, P_brk = fuel_and_brake_for(P_p, P_k, p, P_g_max=P_g_max)
        u = Control(P_f, P_k, P_brk, 0.0, a_lat)
        U[:, k] = u
        F_long = propulsive_power(P_f, P_k, P_brk, p) / v
        F_acc[k] = max(F_long, 0.0)
        x = euler_step(x, u, ds[k], curvature[k], theta[k], 0.0, p, NP)
        x = x._replace(v=max(x.v, p.v_min + 0.5))
        X[:, k + 1] = x
    return X, U, F_acc
