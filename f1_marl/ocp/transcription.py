"""One car's minimum-lap-time OCP transcribed to NLP pieces (docs/spec.md).

Multiple shooting with explicit Euler in s on a :class:`~f1_marl.track.Mesh`: states on
the N nodes, controls (plus the traction part F_acc of the longitudinal force) on the
N-1 intervals. Everything the model says is a constraint of this car is here, written
with the physics functions of :mod:`f1_marl.physics` on CasADi symbols.

The other cars enter as *symbols* (their time and lateral offset at every node). A
best response gives them values (NLP parameters); a game substitutes the other cars'
own state expressions (see :mod:`f1_marl.ocp.kkt` and :mod:`f1_marl.games`).

Conventions that keep the NLP lean (docs/spec.md, readings: no doubled constraints):

* the states fixed at the start (t, E_f, E_b, E_K2ES) are not variables at all: they
  are the parameters ``t_init`` and ``E_b0`` or zero;
* on a flying lap v, y and phi at the finish *are* the start variables (periodicity by
  construction, no equality);
* E_f and E_K2ES are monotone in s (P_f >= 0, P_K2ES <= 0), so their per-lap budgets
  bound the finish value only, which implies every path bound of docs/spec.md;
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
    CONTROL_NAMES,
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
from f1_marl.physics.aero_modes import aero_mask, aero_modes_active, mode_params
from f1_marl.physics.deployment import deploy_cap, derating_active
from f1_marl.physics.limits import control_bounds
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
#: The vehicle fields that enter a car's problem only as parameter values: problems of
#: cars that differ in these alone are the same NLP (one build serves them all).
VEHICLE_PARAM_FIELDS = ("E_b0", "dE_b_target")
FIXED_START_PARAMS = ("v0", "y0", "phi0")
#: A window's scalar parameters after the fixed start's (:func:`build_window_problem`):
#: the caps on the fuel energy and the MGU-K-to-ES energy the window may use [J], the
#: terminal value's slopes in speed [s per m/s] (from the speed ``v_ref`` [m/s]) and in
#: the fuel used, the battery's change and the K2ES energy over the window [s/J]; and
#: the collision margin kept (>= 0; 0 is the lap game's ellipse, m widens it by
#: sqrt(1 + m) in both semi-axes).
WINDOW_PARAMS = (
    "E_f_cap", "E_K2ES_cap", "value_v", "v_ref", "value_E_f", "value_E_b", "value_E_K2ES",
    "clear_margin",
)
#: A window's track data, parameters too: per step (ds [m], gamma [1/m], theta [rad],
#: and with active aero the straight-mode share) then per node (y_min, y_max [m]).
WINDOW_STEP_ARRAYS = ("ds", "gamma", "theta", "straight")
WINDOW_NODE_ARRAYS = ("y_min", "y_max")
#: What a keep-clear switch of 0 adds to a window's collision margins (margins are
#: O(1) where they bind: the ellipse's (gap/semi-axis)^2 sum minus 1).
KEEP_CLEAR_OFF = 1.0e3
#: A window problem's scalar parameters, in order (its arrays follow them).
WINDOW_SCALARS = PARAM_NAMES + FIXED_START_PARAMS + WINDOW_PARAMS
#: What a car's problem sees of each other car, at every node (its ``q``, in this order).
OTHER_CAR_NODE_STATES = ("t", "y", "v")

_ROW = {key: i for i, key in enumerate(STATE_NAMES)}  # row of each state in X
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
    parameters (``param_names``); ``q`` the other cars' node times, offsets and speeds
    (``others``: name -> (t, y, v) slices of q, :data:`OTHER_CAR_NODE_STATES`). Constraints: ``h == 0`` and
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
        return self.X[_ROW["t"], :].T

    @property
    def v_nodes(self) -> ca.SX:
        """This car's speed at the N nodes [m/s] (expression of w, p)."""
        return self.X[_ROW["v"], :].T

    @property
    def y_nodes(self) -> ca.SX:
        """This car's lateral offset at the N nodes [m] (expression of w, p)."""
        return self.X[_ROW["y"], :].T

    def param_values(
        self,
        t_init: float | None = None,
        params: VehicleParams | None = None,
        **fixed_start: float,
    ) -> np.ndarray:
        """Numeric parameter vector: t_init [s] (default 0), E_b0 and dE_b_target [J] of
        ``params`` (default: the vehicle parameters the problem was built with; another
        car's, of the same build otherwise, when one build serves several cars, see
        :data:`VEHICLE_PARAM_FIELDS`); v0, y0, phi0 for a fixed start."""
        params = self.params if params is None else params
        values = [
            0.0 if t_init is None else float(t_init),
            params.E_b0,
            params.dE_b_target,
        ]
        if self.start == "fixed":
            values += [float(fixed_start.get(k, 0.0)) for k in FIXED_START_PARAMS]
        return np.array(values)


