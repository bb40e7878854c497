"""Batched simulator: every car of every environment advanced by one mesh interval.

A pure functional core (like gymnax/brax): :class:`SimState` is a struct of arrays of
shape ``(n_envs, n_cars)``, :func:`step` returns a new state and a :class:`StepReport`
and changes nothing. Each environment sits at its own mesh node (``node``, shape
``(n_envs,)``); all cars of one environment are at the same node ("at the same place",
docs/spec.md). The step is the transcription's (``f1_marl.ocp.transcription``):

* the wake felt by car i on interval k is computed from the gaps at node k,
  ``wake_factors(t_i - t_j, y_i - y_j)`` combined over the other racing cars j with
  ``combine_reductions``; C_x enters the drag, C_z the friction ellipses;
* the controls are projected onto the model's limits (:mod:`f1_marl.sim.core`);
* the physics' ``euler_step(x, u, ds[k], curvature[k], slope[k], C_x)``;
* at node k+1: guards (stall, spin), track limits (walls or reported) and the
  collision ellipse ``collision_margin(t_gap, y_gap) >= 0`` between racing cars.

At the line (node N-1) a car that has laps left starts its next lap at node 0 with the
per-lap counters E_f and E_K2ES reset; t and E_b run on.

Cars that stalled or spun stop racing (``active`` false): they are frozen where they
stopped and no longer make a wake or collide. Whether leaving the track or colliding
ends a car's race is the caller's decision (:func:`retire`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from f1_marl.physics import STATE_NAMES, Control, State, combine_reductions
from f1_marl.sim.core import LIMITS, NPX, advance_car
from f1_marl.sim.model import SimModel, step_params
from f1_marl.sim.pairs import lap_end, pair_collides, pair_wake, wake_felt

_E_F, _T, _E_K2ES, _Y, _V = (
    STATE_NAMES.index(k) for k in ("E_f", "t", "E_K2ES", "y", "v")
)


class SimState(NamedTuple):
    """State of a batch of races: SI units, arrays of shape (n_envs, n_cars) unless
    noted."""

    v: np.ndarray  # m/s
    E_f: np.ndarray  # J, fuel used this lap
    E_b: np.ndarray  # J, battery energy
    t: np.ndarray  # s, time
    E_K2ES: np.ndarray  # J, MGU-K energy counted into the store this lap
    y: np.ndarray  # m, lateral offset, positive right
    phi: np.ndarray  # rad, heading relative to the centerline
    node: np.ndarray  # (n_envs,) int, mesh node of every car of the environment
    lap: np.ndarray  # (n_envs,) int, laps completed
    active: np.ndarray  # bool, still racing

    @property
    def cars(self) -> State:
        """The physics state of all cars (fields of shape (n_envs, n_cars))."""
        return State(self.v, self.E_f, self.E_b, self.t, self.E_K2ES, self.y, self.phi)

    @property
    def n_envs(self) -> int:
        """Number of environments."""
        return int(self.v.shape[0])


class StepReport(NamedTuple):
    """What one :func:`step` did, arrays of shape (n_envs, n_cars) unless noted."""

    controls: Control  # applied (projected) controls, SI
    violations: dict[str, np.ndarray]  # limit -> violation before projection (LIMITS units)
    projected: np.ndarray  # bool, some control was projected
    infeasible: np.ndarray  # bool, some limits could not all hold
    c_x: np.ndarray  # -, wake drag reduction felt on the step
    c_z: np.ndarray  # -, wake downforce reduction felt on the step
    dt: np.ndarray  # s, time spent on the step
    off_track: np.ndarray  # bool, beyond a track limit at the new node
    wall: np.ndarray  # bool, pushed back by a wall
    stalled: np.ndarray  # bool, v < v_min: stopped racing
    spun: np.ndarray  # bool, |phi| > phi_max: stopped racing
    collision: np.ndarray  # bool, inside another racing car's collision ellipse
    line: np.ndarray  # (n_envs,) bool, reached the line (node N-1) on this step
    finished: np.ndarray  # (n_envs,) bool, reached the line on the last lap
    E_f_end: np.ndarray  # J, E_f at the new node before a lap reset
    E_K2ES_end: np.ndarray  # J, E_K2ES at the new node before a lap reset


def initial_state(
    model: SimModel,
    n_envs: int,
    *,
    v: np.ndarray | float,
    y: np.ndarray | float = 0.0,
    phi: np.ndarray | float = 0.0,
    t: np.ndarray | float = 0.0,
    E_b: np.ndarray | float | None = None,
) -> SimState:
    """Start of ``n_envs`` races at node 0 (each value broadcast to (n_envs, n_cars)):
    speed v [m/s], offset y [m], heading phi [rad], time t [s], battery E_b [J]
    (default: each car's E_b0); E_f = E_K2ES = 0."""
    shape = (int(n_envs), model.n_cars)
    E_b = model.stacked.E_b0 if E_b is None else E_b

    def full(value: np.ndarray | float) -> np.ndarray:
        return np.array(np.broadcast_to(np.asarray(value, dtype=float), shape))

    zeros = np.zeros(shape)
    return SimState(
        v=full(v),
        E_f=zeros,
        E_b=full(E_b),
        t=full(t),
        E_K2ES=zeros.copy(),
        y=full(y),
        phi=full(phi),
        node=np.zeros(shape[0], dtype=np.int64),
        lap=np.zeros(shape[0], dtype=np.int64),
        active=np.ones(shape, dtype=bool),
    )


def of_others(model: SimModel, a: np.ndarray) -> np.ndarray:
    """``a`` (n_envs, n_cars) seen from each car: (n_envs, n_cars, n_cars - 1), entry
    [e, i, j] the value of the j-th other car of car i (a view for two cars)."""
    if model.n_cars == 2:
        return a[:, ::-1, None]
    return a[:, model.others]


def _gaps(model: SimModel, t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return t[:, :, None] - of_others(model, t), y[:, :, None] - of_others(model, y)


def wake(model: SimModel, state: SimState) -> tuple[np.ndarray, np.ndarray]:
    """(C_x_int, C_z_int) [-] felt by every car at its current node, (n_envs, n_cars):
    the wakes of the other racing cars combined (zero for a car not racing, and when
    the model has no wake).

    Only the pairs whose time gap opens the curves' gate are evaluated (the others are
    exactly zero by construction of the curves), roughly half of them.
    """
    shape = state.v.shape
    if not model.wake or model.n_cars < 2:
        return np.zeros(shape), np.zeros(shape)
    t_gap, y_gap = _gaps(model, state.t, state.y)
    v = state.v[:, :, None]  # this car's speed, against each other car
    act = state.active
    if act.all():  # every car racing: only the gaps decide
        felt = wake_felt(t_gap, v, True, True, model.pairs)
    else:
        felt = wake_felt(t_gap, v, act[:, :, None], of_others(model, act), model.pairs)
    cx, cz = pair_wake(t_gap, y_gap, v, felt, model.pairs, NPX)
    if np.ndim(cx) == 0:  # no pair feels a wake
        return np.zeros(shape), np.zeros(shape)
    n_other = model.n_cars - 1
    return (
        combine_reductions([cx[..., j] for j in range(n_other)]),
        combine_reductions([cz[..., j] for j in range(n_other)]),
    )


def collisions(
    model: SimModel, t: np.ndarray, y: np.ndarray, v: np.ndarray, active: np.ndarray
) -> np.ndarray:
    """Cars (n_envs, n_cars) inside the collision ellipse of another racing car (beyond
    the tolerance), from times t [s], offsets y [m] and speeds v [m/s] at a common node
    (the ellipse's distance floor takes the pair's mean speed, as the solver's)."""
    if not model.collision or model.n_cars < 2:
        return np.zeros(t.shape, dtype=bool)
    t_gap, y_gap = _gaps(model, t, y)
    v_pair = 0.5 * (v[:, :, None] + of_others(model, v))  # the pair's mean speed
    hit = pair_collides(t_gap, y_gap, v_pair, model.pairs, NPX) & of_others(model, active)
    return hit.any(axis=2) & active


def step(
    model: SimModel,
    state: SimState,
    controls: Control,
    *,
    wake_now: tuple[np.ndarray, np.ndarray] | None = None,
    k2es_follows: bool | np.ndarray = False,
    override: np.ndarray | None = None,
) -> tuple[SimState, StepReport]:
    """Advance every racing car of every environment by one mesh interval.

    ``controls`` holds arrays of shape (n_envs, n_cars) in SI units; ``wake_now`` the
    wake at the current node if already computed (:func:`wake`); ``k2es_follows``
    (bool or per-car bools) sets P_K2ES = min(0, P_kdc); ``override`` ((n_envs, n_cars)
    bool, 2026 rules) steps the cars it marks in override mode. Environments whose race is over
    must be reset by the caller before stepping them again.
    """
    k = state.node
    c_x, c_z = wake(model, state) if wake_now is None else wake_now
    act = state.active
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        out = advance_car(
            state.cars,
            controls,
            model.ds_cars.take(k, axis=0),
            model.curvature_cars.take(k, axis=0),
            0.0 if model.flat else model.slope_cars.take(k, axis=0),
            c_x,
            c_z,
            model.y_min.take(k + 1, axis=0),
            model.y_max.take(k + 1, axis=0),
            step_params(model, k, override),
            NPX,
            k2es_follows=k2es_follows,
            walls=model.walls,
        )
    everyone = bool(act.all())
    if everyone:
        fields = list(out.x)
    else:
        fields = [np.where(act, new, old) for new, old in zip(out.x, state.cars, strict=True)]
    E_f_end, E_K2ES_end = fields[_E_F], fields[_E_K2ES]
    node, lap, line, finished, wrap = lap_end(model, k + 1, state.lap, NPX)
    if wrap.any():
        fields[_E_F] = np.where(wrap[:, None], 0.0, fields[_E_F])
        fields[_E_K2ES] = np.where(wrap[:, None], 0.0, fields[_E_K2ES])
    shape = act.shape
    stalled = out.stalled & act
    spun = out.spun & act
    stopped = stalled | spun
    violations = {}
    projected = np.zeros(shape, dtype=bool)
    for name in LIMITS:
        value = out.violations[name]
        if np.ndim(value) == 0:
            violations[name] = np.zeros(shape)
            continue
        value = value if everyone else np.where(act, value, 0.0)
        violations[name] = value
        projected |= value > 0.0
    new_state = SimState(
        *fields, node=node, lap=lap, active=act & ~stopped if stopped.any() else act
    )
    report = StepReport(
        controls=out.u,
        violations=violations,
        projected=projected,
        infeasible=out.infeasible & act,
        c_x=c_x,
        c_z=c_z,
        dt=out.dt if everyone else np.where(act, out.dt, 0.0),
        off_track=out.off_track & act,
        wall=out.wall & act,
        stalled=stalled,
        spun=spun,
        collision=collisions(model, fields[_T], fields[_Y], fields[_V], act),
        line=line,
        finished=finished,
        E_f_end=E_f_end,
        E_K2ES_end=E_K2ES_end,
    )
    return new_state, report


def retire(state: SimState, cars: np.ndarray) -> SimState:
    """The state with the cars marked in ``cars`` (bool, (n_envs, n_cars)) no longer
    racing (the caller's verdict on leaving the track or a collision)."""
    return state._replace(active=state.active & ~cars)


def put_envs(state: SimState, envs: np.ndarray, part: SimState) -> SimState:
    """``state`` with the environments ``envs`` (indices) replaced by the batch ``part``
    (e.g. new starts after an automatic reset); ``state`` itself is left unchanged."""
    fields = []
    for full, new in zip(state, part, strict=True):
        out = full.copy()
        out[envs] = new
        fields.append(out)
    return SimState(*fields)
