"""A best response's independent starts solved in parallel processes.

The starts of one best response (:meth:`ResponseSolvers.respond`) are independent
NLP solves of the same compiled problem: they run in ``jobs`` forked processes, which
inherit the compiled solvers and solo laps (built in the parent first, so no process
builds anything), and the parent picks the best exactly as the serial loop does (the
first start wins a tie; the restarts follow, from the best, one after another). The
result is the serial one, bit for bit: each solve is deterministic and gets the same
start point. Where no process can be forked the serial loop runs.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

from f1_marl.games.response import Attempt, parse_start
from f1_marl.ocp.solution import CarSolution
from f1_marl.ocp.solver import NlpResult

if TYPE_CHECKING:
    from f1_marl.games.response import ResponseSolvers

#: What the forked workers read: (solvers, car, current), set just before the fork.
_TASK: tuple | None = None


def _solve_one(start: str) -> tuple[CarSolution | None, NlpResult | None, list[Attempt]]:
    solvers, car, current = _TASK
    return solvers.respond_here(car, current, [start], 0, 0.0)  # one start: no fallback here


def fork_available() -> bool:
    """Whether worker processes can be forked here (they inherit the compiled solvers):
    a platform with ``fork``, and not inside a daemonic worker (e.g. a sweep's case
    pool), which may not have children."""
    return (
        "fork" in multiprocessing.get_all_start_methods()
        and not multiprocessing.current_process().daemon
    )


def respond_in_parallel(
    solvers: ResponseSolvers,
    car: str,
    current: dict[str, CarSolution],
    starts: Sequence[str],
    restarts: int,
    tol: float,
    jobs: int,
) -> tuple[CarSolution | None, NlpResult | None, list[Attempt]]:
    """:meth:`ResponseSolvers.respond` with its starts spread over ``jobs`` processes
    (same arguments and result; see the module docstring)."""
    global _TASK
    solver = solvers.solver(car)  # built here, inherited by the workers
    if any(parse_start(kind)[0] == "solo" for kind in starts):
        solvers.solo(car)
    runs = list(starts)
    if "multipliers" in runs and "primal" in runs:
        if solver.start_from(current[car]).lam_x is None:
            runs.remove("multipliers")  # no multipliers of this layout: primal covers it
    _TASK = (solvers, car, current)
    try:
        context = multiprocessing.get_context("fork")
        with context.Pool(min(jobs, len(runs))) as pool:
            results = pool.map(_solve_one, runs, chunksize=1)
    finally:
        _TASK = None
    best: tuple[CarSolution, NlpResult] | None = None
    attempts: list[Attempt] = []
    for sol, res, tried in results:
        attempts += tried
        if sol is not None and (best is None or sol.lap_time < best[0].lap_time):
            best = (sol, res)
    for i in range(restarts):
        if best is None:
            break
        before = best[0].lap_time
        sol, res, tried = solvers.respond_here(car, {**current, car: best[0]}, ["primal"], 0, 0.0)
        attempts += [replace(a, start=f"restart {i + 1}") for a in tried]
        if sol is not None and sol.lap_time < best[0].lap_time:
            best = (sol, res)
        if before - best[0].lap_time <= tol:
            break
    if best is None:
        return None, None, attempts
    return best[0], best[1], attempts