def interval_function(params: VehicleParams) -> ca.Function:
    """One interval's constraints as a CasADi function (built once, mapped over the lap).

    Inputs: x (7), u (6: the five controls and F_acc), x_next (7), ds [m], gamma [1/m],
    theta [rad], c_x, c_z [-]. Outputs: the Euler defect (7, scaled by STATE_SCALE) and
    the five interval inequalities (scaled): P_kdc, P_K2ES - P_kdc, F_dec, and the two
    friction ellipses. A vehicle with active aero takes one more input, its straight-mode
    share on the interval (``straight``, 0 or 1); one with the speed derating has a sixth
    inequality, P_kdc - deploy_cap(v) (scaled). Neither is built for the 2025 rules.
    """
    x = ca.SX.sym("x", len(STATE_NAMES))
    u = ca.SX.sym("u", len(CONTROL_VARS))
    x_next = ca.SX.sym("x_next", len(STATE_NAMES))
    ds, gamma, theta, c_x, c_z = (ca.SX.sym(k) for k in ("ds", "gamma", "theta", "c_x", "c_z"))
    inputs = [x, u, x_next, ds, gamma, theta, c_x, c_z]
    mode = params
    if aero_modes_active(params):
        straight = ca.SX.sym("straight")
        inputs.append(straight)
        mode = mode_params(params, straight)
    xs = State(*ca.vertsplit(x))
    P_f, P_k, P_brk, P_K2ES, a_lat, F_acc = ca.vertsplit(u)
    step = euler_step(
        xs, Control(P_f, P_k, P_brk, P_K2ES, a_lat), ds, gamma, theta, c_x, mode, CA
    )
    defect = (x_next - ca.vertcat(*step)) / STATE_SCALE
    P_kdc = mguk_dc_power(P_k, params)
    F_dec = propulsive_power(P_f, P_k, P_brk, params) / xs.v - F_acc
    e_acc, e_dec = envelope_margins(xs.v, a_lat, F_acc, F_dec, c_z, mode)
    rows = [P_kdc / POWER_SCALE, (P_K2ES - P_kdc) / POWER_SCALE, F_dec / FORCE_SCALE, e_acc, e_dec]
    if derating_active(params):
        rows.append((P_kdc - deploy_cap(xs.v, params, CA)) / POWER_SCALE)
    return ca.Function("interval", inputs, [defect, ca.vertcat(*rows)])


def pair_function(params: VehicleParams) -> ca.Function:
    """Wake felt from, and collision margin to, one other car at one node.

    Inputs: t, y, v (this car), t_o, y_o, v_o (the other car). Outputs: C_x_int,
    C_z_int, collision margin (>= 0 clear). This car's speed enters where the wake set
    takes the distance gap; the collision ellipse's distance floor takes the pair's mean
    speed, so that both cars of a pair keep the same ellipse (two slightly different
    ones, each active for one car, leave the KKT games degenerate).
    """
    names = ("t", "y", "v", "t_o", "y_o", "v_o")
    t, y, v, t_o, y_o, v_o = (ca.SX.sym(k) for k in names)
    c_x, c_z = wake_factors(t - t_o, y - y_o, params, CA, v=v)
    margin = collision_margin(t - t_o, y - y_o, params, CA, v=0.5 * (v + v_o))
    return ca.Function("pair", [t, y, v, t_o, y_o, v_o], [c_x, c_z, margin])


