"""Checks of a solved lap against the model: energy end conditions, friction ellipses
and the use of the track in the corners.

These are the numbers the solver benchmark reports per circuit and the tests assert;
they are computed here once, from the stored solution (states, controls and the
solver's longitudinal split ``F_acc``), with the same physics functions the NLP uses.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from f1_marl.physics import envelope_cap, envelope_usage, propulsive_power

if TYPE_CHECKING:
    from f1_marl.ocp.solution import CarSolution
    from f1_marl.track import Mesh

__all__ = [
    "ELLIPSE_TOL",
    "ENERGY_TOL_J",
    "TOUCH_M",
    "corner_limit_distances",
    "ellipse_usage",
    "failed_checks",
    "solution_checks",
]

ENERGY_TOL_J = 10.0
"""[J] slack allowed on the energy end conditions: IPOPT's bound relaxation allows
about 1 J on the 76 MJ budget."""
ELLIPSE_TOL = 1e-6
"""[-] relative violation of a friction ellipse counted as a failure."""
TOUCH_M = 0.05
"""[m] a corner "touches" a track limit when the line comes this close to it."""


def ellipse_usage(car: CarSolution) -> tuple[np.ndarray, np.ndarray]:
    """Use of the two friction ellipses on each interval, relative to the wake-reduced
    capacity (:func:`~f1_marl.physics.envelope_cap`) [-]: ``(acceleration, deceleration)``, feasible where
    both are <= 1. The longitudinal force is split as the solver split it: ``F_acc``
    and ``F_dec = P_prop / v - F_acc``."""
    p = car.params
    v = car.state("v")[:-1]
    P_f, P_k, P_brk = car.control("P_f"), car.control("P_k"), car.control("P_brk")
    F_dec = propulsive_power(P_f, P_k, P_brk, p) / v - car.F_acc
    a_lat = car.control("a_lat")
    use_acc, use_dec = envelope_usage(v, a_lat, car.F_acc, F_dec, p, car.c_z_int)
    cap = envelope_cap(car.c_z_int, p)
    return use_acc / cap, use_dec / cap


def corner_limit_distances(car: CarSolution, mesh: Mesh) -> list[float]:
    """For each corner of ``mesh`` (:meth:`Mesh.corners`), the smallest distance [m]
    from the car's centre to a track limit of its width over the corner's nodes."""
    y_min, y_max = mesh.y_bounds(car.params.w_car)
    y = car.state("y")
    distance = np.minimum(y_max - y, y - y_min)
    return [float(np.min(distance[corner.nodes()])) for corner in mesh.corners()]


def solution_checks(
    car: CarSolution,
    mesh: Mesh,
    *,
    energy_tol_J: float = ENERGY_TOL_J,
    touch_m: float = TOUCH_M,
) -> dict[str, Any]:
    """The checks of one car's lap on ``mesh``: margins [J] of the battery end
    condition (``dE_b >= dE_b_target``), the K2ES limit and the fuel budget, each with
    an ``*_ok`` flag within ``energy_tol_J`` [J]; the largest relative violation and
    use of the friction ellipses [-]; the number of corners, the worst corner's
    smallest distance to a track limit [m] and the share of corners whose line comes
    within ``touch_m`` [m] of a limit (a minimum-time line touches them)."""
    p = car.params
    energy = car.energy_summary()
    use_acc, use_dec = ellipse_usage(car)
    violation = float(max(0.0, np.max(use_acc - 1.0), np.max(use_dec - 1.0)))
    corner_min = corner_limit_distances(car, mesh)
    margins = {
        "battery": energy["dE_b"] - p.dE_b_target,
        "k2es": p.E_K2ES_max - energy["E_K2ES"],
        "fuel": p.E_f_max - energy["E_f"],
    }
    checks: dict[str, Any] = {}
    for name, margin in margins.items():
        checks[f"{name}_margin_J"] = float(margin)
        checks[f"{name}_ok"] = bool(margin >= -energy_tol_J)
    return {
        **checks,
        "ellipse_violation_rel": violation,
        "ellipse_usage_max": float(max(np.max(use_acc), np.max(use_dec))),
        "corners": len(corner_min),
        "corner_worst_min_dist_m": max(corner_min) if corner_min else float("nan"),
        "corner_touch_fraction": (
            float(np.mean(np.array(corner_min) <= touch_m)) if corner_min else float("nan")
        ),
    }


def failed_checks(checks: dict[str, Any], *, ellipse_tol: float = ELLIPSE_TOL) -> list[str]:
    """Names of the checks of :func:`solution_checks` that fail (empty: all pass);
    the ellipses fail above ``ellipse_tol`` relative violation [-]."""
    verdicts = (
        ("battery", checks["battery_ok"]),
        ("K2ES", checks["k2es_ok"]),
        ("fuel", checks["fuel_ok"]),
        ("ellipse", checks["ellipse_violation_rel"] <= ellipse_tol),
    )
    return [name for name, ok in verdicts if not ok]
