"""Where the solutions that replays play come from: the stored ``baselines/`` files
when the scenario is theirs, else solved once and cached in ``$F1_MARL_CACHE/equilibria``
(default ``~/.cache/f1_marl/equilibria``), keyed by what a solution depends on."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

from f1_marl.drivers.policies import baseline_names, load_baseline
from f1_marl.games.runner import baseline_name, run_game
from f1_marl.ocp.solution import Solution
from f1_marl.scenario import Scenario, scenario_to_dict

Progress = Callable[[str], None]


def replayed_solution(
    kind: str,
    arg: str,
    car: str,
    scenario: Scenario,
    *,
    progress: Progress | None = None,
    solve: bool = True,
) -> Solution | None:
    """The solution a replay spec plays: stored baseline, cached, or solved now (None
    instead of solving when ``solve`` is false)."""
    if arg:
        scenario.car(arg)  # the leader must be a car of the scenario
    stem = f"single_{car}" if kind == "single" else baseline_name(kind, arg)
    if kind != "single" and stem in baseline_names():
        stored = load_baseline(stem)
        if solution_key(stored.scenario) == solution_key(scenario):
            return stored
    cached = cache_dir() / solution_key(scenario) / f"{kind}_{arg or car}.npz"
    if cached.is_file():
        return Solution.load(cached)
    if not solve:
        return None
    say = progress or (lambda text: None)
    say(f"no stored {kind} solution for scenario {scenario.name!r}: solving it ({cached})")
    solution = _solve(kind, arg, car, scenario, progress)
    cached.parent.mkdir(parents=True, exist_ok=True)
    solution.save(cached)
    return solution


def _solve(
    kind: str, arg: str, car: str, scenario: Scenario, progress: Progress | None
) -> Solution:
    """Solve the game a replay spec plays (:func:`f1_marl.games.runner.run_game`;
    a solver failure raises): ``refined:CAR`` is the refined set with CAR leading."""
    if kind == "refined":
        result = run_game(
            "refined", scenario, progress=progress, leaders=(arg,), raise_on_failure=True
        )
        return next(p.solution for p in result.parts if p.leader == arg)
    return run_game(
        kind, scenario, car=car, leader=arg or None, progress=progress, raise_on_failure=True
    ).solution


def solution_key(scenario: Scenario) -> str:
    """A short hash of what a solution depends on: track, mesh, switches, cars'
    parameters and start (not the env's random start ranges, names or sources)."""
    d = scenario_to_dict(scenario)
    keep = {
        k: d[k] for k in ("track_name", "mesh_n", "mesh_refinement", "wake", "collision", "start")
    }
    keep["cars"] = [
        {k: c[k] for k in ("name", "params", "t_init", "y_init", "v_init", "phi_init")}
        for c in d["cars"]
    ]
    if d.get("straight_zones") is not None:  # only when set: older keys stay as they were
        keep["straight_zones"] = d["straight_zones"]
    return hashlib.sha1(json.dumps(keep, sort_keys=True).encode()).hexdigest()[:16]


def cache_dir() -> Path:
    """Folder of solved-and-cached equilibria."""
    explicit = os.environ.get("F1_MARL_CACHE")
    if explicit:
        return Path(explicit).expanduser() / "equilibria"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "f1_marl" / "equilibria"
