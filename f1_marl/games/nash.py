"""Nash equilibria by the KKT reformulation (paper problem 5): every car a follower
(its KKT block), no leader, solved and verified by the shared sequence of
:mod:`f1_marl.games.strategy`.

Why that sequence converges on a full lap (measured in docs/games.md): the IBR start
nearly satisfies complementarity already, so the stacked-KKT NLP is solved with IPOPT's
warm start at a small Scholtes relaxation; a large eps lets the summed objective drift
to cooperative, non-equilibrium points (the car ahead gives up time for the car behind).
"""

from __future__ import annotations

from f1_marl.games.game import GameNLP
from f1_marl.games.kkt_start import ibr_start
from f1_marl.games.options import GameOptions
from f1_marl.games.response import Progress, ResponseSolvers
from f1_marl.games.strategy import solve_kkt_game
from f1_marl.ocp.solution import CarSolution, Solution
from f1_marl.scenario import Scenario

__all__ = ["GameOptions", "ibr_start", "solve_nash"]  # the first two re-exported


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
    exploitability; a car that can gain more than ``options.exploit_tol`` has its best
    response put into the start and the solve repeated (``options.repairs`` times).
    Raises :class:`~f1_marl.errors.SolverError` with IPOPT's status and the last
    iterate (``error.solution``) if the final stage does not converge.
    """
    options = options or GameOptions()
    if len(scenario.cars) < 2:
        raise ValueError("a Nash game needs at least two cars")
    return solve_kkt_game(
        "nash",
        "Nash game",
        scenario,
        repairs=options.repairs,
        options=options,
        start=start,
        solvers=solvers,
        game=game,
        progress=progress,
        raise_on_failure=raise_on_failure,
        coarse_solve=solve_nash,
        meta={},
    )
