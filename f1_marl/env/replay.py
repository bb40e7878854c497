"""Where the solver and the environment meet: every car of a
:class:`~f1_marl.ocp.solution.Solution` replayed in :class:`F1RacingEnv` (physical
actions, the solution's own start) and compared with the solver's states, the check
that the env and the NLP step the same model (:func:`replay_solution`)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from typing import Any

import numpy as np

from f1_marl.drivers.policies import ReplayPolicy, start_of
from f1_marl.env.parallel import F1RacingEnv
from f1_marl.errors import F1MarlError, SolutionFormatError
from f1_marl.ocp.solution import Solution
from f1_marl.physics import STATE_NAMES
from f1_marl.scenario import Scenario

#: Replay consistency thresholds of the tests (and of ``consistent`` in the result).
LAP_TIME_TOL_S = 1e-3
V_TOL = 1e-2


def replay_solution(
    solution: Solution, *, env_kwargs: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """Replay every car of ``solution`` in :class:`F1RacingEnv` and compare.

    The env runs the solution's scenario for one lap in physical action mode from the
    solution's node-0 state (t_init, v, y, phi, E_b0), with track limits and collisions
    reported but not ending the run (``env_kwargs`` may change any env argument).

    Returns a JSON-friendly dict: ``lap_time_error_s`` (env minus solver of the car with
    the largest absolute error, signed), ``max_abs_lap_time_error_s``,
    ``max_abs_v_error`` [m/s] (over cars and nodes), ``projections`` (number of car
    steps on which some control was projected), ``consistent`` (lap times within 1 ms,
    speeds within 0.01 m/s, no projection, no off-track or collision step), ``steps``
    and ``cars``: per car the lap times, the largest absolute error of every state over
    the nodes, the projections by limit (count and largest violation), off-track and
    collision step counts and the retirement reason.

    A solution made on another mesh or another version of its track file (see
    :meth:`~f1_marl.ocp.solution.Solution.check_mesh`) is refused with a
    :class:`~f1_marl.errors.SolutionFormatError` naming its file.
    """
    scenario: Scenario = solution.scenario
    where = solution.describe()
    names = list(scenario.car_names)
    missing = [n for n in names if n not in solution.cars]
    if missing:
        raise SolutionFormatError(
            f"{where}: no trajectory for car(s) {missing} of its scenario {scenario.name!r}"
        )
    solution.check_mesh()  # the track file may have changed since the solve
    kwargs = {"track_limits": "ignore", "collisions": "ignore", **(env_kwargs or {})}
    try:
        env = F1RacingEnv(scenario, action_mode="physical", laps=1, **kwargs)
        obs, infos = env.reset(options={"start": start_of(solution, names)})
    except F1MarlError as exc:
        raise SolutionFormatError(f"{where}: cannot replay it: {exc}") from None
    n_nodes = env.model.n_nodes
    policies = {n: ReplayPolicy(solution, n) for n in names}
    states = {n: np.full((7, n_nodes), np.nan) for n in names}
    for n in names:
        states[n][:, 0] = [infos[n]["state"][k] for k in STATE_NAMES]
    per_car = {
        n: {
            "projected_steps": 0,
            "limits": Counter(),
            "max_violation": {},
            "off_track_steps": 0,
            "collision_steps": 0,
            "retired": None,
        }
        for n in names
    }
    steps = 0
    last: dict[str, dict] = {}
    while env.agents:
        actions = {a: policies[a](obs[a], infos[a]) for a in env.agents}
        obs, _, _, _, infos = env.step(actions)
        steps += 1
        for a, info in infos.items():
            rec = per_car[a]
            states[a][:, steps] = [info["state"][k] for k in STATE_NAMES]
            if info["projections"]:
                rec["projected_steps"] += 1
                for limit, value in info["projections"].items():
                    rec["limits"][limit] += 1
                    rec["max_violation"][limit] = max(
                        rec["max_violation"].get(limit, 0.0), float(value)
                    )
            rec["off_track_steps"] += int(info["off_track"])
            rec["collision_steps"] += int(info["collision"])
            rec["retired"] = info["retired"]
            last[a] = info
    cars: dict[str, Any] = {}
    for n in names:
        ref = solution.car(n)
        env_states = states[n]
        reached = ~np.isnan(env_states[0])
        errors = np.abs(env_states[:, reached] - ref.states[:, reached]).max(axis=1)
        lap_env = last[n]["lap_times"][0] if last[n]["lap_times"] else float("nan")
        rec = per_car[n]
        cars[n] = {
            "lap_time_solver_s": ref.lap_time,
            "lap_time_env_s": lap_env,
            "lap_time_error_s": lap_env - ref.lap_time,
            "max_abs_state_error": dict(zip(STATE_NAMES, errors.tolist(), strict=True)),
            "nodes_reached": int(reached.sum()),
            "projected_steps": rec["projected_steps"],
            "projections_by_limit": dict(rec["limits"]),
            "max_violation": rec["max_violation"],
            "off_track_steps": rec["off_track_steps"],
            "collision_steps": rec["collision_steps"],
            "retired": rec["retired"],
        }
    worst = max(names, key=lambda n: abs(np.nan_to_num(cars[n]["lap_time_error_s"], nan=np.inf)))
    lap_error = cars[worst]["lap_time_error_s"]
    v_error = max(cars[n]["max_abs_state_error"]["v"] for n in names)
    projections = sum(cars[n]["projected_steps"] for n in names)
    return {
        "kind": solution.kind,
        "cars": cars,
        "steps": steps,
        "lap_time_error_s": lap_error,
        "max_abs_lap_time_error_s": abs(lap_error),
        "max_abs_v_error": v_error,
        "projections": projections,
        "consistent": bool(
            abs(lap_error) <= LAP_TIME_TOL_S
            and v_error <= V_TOL
            and projections == 0
            and not any(cars[n]["off_track_steps"] or cars[n]["collision_steps"] for n in names)
        ),
    }
