"""Iterated best response: the classical alternative to the KKT games.

Each sweep replaces every car's strategy by its best response to the others (fixed),
in order of position (the car ahead first), until no car's lap changes by more than
``tol`` in a sweep: a fixed point, i.e. a Nash equilibrium up to the local search of
each response (:mod:`f1_marl.games.response`). The solvers are compiled once for the
whole run. One sweep from the solo laps is also the KKT games' start point: every
response carries its IPOPT multipliers in the layout the KKT blocks use.
"""

from __future__ import annotations

from collections.abc import Sequence

from f1_marl.games.response import Progress, ResponseSolvers, parse_start
from f1_marl.ocp.solution import CarSolution, Solution
from f1_marl.ocp.solver import SolverOptions
from f1_marl.scenario import Scenario
from f1_marl.validation import finite_number, names, whole_number


def position_order(scenario: Scenario) -> list[str]:
    """Cars ordered by start time (the car ahead, smallest t_init, first)."""
    return [c.name for c in sorted(scenario.cars, key=lambda c: c.t_init)]


def best_response_sweep(
    solvers: ResponseSolvers,
    current: dict[str, CarSolution],
    *,
    sweep: int = 1,
    starts: Sequence[str] = ("multipliers", "primal"),
    restarts: int = 1,
    history: list[dict] | None = None,
) -> tuple[dict[str, CarSolution], float, bool]:
    """One sweep of best responses in position order. Returns the new strategies, the
    largest lap-time change [s] and whether every response converged."""
    current = dict(current)
    worst, all_ok = 0.0, True
    for car in position_order(solvers.scenario):
        sol, res, attempts = solvers.respond(car, current, starts=starts, restarts=restarts)
        if sol is None:
            all_ok = False
            if history is not None:
                history.append(
                    {
                        "sweep": sweep,
                        "car": car,
                        "converged": False,
                        "attempts": [a.as_dict() for a in attempts],
                    }
                )
            continue
        change = sol.lap_time - current[car].lap_time
        worst = max(worst, abs(change))
        if history is not None:
            history.append(
                {
                    "sweep": sweep,
                    "car": car,
                    "lap_time_s": sol.lap_time,
                    "change_s": change,
                    "converged": True,
                    "attempts": [a.as_dict() for a in attempts],
                }
            )
        solvers.say(
            f"sweep {sweep} {car}: lap {sol.lap_time:.4f} s (change {change * 1e3:+.2f} ms)"
        )
        current[car] = sol
    return current, worst, all_ok


def iterated_best_response(
    scenario: Scenario,
    *,
    max_sweeps: int = 10,
    tol: float = 1e-4,
    start: dict[str, CarSolution] | None = None,
    solvers: ResponseSolvers | None = None,
    options: SolverOptions | None = None,
    progress: Progress | None = None,
    first_starts: Sequence[str] = ("solo", "solo:+1.0", "solo:-1.0"),
    starts: Sequence[str] = ("multipliers", "primal"),
    restarts: int = 1,
) -> Solution:
    """Iterated best response from ``start`` (default: every car's solo lap).

    Converged (status ``fixed_point``) when a sweep after the first changes no lap time
    by more than ``tol`` [s] and every response converged. Each response is the best
    over its starts (``first_starts`` in the first sweep from the solo laps,
    ``starts`` otherwise) and
    ``restarts`` (:meth:`ResponseSolvers.respond`).
    ``meta["history"]`` holds one row per response (sweep, car, lap, change, attempts).
    """
    whole_number(max_sweeps, "iterated_best_response: max_sweeps", minimum=1)
    finite_number(tol, "iterated_best_response: tol", minimum=0.0)
    whole_number(restarts, "iterated_best_response: restarts", minimum=0)
    for kind in (
        *names(first_starts, "iterated_best_response: first_starts"),
        *names(starts, "iterated_best_response: starts"),
    ):
        parse_start(kind)
    solvers = solvers or ResponseSolvers(scenario, options or SolverOptions(), progress)
    current = dict(start) if start is not None else {n: solvers.solo(n) for n in scenario.car_names}
    history: list[dict] = []
    converged, status = False, "max_sweeps"
    for sweep in range(1, max_sweeps + 1):
        current, worst, all_ok = best_response_sweep(
            solvers,
            current,
            sweep=sweep,
            starts=first_starts if sweep == 1 and start is None else starts,
            restarts=restarts,
            history=history,
        )
        if not all_ok:
            status = "response_failed"
        elif sweep > 1 and worst <= tol:
            converged, status = True, "fixed_point"
            break
    return Solution(
        kind="ibr",
        scenario=scenario,
        s=scenario.mesh().s,
        cars=current,
        converged=converged,
        status=status,
        stats={
            "sweeps": sweep,
            "build_s": solvers.build_s,
            "iterations": sum(a["iterations"] for h in history for a in h["attempts"]),
        },
        meta={"history": history, "tol_s": tol},
    )
