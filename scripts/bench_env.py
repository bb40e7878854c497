"""Throughput of the F1 environments: the PettingZoo ParallelEnv (one race, two cars),
the batched simulator and the SB3 VecEnv at 1, 64 and 1024 races, and PettingZoo's
MPE2 simple_spread (2 agents) for comparison when it is installed (``pip install
mpe2``), with the ratio of the two measured alternately.

    python scripts/bench_env.py            # full table (about a minute)
    python scripts/bench_env.py --quick    # fewer steps

Times are wall-clock (``time.perf_counter``) around the step calls only (resets are
excluded for the ParallelEnv; the batched loops restart ended races inside the timed
loop, as training would); each number is the best of ``--repeats`` runs.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from f1_marl import load_scenario
from f1_marl.benchmarking import machine_line
from f1_marl.env import parallel_env
from f1_marl.ocp.guess import quasi_steady_speed
from f1_marl.sim import (
    NPX,
    build_model,
    controls_from_normalized,
    initial_state,
    put_envs,
    step,
    wake,
)


def bench_parallel_env(steps: int, actions: str, seed: int = 0) -> float:
    """Env-steps/s of F1RacingEnv (default scenario, 2 cars, walls), resets excluded."""
    env = parallel_env(track_limits="wall")
    rng = np.random.default_rng(seed)
    table = rng.uniform(-1.0, 1.0, size=(steps, 4)).astype(np.float32)
    const = np.array([0.2, 0.0, -1.0, 0.0], dtype=np.float32)
    done, elapsed = 0, 0.0
    while done < steps:
        env.reset(seed=done)
        while env.agents and done < steps:
            a = const if actions == "constant" else table[done]
            batch = {agent: a for agent in env.agents}
            t0 = time.perf_counter()
            env.step(batch)
            elapsed += time.perf_counter() - t0
            done += 1
    return done / elapsed


def bench_simulator(n_envs: int, steps: int, actions: str, seed: int = 0) -> tuple[float, float]:
    """Agent-steps/s of the batched simulator (wake, action mapping, projection, Euler
    step) with random or constant normalized actions; races in which a car stopped, or
    that reached the line, restart inside the timed loop. Returns (rate, racing share)."""
    sc = load_scenario("default")
    model = build_model(sc, walls=True)
    mesh = sc.mesh()
    v0 = quasi_steady_speed(mesh.s, mesh.curvature, mesh.slope, sc.cars[0].params)[0]
    t0_cars = np.array([c.t_init for c in sc.cars])
    fresh = initial_state(model, n_envs, v=v0, t=t0_cars)
    rng = np.random.default_rng(seed)
    if actions == "random":
        table = rng.uniform(-1.0, 1.0, size=(64, 4, n_envs, model.n_cars))
    else:
        table = np.broadcast_to(
            np.array([0.2, 0.0, -1.0, 0.0])[None, :, None, None], (1, 4, n_envs, model.n_cars)
        )
    state = fresh
    racing = 0.0
    t0 = time.perf_counter()
    for k in range(steps):
        a = table[k % len(table)]
        c_x, c_z = wake(model, state)
        u = controls_from_normalized(
            state.cars,
            a[0],
            a[1],
            a[2],
            a[3],
            c_z,
            model.curvature_cars.take(state.node, axis=0),
            model.stacked,
            NPX,
        )
        state, report = step(model, state, u, wake_now=(c_x, c_z), k2es_follows=True)
        racing += state.active.mean()
        ended = np.flatnonzero(report.finished | ~state.active.all(axis=1))
        if ended.size:
            state = put_envs(state, ended, initial_state(model, ended.size, v=v0, t=t0_cars))
    elapsed = time.perf_counter() - t0
    return steps * n_envs * model.n_cars / elapsed, racing / steps


def bench_vec_env(n_races: int, steps: int, seed: int = 0) -> float:
    """Agent-steps/s of the SB3 VecEnv (observations, rewards, infos, auto-reset)."""
    from f1_marl.env.vec_env import F1VecEnv

    venv = F1VecEnv(n_races=n_races, track_limits="wall", seed=seed)
    venv.reset()
    rng = np.random.default_rng(seed)
    table = rng.uniform(-1.0, 1.0, size=(32, venv.num_envs, 4)).astype(np.float32)
    t0 = time.perf_counter()
    for k in range(steps):
        venv.step(table[k % len(table)])
    return steps * venv.num_envs / (time.perf_counter() - t0)


def bench_mpe2(steps: int, seed: int = 0, agents: int = 2) -> float | None:
    """Env-steps/s of PettingZoo's MPE2 simple_spread (``agents`` agents, continuous
    actions, constant actions as :func:`bench_parallel_env`'s loop), or None if
    missing (``pip install mpe2``; ``simple_spread_v4`` in mpe2 1.2, ``v3`` before)."""
    try:
        from mpe2 import simple_spread_v4 as spread
    except ImportError:
        try:
            from mpe2 import simple_spread_v3 as spread
        except ImportError:
            return None
    env = spread.parallel_env(N=agents, max_cycles=10**9, continuous_actions=True)
    env.reset(seed=seed)
    for agent in env.agents:
        env.action_space(agent).seed(seed)
    actions = {a: env.action_space(a).sample() for a in env.agents}
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    return steps / (time.perf_counter() - t0)


def against_mpe2(steps: int, rounds: int) -> tuple[float, list[float]] | None:
    """The ParallelEnv's rate (random actions) over MPE2 simple_spread's with 2 agents,
    measured alternately ``rounds`` times in this process: (median ratio, ratios), or
    None without mpe2."""
    ratios = []
    for k in range(rounds):
        mpe = bench_mpe2(steps, seed=k)
        if mpe is None:
            return None
        ratios.append(bench_parallel_env(steps, "random", seed=k) / mpe)
    return float(np.median(ratios)), ratios


def best(f, repeats: int):
    """The best (highest) of ``repeats`` runs of ``f`` (first element if a tuple)."""
    results = [f() for _ in range(repeats)]
    return max(results, key=lambda r: r[0] if isinstance(r, tuple) else r)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps")
    parser.add_argument("--repeats", type=int, default=3, help="runs per number (best kept)")
    args = parser.parse_args()
    env_steps = 5_000 if args.quick else 20_000
    sim_steps = {1: 2_000, 64: 1_000, 1024: 200} if args.quick else {1: 5_000, 64: 2_000, 1024: 500}
    r = args.repeats
    rows = []
    for actions in ("constant", "random"):
        rate = best(lambda a=actions: bench_parallel_env(env_steps, a), r)
        rows.append((f"ParallelEnv, 1 race x 2 cars, {actions} actions", rate, "env-steps/s"))
    for n in (1, 64, 1024):
        for actions in ("constant", "random"):
            rate, share = best(lambda n=n, a=actions: bench_simulator(n, sim_steps[n], a), r)
            rows.append(
                (
                    f"simulator, {n} envs x 2 cars, {actions} actions ({100 * share:.0f} % racing)",
                    rate,
                    "agent-steps/s",
                )
            )
    try:
        for n in (1, 64, 1024):
            rate = best(lambda n=n: bench_vec_env(n, sim_steps[n]), r)
            rows.append((f"SB3 VecEnv, {n} races x 2 cars, random actions", rate, "agent-steps/s"))
    except ImportError:
        rows.append(("SB3 VecEnv (stable-baselines3 not installed)", float("nan"), "skipped"))
    mpe = best(lambda: bench_mpe2(env_steps), r) if bench_mpe2(10) is not None else None
    rows.append(
        (
            "MPE2 simple_spread, 2 agents"
            if mpe is not None
            else "MPE2 simple_spread (not installed: skipped)",
            mpe if mpe is not None else float("nan"),
            "env-steps/s",
        )
    )
    ratio = against_mpe2(env_steps, max(3, r))
    if ratio is not None:
        rows.append(
            (
                "ParallelEnv / MPE2 simple_spread (2 agents), alternating, median of "
                f"{len(ratio[1])} (" + ", ".join(f"{x:.2f}" for x in ratio[1]) + ")",
                ratio[0],
                "x",
            )
        )
    print(f"machine: {machine_line()}")
    width = max(len(name) for name, _, _ in rows)
    print(f"{'benchmark':<{width}}  {'rate':>12}  unit")
    for name, rate, unit in rows:
        shown = "-" if rate != rate else f"{rate:12.2f}" if unit == "x" else f"{rate:12,.0f}"
        print(f"{name:<{width}}  {shown:>12}  {unit}")


if __name__ == "__main__":
    main()
