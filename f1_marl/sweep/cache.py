"""Built game NLPs kept across the cases of one worker process, keyed by structure.

Building the stacked-KKT NLP is most of a game's build time (15-17 s of the 20 s on the
full Catalunya lap, docs/benchmarks.md), and it depends only on the problem's
structure: the mesh, every car's vehicle parameters, the switches, which cars lead and
the order of the cars' blocks (which follows their positions at the start). A car's
start (``t_init``, and ``v_init``, ``y_init``, ``phi_init`` of a fixed start) is an NLP
parameter that :class:`~f1_marl.games.game.GameNLP` reads from its ``scenario`` at
every solve, so cases that differ only in their start times and keep the cars' order
(the gaps of case study 2 of one sign) share one build: the cached NLP is handed out
as a shallow copy bound to the case's scenario. The battery's start and target
(``E_b0``, ``dE_b_target``) are NLP parameters too, read from the case's cars at every
solve, so the cases of an energy sweep share one build as well (its problems rebound
to the case's vehicle parameters, which the solutions carry). The single-car solvers
of the best responses are shared the same way (:attr:`SolverCache.cars`, keyed by
:func:`~f1_marl.ocp.car_solver.build_key`).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

from f1_marl.games.game import GameNLP, block_order
from f1_marl.games.response import ResponseSolvers
from f1_marl.ocp.car_solver import build_data, build_digest
from f1_marl.scenario import Scenario

# Fields of a car read from the scenario at solve time (not baked into the build).
START_FIELDS = ("t_init", "v_init", "y_init", "phi_init", "t_init_range", "y_init_range",
                "E_b0_range")


def structure_key(scenario: Scenario, leaders: Sequence[str], options: object) -> str:
    """What a game NLP's build depends on, hashed: the scenario without its cars'
    start fields and the vehicle fields that are parameter values
    (:func:`~f1_marl.ocp.car_solver.build_data`), the leaders, the order of the cars'
    blocks (:func:`~f1_marl.games.game.block_order`: it follows the start times) and the
    IPOPT options (``repr``)."""
    data = build_data(scenario)
    for car in data["cars"]:
        for key in START_FIELDS:
            car.pop(key, None)
    followers = [n for n in scenario.car_names if n not in leaders]
    order = list(block_order(scenario, leaders, followers))
    return build_digest(
        {"scenario": data, "leaders": list(leaders), "order": order, "options": repr(options)}
    )


@dataclass
class SolverCache:
    """Game NLPs built in this process, by :func:`structure_key`, and single-car
    solvers, by :func:`~f1_marl.ocp.car_solver.build_key`; counts the game NLPs' hits
    and the build time [s] that they did not spend."""

    games: dict[str, object] = field(default_factory=dict)
    cars: dict[str, object] = field(default_factory=dict)
    hits: int = 0
    misses: int = 0
    saved_build_s: float = 0.0

    def game_nlp(self, scenario: Scenario, leaders: Sequence[str], options: object):
        """A :class:`~f1_marl.games.game.GameNLP` of ``scenario`` with ``leaders``
        (primal) and the other cars as followers, built once per structure."""
        key = structure_key(scenario, leaders, options)
        built = self.games.get(key)
        if built is None:
            self.misses += 1
            built = GameNLP(scenario, leaders=tuple(leaders), options=options)
            self.games[key] = built
            return built
        self.hits += 1
        self.saved_build_s += built.build_s
        bound = copy.copy(built)
        bound.scenario = scenario
        bound.problems = {
            n: replace(pr, params=scenario.car(n).params) for n, pr in built.problems.items()
        }
        return bound

    def response_solvers(self, scenario: Scenario, options: object, progress, jobs: int):
        """A :class:`~f1_marl.games.response.ResponseSolvers` of ``scenario`` whose car
        solvers come from (and go into) :attr:`cars`."""
        return ResponseSolvers(scenario, options, progress, jobs, compiled=self.cars)
