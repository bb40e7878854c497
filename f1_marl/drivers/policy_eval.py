"""Policies raced against each other: the benchmark's per-car metrics, with 95 %
confidence intervals, next to the equilibria of the scenario.

:func:`evaluate_drivers` races resolved drivers (:mod:`f1_marl.drivers.specs`) for K
seeded episodes of :class:`~f1_marl.env.F1RacingEnv` (one lap, the env's default rules:
leaving the track or a collision retires the car). Replayed solutions start at their
own start state, every other car at a start drawn by ``reset(seed)`` from the
scenario's ranges. :func:`race_once` is one episode with everything recorded (the
trajectories the exploitability measure fixes).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats as sps

from f1_marl.drivers.solutions import replayed_solution
from f1_marl.drivers.specs import Driver, Progress, describe
from f1_marl.env.parallel import F1RacingEnv
from f1_marl.physics import CONTROL_NAMES, STATE_NAMES
from f1_marl.scenario import Scenario

#: A car is "in the wake" on a step where the drag reduction it feels exceeds this.
WAKE_CX = 0.01


@dataclass
class CarRun:
    """One car's episode: per-node states, and what happened."""

    states: list[list[float]] = field(default_factory=list)  # per reached node, STATE_NAMES
    nodes: list[int] = field(default_factory=list)
    controls: list[list[float]] = field(default_factory=list)  # applied, CONTROL_NAMES [SI]
    lap_time_s: float = math.nan
    race_time_s: float = math.nan
    finish_t: float = math.nan
    retired: str | None = None
    collision_steps: int = 0
    projected_steps: int = 0
    penalty_s: float = 0.0
    episode_return: float = 0.0  # sum of the env's rewards
    gap_sum_s: float = 0.0  # sum over racing steps of t - min over cars of t [s]
    gap_steps: int = 0
    wake_m: float = 0.0
    distance_m: float = 0.0
    fuel_J: float = 0.0
    k2es_J: float = 0.0
    battery_J: float = 0.0  # E_b at the end minus at the start
    overtakes_s: list[float] = field(default_factory=list)  # arc length of each pass [m]

    @property
    def finished(self) -> bool:
        return not math.isnan(self.finish_t)

    def state_array(self) -> np.ndarray:
        """(7, nodes reached) states in STATE_NAMES order."""
        return np.asarray(self.states, dtype=float).T

    def control_array(self) -> np.ndarray:
        """(5, steps) applied controls in CONTROL_NAMES order [SI]."""
        return np.asarray(self.controls, dtype=float).reshape(-1, len(CONTROL_NAMES)).T


def race_env(drivers: Mapping[str, Driver], scenario: Scenario, **env_kwargs: Any) -> F1RacingEnv:
    """The PettingZoo env of ``scenario`` in which ``drivers`` race: each car in its
    driver's action mode (``env_kwargs``: the env's other options)."""
    modes = {car: d.policy.action_mode for car, d in drivers.items()}
    return F1RacingEnv(scenario, action_mode=modes, **env_kwargs)


def fixed_starts(
    drivers: Mapping[str, Driver], starts: Mapping[str, Mapping[str, float]] | None = None
) -> dict[str, Mapping[str, float]]:
    """The start states a race fixes: each replay's own start, then ``starts``."""
    return {
        **{car: d.start for car, d in drivers.items() if d.start is not None},
        **dict(starts or {}),
    }


