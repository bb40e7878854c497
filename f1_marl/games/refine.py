"""Refined Stackelberg solutions (paper algorithm 1) and their taxonomy (appendix B).

Solve Nash first; then, for each car as leader, the Stackelberg game with the leader's
lap time bounded by its Nash lap time, started from the Nash solution (whose follower
multipliers are already those of a KKT point). A leader can always do at least as well
as in Nash, so the bound only excludes the worse local solutions a plain Stackelberg
solve can land on (its summed objective trades the leader's time for the follower's).
Result: the solution set {NG, SG(A,B), SG(B,A)} and, for two cars, its classification.

Where a leader's bounded game does not converge, warm started or in the cold retry of
:func:`f1_marl.games.game.run_stages` (on a CPU without AVX-512 the default scenario's
leader-A game at N = 60 needed that retry: docs/games.md), the Nash solution is that
leader's refined result, labelled ``status = NASH_KEPT`` and ``converged =
False``, with the failed solve's status and laps in ``meta["refined_fallback"]``: the
Nash strategies meet the bound (the leader's lap is its Nash lap and the followers
answer it with their Nash strategies), so algorithm 1's guarantee holds, but no better
Stackelberg point was found.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from f1_marl.games.nash import solve_nash
from f1_marl.games.options import GameOptions
from f1_marl.games.response import Progress, ResponseSolvers
from f1_marl.games.stackelberg import solve_stackelberg
from f1_marl.games.taxonomy import Classification, GameCosts, classify
from f1_marl.ocp.solution import Solution
from f1_marl.scenario import Scenario

#: the status of a leader's refined result that is the Nash solution (its game failed)
NASH_KEPT = "nash_kept"


def nash_kept(nash: Solution, leader: str, failed: Solution) -> Solution:
    """The Nash solution as ``leader``'s refined Stackelberg result when that game's
    solve ``failed``: kind stackelberg, status NASH_KEPT, not converged, the failed
    solve's status and lap times [s] in ``meta["refined_fallback"]``."""
    meta = dict(nash.meta)
    meta.update(
        leader=leader,
        leader_bound_s=nash.lap_times()[leader],
        refined_fallback={"status": failed.status, "lap_time_s": failed.lap_times()},
    )
    return replace(nash, kind="stackelberg", status=NASH_KEPT, converged=False, meta=meta)


@dataclass
class RefinedSet:
    """The solution set of algorithm 1: Nash and one refined Stackelberg game per leader."""

    nash: Solution
    stackelberg: dict[str, Solution]  # leader name -> SG(leader, others)
    classification: Classification | None  # two cars only

    def games(self) -> list[tuple[str, str | None, Solution]]:
        """(game kind, leader, solution) for every game of the set, Nash first."""
        return [("nash", None, self.nash)] + [
            ("stackelberg", leader, sol) for leader, sol in self.stackelberg.items()
        ]


def solve_refined(
    scenario: Scenario,
    *,
    leaders: tuple[str, ...] | None = None,
    options: GameOptions | None = None,
    nash: Solution | None = None,
    progress: Progress | None = None,
    raise_on_failure: bool = True,
) -> RefinedSet:
    """Algorithm 1 on ``scenario``: Nash, then each Stackelberg game (default: every car
    leads once) with ``J_leader <= J_leader_Nash``; a leader whose game does not
    converge gets the Nash solution (:func:`nash_kept`). ``raise_on_failure`` applies
    to the Nash solve."""
    options = options or GameOptions()
    solvers = ResponseSolvers(scenario, options.car_solver, progress, options.jobs)
    if nash is None:
        nash = solve_nash(
            scenario,
            options=options,
            solvers=solvers,
            progress=progress,
            raise_on_failure=raise_on_failure,
        )
    nash_laps = nash.lap_times()
    out = {}
    for leader in leaders or scenario.car_names:
        if progress:
            progress(
                f"refined Stackelberg, leader {leader}: J_{leader} <= "
                f"{nash_laps[leader]:.4f} s (its Nash lap)"
            )
        sg = solve_stackelberg(
            scenario,
            leader,
            leader_bound=nash_laps[leader],
            options=options,
            start=nash.cars,
            solvers=solvers,
            progress=progress,
            raise_on_failure=False,
        )
        if not sg.converged:
            if progress:
                progress(
                    f"refined Stackelberg, leader {leader}: {sg.status}; the Nash solution "
                    "is kept as its result (it meets the bound; no better point found)"
                )
            sg = nash_kept(nash, leader, sg)
        out[leader] = sg
    classification = None
    names = scenario.car_names
    if len(names) == 2 and set(out) == set(names):
        a, b = names
        classification = classify(
            GameCosts(
                nash=(nash_laps[a], nash_laps[b]),
                a_leads=(out[a].lap_times()[a], out[a].lap_times()[b]),
                b_leads=(out[b].lap_times()[a], out[b].lap_times()[b]),
            )
        )
    return RefinedSet(nash=nash, stackelberg=out, classification=classification)
