"""One car's minimum-lap-time OCP transcribed to NLP pieces (spec sections 2, 3, 5).

Multiple shooting with explicit Euler in s on a :class:`~f1_marl.track.Mesh`: states on
the N nodes, controls (plus the traction part F_acc of the longitudinal force) on the
N-1 intervals. Everything the model says is a constraint of this car is here, written
with the physics functions of :mod:`f1_marl.physics` on CasADi symbols.

The other cars enter as *symbols* (their time and lateral offset at every node). A
best response gives them values (NLP parameters); a game substitutes the other cars'
own state expressions (see :mod:`f1_marl.ocp.kkt` and :mod:`f1_marl.games`).

Conventions that keep the NLP lean (spec section 5: no doubled constraints):

* the states fixed at the start (t, E_f, E_b, E_K2ES) are not variables at all: they
  are the parameters ``t_init`` and ``E_b0`` or zero;
* on a flying lap v, y and phi at the finish *are* the start variables (periodicity by
  construction, no equality);
* E_f and E_K2ES are monotone in s (P_f >= 0, P_K2ES <= 0), so their per-lap budgets
  bound the finish value only, which implies every path bound of the spec;
* variables and constraints are scaled to order one (``STATE_SCALE`` etc.).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from f1_marl.physics import (
    CA,
    STATE_NAMES,
    Control,
    State,
    collision_margin,
    combine_reductions,
    envelope_margins,
    euler_step,
    mguk_dc_power,
    propulsive_power,
    wake_factors,
)
from f1_marl.vehicle import VehicleParams

#: Scale of each state (v, E_f, E_b, t, E_K2ES, y, phi): variable = value / scale.
STATE_SCALE = np.array([100.0, 1e7, 1e6, 10.0, 1e6, 1.0, 0.1])
#: Names and scales of the interval variables (the five controls plus F_acc).
CONTROL_VARS = ("P_f", "P_k", "P_brk", "P_K2ES", "a_lat", "F_acc")
CONTROL_SCALE = np.array([1e6, 1e5, 1e6, 1e5, 10.0, 1e4])
POWER_SCALE = 1e5  # W, power constraints
FORCE_SCALE = 1e4  # N, force constraints
ENERGY_SCALE = 1e6  # J, energy constraints
#: Parameters of one car's problem, in this order (a fixed start appends v0, y0, phi0).
PARAM_NAMES = ("t_init", "E_b0", "dE_b_target")
FIXED_START_PARAMS = ("v0", "y0", "phi0")

_FLYING_FREE_START = ("v", "y", "phi")
_FLYING_FREE_FINISH = ("E_f", "E_b", "t", "E_K2ES")


@dataclass
class ConstraintBlock:
    """A named group of rows of a constraint vector (for diagnostics and KKT)."""

    name: str
    start: int
    stop: int


@dataclass(frozen=True)
class VariableMap:
    """Where each entry of w lives: X[row, col] (is_state) or U[row, col], and its scale."""

    is_state: np.ndarray
    row: np.ndarray
    col: np.ndarray
    scale: np.ndarray


@dataclass
class AgentProblem:
    """Symbols, bounds, constraints and cost of one car's OCP on a mesh.

    ``w`` are the car's own (scaled) variables with bounds ``lbw <= w <= ubw``; ``p`` its
    parameters (``param_names``); ``q`` the other cars' node times and offsets
    (``others``: name -> (t, y) slices of q). Constraints: ``h == 0`` and
    ``lbg <= g <= ubg``; cost ``J`` = own lap time [s]. ``X`` (7 x N) and ``U``
    (6 x N-1) are the unscaled states and interval variables as expressions of w, p.
    """

    name: str
    params: VehicleParams
    mesh: Any
    wake: bool
    collision: bool
    start: str
    w: ca.SX
    lbw: np.ndarray
    ubw: np.ndarray
    p: ca.SX
    param_names: tuple[str, ...]
    q: ca.SX
    others: dict[str, tuple[slice, slice]]
    X: ca.SX
    U: ca.SX
    J: ca.SX
    h: ca.SX
    g: ca.SX
    lbg: np.ndarray
    ubg: np.ndarray
    h_blocks: list[ConstraintBlock] = field(default_factory=list)
    g_blocks: list[ConstraintBlock] = field(default_factory=list)
    w_map: VariableMap | None = None
    wake_x: ca.SX | None = None  # C_x_int at the N-1 interval starts (expressions)
    wake_z: ca.SX | None = None  # C_z_int at the N-1 interval starts
    _functions: dict = field(default_factory=dict, repr=False)

    def functions(self) -> dict:
        """Cache of compiled helper functions of this problem."""
        return self._functions

    @property
    def n_nodes(self) -> int:
        """Number of mesh nodes N."""
        return int(self.X.shape[1])

    @property
    def t_nodes(self) -> ca.SX:
        """This car's time at the N nodes [s] (expression of w, p)."""
        return self.X[3, :].T

    @property
    def y_nodes(self) -> ca.SX:
        """This car's lateral offset at the N nodes [m] (expression of w, p)."""
        return self.X[5, :].T

    def param_values(self, t_init: float | None = None, **fixed_start: float) -> np.ndarray:
        """Numeric parameter vector: t_init [s] (default 0), E_b0 and dE_b_target [J] from
        the vehicle parameters; v0, y0, phi0 for a fixed start."""
        values = [0.0 if t_init is None else float(t_init), self.params.E_b0,
                  self.params.dE_b_target]
        if self.start == "fixed":
            values += [float(fixed_start.get(k, 0.0)) for k in FIXED_START_PARAMS]
        return np.array(values)


