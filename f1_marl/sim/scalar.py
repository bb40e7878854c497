"""Scalar path of the simulator: one environment, Python floats per car.

The functions of :mod:`f1_marl.sim.simulator` under the same names (``initial_state``,
``wake``, ``collisions``, ``step``, ``retire``) with the same per-car core
(:func:`~f1_marl.sim.core.advance_car`), pair rules and lap end
(:mod:`f1_marl.sim.pairs`), on Python floats (``MATHX``), for the single environment
behind the PettingZoo env: on two cars it takes about 55 us per step where the batched
numpy path takes about 275 us, numpy's per-call overhead dwarfing the arithmetic on
arrays of two elements.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

from f1_marl.physics import Control, State, combine_reductions
from f1_marl.sim.core import MATHX, CarOutcome, advance_car
from f1_marl.sim.model import SimModel, car_params
from f1_marl.sim.pairs import lap_end, pair_collides, pair_wake, wake_felt


class RaceState(NamedTuple):
    """One race: each car's physics state (floats, SI), the common mesh node, the laps
    completed and which cars are still racing."""

    cars: tuple[State, ...]
    node: int
    lap: int
    active: tuple[bool, ...]


class CarReport(NamedTuple):
    """What one step did to one racing car."""

    controls: Control  # applied (projected) controls, SI
    projections: dict[str, float]  # limit -> violation before projection, only those > 0
    infeasible: bool  # some limits could not all hold
    dt: float  # s, time spent on the step
    c_x: float  # -, wake drag reduction felt on the step
    c_z: float  # -, wake downforce reduction felt on the step
    off_track: bool
    wall: bool
    stalled: bool
    spun: bool
    collision: bool


class RaceReport(NamedTuple):
    """What one step did to the race; ``cars[i]`` is None for a car not racing."""

    cars: tuple[CarReport | None, ...]
    line: bool  # reached the line (node N-1)
    finished: bool  # reached the line on the last lap
    E_f_end: tuple[float, ...]  # J, E_f at the new node before a lap reset
    E_K2ES_end: tuple[float, ...]  # J, E_K2ES at the new node before a lap reset


def initial_state(
    model: SimModel,
    *,
    v: Sequence[float],
    y: Sequence[float],
    phi: Sequence[float],
    t: Sequence[float],
    E_b: Sequence[float],
) -> RaceState:
    """A race at node 0: per car speed [m/s], offset [m], heading [rad], time [s] and
    battery [J]; E_f = E_K2ES = 0."""
    cars = tuple(
        State(float(v[i]), 0.0, float(E_b[i]), float(t[i]), 0.0, float(y[i]), float(phi[i]))
        for i in range(model.n_cars)
    )
    return RaceState(cars=cars, node=0, lap=0, active=(True,) * model.n_cars)


def wake(model: SimModel, state: RaceState) -> tuple[tuple[float, float], ...]:
    """(C_x_int, C_z_int) [-] felt by every car at the current node (zero for cars not
    racing and without a wake)."""
    n = model.n_cars
    if not model.wake or n < 2:
        return ((0.0, 0.0),) * n
    cars, active = state.cars, state.active
    out = []
    for i in range(n):
        xi = cars[i]
        cx, cz = [], []
        for j in range(n):
            if j != i:
                xj = cars[j]
                t_gap = xi.t - xj.t
                felt = wake_felt(t_gap, xi.v, active[i], active[j], model.cars[i])
                a, b = pair_wake(t_gap, xi.y - xj.y, xi.v, felt, model.cars[i], MATHX)
                cx.append(a)
                cz.append(b)
        out.append((float(combine_reductions(cx)), float(combine_reductions(cz))))
    return tuple(out)


def collisions(model: SimModel, cars: Sequence[State], active: Sequence[bool]) -> list[bool]:
    """Cars inside the collision ellipse of another racing car (beyond the tolerance),
    from the states ``cars`` at a common node."""
    n = model.n_cars
    hit = [False] * n
    if not model.collision:
        return hit
    for i in range(n):
        if active[i]:
            xi, p = cars[i], model.cars[i]
            for j in range(n):
                if (
                    j != i
                    and active[j]
                    and pair_collides(
                        xi.t - cars[j].t, xi.y - cars[j].y, 0.5 * (xi.v + cars[j].v), p, MATHX
                    )
                ):
                    hit[i] = True
                    break
    return hit


def step(
    model: SimModel,
    state: RaceState,
    controls: Sequence[Control | None],
    *,
    wake_now: Sequence[tuple[float, float]] | None = None,
    k2es_follows: Sequence[bool] | None = None,
    override: Sequence[bool] | None = None,
) -> tuple[RaceState, RaceReport]:
    """Advance every racing car by one mesh interval (``controls[i]`` is ignored for a
    car not racing). Same semantics as :func:`f1_marl.sim.simulator.step`; ``override``
    (per car) steps the cars it marks in their override mode (2026 rules)."""
    k = state.node
    tables = model.lists
    ds, gamma, theta = tables.ds[k], tables.curvature[k], tables.slope[k]
    wake_now = wake(model, state) if wake_now is None else wake_now
    follows = k2es_follows or (False,) * model.n_cars
    y_lo, y_hi = tables.y_min[k + 1], tables.y_max[k + 1]
    outcomes: list[CarOutcome | None] = []
    cars = []
    plain = model.mode_cars is None and not override  # the 2025 rules: own parameters
    for i, x in enumerate(state.cars):
        if not state.active[i]:
            outcomes.append(None)
            cars.append(x)
            continue
        c_x, c_z = wake_now[i]
        o = advance_car(
            x,
            controls[i],
            ds,
            gamma,
            theta,
            c_x,
            c_z,
            y_lo[i],
            y_hi[i],
            model.cars[i] if plain else car_params(model, k, i, bool(override and override[i])),
            MATHX,
            k2es_follows=follows[i],
            walls=model.walls,
        )
        outcomes.append(o)
        cars.append(o.x)
    hit = collisions(model, cars, state.active)
    E_f_end = tuple(x.E_f for x in cars)
    E_K2ES_end = tuple(x.E_K2ES for x in cars)
    node, lap, line, finished, wrap = lap_end(model, k + 1, state.lap, MATHX)
    if wrap:
        cars = [x._replace(E_f=0.0, E_K2ES=0.0) for x in cars]
    reports: list[CarReport | None] = []
    active = []
    for i, o in enumerate(outcomes):
        if o is None:
            reports.append(None)
            active.append(False)
            continue
        c_x, c_z = wake_now[i]
        reports.append(
            CarReport(
                o.u,
                {name: v for name, v in o.violations.items() if v > 0.0},
                o.infeasible,
                o.dt,
                c_x,
                c_z,
                o.off_track,
                o.wall,
                o.stalled,
                o.spun,
                hit[i],
            )
        )
        active.append(not (o.stalled or o.spun))
    new_state = RaceState(cars=tuple(cars), node=node, lap=lap, active=tuple(active))
    return new_state, RaceReport(tuple(reports), line, finished, E_f_end, E_K2ES_end)


def retire(state: RaceState, cars: Sequence[bool]) -> RaceState:
    """The race with the cars marked in ``cars`` no longer racing."""
    return state._replace(
        active=tuple(a and not c for a, c in zip(state.active, cars, strict=True))
    )
