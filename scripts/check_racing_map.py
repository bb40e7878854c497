"""Checks of the RL "racing" action map and its scripted reference, before training.

Prints, for a scenario (default: the default scenario's compact circuit):

1. the planned (quasi-steady) lap of the centerline and of the minimum-curvature line
   at several margins, with the scripted driver's margins (grip 0.9, braking 0.7,
   power 0.9) and with none: the ceiling of each reference;
2. the scripted drivers ``centerline`` and ``racingline`` in the PettingZoo env;
3. the "racing" map in the batched env at zero residual and with per-step Gaussian
   residual noise (all three actions, or one at a time): the share of races that both
   cars finish, the lead car's race time; the noise a fresh PPO policy starts with is
   std = exp(log_std_init).

    python scripts/check_racing_map.py [--scenario default] [--races 16]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from f1_marl.benchmarking import machine_line
from f1_marl.drivers.policies import CenterlinePolicy
from f1_marl.drivers.policy_eval import evaluate_drivers
from f1_marl.drivers.specs import resolve_all
from f1_marl.env.vec_env import F1VecEnv
from f1_marl.rl.actions import LineLaw, to_env_actions
from f1_marl.rl.vec_eval import evaluate_vec
from f1_marl.scenario import load_scenario


def planned_lap(scenario, line: str, margin: float, **margins: float) -> float:
    """Lap time [s] of the scripted driver's planned speed profile along its line."""
    driver = CenterlinePolicy(scenario, "A", line=line, margin=margin, **margins)
    mesh = scenario.mesh()
    y = driver.reference.y
    ds = np.diff(mesh.s) * (1.0 - 0.5 * (y[:-1] + y[1:]) * np.asarray(mesh.curvature))
    v = driver.v_target
    return float(np.sum(2.0 * ds / (v[:-1] + v[1:])))


def noisy_map(scenario, law, races: int, std: float, axes: tuple[int, ...], seed: int = 0) -> dict:
    """The "racing" map's batched evaluation with N(0, std) residuals on ``axes``."""
    rng = np.random.default_rng(seed)

    def predict(obs: np.ndarray) -> np.ndarray:
        residual = np.zeros((obs.shape[0], 3))
        if std:
            for axis in axes:
                residual[:, axis] = np.clip(rng.normal(0.0, std, obs.shape[0]), -1.0, 1.0)
        return to_env_actions(residual, "racing", obs, law)

    return evaluate_vec(predict, F1VecEnv(scenario, races, seed=3))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="default")
    parser.add_argument("--races", type=int, default=16)
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    print(machine_line())
    t0 = time.perf_counter()

    print("\nplanned lap [s] (quasi-steady profile along the line)")
    print("| line | margin [m] | driver's margins | no margins |")
    print("|---|---|---|---|")
    full = dict(grip_margin=1.0, brake_margin=1.0, power_fraction=1.0)
    for line, margin in [("centerline", 0.0), ("min-curvature", 2.0), ("min-curvature", 1.0),
                         ("min-curvature", 0.0)]:
        print(f"| {line} | {margin:g} | {planned_lap(scenario, line, margin):.3f} | "
              f"{planned_lap(scenario, line, margin, **full):.3f} |")

    print("\nscripted drivers in the PettingZoo env (4 episodes)")
    for spec in ("centerline", "racingline"):
        cars = evaluate_drivers(resolve_all({"A": spec, "B": spec}, scenario), scenario,
                                episodes=4, reference=False)["cars"]
        print(f"{spec}: " + ", ".join(
            f"{c} {m['finish_rate']:.0%} {m['mean_lap_time_s']:.3f} s" for c, m in cars.items()))

    print(f"\n'racing' map, batched env, {args.races} races: residual noise N(0, std)")
    print("| std | on | both finished | lead car [s] | B [s] |")
    print("|---|---|---|---|---|")
    law = LineLaw.for_scenario(scenario, mapping="racing")
    names = {(0, 1, 2): "all", (0,): "speed", (1,): "MGU-K", (2,): "offset"}
    for std, axes in [(0.0, (0, 1, 2)), (0.14, (0, 1, 2)), (0.22, (0, 1, 2)), (0.37, (0, 1, 2)),
                      (0.37, (0,)), (0.37, (1,)), (0.37, (2,)), (0.6, (0, 1, 2))]:
        r = noisy_map(scenario, law, args.races, std, axes)
        print(f"| {std:g} | {names[axes]} | {r['clean_rate']:.0%} | {r['lead_time_s']:.3f} | "
              f"{r['cars']['B']['mean_race_time_s']:.3f} |")
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
