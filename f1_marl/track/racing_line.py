"""A geometric racing line: the minimum-curvature line through the track limits.

The classic planning prior of racing-line work (the line that minimises the summed
squared curvature within the limits is close to the minimum-time line wherever the car
is grip-limited; it ignores power, so it cuts the same apex early or late as a
minimum-time line would only where the corner's exit matters). Here it is the
reference line of the scripted driver ``racingline`` and of the RL ``"racing"`` action
map; it knows nothing of the car's dynamics beyond its width.

With ``y`` the offset (positive to the right, the track's convention) and ``gamma`` the
centerline curvature (positive turning right), the line's curvature is linearised as
``kappa = gamma + y''`` (small ``y gamma`` and heading), so the problem
``min sum_i (gamma_i + y''_i)^2  s.t. y_min_i + margin <= y_i <= y_max_i - margin`` is a
bounded linear least-squares problem in the node offsets (periodic: the finish node is
the start node), solved by IPOPT (a convex QP: 0.04 s on the compact track's 430 nodes,
where scipy's ``lsq_linear`` took 2-8 s for the same optimum).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy import sparse

from f1_marl._arrays import readonly
from f1_marl.errors import InvalidParameterError

__all__ = ["LINES", "RacingLine", "min_curvature_line", "reference_line"]

LINES = ("centerline", "min-curvature")


@dataclass(frozen=True, eq=False)
class RacingLine:
    """A line on the mesh nodes (N values each, the last node = the first)."""

    y: np.ndarray
    """[m] lateral offset of the line (positive to the right)."""
    phi: np.ndarray
    """[rad] heading of the line against the centerline, atan(y' / (1 - y gamma))."""
    kappa: np.ndarray
    """[1/m] the line's curvature (linearised, gamma + y'')."""
    gamma: np.ndarray
    """[1/m] the centerline's curvature at the same nodes (mean of the two intervals)."""
    margin_m: float
    """[m] distance kept from the car's limits."""


def min_curvature_line(mesh, w_car: float, margin_m: float = 1.5) -> RacingLine:
    """The minimum-curvature line of ``mesh`` for a car ``w_car`` [m] wide that keeps
    ``margin_m`` [m] from the limits of its centre (see the module docstring)."""
    if not np.isfinite(margin_m) or margin_m < 0:
        raise InvalidParameterError(f"racing line: margin_m must be >= 0 m, got {margin_m!r}")
    s = np.asarray(mesh.s, dtype=float)
    gamma = np.asarray(mesh.curvature, dtype=float)  # per interval
    y_min, y_max = mesh.y_bounds(w_car)
    lo, hi = y_min + margin_m, y_max - margin_m
    narrow = np.flatnonzero(hi < lo)
    if narrow.size:
        k = int(narrow[0])
        raise InvalidParameterError(
            f"racing line: margin_m = {margin_m} m leaves no room at {narrow.size} node(s), "
            f"first at s = {s[k]:.1f} m (usable width {y_max[k] - y_min[k]:.2f} m)"
        )
    n = s.size - 1  # periodic unknowns: node n is node 0
    ds = np.diff(s)
    ds_before = np.roll(ds, 1)  # interval i-1 (wrapping) before node i
    h = 0.5 * (ds + ds_before)
    gamma_node = _node_gamma(gamma)[:-1]
    i = np.arange(n)
    rows = np.concatenate([i, i, i])
    cols = np.concatenate([(i - 1) % n, i, (i + 1) % n])
    vals = np.concatenate(
        [1.0 / (ds_before * h), -1.0 / (ds_before * h) - 1.0 / (ds * h), 1.0 / (ds * h)]
    )
    second = sparse.csr_matrix((vals, (rows, cols)), shape=(n, n))
    x = _least_squares(second, -gamma_node, lo[:n], hi[:n])
    y = np.append(x, x[0])
    kappa = gamma_node + second @ x
    dy = (np.roll(x, -1) - np.roll(x, 1)) / (ds + ds_before)
    phi = np.arctan(dy / (1.0 - x * gamma_node))
    return RacingLine(
        y=readonly(y),
        phi=readonly(np.append(phi, phi[0])),
        kappa=readonly(np.append(kappa, kappa[0])),
        gamma=readonly(_node_gamma(gamma)),
        margin_m=float(margin_m),
    )


def reference_line(
    mesh, w_car: float, line: str = "centerline", margin_m: float = 1.5
) -> RacingLine:
    """The reference line of a scripted driver or an RL action map on ``mesh``:
    ``"centerline"`` (y = phi = 0, kappa = gamma) or ``"min-curvature"``
    (:func:`min_curvature_line` for a car ``w_car`` [m] wide, ``margin_m`` [m] inside
    its limits)."""
    if line not in LINES:
        raise InvalidParameterError(f"reference line must be one of {LINES}, got {line!r}")
    if line == "min-curvature":
        return min_curvature_line(mesh, w_car, margin_m)
    gamma_node = readonly(_node_gamma(np.asarray(mesh.curvature, dtype=float)))
    zero = readonly(np.zeros(gamma_node.size))
    return RacingLine(y=zero, phi=zero, kappa=gamma_node, gamma=gamma_node, margin_m=0.0)


def _node_gamma(gamma: np.ndarray) -> np.ndarray:
    """The centerline curvature [1/m] at the N nodes of a closed lap from its N-1
    interval values: the mean of the two intervals at each node (the last node is the
    first)."""
    node = 0.5 * (gamma + np.roll(gamma, 1))
    return np.append(node, node[0])


def _least_squares(
    a: sparse.csr_matrix, b: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """argmin ||a x - b||^2 subject to lo <= x <= hi (convex: IPOPT's optimum is global)."""
    n = a.shape[0]
    coo = a.tocoo()
    a_dm = ca.DM.triplet(coo.row.tolist(), coo.col.tolist(), ca.DM(coo.data), n, n)
    x = ca.MX.sym("y", n)
    r = ca.mtimes(a_dm, x) - b
    solver = ca.nlpsol(
        "racing_line",
        "ipopt",
        {"x": x, "f": ca.dot(r, r)},
        {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-12},
    )
    out = solver(x0=np.clip(0.0, lo, hi), lbx=lo, ubx=hi)
    status = solver.stats()["return_status"]
    if not solver.stats()["success"]:
        raise InvalidParameterError(f"racing line: the least-squares solve failed ({status})")
    return np.clip(np.asarray(out["x"], dtype=float).ravel(), lo, hi)