def _wake_and_collision(
    t: ca.SX, y: ca.SX, q: ca.SX, others: dict[str, tuple[slice, slice]], p: VehicleParams
) -> tuple[list[Any], list[Any], list[ca.SX]]:
    """Per-node wake reductions (combined over other cars) and collision margins."""
    n = t.shape[0]
    c_x, c_z, margins = [], [], []
    for k in range(n):
        cx_k, cz_k = [], []
        for t_sl, y_sl in others.values():
            t_gap = t[k] - q[t_sl][k]
            y_gap = y[k] - q[y_sl][k]
            cx, cz = wake_factors(t_gap, y_gap, p, CA)
            cx_k.append(cx)
            cz_k.append(cz)
        c_x.append(combine_reductions(cx_k))
        c_z.append(combine_reductions(cz_k))
    for t_sl, y_sl in others.values():
        margins.append(collision_margin(t - q[t_sl], y - q[y_sl], p))
    return c_x, c_z, margins


def build_agent_problem(
    mesh: Any,
    params: VehicleParams,
    *,
    name: str = "A",
    others: Sequence[str] = (),
    wake: bool = True,
    collision: bool = True,
    start: str = "flying",
) -> AgentProblem:
    """Transcribe one car's OCP on ``mesh`` (the other cars ``others`` as symbols)."""
    if start not in ("flying", "fixed"):
        raise ValueError(f"start must be 'flying' or 'fixed', got {start!r}")
    n = int(mesh.s.size)
    ds = np.asarray(mesh.ds, dtype=float)
    gamma = np.asarray(mesh.curvature, dtype=float)
    theta = np.asarray(mesh.slope, dtype=float)
    y_min, y_max = mesh.y_bounds(params.w_car)
    pr = params

    par_names = PARAM_NAMES + (FIXED_START_PARAMS if start == "fixed" else ())
    p_sym = ca.SX.sym(f"p_{name}", len(par_names))
    par = dict(zip(par_names, ca.vertsplit(p_sym), strict=True))

    q_parts, other_slices, offset = [], {}, 0
    for other in others:
        q_parts.append(ca.SX.sym(f"t_{other}_for_{name}", n))
        q_parts.append(ca.SX.sym(f"y_{other}_for_{name}", n))
        other_slices[other] = (slice(offset, offset + n), slice(offset + n, offset + 2 * n))
        offset += 2 * n
    q = ca.vertcat(*q_parts) if q_parts else ca.SX(0, 1)

    inf = np.inf
    state_bounds = {
        "v": (pr.v_min, inf), "E_f": (-inf, inf), "E_b": (0.0, pr.E_b_max), "t": (-inf, inf),
        "E_K2ES": (-inf, inf), "y": None, "phi": (-pr.phi_max, pr.phi_max),
    }
    control_bounds = {
        "P_f": (0.0, pr.P_f_max), "P_k": (-pr.P_k_abs_max, pr.P_k_abs_max),
        "P_brk": (0.0, pr.P_brk_max), "P_K2ES": (pr.P_kdc_min, 0.0),
        "a_lat": (pr.a_lat_min, pr.a_lat_max), "F_acc": (0.0, inf),
    }

    w_parts: list[ca.SX] = []
    lbw: list[float] = []
    ubw: list[float] = []
    where: list[tuple[bool, int, int, float]] = []

    def new_var(label: str, scale: float, lo: float, hi: float, loc: tuple[bool, int, int]):
        sym = ca.SX.sym(label)
        w_parts.append(sym)
        lbw.append(lo / scale)
        ubw.append(hi / scale)
        where.append((*loc, scale))
        return sym * scale

    def new_state(i: int, k: int, bounds_override: tuple[float, float] | None = None) -> ca.SX:
        key = STATE_NAMES[i]
        lo, hi = bounds_override or state_bounds[key] or (y_min[k], y_max[k])
        return new_var(f"{key}_{name}_{k}", STATE_SCALE[i], lo, hi, (True, i, k))

    start_values = {"E_f": 0.0, "E_b": par["E_b0"], "t": par["t_init"], "E_K2ES": 0.0}
    if start == "fixed":
        start_values.update(v=par["v0"], y=par["y0"], phi=par["phi0"])

    columns: list[list[Any]] = []
    controls: list[list[Any]] = []
    for k in range(n):
        col: list[Any] = []
        for i, key in enumerate(STATE_NAMES):
            if k == 0:
                col.append(start_values[key] if key in start_values else new_state(i, k))
            elif k == n - 1 and start == "flying" and key in _FLYING_FREE_START:
                col.append(columns[0][i])
            elif k == n - 1 and key == "E_f":
                col.append(new_state(i, k, (-inf, pr.E_f_max)))
            elif k == n - 1 and key == "E_K2ES":
                col.append(new_state(i, k, (-inf, pr.E_K2ES_max)))
            else:
                col.append(new_state(i, k))
        columns.append(col)
        if k < n - 1:
            controls.append([
                new_var(f"{key}_{name}_{k}", CONTROL_SCALE[j], *control_bounds[key], (False, j, k))
                for j, key in enumerate(CONTROL_VARS)
            ])

    X = ca.horzcat(*[ca.vertcat(*c) for c in columns])
    U = ca.horzcat(*[ca.vertcat(*c) for c in controls])
    t_nodes = X[3, :].T
    y_nodes = X[5, :].T

    if others and wake:
        c_x, c_z, margins = _wake_and_collision(t_nodes, y_nodes, q, other_slices, pr)
    else:
        c_x, c_z = [0.0] * n, [0.0] * n
        margins = _wake_and_collision(t_nodes, y_nodes, q, other_slices, pr)[2] if others else []

    defects, g_kdc, g_k2es, g_dec, g_ell_acc, g_ell_dec = [], [], [], [], [], []
    for k in range(n - 1):
        x = State(*ca.vertsplit(X[:, k]))
        P_f, P_k, P_brk, P_K2ES, a_lat, F_acc = ca.vertsplit(U[:, k])
        u = Control(P_f, P_k, P_brk, P_K2ES, a_lat)
        x_next = euler_step(x, u, ds[k], gamma[k], theta[k], c_x[k], pr, CA)
        defects.append((X[:, k + 1] - ca.vertcat(*x_next)) / STATE_SCALE)
        P_kdc = mguk_dc_power(P_k, pr)
        g_kdc.append(P_kdc / POWER_SCALE)
        g_k2es.append((P_K2ES - P_kdc) / POWER_SCALE)
        F_dec = propulsive_power(P_f, P_k, P_brk, pr) / x.v - F_acc
        g_dec.append(F_dec / FORCE_SCALE)
        e_acc, e_dec = envelope_margins(x.v, a_lat, F_acc, F_dec, c_z[k], pr)
        g_ell_acc.append(e_acc)
        g_ell_dec.append(e_dec)

    h_rows = [ca.vertcat(*defects)]
    h_blocks = [ConstraintBlock("dynamics", 0, 7 * (n - 1))]

    g_rows: list[ca.SX] = []
    lbg: list[np.ndarray] = []
    ubg: list[np.ndarray] = []
    g_blocks: list[ConstraintBlock] = []

    def add_g(label: str, rows: Any, lo: float | np.ndarray, hi: float | np.ndarray) -> None:
        rows = ca.vertcat(*rows) if isinstance(rows, list) else rows
        m = rows.shape[0]
        start_row = sum(r.shape[0] for r in g_rows)
        g_rows.append(rows)
        lbg.append(np.broadcast_to(lo, (m,)).astype(float))
        ubg.append(np.broadcast_to(hi, (m,)).astype(float))
        g_blocks.append(ConstraintBlock(label, start_row, start_row + m))

    add_g("mguk_power", g_kdc, pr.P_kdc_min / POWER_SCALE, pr.P_kdc_max / POWER_SCALE)
    add_g("k2es_counts_harvest", g_k2es, -inf, 0.0)
    add_g("force_split", g_dec, -inf, 0.0)
    add_g("envelope_acc", g_ell_acc, -inf, 0.0)
    add_g("envelope_dec", g_ell_dec, -inf, 0.0)
    add_g(
        "battery_target",
        [(X[2, n - 1] - par["E_b0"] - par["dE_b_target"]) / ENERGY_SCALE],
        0.0, inf,
    )
    if collision:
        for other, margin in zip(others, margins, strict=True):
            add_g(f"collision_{other}", margin, 0.0, inf)

    return AgentProblem(
        name=name, params=pr, mesh=mesh, wake=wake, collision=collision, start=start,
        w=ca.vertcat(*w_parts), lbw=np.array(lbw), ubw=np.array(ubw),
        p=p_sym, param_names=par_names, q=q, others=other_slices,
        X=X, U=U, J=X[3, n - 1] - par["t_init"],
        h=ca.vertcat(*h_rows), g=ca.vertcat(*g_rows),
        lbg=np.concatenate(lbg), ubg=np.concatenate(ubg),
        h_blocks=h_blocks, g_blocks=g_blocks,
        w_map=VariableMap(*(np.array(c) for c in zip(*where, strict=True))),
        wake_x=ca.vertcat(*c_x[: n - 1]) if others and wake else None,
        wake_z=ca.vertcat(*c_z[: n - 1]) if others and wake else None,
    )


def pack_variables(problem: AgentProblem, X: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Scaled variable vector w from unscaled states X (7 x N) and interval variables
    U (6 x N-1) (the inverse of evaluating ``problem.X`` and ``problem.U``)."""
    X = np.asarray(X, dtype=float)
    U = np.asarray(U, dtype=float)
    m = problem.w_map
    values = np.empty(m.scale.size)
    values[m.is_state] = X[m.row[m.is_state], m.col[m.is_state]]
    values[~m.is_state] = U[m.row[~m.is_state], m.col[~m.is_state]]
    return values / m.scale


def unpack_variables(
    problem: AgentProblem, w: np.ndarray, p: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Unscaled states X (7 x N) and interval variables U (6 x N-1) from w and p."""
    f = problem.functions().get("XU")
    if f is None:
        f = ca.Function("XU", [problem.w, problem.p], [problem.X, problem.U])
        problem.functions()["XU"] = f
    X, U = f(w, p)
    return np.array(X.full()), np.array(U.full())
