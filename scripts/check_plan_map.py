"""Checks of the RL "plan" action map before training (f1_marl.rl.plan_map).

Prints, for a scenario (default: the default scenario):

1. each car's solo optimum and its plan (the optimum of a car 2 x PLAN_EDGE_MARGIN_M
   wider), and one car alone driven by the map at zero residual: its lap against both;
2. the pair at zero residual on ``--races`` starts drawn from the scenario's ranges:
   finish share, mean laps;
3. the pair with per-step Gaussian residual noise (all three actions, or one at a time):
   finish share; a fresh PPO policy starts with std = exp(log_std_init) (0.22 at -1.5).

    python scripts/check_plan_map.py [--scenario default] [--races 16] [--seed 1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from f1_marl.benchmarking import machine_line
from f1_marl.drivers.solutions import replayed_solution
from f1_marl.env.vec_env import F1VecEnv
from f1_marl.rl.actions import LineLaw, to_env_actions
from f1_marl.rl.plan_map import plan_solutions
from f1_marl.scenario import load_scenario


def race(scenario, law, races: int, seed: int, noise: np.ndarray) -> dict:
    """Races of the learner rows of ``law`` at residual N(0, noise): finish share and the
    mean race time per car of the finished rows [s]."""
    env = F1VecEnv(scenario, races, seed=seed, learner_mode="physical")
    obs = env.reset()
    rng = np.random.default_rng(seed)
    done: dict[int, tuple] = {}
    n = obs.shape[0]
    while len(done) < n:
        residual = noise * rng.standard_normal((n, 3))
        obs, _, dones, infos = env.step(to_env_actions(residual, "plan", obs, law))
        for row in np.flatnonzero(dones):
            done.setdefault(int(row), (infos[row]["finished"], infos[row]["race_time"]))
    cars = law.plan.cars
    laps = {c: [t for r, (f, t) in done.items() if f and r % len(cars) == i]
            for i, c in enumerate(cars)}
    return {
        "finished": sum(f for f, _ in done.values()) / n,
        "laps": {c: float(np.mean(v)) if v else float("nan") for c, v in laps.items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="default")
    parser.add_argument("--races", type=int, default=16)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    print(machine_line(), time.strftime("%Y-%m-%d %H:%M"))
    scenario = load_scenario(args.scenario)
    for car in scenario.car_names:
        alone = scenario.replace(cars=(scenario.car(car),))
        optimum = replayed_solution("single", "", car, alone).car(car).lap_time
        plan = plan_solutions(alone, [car])[0].car(car).lap_time
        law = LineLaw.for_scenario(alone, [car], mapping="plan")
        lap = race(alone, law, 4, args.seed, np.zeros(3))["laps"][car]
        print(f"{car} alone: solo optimum {optimum:.4f} s, plan {plan:.4f} s, the map at zero "
              f"residual {lap:.4f} s ({100 * (lap / optimum - 1):+.3f} % of the optimum)")
    law = LineLaw.for_scenario(scenario, list(scenario.car_names), mapping="plan")
    for label, noise in (
        ("zero residual", (0.0, 0.0, 0.0)),
        ("noise 0.22 speed", (0.22, 0.0, 0.0)),
        ("noise 0.22 mguk", (0.0, 0.22, 0.0)),
        ("noise 0.22 offset", (0.0, 0.0, 0.22)),
        ("noise 0.22 all", (0.22, 0.22, 0.22)),
        ("noise 0.37 all", (0.37, 0.37, 0.37)),
    ):
        out = race(scenario, law, args.races, args.seed, np.array(noise))
        laps = ", ".join(f"{c} {t:.3f} s" for c, t in out["laps"].items())
        print(f"pair, {label}: {out['finished']:.0%} of {2 * args.races} cars finish; {laps}")


if __name__ == "__main__":
    main()
