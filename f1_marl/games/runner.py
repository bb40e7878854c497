"""One way to run a game end to end: solve it by name, verify it, name its files.

:func:`run_game` is what ``f1-marl solve``, the sweep's cases and the drivers that
play an equilibrium (``drivers/specs.py``) call: it solves the game through the games
registry (:mod:`f1_marl.games.registry`), runs the IBR game's verification (the KKT
games verify themselves), and returns a :class:`GameResult`: the game's solution(s),
each with its file label, and the refined set's taxonomy. The file labels of a
refined set's games have one owner here (:func:`part_name`, :func:`baseline_name`);
the callers only join them to their own stems.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from f1_marl.games.options import GameOptions
from f1_marl.games.registry import solve_game
from f1_marl.games.response import ResponseSolvers
from f1_marl.games.taxonomy import Classification
from f1_marl.games.verify import judge_verification, verify_equilibrium
from f1_marl.ocp.solution import Solution
from f1_marl.ocp.solver import SolverOptions
from f1_marl.scenario import Scenario

Progress = Callable[[str], None]


def part_name(kind: str, leader: str | None) -> str:
    """The name of one game of a refined set in its file names: ``nash``,
    ``stackelberg_A`` (``f1-marl solve refined``: ``<stem>_<name>.npz``; a sweep case:
    ``<case>.<name>.npz``)."""
    return kind + (f"_{leader}" if leader else "")


def baseline_name(kind: str, leader: str | None) -> str:
    """The stored baseline's file stem of a game (``baselines/``): ``nash`` or
    ``stackelberg_<leader>_leads`` (the refined set's Stackelberg games)."""
    return "nash" if kind == "nash" else f"stackelberg_{leader}_leads"


@dataclass(frozen=True)
class GamePart:
    """One solved game of a run: its kind, leader (Stackelberg) and solution;
    ``name`` is :func:`part_name` for the games of a refined set, None for a run of
    one game (whose files take the caller's stem alone)."""

    kind: str
    leader: str | None
    solution: Solution
    name: str | None = None

    def label(self, sep: str) -> str:
        """The file label after the caller's stem: ``""`` for one game, else ``sep``
        and the part's name (``"_"`` in the CLI, ``"."`` in a sweep)."""
        return "" if self.name is None else f"{sep}{self.name}"


@dataclass
class GameResult:
    """What :func:`run_game` returns: the game's parts (one, or a refined set's games,
    Nash first) and, for a refined set of two cars, its classification."""

    kind: str
    parts: list[GamePart]
    classification: Classification | None = None

    @property
    def solution(self) -> Solution:
        """The (first) game's solution."""
        return self.parts[0].solution

    def taxonomy(self) -> dict[str, Any] | None:
        """The refined set's classification as a record (``case``, ``equilibrium``,
        ``explanation``); None when there is none."""
        c = self.classification
        if c is None:
            return None
        return {"case": c.case, "equilibrium": c.equilibrium, "explanation": c.explanation}


def run_game(
    kind: str,
    scenario: Scenario,
    *,
    options: GameOptions | None = None,
    car_options: SolverOptions | None = None,
    car: str | None = None,
    leader: str | None = None,
    solvers: ResponseSolvers | None = None,
    progress: Progress | None = None,
    verify: bool = True,
    judge: bool = True,
    raise_on_failure: bool = False,
    **solve_kwargs: Any,
) -> GameResult:
    """Solve the game ``kind`` on ``scenario`` (the registry's name).

    ``single``: ``car`` (default the first) alone with ``car_options``. ``ibr``: from
    the solo laps with ``solvers``, then (``verify``) every car's best response
    (one restart) and, with ``judge``, the verdict within ``options.exploit_tol`` [s]
    stored in the solution (the sweep judges in its record instead). ``nash``,
    ``stackelberg`` (``leader``, default the first car) and ``refined``: with
    ``options``; they verify themselves. ``raise_on_failure``: raise a solver error
    instead of returning the failed solution. ``solve_kwargs`` go to the solver
    (a sweep's reused NLP and start, a refined set's ``leaders``). None of the
    options is changed or defaulted here: every caller passes what it did before.
    """
    if kind == "single":
        chosen = scenario.car_or_first(car)
        kwargs = dict(solve_kwargs)
        if car_options is not None:
            kwargs["options"] = car_options
        if not raise_on_failure:
            kwargs["raise_on_failure"] = False
        solution = solve_game("single", scenario, car=chosen, **kwargs)
        return GameResult(kind, [GamePart(kind, None, solution)])
    if kind == "ibr":
        kwargs = dict(solve_kwargs)
        if solvers is not None:
            kwargs["solvers"] = solvers
        solution = solve_game("ibr", scenario, progress=progress, **kwargs)
        if verify:
            verify_equilibrium(solution, restarts=1, solvers=solvers)
            if judge:
                judge_verification(solution, (options or GameOptions()).exploit_tol)
        return GameResult(kind, [GamePart(kind, None, solution)])
    kwargs = dict(solve_kwargs, progress=progress)
    if options is not None:
        kwargs["options"] = options
    if solvers is not None:
        kwargs["solvers"] = solvers
    if not raise_on_failure:
        kwargs["raise_on_failure"] = False
    if kind == "refined":
        refined = solve_game("refined", scenario, **kwargs)
        parts = [GamePart(k, ld, sol, part_name(k, ld)) for k, ld, sol in refined.games()]
        return GameResult(kind, parts, refined.classification)
    if kind == "stackelberg":
        kwargs["leader"] = leader
    solution = solve_game(kind, scenario, **kwargs)
    chosen_leader = solution.meta.get("leader") if kind == "stackelberg" else None
    return GameResult(kind, [GamePart(kind, chosen_leader, solution)])