def race_once(
    drivers: Mapping[str, Driver],
    env: F1RacingEnv,
    seed: int,
    starts: Mapping[str, Mapping[str, float]] | None = None,
) -> dict[str, CarRun]:
    """One episode of ``drivers`` in ``env`` (seed ``seed``), every car recorded;
    ``starts`` fixes cars' start states (``{car: {"t", "v", "y", "phi", "E_b"}}``), for
    the others a replay starts at its solution's start, anything else as drawn."""
    starts = fixed_starts(drivers, starts)
    obs, infos = env.reset(seed=seed, options={"start": starts} if starts else None)
    names = list(env.possible_agents)
    runs = {n: CarRun() for n in names}
    ds = np.diff(env.model.s)
    prev = {n: infos[n] for n in names}
    t0 = {n: infos[n]["state"]["t"] for n in names}
    for n in names:
        runs[n].states.append([infos[n]["state"][k] for k in STATE_NAMES])
        runs[n].nodes.append(int(infos[n]["node"]))
    time_reward = env.reward_mode == "time"
    while env.agents:
        actions = {a: drivers[a].policy(obs[a], infos[a]) for a in env.agents}
        obs, rewards, _, _, infos = env.step(actions)
        leader_t = min(info["state"]["t"] for info in infos.values())
        for a, info in infos.items():
            run, before = runs[a], prev[a]
            x, x0 = info["state"], before["state"]
            step_m = float(ds[int(before["node"])])
            run.distance_m += step_m
            run.wake_m += step_m * (info["wake"]["C_x"] > WAKE_CX)
            run.fuel_J += x["E_f"] - x0["E_f"] if x["E_f"] >= x0["E_f"] else x["E_f"]
            run.k2es_J += x["E_K2ES"] - x0["E_K2ES"] if x["E_K2ES"] >= x0["E_K2ES"] else x["E_K2ES"]
            if time_reward:
                run.penalty_s += -float(rewards[a]) - (x["t"] - x0["t"])
            run.episode_return += float(rewards[a])
            run.gap_sum_s += x["t"] - leader_t
            run.gap_steps += 1
            run.collision_steps += int(info["collision"])
            run.projected_steps += int(bool(info["projections"]))
            for other, (t_gap, _) in info["gaps"].items():
                was = before["gaps"].get(other)
                if was is not None and was[0] > 0.0 >= t_gap:
                    run.overtakes_s.append(float(info["s"]))
            run.states.append([x[k] for k in STATE_NAMES])
            run.controls.append([info["controls"].get(k, 0.0) for k in CONTROL_NAMES])
            run.nodes.append(int(info["node"]))
            if info["finished"]:
                run.finish_t = x["t"]
                run.race_time_s = x["t"] - t0[a]
                run.lap_time_s = float(np.mean(info["lap_times"]))
            elif info["retired"] is not None:
                run.retired = info["retired"]
            prev[a] = info
    for n in names:
        first, last = runs[n].states[0], runs[n].states[-1]
        runs[n].battery_J = last[STATE_NAMES.index("E_b")] - first[STATE_NAMES.index("E_b")]
    return runs


