"""Single-car games: a car's minimum lap time alone, and its best response to fixed
other cars (the building block of IBR and of equilibrium verification)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from f1_marl.ocp.car_solver import CarSolver, OtherTrajectories, StartPoint, resolve_start
from f1_marl.ocp.solution import CarSolution, Solution
from f1_marl.ocp.solver import SolverOptions, raise_if_failed
from f1_marl.scenario import Scenario, load_scenario


def _stats(solver: CarSolver, result) -> dict:
    return {
        "status": result.status,
        "iterations": result.iterations,
        "solve_s": result.solve_s,
        "build_s": solver.build_s,
        "n_var": solver.nlp.n_var,
        "n_con": solver.nlp.n_con,
        "ipopt": result.stats,
    }


def solve_single(
    scenario: Scenario | str | None = None,
    car: str | None = None,
    *,
    guess: Solution | CarSolution | None = None,
    options: SolverOptions | None = None,
    solver: CarSolver | None = None,
    raise_on_failure: bool = True,
) -> Solution:
    """Minimum lap time of one car alone (default: the scenario's first car).

    ``guess`` warm-starts IPOPT from a previous solution (with its multipliers, when
    they fit this problem). Raises :class:`~f1_marl.ocp.solver.SolverError` with IPOPT's
    status and the last iterate (``error.solution``) unless ``raise_on_failure=False``.
    """
    scenario = (
        load_scenario(scenario or "default") if not isinstance(scenario, Scenario) else scenario
    )
    # a common start's speed is the whole race's: kept when the car is taken alone
    scenario = resolve_start(scenario)
    car = scenario.car_or_first(car)
    solver = solver or CarSolver(scenario, car, options=options)
    car_sol, result = solver.solve(start=_start(solver, guess, car))
    solution = Solution(
        kind="single",
        scenario=scenario.replace(cars=(scenario.car(car),)),
        s=solver.mesh.s,
        cars={car: car_sol},
        converged=result.success,
        status=result.status,
        stats=_stats(solver, result),
    )
    if raise_on_failure:
        raise_if_failed(result, f"single-car solve of {car!r} on {scenario.track_name!r}", solution)
    return solution


def best_response(
    scenario: Scenario,
    car: str,
    fixed: Solution | OtherTrajectories,
    *,
    guess: Solution | CarSolution | None = None,
    with_multipliers: bool = True,
    options: SolverOptions | None = None,
    solver: CarSolver | None = None,
    raise_on_failure: bool = True,
) -> Solution:
    """Best lap of ``car`` with every other car fixed on its trajectory in ``fixed``
    (wake and collision act on ``car`` alone). The returned solution holds ``car``'s new
    trajectory and the fixed cars unchanged (when ``fixed`` is a Solution)."""
    others = [c.name for c in scenario.cars if c.name != car]
    trajectories = _trajectories(fixed, others)
    solver = solver or CarSolver(scenario, car, others=others, options=options)
    start = _start(solver, guess, car, with_multipliers)
    car_sol, result = solver.solve(others=trajectories, start=start)
    cars = {car: car_sol}
    if isinstance(fixed, Solution):
        cars.update({name: fixed.cars[name] for name in others})
    solution = Solution(
        kind="best_response",
        scenario=scenario,
        s=solver.mesh.s,
        cars=cars,
        converged=result.success,
        status=result.status,
        stats=_stats(solver, result),
        meta={"responder": car},
    )
    if raise_on_failure:
        raise_if_failed(result, f"best response of {car!r}", solution)
    return solution


def _trajectories(fixed: Solution | OtherTrajectories, names: list[str]) -> dict:
    if isinstance(fixed, Solution):
        missing = [n for n in names if n not in fixed.cars]
        if missing:
            raise ValueError(f"the fixed solution has no trajectory for car(s) {missing}")
        return {
            n: tuple(fixed.cars[n].state(k) for k in ("t", "y", "v")) for n in names
        }
    if not isinstance(fixed, Mapping):
        raise TypeError("fixed must be a Solution or a mapping name -> (t, y[, v])")
    return {n: tuple(np.asarray(a) for a in fixed[n]) for n in names}


def _start(solver: CarSolver, guess, car: str, with_multipliers: bool = True) -> StartPoint | None:
    if guess is None:
        return None
    car_sol = guess.cars[car] if isinstance(guess, Solution) else guess
    return solver.start_from(car_sol, with_multipliers)
