"""f1_marl: multi-agent Formula 1 racing with coupled wake physics.

Public API (short on purpose):

* :func:`load_track` - a circuit by name or path (built-in, ``F1_MARL_TRACKS``, cache);
* :func:`load_vehicle` - vehicle parameters from a preset with overrides;
* :func:`load_scenario` - a race set-up (``envs/*.toml``);
* :func:`parallel_env`, :func:`env` - the PettingZoo environments (parallel, AEC);
* :func:`solve` - a single-car problem or a game of a scenario (``f1_marl.games``).
"""

from typing import Any

from f1_marl.errors import (
    F1MarlError,
    InvalidParameterError,
    ScenarioError,
    SolverError,
    TrackFormatError,
    TrackNotFoundError,
)
from f1_marl.scenario import Scenario, load_scenario
from f1_marl.vehicle import VehicleParams, load_vehicle

__version__ = "0.1.0"


def solve(game: str = "nash", scenario: str | Scenario = "default", **kwargs: Any) -> Any:
    """Solve ``game`` on ``scenario`` (a name, path or Scenario): ``single`` (first car,
    or ``car=``), ``nash``, ``stackelberg`` (``leader=``, default the first car),
    ``refined`` (a RefinedSet), ``ibr``; ``kwargs`` go to the solver function (the
    registry :data:`f1_marl.games.registry.GAMES`)."""
    # deferred: CasADi (the games); `import f1_marl` stays light
    from f1_marl.games.registry import solve_game

    scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    return solve_game(game, scenario, **kwargs)


def __getattr__(name: str):
    # Lazy imports keep `import f1_marl` light (no pettingzoo, no plotting).
    if name in ("load_track", "Track", "Mesh"):
        from f1_marl import track

        return getattr(track, name)
    if name in ("parallel_env", "env"):
        import importlib

        module = importlib.import_module("f1_marl.env")  # callable: f1_marl.env(...) is AEC
        return module if name == "env" else module.parallel_env
    raise AttributeError(f"module 'f1_marl' has no attribute {name!r}")


__all__ = [
    "F1MarlError",
    "InvalidParameterError",
    "ScenarioError",
    "SolverError",
    "TrackFormatError",
    "TrackNotFoundError",
    "Scenario",
    "load_scenario",
    "VehicleParams",
    "load_vehicle",
    "load_track",
    "Track",
    "Mesh",
    "parallel_env",
    "env",
    "solve",
]
