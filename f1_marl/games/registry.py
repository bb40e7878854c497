"""The games that :func:`f1_marl.solve` and ``f1-marl solve`` know, by name.

Each entry imports its solver on first use, so that listing the games (the CLI's
argument parser) loads no CasADi.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from f1_marl.scenario import Scenario


@dataclass(frozen=True)
class Game:
    """One solvable game: its name, a one-line summary and its solver
    ``solve(scenario, **kwargs)``."""

    name: str
    summary: str
    solve: Callable[..., Any]


def _single(scenario: Scenario, **kwargs: Any) -> Any:
    from f1_marl.games.single import solve_single  # deferred: CasADi

    return solve_single(scenario, **kwargs)


def _nash(scenario: Scenario, **kwargs: Any) -> Any:
    from f1_marl.games.nash import solve_nash  # deferred: CasADi

    return solve_nash(scenario, **kwargs)


def _stackelberg(scenario: Scenario, leader: str | None = None, **kwargs: Any) -> Any:
    from f1_marl.games.stackelberg import solve_stackelberg  # deferred: CasADi

    return solve_stackelberg(scenario, scenario.car_or_first(leader), **kwargs)


def _refined(scenario: Scenario, **kwargs: Any) -> Any:
    from f1_marl.games.refine import solve_refined  # deferred: CasADi

    return solve_refined(scenario, **kwargs)


def _ibr(scenario: Scenario, **kwargs: Any) -> Any:
    from f1_marl.games.ibr import iterated_best_response  # deferred: CasADi

    return iterated_best_response(scenario, **kwargs)


GAMES: dict[str, Game] = {
    game.name: game
    for game in (
        Game("single", "one car's minimum lap time alone (car=, default the first)", _single),
        Game("nash", "Nash equilibrium of every car (stacked KKT), verified", _nash),
        Game(
            "stackelberg",
            "Stackelberg game, leader= (default the first car), the others follow",
            _stackelberg,
        ),
        Game(
            "refined", "Nash and one refined Stackelberg game per leader (a RefinedSet)", _refined
        ),
        Game("ibr", "iterated best response from the solo laps", _ibr),
    )
}


def game_names() -> tuple[str, ...]:
    """Names of the known games, in the order of the registry."""
    return tuple(GAMES)


def solve_game(name: str, scenario: Scenario, **kwargs: Any) -> Any:
    """Solve the game ``name`` on ``scenario``; ``kwargs`` go to its solver function
    (ValueError listing the known games if ``name`` is not one)."""
    if name not in GAMES:
        raise ValueError(f"unknown game {name!r}; known: {game_names()}")
    return GAMES[name].solve(scenario, **kwargs)
