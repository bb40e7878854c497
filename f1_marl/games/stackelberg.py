"""Stackelberg games by the KKT reformulation (paper problem 3 and appendix A).

The leader keeps its own constraints; every follower is replaced by its KKT conditions
(each follower taking the leader and the other followers as given), and the cost is
the sum of all lap times, so the followers' stationary points are minima (paper,
section 3). With one follower this is problem 3; with several it is the
single-leader-multi-follower game of appendix A. ``leader_bound`` adds the refined
Stackelberg constraint ``J_leader <= bound`` of algorithm 1 (see
:mod:`f1_marl.games.refine`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from f1_marl.games.game import GameNLP, game_solution, run_stages
from f1_marl.games.nash import GameOptions, ibr_start
from f1_marl.games.response import Progress, ResponseSolvers
from f1_marl.games.verify import format_gains, verify_equilibrium
from f1_marl.ocp.solution import CarSolution, Solution
from f1_marl.ocp.solver import SolverError
from f1_marl.scenario import Scenario


def solve_stackelberg(
    scenario: Scenario,
    leader: str,
    *,
    followers: Sequence[str] | None = None,
    leader_bound: float | None = None,
    options: GameOptions | None = None,
    start: dict[str, CarSolution] | None = None,
    solvers: ResponseSolvers | None = None,
    game: GameNLP | None = None,
    progress: Progress | None = None,
    raise_on_failure: bool = True,
) -> Solution:
    """Stackelberg game with ``leader`` and the other cars (default) as followers.

    ``start``: car solutions with follower multipliers (default: an IBR start point, as
    for Nash); a Nash solution is the natural start of a refined game.
    ``leader_bound`` [s]: upper bound on the leader's lap time (algorithm 1).
    Verification reports every car's best-response improvement; only the followers'
    must vanish (a leader may gain by deviating if the followers did not react).
    """
    options = options or GameOptions()
    scenario.car(leader)
    followers = (
        tuple(followers)
        if followers is not None
        else tuple(n for n in scenario.car_names if n != leader)
    )
    t0 = time.perf_counter()
    solvers = solvers or ResponseSolvers(scenario, options.car_solver, progress)
    meta: dict = {"leader": leader}
    if start is None:
        start, meta["start"] = ibr_start(scenario, options, solvers)
    start_s = time.perf_counter() - t0
    if game is None:
        game = GameNLP(
            scenario,
            leaders=(leader,),
            followers=followers,
            leader_bound=leader_bound is not None,
            options=options.game_solver,
        )
    bound = np.inf if leader_bound is None else float(leader_bound)
    cars, stages, result = run_stages(
        game, start, options.eps_schedule, leader_bound=bound, progress=progress
    )
    solution = game_solution("stackelberg", scenario, game, cars, result, stages, meta)
    if leader_bound is not None:
        solution.meta["leader_bound_s"] = bound
    if result.success and options.verify:
        report, _ = verify_equilibrium(
            solution, solvers=solvers, starts=options.verify_starts, restarts=options.restarts
        )
        for car, entry in report.items():
            entry["must_vanish"] = car in followers
        if progress:
            progress("best-response gains: " + format_gains(report))
    solution.stats.update(
        build_s=game.build_s + solvers.build_s,
        start_s=start_s,
        total_s=time.perf_counter() - t0,
        iterations=sum(s["iterations"] for s in stages),
        solve_s=sum(s["solve_s"] for s in stages),
    )
    if raise_on_failure and not result.success:
        raise SolverError(
            f"Stackelberg game (leader {leader}): IPOPT did not converge (status "
            f"{result.status}); the last iterate is kept in error.solution",
            result.status,
            result,
            solution,
        )
    return solution
