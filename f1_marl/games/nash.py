"""Nash equilibria by the KKT reformulation (paper problem 5), with the solving strategy
that makes it converge on a full lap, and verification of every result.

Strategy (measured in docs/games.md):

1. start point: iterated best response from the solo laps (a few sweeps, every response
   from several starts), so each car's strategy is a best response to the others and
   carries its IPOPT multipliers, mapped into the KKT variables;
2. the stacked-KKT NLP (one build per scenario structure) solved with IPOPT's
   warm start at a small Scholtes relaxation: the start nearly satisfies
   complementarity already, and a large eps lets the summed objective drift to
   cooperative, non-equilibrium points (the car ahead gives up time for the car behind);
   each stage of ``eps_schedule`` is warm-started from the previous one;
3. verification (:mod:`f1_marl.games.verify`); a car whose best response beats its
   equilibrium lap by more than ``exploit_tol`` has that response put into the start
   point, and the KKT solve is repeated (``repairs`` times at most).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from f1_marl.games.game import GameNLP, game_solution, run_stages
from f1_marl.games.ibr import iterated_best_response
from f1_marl.games.response import THOROUGH_STARTS, Progress, ResponseSolvers
from f1_marl.games.verify import format_gains, verify_equilibrium
from f1_marl.ocp.solution import CarSolution, Solution
from f1_marl.ocp.solver import SolverError, SolverOptions
from f1_marl.scenario import Scenario


@dataclass
class GameOptions:
    """Settings of a KKT game solve (times in s)."""

    eps_schedule: Sequence[float] = (1e-6,)  # Scholtes relaxation per stage
    start_sweeps: int = 2  # IBR sweeps for the start point ...
    start_first: Sequence[str] = ("solo", "solo:+1.0", "solo:-1.0")  # ... first sweep from
    start_later: Sequence[str] = ("multipliers",)  # ... and later sweeps from these starts
    verify: bool = True  # compute every car's exploitability ...
    verify_starts: Sequence[str] = THOROUGH_STARTS  # ... from these
    restarts: int = 1  # extra primal restarts in every verification response
    exploit_tol: float = 1e-3  # repair the start when a car can gain more than this
    repairs: int = 2  # at most this many repaired re-solves
    # The outer NLP is a relaxed MPCC: its overall error stalls near 1e-9, so it stops at
    # 1e-8 (the constraint violation, which the replay needs small, stays at 1e-10).
    game_solver: SolverOptions = field(
        default_factory=lambda: SolverOptions(
            warm_start=True, mu_init=1e-6, max_iter=1000, tol=1e-8, acceptable_tol=1e-6
        )
    )
    car_solver: SolverOptions = field(default_factory=SolverOptions)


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


def solve_nash(
    scenario: Scenario,
    *,
    options: GameOptions | None = None,
    start: dict[str, CarSolution] | None = None,
    solvers: ResponseSolvers | None = None,
    game: GameNLP | None = None,
    progress: Progress | None = None,
    raise_on_failure: bool = True,
) -> Solution:
    """Nash equilibrium of all the scenario's cars (n >= 2) by stacked KKT conditions.

    Returns a Solution of kind ``nash`` whose ``meta`` holds the start point's IBR
    history, per-stage statistics and (with ``options.verify``) each car's
    exploitability. Raises :class:`~f1_marl.ocp.solver.SolverError` with IPOPT's status
    and the last iterate (``error.solution``) if the final stage does not converge.
    """
    options = options or GameOptions()
    if len(scenario.cars) < 2:
        raise ValueError("a Nash game needs at least two cars")
    t0 = time.perf_counter()
    solvers = solvers or ResponseSolvers(scenario, options.car_solver, progress)
    meta: dict = {}
    if start is None:
        start, meta["start"] = ibr_start(scenario, options, solvers)
    start_s = time.perf_counter() - t0
    if game is None:
        game = GameNLP(scenario, leaders=(), options=options.game_solver)
    attempts = []
    for attempt in range(options.repairs + 1):
        cars, stages, result = run_stages(game, start, options.eps_schedule, progress=progress)
        solution = game_solution("nash", scenario, game, cars, result, stages, meta)
        attempts.append({"stages": stages})
        if not result.success or not options.verify:
            break
        report, responses = verify_equilibrium(
            solution, solvers=solvers, starts=options.verify_starts, restarts=options.restarts
        )
        attempts[-1]["exploitability_s"] = solution.meta["exploitability_s"]
        if progress:
            progress("exploitability: " + format_gains(report))
        bad = [
            c
            for c, r in report.items()
            if r["exploitability_s"] is not None and r["exploitability_s"] > options.exploit_tol
        ]
        if not bad or attempt == options.repairs:
            break
        start = {**cars, **{c: responses[c] for c in bad}}
        if progress:
            progress(
                f"repair {attempt + 1}: restarting the KKT solve with the best responses of {bad}"
            )
    solution.meta["attempts"] = attempts
    solution.stats.update(
        build_s=game.build_s + solvers.build_s,
        start_s=start_s,
        total_s=time.perf_counter() - t0,
        iterations=sum(s["iterations"] for a in attempts for s in a["stages"]),
        solve_s=sum(s["solve_s"] for a in attempts for s in a["stages"]),
    )
    if raise_on_failure and not result.success:
        raise SolverError(
            f"Nash game: IPOPT did not converge (status {result.status}); the "
            "last iterate is kept in error.solution",
            result.status,
            result,
            solution,
        )
    return solution
