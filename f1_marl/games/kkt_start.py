"""The start point of a KKT game: sweeps of iterated best response, from the solo laps
(:func:`ibr_start`) or from given laps (:func:`start_from_laps`)."""

from __future__ import annotations

from dataclasses import replace

from f1_marl.games.ibr import iterated_best_response
from f1_marl.games.options import GameOptions
from f1_marl.games.response import ResponseSolvers
from f1_marl.ocp.solution import CarSolution
from f1_marl.scenario import Scenario


def ibr_start(
    scenario: Scenario, options: GameOptions, solvers: ResponseSolvers
) -> tuple[dict[str, CarSolution], dict]:
    """The KKT games' start point: ``options.start_sweeps`` sweeps of iterated best
    response from the solo laps. Returns the cars and a record of the sweeps."""
    ibr = iterated_best_response(
        scenario,
        max_sweeps=options.start_sweeps,
        solvers=solvers,
        first_starts=options.start_first,
        starts=options.start_later,
        restarts=0,
    )
    return ibr.cars, {"ibr_status": ibr.status, "history": ibr.meta["history"]}


def start_from_laps(
    scenario: Scenario,
    cars: dict[str, CarSolution],
    options: GameOptions,
    solvers: ResponseSolvers,
) -> tuple[dict[str, CarSolution], dict]:
    """A KKT start from given laps (another case's or another mesh's equilibrium):
    ``cars`` with ``scenario``'s vehicle parameters, answered by ``options.start_sweeps``
    sweeps of best responses in ``scenario`` (warm starts from those laps: their
    multipliers where they fit, else their primal values). Returns the cars and a
    record of the sweeps."""
    missing = sorted(set(scenario.car_names) - set(cars))
    if missing:
        raise ValueError(f"start laps: no lap of car(s) {missing}")
    laps = {n: replace(cars[n], params=scenario.car(n).params) for n in scenario.car_names}
    ibr = iterated_best_response(
        scenario,
        start=laps,
        max_sweeps=options.start_sweeps,
        solvers=solvers,
        starts=("multipliers", "primal"),
        restarts=0,
    )
    return ibr.cars, {"ibr_status": ibr.status, "history": ibr.meta["history"]}