def evaluate_drivers(
    drivers: Mapping[str, Driver],
    scenario: Scenario,
    *,
    episodes: int = 10,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    starts: Mapping[str, Mapping[str, float]] | None = None,
    reference: bool = True,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Race ``drivers`` for ``episodes`` episodes (seeds ``seed`` ..; ``starts`` fixes
    cars' start states in every episode, see :func:`race_once`) and report per car:
    ``finish_rate``, ``mean_lap_time_s`` and ``mean_race_time_s`` (finished episodes;
    with ``*_ci95`` = [low, high], Student t), ``wins``, ``final_gap_s`` (to the winner,
    both finished), ``collisions`` (episodes with a collision) and ``collision_steps``,
    ``overtakes`` (count) and ``overtakes_s`` (arc length of each [m]), ``retired``
    (reason -> count), ``energy`` (mean fuel used, battery change and K2ES [MJ]),
    ``wake_share`` (of the distance driven with C_x > 0.01), ``projected_steps`` and
    ``penalty_s`` (per episode, means), ``mean_return`` (the env's rewards summed),
    ``mean_gap_to_leader_s`` (t - the earliest car's t at the common node, mean over
    the racing steps and episodes); with ``reference`` also ``solo_lap_time_s``,
    ``nash_lap_time_s`` (None when no Nash solution is stored or cached) and the
    driven lap's gaps to them (``gap_to_solo_s``, ``gap_to_nash_s``)."""
    if not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    env = race_env(drivers, scenario, **dict(env_kwargs or {}))
    names = list(env.possible_agents)
    runs: list[dict[str, CarRun]] = []
    winners: list[str | None] = []
    for ep in range(episodes):
        race = race_once(drivers, env, seed + ep, starts)
        runs.append(race)
        done = {n: r.finish_t for n, r in race.items() if r.finished}
        winners.append(min(done, key=done.get) if done else None)
        if progress:
            laps = ", ".join(
                f"{n} {r.lap_time_s:.3f} s" if r.finished else f"{n} {r.retired}"
                for n, r in race.items()
            )
            progress(f"episode {ep + 1}/{episodes} (seed {seed + ep}): {laps}")
    cars = {n: _car_metrics(n, runs, winners) for n in names}
    for n in names:  # a driver's own figures (the receding-horizon drivers' solves)
        report = getattr(drivers[n].policy, "report", None)
        if callable(report):
            cars[n].update(report())
    if reference:
        _add_reference(cars, scenario, progress)
    return {
        "scenario": scenario.name,
        "episodes": episodes,
        "seed": seed,
        "policies": describe(drivers),
        "cars": cars,
        "winners": winners,
    }


def _car_metrics(name: str, runs: list[dict[str, CarRun]], winners: list) -> dict[str, Any]:
    mine = [race[name] for race in runs]
    done = [r for r in mine if r.finished]
    gaps = [
        r.finish_t - race[w].finish_t
        for race, r, w in zip(runs, mine, winners, strict=True)
        if r.finished and w is not None
    ]
    laps = [r.lap_time_s for r in done]
    races = [r.race_time_s for r in done]
    passes = [s for r in mine for s in r.overtakes_s]
    return {
        "finish_rate": len(done) / len(mine),
        "mean_lap_time_s": _mean(laps),
        "lap_time_ci95_s": ci95(laps),
        "mean_race_time_s": _mean(races),
        "race_time_ci95_s": ci95(races),
        "wins": sum(w == name for w in winners),
        "final_gap_s": _mean(gaps),
        "collisions": sum(r.collision_steps > 0 for r in mine),
        "collision_steps": sum(r.collision_steps for r in mine),
        "overtakes": len(passes),
        "overtakes_s": passes,
        "retired": dict(Counter(r.retired for r in mine if r.retired is not None)),
        "energy": {
            "fuel_MJ": _mean([r.fuel_J / 1e6 for r in mine]),
            "battery_change_MJ": _mean([r.battery_J / 1e6 for r in mine]),
            "k2es_MJ": _mean([r.k2es_J / 1e6 for r in mine]),
        },
        "wake_share": _mean([r.wake_m / r.distance_m for r in mine if r.distance_m > 0]),
        "projected_steps": _mean([r.projected_steps for r in mine]),
        "penalty_s": _mean([r.penalty_s for r in mine]),
        "mean_return": _mean([r.episode_return for r in mine]),
        "mean_gap_to_leader_s": _mean([r.gap_sum_s / r.gap_steps for r in mine if r.gap_steps]),
    }


def _add_reference(cars: dict[str, dict], scenario: Scenario, progress: Progress | None) -> None:
    """Each car's solo lap (solved once and cached) and Nash lap (when stored or
    cached: a Nash solve takes minutes, ``--policy CAR=nash`` once caches it), and the
    gaps of the driven lap to them."""
    for car, entry in cars.items():
        lap = entry["mean_lap_time_s"]
        solo = replayed_solution("single", "", car, scenario, progress=progress)
        nash = replayed_solution("nash", "", car, scenario, progress=progress, solve=False)
        for name, sol in (("solo", solo), ("nash", nash)):
            ref = None if sol is None else sol.car(car).lap_time
            entry[f"{name}_lap_time_s"] = ref
            entry[f"gap_to_{name}_s"] = None if ref is None else lap - ref


def ci95(values: list[float]) -> list[float] | None:
    """95 % confidence interval of the mean (Student t), None for fewer than 2 values."""
    n = len(values)
    if n < 2:
        return None
    mean = float(np.mean(values))
    half = float(sps.t.ppf(0.975, n - 1) * np.std(values, ddof=1) / math.sqrt(n))
    return [mean - half, mean + half]


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else math.nan
