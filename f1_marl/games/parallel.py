"""Best responses' independent starts solved in parallel processes.

The starts of one best response (:meth:`ResponseSolvers.respond`), and those of several
cars' independent responses (:meth:`ResponseSolvers.respond_each`, a verification), are
independent NLP solves of compiled problems: they run in ``jobs`` forked processes, which
inherit the compiled solvers and solo laps (built in the parent first, so no process
builds anything), and the parent picks the best exactly as the serial loop does (the
first start wins a tie; the restarts follow, from the best, one after another). The
result is the serial one, bit for bit: each solve is deterministic and gets the same
start point. Where no process can be forked the serial loop runs. While the workers
solve, the parent runs the solvers' deferred work (:meth:`ResponseSolvers.defer`).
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

#: What the forked workers read: (solvers, current), set just before the fork.
_TASK: tuple | None = None


def _solve_one(run: tuple[str, str]) -> tuple[CarSolution | None, NlpResult | None, list[Attempt]]:
    solvers, current = _TASK
    car, start = run
    return solvers.respond_here(car, current, [start], 0, 0.0)  # one start: no fallback here


def fork_available() -> bool:
    """Whether worker processes can be forked here (they inherit the compiled solvers):
    a platform with ``fork``, and not inside a daemonic worker (e.g. a sweep's case
    pool), which may not have children."""
    return (
        "fork" in multiprocessing.get_all_start_methods()
        and not multiprocessing.current_process().daemon
    )


def respond_each_in_parallel(
    solvers: ResponseSolvers,
    cars: Sequence[str],
    current: dict[str, CarSolution],
    starts: Sequence[str],
    restarts: int,
    tol: float,
    jobs: int,
) -> dict[str, tuple[CarSolution | None, NlpResult | None, list[Attempt]]]:
    """The best responses of each of ``cars`` to the others of ``current`` (independent
    of one another, as in a verification), every start of every car in one pool of
    ``jobs`` processes; per car the result of :meth:`ResponseSolvers.respond_here`
    (the restarts follow in this process, car by car)."""
    global _TASK
    runs: list[tuple[str, str]] = []
    for car in cars:
        solver = solvers.solver(car)  # built here, inherited by the workers
        if any(parse_start(kind)[0] == "solo" for kind in starts):
            solvers.solo(car)
        mine = list(starts)
        if "multipliers" in mine and "primal" in mine:
            if solver.start_from(current[car]).lam_x is None:
                mine.remove("multipliers")  # no multipliers of this layout: primal covers it
        runs += [(car, kind) for kind in mine]
    _TASK = (solvers, current)
    try:
        context = multiprocessing.get_context("fork")
        with context.Pool(min(jobs, len(runs))) as pool:
            pending = pool.map_async(_solve_one, runs, chunksize=1)
            solvers.run_deferred()  # this process would only wait: its deferred work
            results = pending.get()
    finally:
        _TASK = None
    out = {}
    for car in cars:
        best: tuple[CarSolution, NlpResult] | None = None
        attempts: list[Attempt] = []
        for (who, _), (sol, res, tried) in zip(runs, results, strict=True):
            if who != car:
                continue
            attempts += tried
            if sol is not None and (best is None or sol.lap_time < best[0].lap_time):
                best = (sol, res)
        for i in range(restarts):
            if best is None:
                break
            before = best[0].lap_time
            sol, res, tried = solvers.respond_here(
                car, {**current, car: best[0]}, ["primal"], 0, 0.0
            )
            attempts += [replace(a, start=f"restart {i + 1}") for a in tried]
            if sol is not None and sol.lap_time < best[0].lap_time:
                best = (sol, res)
            if before - best[0].lap_time <= tol:
                break
        out[car] = (None, None, attempts) if best is None else (best[0], best[1], attempts)
    return out