def _free_nodes(key: str, n: int, start: str) -> np.ndarray:
    """Nodes at which a state is a variable (the rest are parameters or shared)."""
    if key in _FLYING_FREE_START and start == "flying":
        return np.arange(0, n - 1)  # node N-1 is node 0 (periodic lap)
    return np.arange(1, n)  # node 0 is fixed by the start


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
    return _build(mesh, int(mesh.s.size), params, name, others, wake, collision, start)


def build_window_problem(
    n_nodes: int,
    params: VehicleParams,
    *,
    name: str = "A",
    others: Sequence[str] = (),
    wake: bool = True,
    collision: bool = True,
) -> AgentProblem:
    """One car's problem on an open stretch of ``n_nodes`` nodes whose track data are
    parameters, so that one build serves every stretch of that many nodes (the
    receding-horizon game, :mod:`f1_marl.games.horizon`).

    The start is fixed (t_init, E_b0, v0, y0, phi0 as in a fixed start; E_f and E_K2ES
    count from 0 at the window's start), the end free. The per-lap budgets become caps
    on what the window may use (:data:`WINDOW_PARAMS`: E_f and E_K2ES at the end, and
    ``dE_b_target`` the battery's least change over the window); the cost is the
    window's time plus a terminal value linear in the end speed and the energies used
    (``value_v * (v_end - v_ref) + value_E_f * E_f_end + ...`` [s]); the track
    limits are constraint rows of the parameters y_min, y_max rather than bounds
    (:data:`WINDOW_STEP_ARRAYS`, :data:`WINDOW_NODE_ARRAYS`); last, one switch per
    other car (1: keep clear of it, 0: its collision rows lifted by
    :data:`KEEP_CLEAR_OFF`; its wake still acts).
    """
    if int(n_nodes) < 2:
        raise ValueError(f"a window needs at least 2 nodes, got {n_nodes!r}")
    return _build(None, int(n_nodes), params, name, others, wake, collision, "window")


