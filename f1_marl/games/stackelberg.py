"""Stackelberg games by the KKT reformulation (paper problem 3 and appendix A).

The leader keeps its own constraints; every follower is replaced by its KKT conditions
(each follower taking the leader and the other followers as given), and the cost is
the sum of all lap times, so the followers' stationary points are minima (paper,
section 3). With one follower this is problem 3; with several it is the
single-leader-multi-follower game of appendix A. ``leader_bound`` adds the refined
Stackelberg constraint ``J_leader <= bound`` of algorithm 1 (see
:mod:`f1_marl.games.refine`). Solved by the shared sequence of
:mod:`f1_marl.games.strategy`.
"""

from __future__ import annotations

from collections.abc import Sequence

from f1_marl.games.game import GameNLP
from f1_marl.games.options import GameOptions
from f1_marl.games.response import Progress, ResponseSolvers
from f1_marl.games.strategy import solve_kkt_game
from f1_marl.ocp.solution import CarSolution, Solution
from f1_marl.scenario import Scenario
from f1_marl.validation import finite_number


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
    must vanish (a leader may gain by deviating if the followers did not react). A
    follower that can gain more than ``options.exploit_tol`` sits at a stationary point
    that is not its best response (the KKT conditions are only first-order): it takes
    that response, the other followers answer it, and the game is solved again from
    there with its cost, ``options.repairs`` times at most (Catalunya, B leading from
    ahead: the follower A was 21 ms from its best response, docs/case-studies.md).
    Raises :class:`~f1_marl.errors.SolverError` as :func:`~f1_marl.games.nash.solve_nash`.
    """
    options = options or GameOptions()
    scenario.car(leader)
    if leader_bound is not None:
        finite_number(leader_bound, "solve_stackelberg: leader_bound")
    followers = (
        tuple(followers)
        if followers is not None
        else tuple(n for n in scenario.car_names if n != leader)
    )
    return solve_kkt_game(
        "stackelberg",
        f"Stackelberg game (leader {leader})",
        scenario,
        leaders=(leader,),
        followers=followers,
        leader_bound=leader_bound,
        repairs=options.repairs,
        options=options,
        start=start,
        solvers=solvers,
        game=game,
        progress=progress,
        raise_on_failure=raise_on_failure,
        coarse_solve=solve_stackelberg,
        meta={"leader": leader},
    )