def _build(
    mesh: Any,
    n: int,
    params: VehicleParams,
    name: str,
    others: Sequence[str],
    wake: bool,
    collision: bool,
    start: str,
) -> AgentProblem:
    pr = params
    window = start == "window"
    active_aero = aero_modes_active(pr)
    if window:
        y_min = np.full(n, -np.inf)  # the limits are rows of parameters (below)
        y_max = np.full(n, np.inf)
    else:
        y_min, y_max = mesh.y_bounds(pr.w_car)

    par_names = PARAM_NAMES + (FIXED_START_PARAMS if start != "flying" else ())
    n_arrays = 0
    if window:  # its scalars, then the track's arrays and a keep-clear switch per car
        par_names += WINDOW_PARAMS
        n_arrays = (n - 1) * (3 + int(active_aero)) + 2 * n + len(others)
    p_sym = ca.SX.sym(f"p_{name}", len(par_names) + n_arrays)
    p_split = ca.vertsplit(p_sym)
    par = dict(zip(par_names, p_split[: len(par_names)], strict=True))
    if window:
        arrays = p_split[len(par_names) :]
        rows_of = {}
        at = 0
        for key in WINDOW_STEP_ARRAYS:
            if key == "straight" and not active_aero:
                continue
            rows_of[key] = ca.horzcat(*arrays[at : at + n - 1])
            at += n - 1
        for key in WINDOW_NODE_ARRAYS:
            rows_of[key] = ca.horzcat(*arrays[at : at + n])
            at += n
        keep_clear = dict(zip(others, arrays[at:], strict=True))

    q_parts, other_slices, offset = [], {}, 0
    for other in others:
        q_parts += [
            ca.SX.sym(f"{key}_{other}_for_{name}", n) for key in OTHER_CAR_NODE_STATES
        ]
        other_slices[other] = tuple(
            slice(offset + i * n, offset + (i + 1) * n)
            for i in range(len(OTHER_CAR_NODE_STATES))
        )
        offset += len(OTHER_CAR_NODE_STATES) * n
    q = ca.vertcat(*q_parts) if q_parts else ca.SX(0, 1)

    inf = np.inf
    ones = np.ones(n)
    node_bounds = {  # (lower, upper) at every node
        "v": (pr.v_min * ones, inf * ones),
        "E_f": (-inf * ones, inf * ones),
        "E_b": (0.0 * ones, pr.E_b_max * ones),
        "t": (-inf * ones, inf * ones),
        "E_K2ES": (-inf * ones, inf * ones),
        "y": (y_min, y_max),
        "phi": (-pr.phi_max * ones, pr.phi_max * ones),
    }
    if not window:  # monotone budgets: bound the finish only (a window: rows, below)
        node_bounds["E_f"][1][-1] = pr.E_f_max
        node_bounds["E_K2ES"][1][-1] = pr.E_K2ES_max
    start_values = {"E_f": 0.0, "E_b": par["E_b0"], "t": par["t_init"], "E_K2ES": 0.0}
    if start != "flying":
        start_values.update(v=par["v0"], y=par["y0"], phi=par["phi0"])

    w_parts, lbw, ubw, where = [], [], [], []
    rows = []
    for i, key in enumerate(STATE_NAMES):
        nodes = _free_nodes(key, n, start)
        sym = ca.SX.sym(f"{key}_{name}", nodes.size)
        w_parts.append(sym)
        lo, hi = node_bounds[key]
        lbw.append(lo[nodes] / STATE_SCALE[i])
        ubw.append(hi[nodes] / STATE_SCALE[i])
        where += [(True, i, k, STATE_SCALE[i]) for k in nodes]
        values = sym.T * STATE_SCALE[i]
        if nodes[0] == 0:  # periodic: the finish shares the start variable
            rows.append(ca.horzcat(values, values[0]))
        else:
            rows.append(ca.horzcat(start_values[key], values))
    u_low, u_high = control_bounds(pr)
    interval_bounds = {
        **{key: (u_low[j], u_high[j]) for j, key in enumerate(CONTROL_NAMES)},
        "F_acc": (0.0, inf),
    }
    u_rows = []
    for j, key in enumerate(CONTROL_VARS):
        sym = ca.SX.sym(f"{key}_{name}", n - 1)
        w_parts.append(sym)
        lo, hi = interval_bounds[key]
        lbw.append(np.full(n - 1, lo / CONTROL_SCALE[j]))
        ubw.append(np.full(n - 1, hi / CONTROL_SCALE[j]))
        where += [(False, j, k, CONTROL_SCALE[j]) for k in range(n - 1)]
        u_rows.append(sym.T * CONTROL_SCALE[j])
    X = ca.vertcat(*rows)
    U = ca.vertcat(*u_rows)

    t_nodes, y_nodes, v_nodes = X[_ROW["t"], :], X[_ROW["y"], :], X[_ROW["v"], :]
    c_x = c_z = ca.DM.zeros(1, n)
    margins = []
    if others:
        pair = pair_function(pr).map(n)
        cx_all, cz_all = [], []
        for t_sl, y_sl, v_sl in other_slices.values():
            cx_j, cz_j, margin_j = pair(
                t_nodes, y_nodes, v_nodes, q[t_sl].T, q[y_sl].T, q[v_sl].T
            )
            cx_all.append(cx_j)
            cz_all.append(cz_j)
            margins.append(margin_j.T)
        if wake:
            c_x, c_z = combine_reductions(cx_all), combine_reductions(cz_all)

    interval = interval_function(pr).map(n - 1)
    if window:
        track_rows = [rows_of["ds"], rows_of["gamma"], rows_of["theta"]]
        straight = [rows_of["straight"]] if active_aero else []
    else:
        track_rows = [ca.DM(mesh.ds).T, ca.DM(mesh.curvature).T, ca.DM(mesh.slope).T]
        straight = [ca.DM(aero_mask(mesh, pr)).T] if active_aero else []
    defects, ineq = interval(
        X[:, :-1], U, X[:, 1:], *track_rows, c_x[:, :-1], c_z[:, :-1], *straight
    )

    g_rows: list[ca.SX] = []
    lbg: list[np.ndarray] = []
    ubg: list[np.ndarray] = []
    g_blocks: list[ConstraintBlock] = []

    def add_g(label: str, expr: ca.SX, lo: float, hi: float) -> None:
        first = sum(int(r.shape[0]) for r in g_rows)
        m = int(expr.shape[0])
        g_rows.append(expr)
        lbg.append(np.full(m, lo))
        ubg.append(np.full(m, hi))
        g_blocks.append(ConstraintBlock(label, first, first + m))

    add_g("mguk_power", ineq[0, :].T, pr.P_kdc_min / POWER_SCALE, pr.P_kdc_max / POWER_SCALE)
    add_g("k2es_counts_harvest", ineq[1, :].T, -inf, 0.0)
    add_g("force_split", ineq[2, :].T, -inf, 0.0)
    add_g("envelope_acc", ineq[3, :].T, -inf, 0.0)
    add_g("envelope_dec", ineq[4, :].T, -inf, 0.0)
    if derating_active(pr):
        add_g("mguk_derating", ineq[5, :].T, -inf, 0.0)
    E_b_end = X[_ROW["E_b"], n - 1]
    add_g("battery_target", (E_b_end - par["E_b0"] - par["dE_b_target"]) / ENERGY_SCALE, 0.0, inf)
    cost = X[_ROW["t"], n - 1] - par["t_init"]
    if window:
        y_free = X[_ROW["y"], 1:]
        add_g("track_left", (y_free - rows_of["y_min"][1:]).T, 0.0, inf)
        add_g("track_right", (y_free - rows_of["y_max"][1:]).T, -inf, 0.0)
        add_g("fuel_cap", (X[_ROW["E_f"], n - 1] - par["E_f_cap"]) / ENERGY_SCALE, -inf, 0.0)
        add_g(
            "k2es_cap", (X[_ROW["E_K2ES"], n - 1] - par["E_K2ES_cap"]) / ENERGY_SCALE, -inf, 0.0
        )
        end = {key: X[_ROW[key], n - 1] for key in ("v", "E_f", "E_b", "E_K2ES")}
        cost = (
            cost
            + par["value_v"] * (end["v"] - par["v_ref"])
            + par["value_E_f"] * end["E_f"]
            + par["value_E_b"] * (end["E_b"] - par["E_b0"])
            + par["value_E_K2ES"] * end["E_K2ES"]
        )
    if collision:
        # A node whose margin does not depend on this car's variables (node 0 of a fixed
        # or common start: both cars' t and y there are parameters) is no constraint of
        # this car: it cannot change it, and in a KKT game its multiplier would be free.
        # Whether the start itself is clear is checked on the values
        # (f1_marl.ocp.car_solver.check_start_clear).
        w_all = ca.vertcat(*w_parts)
        for other, margin in zip(others, margins, strict=True):
            depends = np.array(ca.which_depends(margin, w_all, 1, True), dtype=bool)
            if window:  # switch 0 lifts the row far from binding (a response that
                # leaves keeping clear to the car behind, f1_marl.games.horizon.keep_clear);
                # clear_margin widens the ellipse that is kept clear of
                margin = (
                    margin - par["clear_margin"] + KEEP_CLEAR_OFF * (1 - keep_clear[other])
                )
            add_g(f"collision_{other}", margin[np.flatnonzero(depends).tolist()], 0.0, inf)

    return AgentProblem(
        name=name,
        params=pr,
        mesh=mesh,
        wake=wake,
        collision=collision,
        start=start,
        w=ca.vertcat(*w_parts),
        lbw=np.concatenate(lbw),
        ubw=np.concatenate(ubw),
        p=p_sym,
        param_names=par_names,
        q=q,
        others=other_slices,
        X=X,
        U=U,
        J=cost,
        h=ca.vec(defects),
        g=ca.vertcat(*g_rows),
        lbg=np.concatenate(lbg),
        ubg=np.concatenate(ubg),
        g_blocks=g_blocks,
        w_map=VariableMap(*(np.array(c) for c in zip(*where, strict=True))),
        wake_x=c_x[:, :-1].T if others and wake else None,
        wake_z=c_z[:, :-1].T if others and wake else None,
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


def car_variables(problem: AgentProblem, car: Any) -> np.ndarray:
    """Scaled variables w of a car solution for ``problem``: its stored solver vector
    when it has this layout, else packed from its states and controls."""
    if car.w is not None and car.w.shape == (problem.w.shape[0],):
        return car.w
    return pack_variables(problem, car.states, np.vstack([car.controls, car.F_acc]))
